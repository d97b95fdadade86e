"""The benchmark driver: words the YADE script reads back, runs read by name, Q by the one fit."""
import os
import subprocess

import numpy as np
import pytest

from analysis import paths
from analysis.drivers import bench
from synthetic import write_run
from yade_scripts.contract.params import SiloParams
from yade_scripts.contract.words import split_words

OPTIONS = {"results_dir": "", "cache_dir": "", "timing": "0", "fill_only": "0"}


def test_a_case_is_launched_with_words_and_read_back_with_load_run(tmp_path, monkeypatch):
    launched = []

    def fake_yade(cmd, **kw):
        launched.append((cmd, kw["env"]))
        values, opts = split_words(cmd[6:], OPTIONS)
        p = SiloParams.from_dict(values)
        t = np.arange(0, 0.15, 2.5e-3)
        write_run(os.path.join(opts["results_dir"], p.run_name), q=1.2e-3, m0=5e-3, t=t, mass=5e-3 - 1.2e-3 * t,
                  meta={"steps": 30000, "grain_steps_per_s": 5e5, "discharge_wall_time_s": 12.5,
                        "python_sampling_time_s": 0.5, "engine_times_s": {"newton": 3.0}})
        return subprocess.CompletedProcess(cmd, 0, "", "")
    monkeypatch.setattr(subprocess, "run", fake_yade)
    row = bench.run_case("dt0.2", str(tmp_path), {"timestep_fraction": 0.2})
    cmd, env = launched[0]
    assert cmd[:6] == ["yade", "-n", "-j", "1", "-x", os.path.join(paths.REPO, "yade_scripts", "silo_run.py")]
    assert "timing=1" in cmd and env["PYTHONPATH"].split(os.pathsep)[0] == paths.REPO
    values, opts = split_words(cmd[6:], OPTIONS)
    assert SiloParams.from_dict(values) == SiloParams.from_dict(dict(bench.BENCH_SCENE, run_name="dt0.2",
                                                                     timestep_fraction=0.2))
    assert opts["results_dir"] == os.path.join(str(tmp_path), "runs")
    assert row["status"] == "complete" and row["timestep_fraction"] == 0.2
    assert row["Q_kg_per_s"] == pytest.approx(1.2e-3, rel=1e-6)
    assert row["discharge_wall_s"] == 12.5 and row["engine_newton_s"] == 3.0


def test_a_failed_case_keeps_its_message(tmp_path, monkeypatch):
    def fake_yade(cmd, **kw):
        values, opts = split_words(cmd[6:], OPTIONS)
        write_run(os.path.join(opts["results_dir"], values["run_name"]), status="unstable",
                  meta={"error": "overlap 0.080 d exceeds max_overlap_fraction"})
        return subprocess.CompletedProcess(cmd, 3, "", "Traceback\\nSimulationUnstable")
    monkeypatch.setattr(subprocess, "run", fake_yade)
    row = bench.run_case("stress_dt1", str(tmp_path), {"timestep_fraction": 1.0})
    assert row["status"] == "unstable" and "overlap 0.080 d" in row["error"] and "Q_kg_per_s" not in row
    row = bench.run_case("bad", str(tmp_path), {"timestep_fraction": 2.5})     # past 2 even with the override
    assert row["status"] == "refused" and "timestep_fraction = 2.5" in row["error"]


def test_steady_bench_errors_are_against_the_mean_of_the_reference_runs_with_combined_uncertainty():
    import math
    from analysis.drivers import steady_bench as sb

    def row(q, se, rho=0.6, rho_se=0.006):
        return {"Q_kg_per_s": q, "Q_kg_per_s_se": se, "rho_ratio": rho, "rho_ratio_se": rho_se,
                "Wd_over_Q_J_per_kg": 0.1, "Wd_over_Q_J_per_kg_se": 0.001, "grains": 1000}
    rows = {"dt0.10": row(3.4e-3, 3.4e-5, rho_se=float("nan")), "dt0.10_r2": row(3.2e-3, 3.2e-5), "x": row(3.0e-3, 3e-5)}
    ref = sb.reference(rows)
    assert ref["Q_kg_per_s"] == pytest.approx(3.3e-3)
    assert ref["Q_kg_per_s_se"] == pytest.approx(math.hypot(3.4e-5, 3.2e-5) / 2)
    assert ref["rho_ratio_se"] == pytest.approx(math.hypot(0.006, 0.006) / 2)     # borrowed: the run had none
    out = sb.with_errors(rows)["x"]
    assert out["Q_kg_per_s_error"] == pytest.approx(3.0 / 3.3 - 1)
    assert out["Q_kg_per_s_error_se"] == pytest.approx(math.hypot(3e-5, ref["Q_kg_per_s_se"]) / 3.3e-3)
    text = sb.replicate_text({"dt0.30": row(3.0e-3, 3e-5), "dt0.30_r2": row(3.1e-3, 3e-5)})
    assert "Q sd 2.32 %" in text and "quoted errors 0.98 %" in text


def _mpi_rows():
    """Three repeats of the MPI bench's cases as its CSV holds them (synthetic numbers)."""
    rows = []
    for rep in range(3):
        s = 1.0 + 0.05 * rep
        rows.append({"case": "serial", "ranks": 1, "repeat": rep, "grains": 2812, "steps": 4000, "samples": 8,
                     "discharge_wall_time_s": 20 * s, "grain_steps_per_s": 5.6e5 / s, "rank0_compute_s": 19.0 * s,
                     "rank0_exchange_s": 0.0, "rank0_collide_s": 0.0})
        one = {"case": "master+1", "ranks": 2, "repeat": rep, "grains": 2812, "steps": 4000, "samples": 8,
               "discharge_wall_time_s": 24 * s, "grain_steps_per_s": 4.7e5 / s, "master_steps_s": 23 * s,
               "rank0_reduce_s": 0.4, "rank0_compute_s": 0.5, "rank0_exchange_s": 20.0, "rank0_collide_s": 0.3,
               "rank1_compute_s": 19.5 * s, "rank1_exchange_s": 1.2, "rank1_collide_s": 1.6, "rank1_reduce_s": 0.3,
               "rank1_owned": 2700, "rank1_mirrors": 0, "rank1_state_bytes_per_step": 0}
        two = dict(one, case="master+2", ranks=3, grain_steps_per_s=4.9e5 / s,
                   rank1_compute_s=10.5 * s, rank2_compute_s=10.0 * s, rank2_exchange_s=2.0, rank2_collide_s=1.7,
                   rank2_reduce_s=0.3, rank1_owned=1350, rank2_owned=1350, rank1_mirrors=150, rank2_mirrors=160,
                   rank1_state_bytes_per_step=15600, rank2_state_bytes_per_step=16640)
        rows += [one, two]
    return rows


def test_the_mpi_benchs_model_is_fed_by_its_cases_and_the_readme_names_what_it_could_not_check():
    from analysis.drivers import mpi_bench
    rows = _mpi_rows()
    m = mpi_bench.measured(rows)
    assert m["serial_compute_per_grain_step_s"] == pytest.approx(19.95 / 4000 / 2812)      # the median repeat
    assert m["sync_per_step_s"] == pytest.approx(1.2 / 4000)
    assert m["two_workers_state_bytes_per_step"] == pytest.approx(16120)
    alpha = mpi_bench.serial_cost_exponent()
    assert 0.0 < alpha < 0.3                     # the serial cost per grain-step grows slowly with the size
    steps = [mpi_bench.model(m, w) for w in (1, 8, 64)]
    one = steps[0]
    assert one["mirrors_per_worker"] == 0 and one["speed_up"] < 1          # one worker: serial work plus overheads
    assert one["compute_s"] == pytest.approx(1.2 * one["serial_step_s"])
    assert steps[1]["speed_up"] > 4 and steps[2]["efficiency"] < steps[1]["efficiency"]
    text = mpi_bench.readme(rows, 0.02)
    assert "| master+2 | 2 |" in text and "Not checkable on 2 cores" in text and "| 64 |" in text
