"""Benchmarks: run time against error, scene choices, stiffness and a stability stress test.

    make bench            (silo-analysis bench --results results/benchmarks)

Every case starts from the same settled packing of the bench scene (the regression
test scene: Ds = 10 mm, Do = 4 mm, z0 = 14 mm, about 1000 grains) unless the case
changes what defines a packing (stiffness, friction, restitution).  Each case is one
YADE process; cases are run one after the other so they see the same machine.

Outputs in ``--results``: ``cases.csv`` (one row per case), ``stress.csv``,
``time_vs_error.png`` and ``README.md`` (the tables, with the choices they support).
Timings are discharge wall time only (the fill is cached); ratios are against the
default case measured in the same invocation.
"""
from __future__ import annotations

import argparse
import csv
import os
import shutil
import subprocess
import time

import numpy as np

from yade_scripts.contract import schema
from yade_scripts.contract.params import ParameterError, SiloParams
from yade_scripts.contract.words import to_words

from analysis.drivers import prog
from analysis.measures import fits
from analysis.runs.io import CONTACT_DISSIPATION_COLUMNS, ENERGY_ALL_COLUMNS, ENERGY_COLUMNS, RunError, load_run
from analysis import paths
from .cases import read_meta, write_csv
from .study_rows import SILO_RUN, yade_env

BENCH_SCENE = {"silo_diameter": 10.0e-3, "orifice_diameter": 4.0e-3, "fill_height": 14.0e-3, "stop_time": 0.15,
               "stop_discharged_fraction": 1.0, "profile_window": [0.0, 1.0], "snapshot_times": [],
               "accept_inaccurate_timestep": True}    # a bench measures past the accurate range too
Q_WINDOW_S = (0.03, 0.15)
REF_AND_DT = (0.1, 0.2, 0.3, 0.5)   # the first is the reference
Q_WINDOW_S_LOCAL = [Q_WINDOW_S]    # simulated-time window of the flow-rate fit in these short runs


def run_case(name, results, params, threads=1, timeout=1800):
    try:
        p = SiloParams.from_dict(dict(BENCH_SCENE, run_name=name, **params))
    except ParameterError as exc:        # refused before YADE starts: the row says why
        return dict({"case": name, "threads": threads, "status": "refused", "rc": None, "error": str(exc)[:300]},
                    **{k: v for k, v in params.items() if not isinstance(v, list)})
    words = to_words(p) + [f"results_dir={os.path.join(results, 'runs')}",
                           f"cache_dir={paths.CACHE}", "timing=1"]
    t0 = time.time()
    proc = subprocess.run(["yade", "-n", "-j", str(threads), "-x", SILO_RUN] + words, capture_output=True, text=True,
                          timeout=timeout, env=yade_env(OMP_NUM_THREADS=str(threads)))
    out = os.path.join(results, "runs", name)
    row = {"case": name, "threads": threads, "rc": proc.returncode, "process_wall_s": time.time() - t0}
    row.update({k: v for k, v in params.items() if not isinstance(v, list)})
    meta = read_meta(out)
    # exit 2: refused before it ran (a folder of another run among them): the folder's status is not this run's
    row["status"] = "refused" if proc.returncode == 2 else meta.get("status", "no-output")
    row["error"] = (meta.get("error") or (proc.stderr.strip().splitlines() or [""])[-1])[:300] if proc.returncode else ""
    if row["status"] != schema.COMPLETE:
        return row
    try:
        run = load_run(out)
    except RunError as exc:
        row["read_error"] = str(exc)[:300]
        return row
    ts = run.timeseries
    win = Q_WINDOW_S_LOCAL[0]
    sel = (ts["time_s"] >= win[0]) & (ts["time_s"] <= win[1])
    try:
        q = fits.time_window_flow_rate(ts["time_s"], ts["discharged_mass_kg"], win)
    except ValueError as exc:
        q = fits.Estimate(float("nan"), float("nan"))
        row["Q_error"] = str(exc)
    row.update({"discharge_wall_s": meta["discharge_wall_time_s"], "steps": meta["steps"],
                "grain_steps_per_s": meta["grain_steps_per_s"], "timestep_s": meta["derived"]["timestep_s"],
                "python_sampling_s": meta.get("python_sampling_time_s"),
                "Q_kg_per_s": q.value, "Q_stderr_kg_per_s": q.stderr,
                "discharged_mass_kg": float(ts["discharged_mass_kg"].iloc[-1])})
    for col, key in (("wall_sigma_rr_mean_Pa", "wall_sigma_rr_Pa"), ("base_force_per_silo_area_Pa", "base_force_per_As_Pa"),
                     ("bottom_sigma_zz_grains_Pa", "bottom_sigma_zz_grains_Pa")):
        if run.has([col]):
            row[key] = float(ts.loc[sel, col].mean())
    if run.has(ENERGY_COLUMNS):
        row["max_overlap_over_d"] = float(ts["max_overlap_m"].max() / run.params.grain_diameter)
        wg = float(ts["gravity_work_cum_J"].iloc[-1])
        row["dissipation_over_gravity_work"] = float(ts["dissipated_cum_J"].iloc[-1]) / wg if wg else float("nan")
        if run.has(ENERGY_ALL_COLUMNS):
            wga = float(ts["gravity_work_all_cum_J"].iloc[-1])
            row["dissipation_all_over_gravity_work_all"] = (float(ts["dissipated_all_cum_J"].iloc[-1]) / wga
                                                            if wga else float("nan"))
        if run.has(CONTACT_DISSIPATION_COLUMNS) and run.has(ENERGY_ALL_COLUMNS):
            # YADE's counters see every contact: compare with the balance of every grain
            a1 = sum(float(ts[c].iloc[-1]) for c in CONTACT_DISSIPATION_COLUMNS)
            a2 = float(ts["dissipated_all_cum_J"].iloc[-1])
            row["approach1_minus_2_over_2"] = (a1 - a2) / a2 if a2 else float("nan")
    for k, v in (meta.get("engine_times_s") or {}).items():
        row[f"engine_{k}_s"] = v
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(prog=prog("bench"))
    ap.add_argument("--results", default=paths.BENCHMARKS)
    ap.add_argument("--only", default="", help="comma list of groups: dt,energy,choices,stiffness,stress")
    ap.add_argument("--stop-time", type=float, default=None,
                    help="simulated discharge time per case [s] (default %g)" % BENCH_SCENE["stop_time"])
    ap.add_argument("--summarize", action="store_true", help="only rebuild README.md and the plot from cases.csv")
    ap.add_argument("--note", default="", help="a sentence on how the cases were run, put under the title")
    args = ap.parse_args(argv)
    res = args.results
    if args.stop_time:
        BENCH_SCENE["stop_time"] = args.stop_time
        Q_WINDOW_S_LOCAL[0] = (min(Q_WINDOW_S[0], 0.2 * args.stop_time), args.stop_time)
    if args.summarize:
        summarize(res, read_cases(os.path.join(res, "cases.csv")), args.note)
        return
    os.makedirs(res, exist_ok=True)
    groups = set(filter(None, args.only.split(","))) or {"dt", "energy", "choices", "stiffness", "stress"}
    rows = []

    def case(name, threads=1, group="", **params):
        print(f"[bench] {name} ...", flush=True)
        r = run_case(name, res, params, threads=threads)
        r["group"] = group
        print(f"[bench] {name}: {r['status']} wall {r.get('discharge_wall_s', float('nan')):.1f} s "
              f"Q {r.get('Q_kg_per_s', float('nan')):.4e} {r.get('error', '')}", flush=True)
        rows.append(r)
        write_csv(os.path.join(res, "cases.csv"), rows)
        return r

    case("default", group="choices")            # fills the packing once
    if "dt" in groups:
        for f in REF_AND_DT:
            case(f"dt{f:g}", group="dt", timestep_fraction=f, contact_dissipation=True)
    if "energy" in groups:                        # frictionless, elastic: any dissipation is integration error
        for f in (0.1, 0.3, 0.5):
            case(f"elastic_dt{f:g}", group="energy", timestep_fraction=f, friction_grain=0.0, friction_wall=0.0,
                 restitution=1.0, pour_damping=0.3, stop_time=0.05)
    if "choices" in groups:
        case("straightforward", group="choices", wall_band_height=20e-3, verlet_fraction=0.5, contact_dissipation=True)
        case("bands_full_height", group="choices", wall_band_height=20e-3)
        case("bands_5mm", group="choices", wall_band_height=5e-3)
        for v in (0.05, 0.6):
            case(f"verlet{v:g}", group="choices", verlet_fraction=v)
        case("lean_no_logging", group="choices", log_energy=False, log_pressure=False, log_orifice_profile=False)
        case("approach1_on", group="choices", contact_dissipation=True)
        case("default_j2", threads=2, group="choices")
        case("default_repeat", group="choices")
    if "stiffness" in groups:
        case("soft_Y7MPa", group="stiffness", young_modulus=7e6)
    if "stress" in groups:
        for f in (0.9, 1.0):
            case(f"stress_dt{f:g}", group="stress", timestep_fraction=f)
        case("stress_mu1", group="stress", friction_grain=1.0, friction_wall=1.0)
        case("stress_orifice_min", group="stress", orifice_diameter=2e-3)
        case("stress_orifice_large", group="stress", orifice_diameter=8e-3)
        case("stress_high_pour", group="stress", fill_overshoot=2.5)
        case("stress_e1_mu0_dt0.5", group="stress", restitution=1.0, friction_grain=0.0, friction_wall=0.0,
             pour_damping=0.3, timestep_fraction=0.5, stop_time=0.05)
    summarize(res, rows, args.note)


def read_cases(path):
    rows = []
    with open(path) as fh:
        for r in csv.DictReader(fh):
            out = {}
            for k, v in r.items():
                if v == "":
                    continue
                try:
                    out[k] = int(v) if k in ("threads", "rc", "steps") else float(v)
                except ValueError:
                    out[k] = v
            rows.append(out)
    return rows


def summarize(res, rows, note=""):
    by = {r["case"]: r for r in rows}
    base = by.get("default", {})
    lines = ["# Benchmarks (make bench)", "",
             f"Bench scene: Ds = 10 mm, Do = 4 mm, z0 = 14 mm (about 1000 grains), {BENCH_SCENE['stop_time']:g} s of discharge from one "
             "cached packing; one YADE process per case, run one after another on this 2-core machine. "
             "`ratio` = default discharge wall time / case wall time (higher is faster). Q is fitted over "
             f"t = {Q_WINDOW_S_LOCAL[0][0]:g}-{Q_WINDOW_S_LOCAL[0][1]:g} s.", ""] + ([note, ""] if note else [])

    def table(group, cols):
        sel = [r for r in rows if r.get("group") == group or (group == "choices" and r["case"] == "default")]
        if not sel:
            return []
        out = ["| case | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
        for r in sel:
            cells = []
            for c in cols:
                v = r.get(c, "")
                if c == "ratio" and base.get("discharge_wall_s") and r.get("discharge_wall_s"):
                    v = base["discharge_wall_s"] / r["discharge_wall_s"]
                if c == "dQ_vs_ref" and r.get("Q_kg_per_s") and ref_q:
                    v = r["Q_kg_per_s"] / ref_q - 1
                cells.append(f"{v:.4g}" if isinstance(v, float) else str(v))
            out.append(f"| {r['case']} | " + " | ".join(cells) + " |")
        return out + [""]
    ref_q = by.get(f"dt{REF_AND_DT[0]:g}", {}).get("Q_kg_per_s")
    lines += [f"## Time step (reference: {REF_AND_DT[0]:g} t_R)", ""] + table(
        "dt", ["timestep_fraction", "discharge_wall_s", "grain_steps_per_s", "Q_kg_per_s", "dQ_vs_ref",
               "max_overlap_over_d", "approach1_minus_2_over_2", "wall_sigma_rr_Pa", "base_force_per_As_Pa",
               "bottom_sigma_zz_grains_Pa"])
    lines += ["## Energy drift of frictionless elastic grains (mu = 0, e = 1: W_d should be 0)", ""] + table(
        "energy", ["timestep_fraction", "discharge_wall_s", "dissipation_over_gravity_work",
                   "dissipation_all_over_gravity_work_all", "max_overlap_over_d"])
    lines += ["## Scene choices", ""] + table(
        "choices", ["threads", "discharge_wall_s", "ratio", "grain_steps_per_s", "python_sampling_s", "Q_kg_per_s",
                    "engine_InteractionLoop_s", "engine_collider_s", "engine_newton_s"])
    lines += ["## Grain stiffness", ""] + table(
        "stiffness", ["young_modulus", "timestep_s", "discharge_wall_s", "ratio", "Q_kg_per_s", "wall_sigma_rr_Pa",
                      "base_force_per_As_Pa", "max_overlap_over_d"])
    lines += ["## Stability stress test", "", "Each case either completes (and its numbers are in the row) or stops "
              "with the guard's message.", ""]
    for r in rows:
        if r.get("group") == "stress":
            lines.append(f"- **{r['case']}**: {r['status']}" + (f" - {r['error']}" if r.get("error") else
                                                                   f", Q = {r.get('Q_kg_per_s', float('nan')):.3e} kg/s, "
                                                                   f"max overlap {r.get('max_overlap_over_d', float('nan')):.4f} d"))
    with open(os.path.join(res, "README.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    write_csv(os.path.join(res, "stress.csv"), [r for r in rows if r.get("group") == "stress"])
    _plot(res, rows, ref_q)
    if os.environ.get("BENCH_KEEP_RUNS") != "1":
        shutil.rmtree(os.path.join(res, "runs"), ignore_errors=True)


def _plot(res, rows, ref_q):
    """``time_vs_error.png``: the time-step cases' error against their wall time, the energy cases' drift."""
    try:
        import matplotlib              # lazy: only the plot needs it, and a failed plot costs only the plot
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        dts = [r for r in rows if r.get("group") == "dt" and r.get("Q_kg_per_s")]
        el = [r for r in rows if r.get("group") == "energy" and r.get("discharge_wall_s")]
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        if dts and ref_q:
            axes[0].plot([r["discharge_wall_s"] for r in dts], [abs(r["Q_kg_per_s"] / ref_q - 1) * 100 for r in dts], "o-",
                         label="|Q/Q_ref - 1| (single packing)")
            axes[0].plot([r["discharge_wall_s"] for r in dts], [abs(r.get("approach1_minus_2_over_2", np.nan)) * 100 for r in dts],
                         "s--", label="|A1 - A2|/A2 dissipation (all grains)")
            for r in dts:
                axes[0].annotate(f"{r['timestep_fraction']:g} t_R", (r["discharge_wall_s"], abs(r["Q_kg_per_s"] / ref_q - 1) * 100),
                                 fontsize=7)
            axes[0].set_yscale("log")
            axes[0].set_xlabel("discharge wall time [s]")
            axes[0].set_ylabel("error [%]")
            axes[0].legend(fontsize=8)
        if el:
            axes[1].plot([r["timestep_fraction"] for r in el], [abs(r["dissipation_over_gravity_work"]) * 100 for r in el], "o-")
            axes[1].set_yscale("log")
            axes[1].set_xlabel("dt / t_R")
            axes[1].set_ylabel("|W_d| / W_g [%]  (μ = 0, e = 1)")
        fig.tight_layout()
        fig.savefig(os.path.join(res, "time_vs_error.png"), dpi=120)
    except Exception as exc:  # the tables matter more than the plot
        print(f"[bench] plot failed: {exc}")


if __name__ == "__main__":
    main()
