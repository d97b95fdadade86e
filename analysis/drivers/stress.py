"""Stability stress test: every case ends accurate, flagged, stopped or clogged, never silently wrong.

    silo-analysis stress run [--cases ...] [--cores 0,1]
    silo-analysis stress report                 (make stress runs both)

The scene (``STRESS_SCENE``): steady flow in Ds = 12.5 mm, Do = 6 mm, head 6 mm (about 750
grains), 0.1 s of flow; each case changes one thing: the step from 0.05 to 1.2 t_R with
e = 0.95 and with e = 1, Young's modulus from 7 MPa to 7 GPa at the default step fraction,
mu = 0 and mu = 1, e = 0.5, a pour from twice the height (a cloud half as dense), an orifice of
2 d (it clogs), a silo only 3 d wider than its orifice.  Every case runs with
``accept_inaccurate_timestep`` (else the parameter check refuses the long steps before YADE
starts: that refusal is what a user meets).

The verdict of a case comes from the run itself: ``stopped`` (the guard: status unstable, with
its message), ``clogged`` (stop reason), ``flagged`` (complete, past a threshold of
``contract.accuracy``; the flags name which) or ``accurate`` (complete, every indicator within
its threshold).  Beside it, where the steady bench measured the error of that setting
(``results/benchmarks/steady/cases.csv``: the step at e = 0.95, the stiffness), the measured
error; ``silently_wrong`` marks a case that is accurate by its indicators while the bench
measured an error beyond ``ACCURACY`` there (the table must have none).
"""
from __future__ import annotations

import csv
import json
import math
import os
import sys

import numpy as np

from yade_scripts.contract import accuracy, schema
from yade_scripts.contract.params import ParameterError, SiloParams

from analysis.runs.io import RunError, load_run
from analysis.paths import BENCHMARKS
from .cases import cases_main

OUT = os.path.join(BENCHMARKS, "stress")
STEADY_CASES = os.path.join(BENCHMARKS, "steady", "cases.csv")

STRESS_SCENE = {
    "silo_diameter": 12.5e-3, "orifice_diameter": 6.0e-3, "fill_height": 6.0e-3, "fill_seed": 1,
    "feed": True, "stop_time": 0.1, "stop_discharged_fraction": 1.0, "sample_interval": 2.5e-3,
    "profile_window": [0.02, 1.0], "snapshot_times": [], "slice_interval": 0.0, "log_pressure": False,
    "accept_inaccurate_timestep": True,
}
STEPS = (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0, 1.2, 1.5, 2.0)


def cases() -> dict:
    """name -> parameter changes, in table order."""
    out = {}
    for e in (0.95, 1.0):
        for f in STEPS:
            out[f"dt{f:g}_e{e:g}"] = {"timestep_fraction": f, "restitution": e}
    for y in (7e6, 7e8, 7e9):
        out[f"Y{y / 1e6:g}MPa"] = {"young_modulus": y}
    out.update({
        "mu0": {"friction_grain": 0.0, "friction_wall": 0.0},
        "mu1": {"friction_grain": 1.0, "friction_wall": 1.0},
        "e0.5": {"restitution": 0.5},
        "pour2x": {"pour_cloud_fraction": 0.125},
        "orifice2d": {"orifice_diameter": 2.0e-3, "stop_time": 0.4},
        "narrow3d": {"silo_diameter": 9.0e-3},
    })
    return out


def case_params(name: str) -> SiloParams:
    return SiloParams.from_dict(dict(STRESS_SCENE, run_name=name, **cases()[name]))


def verdict(folder: str) -> dict:
    """The run's own verdict and its indicators."""
    row = {"verdict": "no output", "stop_reason": "", "message": ""}
    try:
        with open(os.path.join(folder, schema.META)) as fh:
            meta = json.load(fh)
    except (OSError, ValueError) as exc:
        row["message"] = f"no readable meta.json ({exc})"[:200]
        return row
    run = None
    if meta.get("status") == schema.COMPLETE:
        try:
            run = load_run(folder)
        except RunError as exc:
            row.update(verdict="unreadable", message=str(exc)[:200])
            return row
    res = meta.get("resolution") or {}
    for k in ("min_steps_per_contact", "max_overlap_fraction", "max_energy_growth", "fraction_under_steps",
              "max_impact_speed_grain_grain_m_per_s"):
        v = res.get(k)
        row[k] = float("nan") if v is None else v
    row["stop_reason"] = meta.get("stop_reason", "")
    if meta["status"] == schema.UNSTABLE:
        row.update(verdict="stopped", message=meta.get("error", "")[:240])
    elif meta["status"] != schema.COMPLETE:
        row.update(verdict=meta["status"], message=meta.get("error", "")[:240])
    elif meta.get("stop_reason") == "clogged":
        row.update(verdict="clogged", message="no grain crossed the orifice for clog_time")
    elif run.flags:              # against the thresholds in force now
        row.update(verdict="flagged", message="; ".join(run.flags)[:240])
    else:
        row["verdict"] = "accurate"
    return row


def bench_errors() -> dict:
    """The steady bench's measured error per setting: (timestep_fraction, Y) -> (largest |error| over Q,
    rho_o/rho_b and W_d/Q, its se); replicates of one setting are averaged (their se over sqrt(n))."""
    groups = {}
    if not os.path.exists(STEADY_CASES):
        return {}
    with open(STEADY_CASES) as fh:
        for r in csv.DictReader(fh):
            if float(r["verlet_fraction"]) != 0.3 or float(r["wall_band_height_m"]) != 2e-3:
                continue
            key = (round(float(r["timestep_fraction"]), 3), float(r["young_modulus_Pa"]))
            groups.setdefault(key, []).append(r)
    out = {}
    for key, rows in groups.items():
        errs = []
        for q in ("Q_kg_per_s", "rho_ratio", "Wd_over_Q_J_per_kg"):
            e = [float(r[f"{q}_error"]) for r in rows if r.get(f"{q}_error")]
            se = [float(r[f"{q}_error_se"]) for r in rows if r.get(f"{q}_error_se")]
            if e and math.isfinite(np.mean(e)):
                errs.append((abs(float(np.mean(e))), float(np.mean(se)) / math.sqrt(len(se)) if se else float("nan")))
        if errs:
            out[key] = max(errs)
    return out


def report(out: str) -> int:
    errors = bench_errors()
    rows = []
    for name, changes in cases().items():
        p = case_params(name)
        row = {"case": name, "timestep_fraction": p.timestep_fraction, "restitution": p.restitution,
               "young_modulus_Pa": p.young_modulus, "friction": p.friction_grain,
               "silo_diameter_m": p.silo_diameter, "orifice_diameter_m": p.orifice_diameter,
               "pour_cloud_fraction": p.pour_cloud_fraction}
        row.update(verdict(os.path.join(out, "runs", name)))
        benched = set(changes) <= {"timestep_fraction", "young_modulus", "restitution"} and p.restitution == 0.95
        err = errors.get((round(p.timestep_fraction, 3), p.young_modulus)) if benched else None
        row["bench_error"], row["bench_error_se"] = err if err else (float("nan"), float("nan"))
        row["silently_wrong"] = bool(err and row["verdict"] == "accurate" and err[0] - 2 * err[1] > accuracy.ACCURACY)
        try:       # what a user without the override meets
            SiloParams.from_dict(dict(STRESS_SCENE, run_name=name, **changes, accept_inaccurate_timestep=False))
            row["without_override"] = "runs"
        except ParameterError as exc:
            row["without_override"] = "refused: " + str(exc)[:160]
        rows.append(row)
    os.makedirs(out, exist_ok=True)
    cols = list(dict.fromkeys(k for r in rows for k in r))
    with open(os.path.join(out, "stress.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.5g}" if isinstance(v, float) else v) for k, v in r.items()})
    plot(out, rows)
    write_readme(out, rows)
    bad = [r["case"] for r in rows if r["silently_wrong"]]
    print(f"[stress] {len(rows)} cases -> {out}; silently wrong: {bad or 'none'}")
    return 1 if bad else 0


COLOURS = {"accurate": "C2", "flagged": "C1", "stopped": "C3", "clogged": "C4"}


def plot(out: str, rows: list) -> None:
    import matplotlib          # lazy: loaded only where a figure is drawn, not on import
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for e, marker in ((0.95, "o"), (1.0, "s")):
        sel = [r for r in rows if r["case"].startswith("dt") and r["restitution"] == e]
        for r in sel:
            y = r.get("min_steps_per_contact", float("nan"))
            ax.plot(r["timestep_fraction"], y if math.isfinite(y) else 1.0, marker, ms=8, mfc="none" if e == 1 else None,
                    color=COLOURS.get(r["verdict"], "k"))
    ax.axhline(accuracy.THRESHOLDS["min_steps_per_contact"], color="0.4", ls="--", lw=1)
    ax.text(0.05, accuracy.THRESHOLDS["min_steps_per_contact"] * 1.05, "flag threshold", fontsize=8, color="0.3")
    for v, c in COLOURS.items():
        ax.plot([], [], "o", color=c, label=v)
    ax.plot([], [], "s", mfc="none", color="k", label="e = 1 (open)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time step / Rayleigh time")
    ax.set_ylabel("fewest steps per Hertz contact seen")
    ax.set_title("Stress test: the verdict of each step, e = 0.95 (filled) and e = 1 (open)\n"
                 "(a case the guard stopped is drawn at 1)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "stress.png"), dpi=110)
    plt.close(fig)


def write_readme(out: str, rows: list) -> None:
    lines = ["# Stability stress test (`python -m analysis.drivers.stress`)", "", __doc__.split("\n\n", 2)[2].strip(), "",
             f"Thresholds (`yade_scripts/contract/accuracy.py`, ACCURACY = {100 * accuracy.ACCURACY:g} %): "
             + ", ".join(f"{k} {v:g}" for k, v in accuracy.THRESHOLDS.items()) + ".", "",
             "| case | verdict | min steps/contact | max overlap [% d] | energy growth | under 10 steps [%] | "
             "bench error [%] | without the override | message |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        be, bse = r["bench_error"], r["bench_error_se"]
        bench = f"{100 * be:.1f} ± {100 * bse:.1f}" if math.isfinite(be) else ""
        lines.append(f"| {r['case']} | **{r['verdict']}** | {r.get('min_steps_per_contact', float('nan')):.1f} | "
                     f"{100 * r.get('max_overlap_fraction', float('nan')):.2f} | {r.get('max_energy_growth', float('nan')):.1e} | "
                     f"{100 * r.get('fraction_under_steps', float('nan')):.2f} | {bench} | "
                     f"{r['without_override'][:90]} | {r['message'][:160]} |")
    lines += ["", "![stress](stress.png)", ""]
    with open(os.path.join(out, "README.md"), "w") as fh:
        fh.write("\n".join(lines))


def main(argv=None) -> int:
    return cases_main(argv, __doc__, {n: case_params(n) for n in cases()}, report, OUT, "stress")


if __name__ == "__main__":
    sys.exit(main())
