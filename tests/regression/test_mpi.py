"""The discharge on YADE's MPI decomposition (``mpi=1``, yade_scripts/parallel/mpi_run.py) against serial.

The scene is the regression tier's (``scenes.TEST_SCENE``: Ds 12.5 mm, Do 5 mm, z0 12.5 mm, about
1600 grains), from the packing the baseline discharge builds (this file shares its xdist group and
work folder); 3 ranks (a master holding the walls, two workers splitting the grains along
z) oversubscribe this machine's cores: this checks correctness, not speed.

* Step for step: a serial run and an MPI run that both start the discharge from fresh contacts
  (``clear_contacts=1``; a split otherwise loses part of the contacts' shear history) follow one
  trajectory to round-off.  Measured here: every column of the time series agrees to 2e-8 of its
  scale over samples 1-3 (1545 steps after the plug opens; sample 0 is the common start), 1e-6 at
  the fourth, 6e-5 at the fifth; then the two flows diverge as any two granular flows do.  The
  test asks 1e-6 up to sample 3.  This covers the partial wall forces summed on the master
  (pressures), the merged contacts (energies, overlaps from the contact forces), the crossings.
* Every step counted: over the 0.03 s of the MPI run (6180 steps, the first grains removed below
  the orifice and erased on every rank), the grains the workers own are exactly the master's
  list at every step (number, sum and sum of squares of their ids).
* What it cannot run is refused by name (checkpoints), and so are the two launch mistakes.

About 2 minutes on one core besides the baseline's fill.  Agreement over a whole discharge, within the measured seed spread,
is the benchmark results/benchmarks/mpi/ (a longer run than a test can afford).
"""
import os

import numpy as np
import pytest

from scenes import TEST_SCENE, mpiexec_executable, run_yade, run_yade_mpi, scene_words

from analysis.runs.io import load_run

pytestmark = pytest.mark.yade

STOP = 0.03
EXACT_SAMPLES = 4          # samples 0..3
EXACT_TOL = 1e-6


def _ok(proc):
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return proc


@pytest.fixture(scope="module")
def runs(baseline, workdir):
    """The serial and the MPI run of the test scene; the baseline's packing is in ``workdir``'s cache."""
    if mpiexec_executable() is None:
        pytest.fail("mpiexec is missing: Debian's yade depends on python3-mpi4py, which brings OpenMPI")
    assert TEST_SCENE["stop_time"] > STOP
    root = os.path.join(workdir, "mpi")
    cache = os.path.join(workdir, "cache")
    words = scene_words("mpi", stop_time=STOP) + [f"cache_dir={cache}", "clear_contacts=1"]
    _ok(run_yade("silo_run.py", words + [f"results_dir={root}/serial"]))
    _ok(run_yade_mpi("silo_run.py", words + [f"results_dir={root}/mpi", "mpi=1", "mpi_count_every_step=1"]))
    out = {"serial": load_run(f"{root}/serial/mpi"), "mpi": load_run(f"{root}/mpi/mpi"), "root": root, "words": words}
    assert out["serial"].meta["packing_reused"] and out["mpi"].meta["packing_reused"], "the baseline's packing was not used"
    return out


def test_the_mpi_run_is_the_serial_run_step_for_step(runs):
    s, m = runs["serial"], runs["mpi"]
    assert s.meta["status"] == m.meta["status"] == "complete"
    assert m.meta["mpi"]["ranks"] == 3 and m.meta["mpi"]["workers"] == 2
    assert sum(m.meta["mpi"]["grains_per_worker_at_split"]) == m.meta["grains"] == s.meta["grains"]
    a, b = s.timeseries, m.timeseries
    assert len(a) == len(b) and np.allclose(a["time_s"], b["time_s"])
    worst = {}
    for col in a.columns:
        if not np.issubdtype(a[col].dtype, np.number):
            continue
        x, y = a[col].to_numpy()[:EXACT_SAMPLES], b[col].to_numpy()[:EXACT_SAMPLES]
        scale = max(np.abs(a[col].to_numpy()).max(), 1e-300)
        worst[col] = float(np.abs(x - y).max() / scale)
    bad = {k: v for k, v in worst.items() if not v <= EXACT_TOL}      # a NaN fails too
    assert not bad, f"serial and MPI differ in the first {EXACT_SAMPLES} samples beyond {EXACT_TOL}: {bad}"
    # the comparison has teeth: the energies and pressures move between samples by far more than the tolerance
    for col in ("kinetic_translational_J", "elastic_normal_J", "base_force_N", "wall_sigma_rr_mean_Pa"):
        x = a[col].to_numpy()[:EXACT_SAMPLES]
        assert np.abs(np.diff(x)).max() > 100 * EXACT_TOL * np.abs(x).max(), col


def test_every_step_the_workers_own_exactly_the_masters_grains(runs):
    m = runs["mpi"].meta
    # a violation stops the run with an error (the fixture's run would have failed); here: every step was counted
    assert m["mpi"]["steps_counted"] == m["steps"] > 6000
    assert len(runs["mpi"].removals) > 0, "no grain was removed: the erase on every rank was not exercised"


@pytest.mark.parametrize("how, extra, ranks, says", [
    ("checkpoints under mpi", ["mpi=1", "checkpoint_interval=0.01"], 3, "checkpoint_interval = 0.01"),
    ("mpi on one rank", ["mpi=1"], 1, "at least 2 MPI ranks"),
    ("ranks without mpi=1", [], 2, "without mpi=1"),
])
def test_what_mpi_cannot_run_is_refused_by_name(runs, how, extra, ranks, says):
    proc = run_yade_mpi("silo_run.py", runs["words"] + [f"results_dir={runs['root']}/refused"] + extra,
                        ranks=ranks, timeout=120, slots=1)      # refused before any step: one slot is enough
    assert proc.returncode != 0, how
    assert says in proc.stdout + proc.stderr, (how, proc.stdout[-2000:], proc.stderr[-2000:])
