"""Checkpoints: a killed or terminated discharge resumes to the same bytes as an uninterrupted run.

A small scene (Ds = 9 mm, Do = 3.5 mm, z0 = 8 mm: about 560 grains, 0.08 s of discharge,
a checkpoint every 0.02 s) keeps the tier short.  It runs in steady flow (``feed``), so the
grains put back and the random generator that places them go through the checkpoints too.  Same seed, one thread: the resumed run's
time series, crossings, removals and wall bands must equal the uninterrupted run's byte for
byte (sim/checkpoint.py: a run reloads what it saved, so both carry on from the same bytes).  The same
scene as a free discharge under a surcharge checks that the lid's load survives the reloads.
"""
import json
import math
import os
import shutil
import signal
import subprocess
import time

import pytest

import budget
from scenes import CHECKPOINT_SCENE, REPO, SCRIPTS, same_files, yade_executable

from analysis.runs.io import load_run

from yade_scripts.contract import SiloParams
from yade_scripts.contract.words import to_words

pytestmark = pytest.mark.yade
SMALL = CHECKPOINT_SCENE


def start(results, cache, name="ckpt", **over):
    words = to_words(SiloParams.from_dict(dict(SMALL, run_name=name, **over)), only_changed=True)
    cmd = [yade_executable(), "-n", "-j", "1", "-x", os.path.join(SCRIPTS, "silo_run.py")] + words + \
          [f"results_dir={results}", f"cache_dir={cache}"]
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=REPO)
    return budget.popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=REPO)


def finish(proc, timeout=600):
    try:
        out, _ = proc.communicate(timeout=budget.timeout(timeout))
    except subprocess.TimeoutExpired:
        proc.kill()                        # the safety net fired: end the process before its slot is given back
        proc.communicate()
        raise
    finally:
        budget.release(proc)
    return proc.returncode, out


def wait_for_checkpoint(folder, timeout=300):
    """Block until the run's checkpoint pointer names a snapshot; return the pointer."""
    t0, timeout = time.time(), budget.timeout(timeout)
    path = os.path.join(folder, "checkpoint", "current.json")
    while time.time() - t0 < timeout:
        try:
            with open(path) as fh:
                cur = json.load(fh)
            return cur
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.2)
    raise AssertionError(f"no checkpoint in {folder} after {timeout} s")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run (it writes and reloads its checkpoints) and its cache."""
    root = tmp_path_factory.mktemp("ckpt")
    cache = str(root / "cache")
    rc, out = finish(start(str(root / "ref"), cache))
    assert rc == 0, out[-3000:]
    folder = str(root / "ref" / "ckpt")
    with open(os.path.join(folder, "meta.json")) as fh:
        meta = json.load(fh)
    with open(os.path.join(folder, "timeseries.csv")) as fh:
        last = sum(1 for _ in fh) - 2                     # index of the last sample (header, sample 0)
    # one checkpoint every 8 samples (0.02 s / 2.5 ms), none at the stopping sample
    assert meta["status"] == "complete" and meta["checkpoints"]["written"] == (last - 1) // 8 >= 3, meta["checkpoints"]
    assert not os.path.exists(os.path.join(folder, "checkpoint")), "a complete run keeps no checkpoint"
    return root, cache, folder


def test_sigkill_after_a_checkpoint_then_resume_gives_the_same_bytes(reference):
    root, cache, ref = reference
    res = str(root / "killed")
    proc = start(res, cache)
    cur = wait_for_checkpoint(os.path.join(res, "ckpt"))
    time.sleep(1.0)                                       # past the checkpoint: that work is lost
    proc.send_signal(signal.SIGKILL)
    finish(proc)
    with open(os.path.join(res, "ckpt", "meta.json")) as fh:
        assert json.load(fh)["status"] == "running"        # never marked complete
    # a kill during the next checkpoint write leaves a half-written snapshot: it must be ignored
    half = os.path.join(res, "ckpt", "checkpoint", f".step-{cur['iter'] + 4000:012d}.tmp-99999")
    os.makedirs(half)
    with open(os.path.join(half, "scene.yade.gz"), "wb") as fh:
        fh.write(b"\x1f\x8b truncated")
    rc, out = finish(start(res, cache))
    assert rc == 0, out[-3000:]
    assert "[resume] from step-" in out
    same_files(ref, os.path.join(res, "ckpt"))
    with open(os.path.join(res, "ckpt", "meta.json")) as fh:
        meta = json.load(fh)
    assert meta["status"] == "complete" and len(meta["resumes"]) == 1
    assert meta["resumes"][0]["checkpoint"] == cur["dir"] or meta["resumes"][0]["discharge_time_s"] >= cur["discharge_time_s"]
    # each stretch's threads, and where the second starts on the discharge's wall clock (the checkpoint's)
    assert meta["first_stretch_threads"] == 1 and meta["resumes"][0]["threads"] == 1
    assert 0 < meta["resumes"][0]["wall_time_at_resume_s"] < meta["discharge_wall_time_s"]


def test_sigterm_writes_a_checkpoint_marks_interrupted_and_resumes(reference):
    root, cache, ref = reference
    res = str(root / "term")
    proc = start(res, cache)
    wait_for_checkpoint(os.path.join(res, "ckpt"))
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    rc, out = finish(proc)
    assert rc == 4, out[-3000:]
    folder = os.path.join(res, "ckpt")
    with open(os.path.join(folder, "meta.json")) as fh:
        meta = json.load(fh)
    assert meta["status"] == "interrupted" and "resume" in meta["error"]
    with open(os.path.join(folder, "checkpoint", "current.json")) as fh:
        cur = json.load(fh)
    assert cur["reason"].startswith("signal")
    # a serial run's key digests the scene's code and not the MPI mode's: a change there refuses no serial checkpoint
    assert "yade_scripts/sim/discharge.py" in cur["key"]["code"]
    assert not any(f.startswith("yade_scripts/parallel/") for f in cur["key"]["code"])
    rc, out = finish(start(res, cache))
    assert rc == 0, out[-3000:]
    same_files(ref, folder)          # it stopped at its next scheduled checkpoint: the same computation


#: the forced run: SMALL's scene as a free discharge under a 1-kPa lid
FORCED = {"feed": False, "surcharge_pressure": 1.0e3, "timestep_fraction": 0.27}


def test_a_forced_run_keeps_its_load_across_reloads_and_resumes_to_the_same_bytes(reference):
    """The lid's load is a permanent force, which O.save does not keep: every checkpoint reload must put it
    back.  The uninterrupted run reloads at each of its checkpoints; after each one the grains still hold the
    lid with P As (within 10 % on average, above half of it at every sample; without the load they would hold
    only the lid's 0.7 % weight).  This short column on the rough wall jams under the lid within a few
    hundredths of a second (the wall holds the load), so the lid's work need not grow.  A run stopped by
    SIGTERM and resumed gives the same bytes."""
    root, cache, _ = reference
    rc, out = finish(start(str(root / "forced-ref"), cache, name="forced", **FORCED))
    assert rc == 0, out[-3000:]
    ref = os.path.join(root, "forced-ref", "forced")
    ts = load_run(ref).timeseries
    load = FORCED["surcharge_pressure"] * math.pi * (0.5 * SMALL["silo_diameter"]) ** 2
    after = ts[ts["time_s"] > SMALL["checkpoint_interval"] + 1e-9]
    assert len(after) > 10
    assert after["lid_grain_force_N"].mean() == pytest.approx(load, rel=0.1), after["lid_grain_force_N"].describe()
    assert (after["lid_grain_force_N"] > 0.5 * load).all(), after["lid_grain_force_N"].describe()
    res = str(root / "forced-term")
    proc = start(res, cache, name="forced", **FORCED)
    wait_for_checkpoint(os.path.join(res, "forced"))
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    rc, out = finish(proc)
    assert rc == 4, out[-3000:]
    rc, out = finish(start(res, cache, name="forced", **FORCED))
    assert rc == 0 and "[resume] from step-" in out, out[-3000:]
    for f in ("timeseries.csv", "crossings.csv", "removals.csv", "wall_bands.csv"):
        with open(os.path.join(ref, f), "rb") as fa, open(os.path.join(res, "forced", f), "rb") as fb:
            assert fa.read() == fb.read(), f"{f} differs between the uninterrupted and the resumed forced run"


def test_a_checkpoint_of_another_scene_definition_is_refused(reference):
    root, cache, ref = reference
    res = str(root / "other")
    proc = start(res, cache)
    wait_for_checkpoint(os.path.join(res, "ckpt"))
    proc.send_signal(signal.SIGKILL)
    finish(proc)
    rc, out = finish(start(res, cache, friction_wall=0.4))      # same folder name, other physics
    assert rc == 2
    assert "refused" in out and "friction_wall: 0.5 there, 0.4 here" in out    # the folder holds another run
    rc, out = finish(start(res, cache))
    assert rc == 0, out[-3000:]                                  # the original definition still resumes
    shutil.rmtree(res, ignore_errors=True)


def fill_only(cache, sig=None, **over):
    words = to_words(SiloParams.from_dict(dict(SMALL, run_name="fill", fill_checkpoint_interval=0.02, **over)),
                     only_changed=True)
    cmd = [yade_executable(), "-n", "-j", "1", "-x", os.path.join(SCRIPTS, "silo_run.py")] + words + \
          [f"cache_dir={cache}", "fill_only=1", f"results_dir={cache}/runs"]
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=REPO)
    return budget.popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=REPO)


def packing_note(cache):
    notes = [f for f in os.listdir(cache) if f.startswith("packing-") and f.endswith(".json")]
    assert len(notes) == 1, notes
    with open(os.path.join(cache, notes[0])) as fh:
        return json.load(fh)


def test_a_fill_killed_after_its_checkpoint_and_one_stopped_by_sigterm_resume_to_the_same_packing(tmp_path):
    ref = str(tmp_path / "ref")
    rc, out = finish(fill_only(ref))
    assert rc == 0, out[-3000:]
    want = packing_note(ref)
    for sig in (signal.SIGKILL, signal.SIGTERM):
        cache = str(tmp_path / f"cache-{int(sig)}")
        proc = fill_only(cache)
        t0 = time.time()
        while not any(f.endswith(".partial") and os.path.exists(os.path.join(cache, f, "current.json"))
                      for f in (os.listdir(cache) if os.path.isdir(cache) else [])):
            assert time.time() - t0 < budget.timeout(300) and proc.poll() is None, "no fill checkpoint"
            time.sleep(0.2)
        proc.send_signal(sig)
        rc, out = finish(proc)
        assert rc == (4 if sig == signal.SIGTERM else -9), out[-2000:]      # SIGTERM: at the next scheduled one
        rc, out = finish(fill_only(cache))
        assert rc == 0 and "[fill] resume from step-" in out, out[-3000:]
        got = packing_note(cache)
        # the wall's support force sums every wall contact force: equal to the last bit only if the scene is
        assert (got["grains"], got["wall_support_N"], got["settled_time_s"]) == \
            (want["grains"], want["wall_support_N"], want["settled_time_s"]), sig
        assert len(got["resumes"]) == 1 and not any(f.endswith(".partial") for f in os.listdir(cache))
