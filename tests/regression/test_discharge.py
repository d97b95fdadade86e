"""Regression tier: short discharges of the test scene in YADE (about 1600 grains each).

The flow-rate check is test_precision.py (steady flow, golden spreads of 20 seeds from
`make golden`); this file checks what one short free discharge must get right.  Energy
tolerances are stated beside each test with where they come from.
"""
import json
import os

import numpy as np
import pytest

import budget
from scenes import REPO, discharge, run_yade, scene_words

from analysis.runs.io import load_run

pytestmark = pytest.mark.yade


def test_baseline_is_complete_and_grains_stay_inside(baseline):
    run = baseline
    assert run.meta["status"] == "complete"
    assert run.meta["stop_reason"] == "stop_time"
    p = run.params
    # the guard (silo_guard) checked every sample; check the snapshots independently
    rw = 0.5 * p.silo_diameter * 1.01 + 0.5 * p.grain_diameter
    for key, a in run.snapshots.items():
        if not key.startswith("t"):
            continue
        r = np.hypot(a[:, 0], a[:, 1])
        assert r.max() < rw, key
        below = a[:, 2] < -0.5 * p.grain_diameter
        assert np.all(r[below] < 0.5 * p.orifice_diameter + p.grain_diameter), key
    # before the plug opened nothing had left, and grains did leave afterwards
    ts = run.timeseries
    assert ts["discharged_mass_kg"].iloc[0] == 0
    assert ts["discharged_mass_kg"].iloc[-1] > 0.05 * run.initial_mass   # about 12 % leave in 0.15 s
    n0 = run.measured["grains"]
    assert int(run.crossings["direction"].sum()) == n0 - ts["grains_inside"].iloc[-1]
    assert len(run.removals) == n0 - ts["grains_inside"].iloc[-1] - ts["grains_in_flight"].iloc[-1]


GOLDEN_DISCHARGE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "golden", "discharge")


def test_the_test_scene_discharges_as_the_golden_discharge_byte_for_byte(baseline):
    """The baseline's samples up to 0.0425 s are, line for line, what the code of 2026-12-21 (afe7cfc, before the
    surcharge's lid existed) wrote for the same scene and packing (``golden/discharge``: its timeseries,
    crossings and removals).  A change that moves any number of the default scene fails here, the lid
    with P = 0 included.  Regenerate only with a change meant to move them: run ``silo_run.py`` with
    ``scene_words("p0", stop_time=0.04, snapshot_times=[0.0])`` on the tier's packing and copy the three files."""
    with open(os.path.join(GOLDEN_DISCHARGE, "timeseries.csv")) as fh:
        t_end = float(fh.read().splitlines()[-1].split(",")[0])     # the golden run's last sample
    for name in sorted(os.listdir(GOLDEN_DISCHARGE)):
        with open(os.path.join(GOLDEN_DISCHARGE, name)) as fh:
            golden = fh.read().splitlines()
        with open(os.path.join(baseline.path, name)) as fh:
            ours = fh.read().splitlines()
        assert len(golden) > 3 and len(ours) >= len(golden), f"{name}: {len(ours)} lines, the golden has {len(golden)}"
        for k, (g, o) in enumerate(zip(golden, ours)):
            assert o == g, f"{name} line {k + 1} differs from the golden discharge:\n ours   {o[:200]}\n golden {g[:200]}"
        if len(ours) > len(golden):     # the golden run's last sample: the baseline's next line is later
            t_next = float(ours[len(golden)].split(",")[0])
            assert t_next > t_end, f"{name}: the baseline has a line at {t_next} s that the golden lacks"


@pytest.fixture(scope="module")
def from_cache(baseline, workdir):
    """A short run of the baseline's scene from its cached packing (the baseline filled its own): 0.02 s."""
    return discharge(os.path.join(workdir, "runs"), "twice", fill_seed=1, stop_time=0.02)


def test_same_seed_one_thread_is_deterministic(baseline, from_cache):
    """A second run from the same packing, now read from the cache and stopped earlier, repeats the baseline
    exactly (the baseline against the golden discharge holds the code against its past; this, the cached
    packing against the packing the fill left in memory)."""
    again = load_run(from_cache)
    assert again.meta["packing_reused"] is True and baseline.meta["packing_reused"] is False
    n = len(again.timeseries)
    assert n > 5
    a = again.timeseries
    b = baseline.timeseries.iloc[:n]
    assert list(a.columns) == list(b.columns)
    assert np.array_equal(a.to_numpy(), b.to_numpy(), equal_nan=True)


def test_a_complete_run_is_rerun_beside_itself_and_a_folder_of_another_run_is_refused(from_cache, workdir):
    """A folder is its run: the same command again reproduces it byte for byte beside it and leaves it as it
    was (meta.json too); the same folder asked for another run (stop_time) is refused, naming the field."""
    runs, folder = os.path.join(workdir, "runs"), from_cache
    files = sorted(os.listdir(folder))
    before = {f: open(os.path.join(folder, f), "rb").read() for f in files}
    proc = run_yade("silo_run.py", scene_words("twice", fill_seed=1, stop_time=0.02) + [f"results_dir={runs}"])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "reproduced" in proc.stdout and "byte for byte" in proc.stdout, proc.stdout[-3000:]
    assert {f: open(os.path.join(folder, f), "rb").read() for f in sorted(os.listdir(folder))} == before
    assert not os.path.exists(os.path.join(runs, ".rerun", "twice"))
    proc = run_yade("silo_run.py", scene_words("twice", fill_seed=1, stop_time=0.03) + [f"results_dir={runs}"])
    assert proc.returncode == 2, proc.stdout[-3000:]
    assert "stop_time: 0.02 there, 0.03 here" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert {f: open(os.path.join(folder, f), "rb").read() for f in sorted(os.listdir(folder))} == before


def test_contact_model_is_the_papers():
    from scenes import run_yade
    proc = run_yade("contact_checks.py", [], threads=1, timeout=300)
    line = [l for l in proc.stdout.splitlines() if l.startswith("CONTACT_CHECKS ")]
    assert line, proc.stdout[-2000:] + proc.stderr[-2000:]
    c = json.loads(line[0].split(" ", 1)[1])
    e = c["restitution_target"]
    assert c["grain_restitution"] == pytest.approx(e, rel=0.01)
    assert c["grain_restitution_fine_dt"] == pytest.approx(e, rel=0.01)
    assert c["wall_restitution"] == pytest.approx(e, rel=0.01)
    assert c["kn_grain_yade"] == pytest.approx(c["kn_grain_paper"], rel=1e-6)
    assert c["kn_wall_yade"] == pytest.approx(c["kn_wall_expected"], rel=1e-6)
    assert c["resting_contacts"] == 1
    assert c["resting_overlap_m"] == pytest.approx(c["resting_overlap_hertz_Rstar_r_m"], rel=0.01)
    assert abs(c["resting_overlap_m"] / c["resting_overlap_hertz_Rstar_2r3_m"] - 1) > 0.05
    # the stored tangential energy is the spring's: the viscous part of the shear force stores none
    assert c["shear_energy_accessor_J"] == pytest.approx(c["shear_energy_elastic_J"], rel=1e-9)
    assert abs(c["shear_energy_total_force_J"] / c["shear_energy_elastic_J"] - 1) > 1e-3, c


def test_bad_parameters_stop_yade_before_it_runs(workdir):
    from scenes import run_yade
    proc = run_yade("silo_run.py", ["orifice_diameter=0.02", f"results_dir={workdir}/bad"], timeout=120)
    assert proc.returncode == 2, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "[params] error: orifice_diameter = 0.02 is not allowed" in proc.stderr
    assert not os.path.exists(os.path.join(workdir, "bad"))


def test_an_interrupted_run_is_never_marked_complete(baseline, workdir):
    """SIGTERM during the discharge: meta.json says 'interrupted' and the readers refuse the run."""
    import signal
    import subprocess
    from scenes import SCRIPTS
    from analysis.runs.io import RunError
    from scenes import scene_words
    words = scene_words("killed", fill_seed=1, stop_time=5.0)
    proc = budget.popen(["yade", "-n", "-j", "1", "-x", os.path.join(SCRIPTS, "silo_run.py")] + words
                        + [f"results_dir={workdir}/runs"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                        env=dict(os.environ, PYTHONPATH=REPO))
    meta = os.path.join(workdir, "runs", "killed", "meta.json")
    # wait until the discharge has started (the run says so when the plug opens), then stop it
    seen = []
    for line in proc.stdout:
        seen.append(line)
        if line.startswith("[discharge] plug open"):
            break
    assert proc.poll() is None, "".join(seen)[-2000:]
    with open(meta) as fh:
        assert json.load(fh)["status"] == "running"
    proc.send_signal(signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=budget.timeout(120))
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    finally:
        budget.release(proc)
    assert proc.returncode != 0, out[-2000:]
    with open(meta) as fh:
        assert json.load(fh)["status"] == "interrupted"
    with pytest.raises(RunError, match="'interrupted', not 'complete'"):
        load_run(os.path.join(workdir, "runs", "killed"))


def test_square_orifice_and_vtk_output(baseline, workdir):
    """The square orifice option discharges from the same packing; VTK files come when asked."""
    run = load_run(discharge(os.path.join(workdir, "runs"), "square", fill_seed=1, orifice_shape="square",
                             orifice_diameter=4.5e-3, stop_time=0.05, vtk_interval=0.025))
    assert run.meta["packing_reused"] is True
    assert run.meta["derived"]["orifice_area_m2"] == pytest.approx(4.5e-3 ** 2)
    assert int(run.crossings["direction"].sum()) > 10
    vtk = os.listdir(os.path.join(run.path, "vtk"))
    assert any(f.endswith(".vtu") or f.endswith(".vtk") for f in vtk), vtk
