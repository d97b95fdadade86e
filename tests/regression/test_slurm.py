"""Studies through a real SLURM (a one-node cluster started here): array rows, fills first, resume.

Starts munge, slurmctld and slurmd (slurm_local.py), submits a two-row tiny table (about
350 grains, 0.04 and 0.06 s of discharge, one packing) with ``analysis.drivers.slurm``,
and checks that both rows complete, that their fill ran once in the job they depended on,
and that they equal the same rows run locally (same seed, one thread: the same exits to the
bit).  Then a longer row is cancelled (``scancel``) after its first checkpoint, shows as
interrupted, and a resubmission resumes it to completion.  If SLURM cannot start, the tests
fail with the reason (they are never skipped when YADE is required).
"""
import json
import os
import subprocess
import time

import pandas as pd
import pytest

import budget
from scenes import REPO, yade_executable
from slurm_local import LocalSlurm

from analysis.drivers import slurm as S
from yade_scripts.contract import SiloParams, schema
from yade_scripts.contract.words import to_words

pytestmark = [pytest.mark.yade, pytest.mark.cluster]

TINY = {"silo_diameter": "0.008", "orifice_diameter": "0.0032", "fill_height": "0.006", "stop_discharged_fraction": "1.0",
        "snapshot_times": "[]", "slice_interval": "0", "log_pressure": "false", "sample_interval": "0.0025"}


def _table(path, rows):
    cols = ["description"] + list(TINY) + sorted({k for r in rows for k in r} - {"description"})
    with open(path, "w") as fh:
        fh.write(" ".join(cols) + "\n")
        for r in rows:
            fh.write(" ".join(str(r.get(c, TINY.get(c))) for c in cols) + "\n")
    return str(path)


def _wait(pred, timeout, what):
    t0, timeout = time.time(), budget.timeout(timeout)
    while time.time() - t0 < timeout:
        if pred():
            return time.time() - t0
        time.sleep(1.0)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture(scope="module", autouse=True)
def _every_yade_slot():
    """The local cluster runs its rows side by side: this module holds every YADE slot while it runs."""
    with budget.yade_slots(budget.SLOTS):
        yield


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    folder = tmp_path_factory.mktemp("slurm")
    c = LocalSlurm(str(folder)).start()
    old = os.environ.get("SLURM_CONF")
    os.environ["SLURM_CONF"] = c.conf
    yield c
    subprocess.run(["scancel", "--user", "root"], env=c.env, capture_output=True)
    c.stop()
    if old is None:
        os.environ.pop("SLURM_CONF", None)
    else:
        os.environ["SLURM_CONF"] = old


@pytest.fixture(scope="module")
def two_rows(cluster, tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    table = _table(root / "tiny.table", [{"description": "a", "stop_time": "0.04", "run_name": "tiny-a"},
                                          {"description": "b", "stop_time": "0.06", "run_name": "tiny-b"}])
    results = str(root / "runs")
    assert S.main(["submit", table, "--results", results, "--time", "5"]) == 0
    took = _wait(lambda: set(S.row_states(table, results).values()) == {"complete"}, 300, "both rows to complete")
    return table, results, took


def test_rows_that_would_share_a_folder_are_refused(tmp_path):
    """Rows of one folder (one explicit run_name) or of one run (they differ in an output field only) are refused;
    rows that differ in a field of the identity (stop_time) are two runs with two folders."""
    for rows, says in (([{"description": "a", "stop_time": "0.04", "run_name": "x"},
                         {"description": "b", "stop_time": "0.06", "run_name": "x"}], r"are one run \(folder x\)"),
                       ([{"description": "a", "stop_time": "0.04", "vtk_interval": "0"},
                         {"description": "b", "stop_time": "0.04", "vtk_interval": "0.01"}], r"are one run \(identity")):
        table = _table(tmp_path / "d.table", rows)
        with pytest.raises(SystemExit, match=says):
            S.main(["submit", table, "--results", str(tmp_path / "runs"), "--dry-run"])
    table = _table(tmp_path / "two.table", [{"description": "a", "stop_time": "0.04"},
                                            {"description": "b", "stop_time": "0.06"}])
    assert S.main(["submit", table, "--results", str(tmp_path / "runs"), "--dry-run"]) == 0


def test_the_dry_run_writes_an_editable_script_with_the_options(tmp_path, capsys):
    table = _table(tmp_path / "t.table", [{"description": "a", "stop_time": "0.04"}])
    results = str(tmp_path / "runs")
    assert S.main(["submit", table, "--results", results, "--dry-run", "--partition", "short", "--account", "proj42",
                   "--module", "module load yade/2023.02"]) == 0
    text = open(os.path.join(tmp_path, "scratch", "slurm", "t", "rows.sbatch")).read()
    assert "#SBATCH --partition=short" in text and "#SBATCH --account=proj42" in text
    assert "module load yade/2023.02" in text and "#SBATCH --array=0-0" in text
    assert "#SBATCH --signal=B:TERM@120" in text and "--time=0:05:00" in text    # the cost model's minimum
    assert os.path.exists(os.path.join(tmp_path, "scratch", "slurm", "t", "fill.sbatch"))   # packing not cached
    assert not os.path.exists(os.path.join(tmp_path, "scratch", "slurm", "t", "submitted.json"))   # nothing sent


def test_mpi_rows_get_their_ranks_and_forward_the_limits_warning_to_mpiexec(tmp_path):
    table = _table(tmp_path / "m.table", [{"description": "a", "stop_time": "0.4", "checkpoint_interval": "0.05"}])
    results = str(tmp_path / "runs")
    assert S.main(["submit", table, "--results", results, "--dry-run", "--mpi-ranks", "9", "--grace", "900"]) == 0
    text = open(os.path.join(tmp_path, "scratch", "slurm", "m", "rows.sbatch")).read()
    assert "#SBATCH --ntasks=9" in text and "#SBATCH --cpus-per-task=1" in text
    assert "#SBATCH --signal=B:USR1@900" in text and "trap 'kill -USR1 $pid' USR1 TERM" in text
    assert 'eval "mpiexec -n $SLURM_NTASKS yade -n -j 1 -x' in text and '$WORDS mpi=1" &' in text
    assert "export OMPI_MCA_mpi_yield_when_idle=1" in text
    fill = open(os.path.join(tmp_path, "scratch", "slurm", "m", "fill.sbatch")).read()
    assert "#SBATCH --ntasks=1" in fill and "mpiexec" not in fill and "B:TERM@900" in fill   # the fill stays serial
    serial = _table(tmp_path / "s.table", [{"description": "a", "stop_time": "0.4"}])
    assert S.main(["submit", serial, "--results", results, "--dry-run"]) == 0
    assert "mpiexec" not in open(os.path.join(tmp_path, "scratch", "slurm", "s", "rows.sbatch")).read()


def test_both_rows_complete_through_sbatch_with_one_fill(two_rows):
    table, results, took = two_rows
    sub = json.load(open(os.path.join(os.path.dirname(results), "scratch", "slurm", "tiny", "submitted.json")))
    assert sub["fill_job"] and sub["rows_job"] and len(sub["tasks"]) == 2
    logs = os.listdir(os.path.join(os.path.dirname(results), "scratch", "slurm", "tiny", "logs"))
    assert len([f for f in logs if f.startswith("tiny-fill")]) == 1            # one packing, one fill task
    for name in sub["tasks"]:
        assert json.load(open(os.path.join(results, name, schema.META)))["status"] == schema.COMPLETE
    # nothing to resubmit now
    assert S.main(["submit", table, "--results", results, "--time", "5"]) == 0
    assert json.load(open(os.path.join(os.path.dirname(results), "scratch", "slurm", "tiny",
                                       "submitted.json")))["rows_job"] == sub["rows_job"]


def test_rows_from_slurm_equal_the_same_rows_run_locally(two_rows, tmp_path):
    table, results, _ = two_rows
    cache = os.path.join(os.path.dirname(results), "cache")
    for _, p, _ in S._rows(table, 1):
        local = str(tmp_path / "local")
        cmd = [yade_executable(), "-n", "-j", "1", "-x", os.path.join(REPO, "yade_scripts", "silo_run.py")] + \
            to_words(p) + [f"results_dir={local}", f"cache_dir={cache}"]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=REPO), cwd=REPO)
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
        a = pd.read_csv(os.path.join(results, p.name, "timeseries.csv"))
        b = pd.read_csv(os.path.join(local, p.name, "timeseries.csv"))
        assert a["discharged_mass_kg"].iloc[-1] > 0
        pd.testing.assert_series_equal(a["discharged_mass_kg"], b["discharged_mass_kg"])
        pd.testing.assert_series_equal(a["kinetic_translational_J"], b["kinetic_translational_J"])


def test_a_cancelled_row_shows_interrupted_and_resumes_when_resubmitted(cluster, two_rows, tmp_path):
    _, results, _ = two_rows                    # its cache holds the packing already
    table = _table(tmp_path / "long.table", [{"description": "c", "stop_time": "0.4", "checkpoint_interval": "0.02",
                                                        "run_name": "tiny-c"}])
    assert S.main(["submit", table, "--results", results, "--time", "5"]) == 0
    (name,) = [p.name for _, p, _ in S._rows(table, 1)]
    cur = os.path.join(results, name, schema.CHECKPOINT_DIR, "current.json")
    _wait(lambda: os.path.exists(cur), 180, "the row's first checkpoint")
    jid = json.load(open(os.path.join(S._state_dir(table, results), "submitted.json")))["tasks"][name]
    assert cluster.run("scancel", jid).returncode == 0
    # YADE stops at its next scheduled checkpoint and marks the run interrupted (it may outlive the task
    # in squeue by a few seconds, when the row shows as failed)
    _wait(lambda: S.row_states(table, results)[name] == "interrupted", 120, "the cancelled row to show interrupted")
    assert S.main(["submit", table, "--results", results, "--time", "5"]) == 0
    _wait(lambda: S.row_states(table, results)[name] == "complete", 300, "the resubmitted row to complete")
    meta = json.load(open(os.path.join(results, name, schema.META)))
    assert len(meta["resumes"]) >= 1
    assert SiloParams.from_dict(meta["parameters"]).stop_time == 0.4
