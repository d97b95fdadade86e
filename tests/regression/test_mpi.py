"""The discharge on YADE's MPI decomposition (``mpi=1``, yade_scripts/parallel/mpi_run.py) against serial.

The scene is the regression tier's (``scenes.TEST_SCENE``: Ds 12.5 mm, Do 5 mm, z0 12.5 mm, about
1600 grains), from the packing the baseline discharge builds (this file shares its xdist group and
work folder); 3 ranks (a master holding the walls, two workers splitting the grains along
z) oversubscribe this machine's cores: this checks correctness, not speed.

* Step for step: a serial run and an MPI run that both start the discharge from fresh contacts
  (``clear_contacts=1``; a split otherwise loses part of the contacts' shear history) follow one
  trajectory to round-off.  Measured here (the workers sampling their own grains, no merge): every
  column of the time series agrees to the file's 9 digits at samples 1-2 (sample 0 is the common
  start), to 5e-9 of its scale at sample 3, 2e-7 at the fourth, 3e-6 at the fifth; then the two flows
  diverge as any two granular flows do.  The test asks 1e-6 up to sample 3, the integer columns
  equal, and the same crossings (grains, order, times) while the flows agree.  This covers the
  workers' parts reduced on the master (energies, pressures, overlaps), the crossings kept from
  the grains whose side changed, and that no scene is merged.
* Every step counted: over the 0.03 s of the MPI run (6180 steps, the first grains removed below
  the orifice and erased on every rank), the grains the workers own are exactly the master's
  list at every step (number, sum and sum of squares of their ids).
* Independent of chaos (``mpi_verify=1``, steady flow to 0.035 s): at every sample the scene is
  also merged and sampled serially; the reduced parts must equal it (counts) or agree to 1e-9 (sums;
  measured 6e-15; an extreme of numpy's per-contact arithmetic once differed by one ulp), and every
  grain put back must sit where ``feed.place`` puts it
  over the merged column.
* What it cannot run is refused by name (the reference mode's cleared contacts with checkpoints), and so
  are the two launch mistakes.

About 4 minutes on one core besides the baseline's fill.  Agreement over a whole discharge, within the measured seed spread,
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
    assert m.meta["mpi"]["merges"] == 0, "the workers sample their own grains: no scene is merged"
    for col in ("grains_inside", "grains_in_flight", "base_contacts", "wall_contacts", "base_seam_doubles"):
        assert np.array_equal(a[col].to_numpy()[:EXACT_SAMPLES], b[col].to_numpy()[:EXACT_SAMPLES]), col
    bad = {k: v for k, v in worst.items() if not v <= EXACT_TOL}      # a NaN fails too
    assert not bad, f"serial and MPI differ in the first {EXACT_SAMPLES} samples beyond {EXACT_TOL}: {bad}"
    # the comparison has teeth: the energies and pressures move between samples by far more than the tolerance
    for col in ("kinetic_translational_J", "elastic_normal_J", "base_force_N", "wall_sigma_rr_mean_Pa"):
        x = a[col].to_numpy()[:EXACT_SAMPLES]
        assert np.abs(np.diff(x)).max() > 100 * EXACT_TOL * np.abs(x).max(), col


def test_the_crossings_ledger_kept_from_the_workers_is_the_serial_one_while_the_flows_agree(runs):
    s, m = runs["serial"], runs["mpi"]
    # the first crossings come at sample 4 (12 of them), 22 by sample 7, where the crossing times (9 digits in
    # the file) differ by 3.8e-9 s (measured): the same grains cross in the same order, at the same times
    t_end = s.timeseries["time_s"].to_numpy()[EXACT_SAMPLES + 3]
    a, b = s.crossings[s.crossings["time_s"] < t_end], m.crossings[m.crossings["time_s"] < t_end]
    assert len(a) > 15, "too few crossings to compare: the test scene's plug opens too late"
    assert a["grain_id"].tolist() == b["grain_id"].tolist() and a["direction"].tolist() == b["direction"].tolist()
    assert np.allclose(a["time_s"], b["time_s"], rtol=0, atol=1e-8)


def test_every_step_the_workers_own_exactly_the_masters_grains(runs):
    m = runs["mpi"].meta
    # a violation stops the run with an error (the fixture's run would have failed); here: every step was counted
    assert m["mpi"]["steps_counted"] == m["steps"] > 6000
    assert len(runs["mpi"].removals) > 0, "no grain was removed: the erase on every rank was not exercised"


VERIFY_STOP = 0.035         # the first put-backs at 0.025 s (the test scene's grains reach the removal plane)


@pytest.fixture(scope="module")
def verified(runs, workdir):
    """Steady flow under MPI with ``mpi_verify=1``: every sample also merged and sampled serially."""
    root = os.path.join(workdir, "mpi_verify")
    words = scene_words("verify", stop_time=VERIFY_STOP, feed=True) + [f"cache_dir={os.path.join(workdir, 'cache')}"]
    _ok(run_yade_mpi("silo_run.py", words + [f"results_dir={root}", "mpi=1", "mpi_verify=1"]))
    return load_run(os.path.join(root, "verify"))


def test_the_workers_parts_are_the_merged_scenes_to_round_off_and_their_put_backs_the_serial_ones(verified):
    """The check that does not depend on chaos: the reduced parts against the serial parts of the same
    scene merged (every contact once: a pair split between workers and counted twice would be off by
    about 5 % in the elastic energy), counts equal, sums within 1e-9 (measured: 6e-15), and
    each grain put back at the height ``feed.place`` gives over the merged column (the run stops with an
    error otherwise)."""
    m = verified.meta
    assert m["status"] == "complete" and verified.params.feed
    v = m["mpi"]["verify"]
    assert v["samples"] == len(verified.timeseries) - 1 == m["mpi"]["merges"]       # every sample after the split
    assert v["put_backs_checked"] == len(verified.insertions) > 10
    diffs = v["largest_relative_difference"]
    for key in ("EnergyRecorder.normal_all", "EnergyRecorder.shear_all", "EnergyRecorder.all[1]",
                "PressureRecorder.band_szz", "PressureRecorder.bottom_szz"):
        assert diffs[key] <= 1e-9, (key, diffs[key])


@pytest.mark.parametrize("how, extra, ranks, says", [
    ("checkpoints of the reference mode", ["mpi=1", "checkpoint_interval=0.01"], 3,      # words: clear_contacts=1
     "clear_contacts=1 with checkpoint_interval = 0.01"),
    ("mpi on one rank", ["mpi=1"], 1, "at least 2 MPI ranks"),
    ("ranks without mpi=1", [], 2, "without mpi=1"),
])
def test_what_mpi_cannot_run_is_refused_by_name(runs, how, extra, ranks, says):
    proc = run_yade_mpi("silo_run.py", runs["words"] + [f"results_dir={runs['root']}/refused"] + extra,
                        ranks=ranks, timeout=120, slots=1)      # refused before any step: one slot is enough
    assert proc.returncode != 0, how
    assert says in proc.stdout + proc.stderr, (how, proc.stdout[-2000:], proc.stderr[-2000:])
