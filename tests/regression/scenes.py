"""The short discharges of the regression tier and a helper that runs them under YADE.

One small scene (about 1600 grains, Ds = 12.5 mm = 2.5 Do, Do = 5 mm, z0 = 12.5 mm) serves
every regression test; tests vary only what they check (friction, restitution,
duration, Approach 1 tracking).  Packings are cached per test session.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPTS = os.path.join(REPO, "yade_scripts")
sys.path.insert(0, REPO)
import budget  # noqa: E402
from yade_scripts.contract import SiloParams  # noqa: E402
from yade_scripts.contract.words import to_words  # noqa: E402

TEST_SCENE = {
    "silo_diameter": 12.5e-3,
    "orifice_diameter": 5.0e-3,
    "fill_height": 12.5e-3,
    "stop_time": 0.15,
    "stop_discharged_fraction": 1.0,
    "sample_interval": 2.5e-3,
    "profile_window": [0.02, 0.5],
    "snapshot_times": [0.0, 0.1],
}
#: discharged-fraction window of the plateau fit for these short runs
TEST_WINDOW = (0.03, 0.40)
#: scenes whose packings are committed (``packings/``, ``make test-packings`` writes them): a frictionless
#: column settles slowly (its fill took 163 of the 281 s of the frictionless Approach-2 test, 2026-12-21),
#: a restore re-settles it in about 11 s.  Each name's overrides of the test scene's packing fields.
COMMITTED_PACKINGS = {
    "frictionless": {"friction_grain": 0.0, "friction_wall": 0.0},
    "elastic": {"friction_grain": 0.0, "friction_wall": 0.0, "restitution": 1.0, "pour_damping": 0.3},
}
PACKINGS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "packings")


#: the checkpoint tiers' small scene (test_checkpoint, test_mpi_checkpoint): about 560 grains, steady flow, so
#: the put-backs and the generator that places them cross the checkpoints
CHECKPOINT_SCENE = {"silo_diameter": 9e-3, "orifice_diameter": 3.5e-3, "fill_height": 8e-3, "stop_time": 0.08,
                    "stop_discharged_fraction": 1.0, "checkpoint_interval": 0.02, "snapshot_times": [0.0, 0.05],
                    "profile_window": [0.0, 1.0], "feed": True}
#: the files a resumed run must write byte for byte as the uninterrupted run does
RESUME_FILES = ("timeseries.csv", "crossings.csv", "removals.csv", "insertions.csv", "wall_bands.csv",
                "orifice_profile.csv")


def same_files(a: str, b: str, what: str = "run") -> None:
    """Assert that the run folders ``a`` (uninterrupted) and ``b`` (resumed) hold the same ``RESUME_FILES``."""
    for f in RESUME_FILES:
        with open(os.path.join(a, f), "rb") as fa, open(os.path.join(b, f), "rb") as fb:
            assert fa.read() == fb.read(), f"{f} differs between the uninterrupted and the resumed {what}"


def scene_words(name: str, **overrides) -> list:
    """``name=value`` words of the test scene with ``overrides`` (only fields that differ from the defaults)."""
    return to_words(SiloParams.from_dict(dict(TEST_SCENE, run_name=name, **overrides)), only_changed=True)


def packing_key(**overrides) -> str:
    """The packing key of the test scene with ``overrides`` (what the cache and the committed files are named by)."""
    return SiloParams.from_dict(dict(TEST_SCENE, **overrides)).packing_key()


def committed_packing_file(name: str) -> str:
    """The committed packing of ``COMMITTED_PACKINGS[name]`` (it exists for this code: a unit test checks)."""
    return os.path.join(PACKINGS_DIR, f"packing-{packing_key(**COMMITTED_PACKINGS[name])}.npz")


def restore_packing(name: str, cache_dir: str) -> str:
    """The committed packing ``name`` rebuilt in ``cache_dir`` (``tools/packings.py restore``) unless it is there."""
    p = SiloParams.from_dict(dict(TEST_SCENE, **COMMITTED_PACKINGS[name]))
    target = os.path.join(cache_dir, f"packing-{p.packing_key()}.yade.gz")
    if not os.path.exists(target):
        proc = run_yade(os.path.join("tools", "packings.py"), ["restore", committed_packing_file(name), cache_dir],
                        timeout=120)
        if proc.returncode != 0:
            raise RuntimeError(f"restoring the committed packing {name!r} failed (rc {proc.returncode}; "
                               f"`make test-packings` rewrites them):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return target


def yade_executable() -> str | None:
    return shutil.which("yade")


def run_yade(script: str, words: list[str], threads: int = 1, timeout: float = 600.0) -> subprocess.CompletedProcess:
    """``script`` under YADE; ``timeout``: what it may need on a fast day (``budget.timeout`` scales it)."""
    exe = yade_executable()
    if exe is None:
        raise RuntimeError("yade is not installed (make test installs Debian's yade package)")
    cmd = [exe, "-n", "-j", str(threads), "-x", os.path.join(SCRIPTS, script)] + words
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), PYTHONPATH=REPO)
    env.pop("PARAM_TABLE", None)
    env.pop("YADE_BATCH", None)
    with budget.yade_slots(threads):
        return subprocess.run(cmd, capture_output=True, text=True, timeout=budget.timeout(timeout), env=env, cwd=REPO)


def discharge(results_dir: str, name: str, threads: int = 1, **overrides) -> str:
    """Run one discharge of the test scene; return its folder (raises with the log on failure)."""
    words = scene_words(name, **overrides) + [f"results_dir={results_dir}"]
    proc = run_yade("silo_run.py", words, threads=threads)
    out = os.path.join(results_dir, name)
    if proc.returncode != 0:
        raise RuntimeError(f"yade run {name} failed (rc {proc.returncode}):\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
    return out


def mpiexec_executable() -> str | None:
    return shutil.which("mpiexec")


def run_yade_mpi(script: str, words: list[str], ranks: int = 3, timeout: float = 600.0,
                 slots: int | None = None) -> subprocess.CompletedProcess:
    """``script`` under ``mpiexec -n ranks`` (oversubscribed: correctness, not speed), one thread per rank.

    ``slots``: the YADE slots it holds, every one by default (its ranks outnumber the cores); a run refused
    before it steps (its parameters checked at start) needs one, so it need not wait for the whole machine."""
    exe, mpiexec = yade_executable(), mpiexec_executable()
    if exe is None or mpiexec is None:
        raise RuntimeError("yade or mpiexec is not installed (make test installs Debian's yade, which brings OpenMPI)")
    cmd = [mpiexec, "--allow-run-as-root", "--oversubscribe", "--bind-to", "none", "-n", str(ranks),
           exe, "-n", "-j", "1", "-x", os.path.join(SCRIPTS, script)] + words
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=REPO, OMPI_MCA_mpi_yield_when_idle="1")
    env.pop("PARAM_TABLE", None)
    env.pop("YADE_BATCH", None)
    # every slot: the ranks are more processes than cores (the MPI tier runs alone)
    proc = budget.popen(cmd, budget.SLOTS if slots is None else slots, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO,
                        start_new_session=True)      # its own process group: a timeout ends every rank
    try:
        out, err = proc.communicate(timeout=budget.timeout(timeout))
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        raise RuntimeError(f"mpiexec timed out after {budget.timeout(timeout):g} s (every rank killed):\n{out[-3000:]}\n{err[-3000:]}")
    finally:
        budget.release(proc)
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)
