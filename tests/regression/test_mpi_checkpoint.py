"""Checkpoints under MPI (``mpi=1``): a killed or signalled discharge resumes to the same bytes.

At a checkpoint the scene is merged onto the master, saved and reloaded there, and split afresh at
the next interval; a resumed run splits the same saved scene (``yade_scripts/parallel/mpi_run.py``).
So, on the same number of ranks, SIGUSR1 to ``mpiexec`` (what a batch queue sends ahead of its limit;
SIGTERM to ``mpiexec`` kills the ranks) stops the run at its next scheduled checkpoint, marked
interrupted; a SIGKILL loses the work since the last checkpoint; and each time the same command
resumes, so the run finishes with the uninterrupted run's files byte for byte (a serial run refuses
the checkpoint, naming its mode).  Two workers: mpy's reallocation between
more than two subdomains pairs them in an order that is not fixed, so the claim is for two.

The checkpoint tier's small scene (``scenes.CHECKPOINT_SCENE``: Ds = 9 mm, Do = 3.5 mm, z0 = 8 mm, about
560 grains, steady flow, so put-backs and their random generator cross the checkpoints), filled by the
first run, 0.05 s of discharge with a checkpoint every 0.01 s; 3 ranks oversubscribe this machine's
cores.  About 3 minutes on the two cores.
"""
import json
import os
import signal
import subprocess
import time

import pytest

import budget
from scenes import CHECKPOINT_SCENE, REPO, SCRIPTS, mpiexec_executable, same_files, yade_executable

from yade_scripts.contract import SiloParams
from yade_scripts.contract.words import to_words

pytestmark = pytest.mark.yade
#: the checkpoint tier's scene with a shorter discharge and checkpoints every 0.01 s
SMALL = dict(CHECKPOINT_SCENE, stop_time=0.05, checkpoint_interval=0.01, snapshot_times=[0.0, 0.03])


def start(results, cache, serial=False):
    """The MPI run on 3 ranks (``serial``: the same run as one process)."""
    exe, mpiexec = yade_executable(), mpiexec_executable()
    if exe is None or mpiexec is None:
        pytest.fail("yade or mpiexec is missing: make test installs Debian's yade, which brings OpenMPI")
    words = to_words(SiloParams.from_dict(dict(SMALL, run_name="ck")), only_changed=True) + \
        [f"results_dir={results}", f"cache_dir={cache}"] + ([] if serial else ["mpi=1"])
    cmd = ([] if serial else [mpiexec, "--allow-run-as-root", "--oversubscribe", "--bind-to", "none", "-n", "3"]) + \
        [exe, "-n", "-j", "1", "-x", os.path.join(SCRIPTS, "silo_run.py")] + words
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=REPO, OMPI_MCA_mpi_yield_when_idle="1")
    env.pop("PARAM_TABLE", None)
    return budget.popen(cmd, slots=budget.SLOTS, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                        env=env, cwd=REPO, start_new_session=True)


def finish(proc, timeout=900):
    try:
        out, _ = proc.communicate(timeout=budget.timeout(timeout))
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise
    finally:
        budget.release(proc)
    return proc.returncode, out


def wait_for_checkpoint(folder, proc, timeout=600):
    t0, timeout = time.time(), budget.timeout(timeout)
    path = os.path.join(folder, "checkpoint", "current.json")
    while time.time() - t0 < timeout:
        try:
            with open(path) as fh:
                return json.load(fh)
        except (OSError, ValueError):
            pass
        assert proc.poll() is None, "the run ended before its first checkpoint"
        time.sleep(0.2)
    raise AssertionError(f"no checkpoint in {folder} after {timeout} s")


def meta_of(folder):
    with open(os.path.join(folder, "meta.json")) as fh:
        return json.load(fh)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted MPI run (it merges, saves, reloads and splits again at each checkpoint)."""
    root = str(tmp_path_factory.mktemp("mpi_ckpt"))
    cache = os.path.join(root, "cache")
    rc, out = finish(start(os.path.join(root, "ref"), cache))
    assert rc == 0, out[-4000:]
    folder = os.path.join(root, "ref", "ck")
    meta = meta_of(folder)
    assert meta["status"] == "complete"
    assert meta["checkpoints"]["written"] >= 2 and meta["mpi"]["checkpoint_merges"] == meta["checkpoints"]["written"]
    assert meta["mpi"]["merges"] == 0, "only the checkpoints merge the scene"
    with open(os.path.join(folder, "insertions.csv")) as fh:
        assert sum(1 for _ in fh) > 2, "no grain was put back: the feed across a checkpoint is untested"
    return root, cache, folder


def test_an_mpi_run_stopped_by_sigusr1_then_killed_resumes_each_time_to_the_same_bytes(reference):
    """One run interrupted twice: SIGUSR1 to ``mpiexec`` after its first checkpoint (it stops at its next
    scheduled one, rc 4, interrupted), resumed and SIGKILLed after a checkpoint of that stretch (the work
    since is lost, the folder still says running), refused by a serial run (its checkpoint names the mode),
    resumed again to the end: the uninterrupted run's bytes."""
    root, cache, ref = reference
    res = os.path.join(root, "twice")
    folder = os.path.join(res, "ck")
    proc = start(res, cache)
    wait_for_checkpoint(folder, proc)
    proc.send_signal(signal.SIGUSR1)                   # mpiexec forwards it to every rank
    rc, out = finish(proc)
    assert rc == 4, out[-4000:]
    meta = meta_of(folder)
    assert meta["status"] == "interrupted" and "resume" in meta["error"]
    with open(os.path.join(folder, "checkpoint", "current.json")) as fh:
        first = json.load(fh)
    assert first["reason"].startswith("signal") and first["mode"] == "mpi" and first["ranks"] == 3
    code = first["key"]["code"]            # the MPI mode's own files are in its key, beside the scene's
    assert "yade_scripts/parallel/mpi_run.py" in code and "yade_scripts/parallel/mpi_sample.py" in code
    assert "yade_scripts/sim/discharge.py" in code
    proc = start(res, cache)                          # resumes; killed after its next checkpoint
    t0 = time.time()
    while wait_for_checkpoint(folder, proc)["iter"] == first["iter"]:
        assert time.time() - t0 < budget.timeout(600) and proc.poll() is None, "the resumed run wrote no checkpoint"
        time.sleep(0.2)
    time.sleep(0.5)                                    # past the checkpoint (two intervals before the end): lost work
    os.killpg(proc.pid, signal.SIGKILL)                # mpiexec and every rank
    finish(proc)
    assert meta_of(folder)["status"] == "running"      # never marked complete
    rc, out = finish(start(res, cache, serial=True))
    assert rc == 2 and "holds a checkpoint of an MPI run" in out, out[-3000:]    # refused, the checkpoint kept
    rc, out = finish(start(res, cache))
    assert rc == 0, out[-4000:]
    assert "[resume] from step-" in out
    same_files(ref, folder, "MPI run")
    meta = meta_of(folder)
    assert meta["status"] == "complete" and len(meta["resumes"]) == 2
