"""Run time against error on steady flow: time step, stiffness, Verlet distance, side-wall facets.

    silo-analysis steady-bench run [--cases dt0.20,dt0.30] [--jobs 2]
    silo-analysis steady-bench report          (make bench-steady runs both)

The scene (``STEADY_BENCH_SCENE``): steady flow (feed) in Ds = 12.5 mm, Do = 6 mm (the default
orifice, 6 d), constant head 10 mm, about 1260 grains, mu = 0.5, e = 0.95: the flowing channel
over the orifice, the stagnant corner by the wall, the free surface where grains are put back
and the jet, i.e. every kind of contact of the larger silos, at a thousandth of their cost.
Each case runs until its steady Q has a relative standard error of 1 % (``stop_relative_error``,
blocks of at least 5 correlation times, at least 10 blocks) or 3 s of flow.  The time-step and
Verlet cases share one packing (the discharge step and the Verlet distance do not define it);
the stiffness and facet cases fill their own.

Per case (``report``): Q, rho_o/rho_b and W_d/Q with their standard errors
(``fits.steady_flow``, ``steady_orifice_density``, ``steady_dissipation_ratio``), the error
against the reference (the mean of the runs at the finest step, ``REFERENCE_RUNS``) with the
uncertainty sqrt(se^2 + se_ref^2), the wall time per simulated second of steady flow (one thread, the other core busy
with the other case: compare within this table only) and the run's resolution indicators
(``measure.resolution``).  Writes ``cases.csv``, ``README.md`` and ``time_vs_error.png`` under
``--out`` (``results/benchmarks/steady``); the run folders go to ``--out/runs`` (not committed).
"""
from __future__ import annotations

import csv
import math
import os
import sys

import numpy as np

from yade_scripts.contract import accuracy, schema
from yade_scripts.contract.params import SiloParams

from analysis.measures import fits, steady
from analysis.runs.io import RunError, load_run
from analysis.paths import BENCHMARKS
from .cases import cases_main, read_meta

OUT = os.path.join(BENCHMARKS, "steady")

STEADY_BENCH_SCENE = {
    "silo_diameter": 12.5e-3, "orifice_diameter": 6.0e-3, "fill_height": 10.0e-3, "fill_seed": 1,
    "feed": True, "stop_relative_error": 0.01, "stop_time": 3.0, "stop_discharged_fraction": 1.0,
    "sample_interval": 2.5e-3, "profile_window": [0.02, 1.0], "snapshot_times": [], "slice_interval": 0.0,
    "log_pressure": False, "checkpoint_interval": 0.25,
    "accept_inaccurate_timestep": True,      # the bench measures the error wherever it is: no refusal
}
#: (case, parameters that differ from the scene); the first is the reference
CASES = (
    ("dt0.10", {"timestep_fraction": 0.1}),
    ("dt0.10_r2", {"timestep_fraction": 0.1, "feed_seed": 2}),   # a replicate of the reference
    ("dt0.20", {"timestep_fraction": 0.2}),
    ("dt0.30", {"timestep_fraction": 0.3}),
    ("dt0.30_r2", {"timestep_fraction": 0.3, "feed_seed": 2}),   # replicates: the same packing and step, other
    ("dt0.30_r3", {"timestep_fraction": 0.3, "feed_seed": 3}),   # insertion points: the noise of one case
    ("dt0.50", {"timestep_fraction": 0.5}),
    ("dt0.70", {"timestep_fraction": 0.7}),
    ("dt1.00", {"timestep_fraction": 1.0}),
    ("dt1.50", {"timestep_fraction": 1.5}),       # past the Rayleigh time: where does the error start?
    ("dt2.00", {"timestep_fraction": 2.0}),
    ("Y20MPa", {"young_modulus": 20.0e6}),
    ("Y7MPa", {"young_modulus": 7.0e6}),
    ("verlet0.5", {"verlet_fraction": 0.5}),
    ("wall1row", {"wall_band_height": 1.0}),
)
REFERENCE = CASES[0][0]
#: the reference is the mean of these runs at the finest step (replicates: other insertion points)
REFERENCE_RUNS = ("dt0.10", "dt0.10_r2")
DEFAULT_CASE = "dt0.30"
DEFAULT_REPLICATES = ("dt0.30", "dt0.30_r2", "dt0.30_r3")


def case_params(name: str) -> SiloParams:
    return SiloParams.from_dict(dict(STEADY_BENCH_SCENE, run_name=name, **dict(CASES)[name]))


def measure(folder: str, partial_ok: bool = False) -> dict:
    """One case's numbers (NaN where the run cannot give one, with the reason in ``note``).

    ``partial_ok``: an interrupted run (SIGTERM: checkpointed, resumable) counts with what it has,
    said in ``note``; the bench does this for the reference replicates only.
    """
    run = load_run(folder, snapshots=True, require_complete=not partial_ok)
    if run.meta["status"] not in (schema.COMPLETE, schema.INTERRUPTED):
        raise RunError(f"{folder}: status {run.meta['status']}")
    row = {"grains": run.measured["grains"], "timestep_fraction": run.params.timestep_fraction,
           "young_modulus_Pa": run.params.young_modulus, "verlet_fraction": run.params.verlet_fraction,
           "wall_band_height_m": run.params.wall_band_height, "stop_reason": run.meta.get("stop_reason"), "note": ""}
    if run.meta["status"] == schema.INTERRUPTED:
        row["note"] = (f"interrupted at t = {run.timeseries['time_s'].iloc[-1]:.2f} s (before its stop criterion; "
                       "resumable): partial; ")
    q = fits.steady_flow(run)
    row.update({"Q_kg_per_s": q.value, "Q_kg_per_s_se": q.stderr})
    for key, fn in (("rho_ratio", steady.steady_orifice_density), ("Wd_over_Q_J_per_kg", steady.steady_dissipation_ratio)):
        try:
            e = fn(run)
            row.update({key: e.value, f"{key}_se": e.stderr})
        except ValueError as exc:
            row.update({key: float("nan"), f"{key}_se": float("nan")})
            row["note"] += f"{key}: {exc}; "
    if not math.isfinite(row["rho_ratio"]):        # no per-sample rings: the value without its error
        row["rho_ratio"] = fits.orifice_density(run).ratio
    ts = run.timeseries
    sim = float(ts["time_s"].iloc[-1])
    row.update({"simulated_s": sim, "discharge_wall_s": run.meta.get("discharge_wall_time_s"),
                "wall_s_per_simulated_s": run.meta.get("discharge_wall_time_s", float("nan")) / sim,
                "grain_steps_per_s": run.meta.get("grain_steps_per_s")})
    res = run.meta.get("resolution") or {}
    for k in ("min_steps_per_contact", "min_steps_grain_grain", "min_steps_grain_wall", "max_overlap_fraction",
              "max_energy_growth", "fraction_under_steps", "max_impact_speed_grain_grain_m_per_s",
              "max_impact_speed_grain_wall_m_per_s"):
        v = res.get(k)
        row[k] = float("nan") if v is None else v
    row["flags"] = "; ".join(run.flags) if res else "not measured (run before the indicators)"   # thresholds now
    return row


QUANTITIES = (("Q_kg_per_s", "Q"), ("rho_ratio", "rho_o/rho_b"), ("Wd_over_Q_J_per_kg", "W_d/Q"))


def reference(rows: dict) -> dict:
    """The mean of the REFERENCE_RUNS present, each quantity with the standard error of that mean
    (a run without its own error for a quantity borrows the largest of the other reference runs', or of
    all cases': dt0.10 ran before the per-sample orifice rings, so its rho_o/rho_b has none)."""
    runs = [rows[n] for n in REFERENCE_RUNS if n in rows]
    ref = {"runs": [n for n in REFERENCE_RUNS if n in rows], "grains": runs[0]["grains"]}
    for key, _ in QUANTITIES:
        ses = [r.get(f"{key}_se", np.nan) for r in runs]
        known = [x for x in ses if math.isfinite(x)] or [x for x in (r.get(f"{key}_se", np.nan) for r in rows.values())
                                                         if math.isfinite(x)]
        ses = [x if math.isfinite(x) else (max(known) if known else np.nan) for x in ses]
        ref[key] = float(np.mean([r[key] for r in runs]))
        ref[f"{key}_se"] = float(math.sqrt(sum(x * x for x in ses)) / len(runs))
    return ref


def replicate_sd(rows: dict) -> dict:
    """Per quantity: the pooled relative sd of the replicate groups (the default step's and the
    reference's runs: one setting, other insertion points) and its degrees of freedom."""
    out = {}
    for key, _ in QUANTITIES:
        ss, dof = 0.0, 0
        for group in (DEFAULT_REPLICATES, REFERENCE_RUNS):
            vals = np.array([rows[n][key] for n in group if n in rows and math.isfinite(rows[n][key])])
            if len(vals) >= 2:
                ss += float(np.sum((vals / vals.mean() - 1.0) ** 2))
                dof += len(vals) - 1
        out[key] = (math.sqrt(ss / dof) if dof else float("nan"), dof)
    return out


def with_errors(rows: dict) -> dict:
    """Add each case's relative error against the reference (``reference``) and two uncertainties: from
    the quoted standard errors (``_error_se``) and from the replicates' scatter (``_error_rep``:
    s_rep sqrt(1 + 1/n_ref))."""
    ref = reference(rows)
    rep = replicate_sd(rows)
    nref = len(ref["runs"])
    for name, r in rows.items():
        for key, _ in QUANTITIES:
            x, se, x0, se0 = r[key], r.get(f"{key}_se", np.nan), ref[key], ref.get(f"{key}_se", np.nan)
            se0 = se0 if math.isfinite(se0) else se                 # reference without one: assume the case's
            r[f"{key}_error"] = x / x0 - 1.0
            r[f"{key}_error_rep"] = rep[key][0] * math.sqrt(1.0 + 1.0 / nref)
            r[f"{key}_error_se"] = math.sqrt(se ** 2 + se0 ** 2) / x0 if math.isfinite(se) else float("nan")
    return rows


def report(out: str) -> int:
    rows, ended = {}, {}
    for name, _ in CASES:
        folder = os.path.join(out, "runs", name)
        try:
            rows[name] = measure(folder, partial_ok=name in REFERENCE_RUNS)
        except (RunError, ValueError, OSError) as exc:
            meta = read_meta(folder)
            if meta.get("status") in (schema.UNSTABLE, schema.FAILED):      # a verdict, not a missing case
                ended[name] = (meta["status"], meta.get("error", ""))
            print(f"[steady-bench] {name}: {exc}", file=sys.stderr)
    if not any(n in rows for n in REFERENCE_RUNS):
        print(f"[steady-bench] no reference ({REFERENCE_RUNS}) yet", file=sys.stderr)
        return 1
    rows = with_errors(rows)
    cols = ["case"] + list(next(iter(rows.values())).keys())
    with open(os.path.join(out, "cases.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for name, r in rows.items():
            w.writerow({"case": name, **{k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()}})
    plot(out, rows)
    write_readme(out, rows, ended)
    print(f"[steady-bench] {len(rows)} cases -> {out}/cases.csv, README.md, time_vs_error.png")
    return 0


def plot(out: str, rows: dict) -> None:
    import matplotlib          # lazy: loaded only where a figure is drawn, not on import
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), sharey=True)
    for ax, (key, label) in zip(axes, QUANTITIES):
        for name, r in rows.items():
            e, se = 100 * r[f"{key}_error"], 100 * r[f"{key}_error_se"]
            ax.errorbar(e, r["wall_s_per_simulated_s"], xerr=se if math.isfinite(se) else None, fmt="o",
                        color="C3" if r["flags"] and not r["flags"].startswith("not") else "C0", capsize=3)
            ax.annotate(name, (e, r["wall_s_per_simulated_s"]), textcoords="offset points", xytext=(4, 4), fontsize=8)
        ax.axvspan(-100 * accuracy.ACCURACY, 100 * accuracy.ACCURACY, color="0.9", zorder=0)
        ax.axvline(0, color="0.5", lw=0.8)
        ax.set_xlabel(f"error in {label} against {' + '.join(REFERENCE_RUNS)} [%]")
        ax.set_yscale("log")
    axes[0].set_ylabel("wall time per simulated second [s]")
    fig.suptitle("Steady flow, Ds 12.5 mm, Do 6 mm, head 10 mm: run time against error "
                 f"(grey: within {100 * accuracy.ACCURACY:g} %; red: flagged by the run's resolution indicators)", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "time_vs_error.png"), dpi=110)
    plt.close(fig)


def _pm(r, key, scale=100.0, digits=1) -> str:
    if r.get("case") in REFERENCE_RUNS:
        return f"{scale * r[f'{key}_error']:+.{digits}f} (ref.)"
    e, se, rep = r[f"{key}_error"], r[f"{key}_error_se"], r.get(f"{key}_error_rep", float("nan"))
    if not math.isfinite(e):
        return "–"
    text = f"{scale * e:+.{digits}f} ± {scale * se:.{digits}f}" if math.isfinite(se) else f"{scale * e:+.{digits}f}"
    return text + (f" (± {scale * rep:.{digits}f})" if math.isfinite(rep) else "")


def replicate_text(rows: dict) -> str:
    """How the runs of one setting scatter against the errors they quote (the default step's replicates)."""
    reps = [rows[n] for n in DEFAULT_REPLICATES if n in rows]
    if len(reps) < 2:
        return "Replicates of the default step: fewer than two complete yet."
    parts = []
    for key, label in QUANTITIES:
        vals = np.array([r[key] for r in reps])
        ses = np.array([r.get(f"{key}_se", np.nan) for r in reps])
        parts.append(f"{label} sd {100 * vals.std(ddof=1) / vals.mean():.2f} % (quoted errors "
                     f"{100 * np.nanmean(ses) / vals.mean():.2f} %)")
    return (f"Replicates of the default step ({', '.join(n for n in DEFAULT_REPLICATES if n in rows)}: one packing, "
            f"other insertion points): " + "; ".join(parts) + ".")


def preset_text(rows: dict, case: str = "Y7MPa", preset: str = "fast") -> str:
    """The preset's case against the paper's material at the default step (the mean of its replicates)."""
    reps = [rows[n] for n in DEFAULT_REPLICATES if n in rows]
    if case not in rows or not reps:
        return f"Preset {preset}: not measured yet."
    r, parts, worst = rows[case], [], 0.0
    for key, label in QUANTITIES:
        x0 = float(np.mean([q[key] for q in reps]))
        se0 = math.sqrt(sum(q[f"{key}_se"] ** 2 for q in reps)) / len(reps)
        e = r[key] / x0 - 1.0
        se = math.hypot(r[f"{key}_se"], se0) / x0
        worst = max(worst, abs(e))
        parts.append(f"{label} {100 * e:+.1f} ± {100 * se:.1f} %")
    speed = float(np.mean([q["wall_s_per_simulated_s"] for q in reps])) / r["wall_s_per_simulated_s"]
    verdict = "within" if worst <= 0.02 else "NOT within"
    return (f"Preset `{preset}` ({case}) against the paper's material at the default step (mean of "
            f"{', '.join(n for n in DEFAULT_REPLICATES if n in rows)}): " + ", ".join(parts)
            + f": {verdict} 2 %, {speed:.1f}x faster per simulated second.")


def write_readme(out: str, rows: dict, ended: dict) -> None:
    ref = reference(rows)
    lines = ["# Run time against error on steady flow (`python -m analysis.drivers.steady_bench`)", "",
             __doc__.split("\n\n", 2)[2].strip(), "",
             f"Reference (mean of {', '.join(ref['runs'])}): Q = {1e3 * ref['Q_kg_per_s']:.4f} ± "
             f"{1e3 * ref['Q_kg_per_s_se']:.4f} g/s, rho_o/rho_b = {ref['rho_ratio']:.4f} ± {ref['rho_ratio_se']:.4f}, "
             f"W_d/Q = {ref['Wd_over_Q_J_per_kg']:.4f} ± {ref['Wd_over_Q_J_per_kg_se']:.4f} J/kg, {ref['grains']} grains.", "",
             replicate_text(rows), "", preset_text(rows), "",
             "| case | Q [g/s] | error Q [%] | error rho_o/rho_b [%] | error W_d/Q [%] | wall s / sim s | "
             "min steps/contact | max overlap [% d] | under 10 steps [%] | flags |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        r["case"] = name
        lines.append(f"| {name} | {1e3 * r['Q_kg_per_s']:.3f} ± {1e3 * r['Q_kg_per_s_se']:.3f} | {_pm(r, 'Q_kg_per_s')} | "
                     f"{_pm(r, 'rho_ratio')} | {_pm(r, 'Wd_over_Q_J_per_kg')} | {r['wall_s_per_simulated_s']:.0f} | "
                     f"{r['min_steps_per_contact']:.1f} | {100 * r['max_overlap_fraction']:.2f} | "
                     f"{100 * r['fraction_under_steps']:.2f} | {r['flags'] or 'none'} |")
    for name, (status, error) in ended.items():
        lines.append(f"| {name} | **{status}** | | | | | | | | {error[:200]} |")
    notes = [f"- {n}: {r['note']}" for n, r in rows.items() if r.get("note")]
    if notes:
        lines += ["", "Notes:"] + notes
    lines += ["", "Errors: against the reference, ± from the runs' quoted standard errors (blocks), (± from the "
              "replicates' scatter, s_rep sqrt(1 + 1/n_ref)): "
              + "; ".join(f"{label} s_rep = {100 * v[0]:.2f} % ({v[1]} degrees of freedom)"
                          for (key, label), v in zip(QUANTITIES, replicate_sd(rows).values())) + "."]
    lines += ["", "![time against error](time_vs_error.png)", ""]
    with open(os.path.join(out, "README.md"), "w") as fh:
        fh.write("\n".join(lines))


def main(argv=None) -> int:
    return cases_main(argv, __doc__, {n: case_params(n) for n, _ in CASES}, report, OUT, "steady-bench")


if __name__ == "__main__":
    sys.exit(main())
