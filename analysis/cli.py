"""Console command ``silo-analysis``: the only part of the package that writes files.

    silo-analysis analyse results/runs --out results/analysis
    silo-analysis quick results/runs --latest       (Q and Q/Q_Beverloo of a run)
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings

import numpy as np


def _save(fig, out_dir: str, name: str) -> list[str]:
    import matplotlib.pyplot as plt
    paths = []
    for ext in ("png", "pdf"):
        path = os.path.join(out_dir, f"{name}.{ext}")
        tmp = path + ".tmp." + ext
        meta = {"CreationDate": None} if ext == "pdf" else {}   # reproducible files: no timestamp
        fig.savefig(tmp, dpi=130, metadata=meta, format=ext)
        os.replace(tmp, path)
        paths.append(path)
    plt.close(fig)
    return paths


def _atomic_text(path: str, text: str) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _jsonable(o):
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return None if not math.isfinite(float(o)) else float(o)
    if isinstance(o, np.integer):
        return int(o)
    return o


def analyse(runs_dir: str, out_dir: str) -> dict:
    from . import figures, report
    from .io import ENERGY_COLUMNS, PRESSURE_COLUMNS, find_runs
    os.makedirs(out_dir, exist_ok=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        runs, skipped = find_runs(runs_dir, snapshots=True)
    for path, why in skipped:
        print(f"warning: skipped {path}: {why}", file=sys.stderr)
    if not runs:
        raise SystemExit(f"no complete run under {runs_dir}: run `make run-yade` first")
    summary, table = report.build_summary(runs)
    written = []
    # one representative run: the default scene if present, else the longest
    rep = max(runs, key=lambda r: (r.params["friction_grain"] == 0.5, r.summary.get("grains", 0)))
    series = report.orifice_series(runs)
    main_runs = list(max(series, key=len)) if series else []
    if rep not in main_runs:
        main_runs.insert(0, rep)
    if rep.has(ENERGY_COLUMNS):
        written += _save(figures.fig_energy_budget(rep), out_dir, "fig3_energy_budget")
    press = [r for r in main_runs if r.has(PRESSURE_COLUMNS)]
    if press:
        td = summary["across_runs"].get("orifice_series", {}).get("tan_delta_all_runs", {}).get("value")
        td = td or summary["runs"][press[0].name].get("tan_delta_fit")
        written += _save(figures.fig_pressures(press, td), out_dir, "fig4_pressures")
    en = [r for r in main_runs if r.has(ENERGY_COLUMNS)]
    if en:
        fit = summary["runs"][en[0].name].get("dissipation_fit")
        allfit = summary["across_runs"].get("orifice_series", {}).get("dissipation_fit_all_runs")
        mf = (allfit["mu_I"]["value"], allfit["alpha"]["value"]) if allfit else (
            (fit["mu_I"], fit["alpha"]) if fit else None)
        written += _save(figures.fig_dissipation(en, mf), out_dir, "fig5_dissipation")
    if table is not None:
        o = summary["across_runs"]["orifice_series"]
        ck = (o["C_free"]["value"], o["k_free"]["value"]) if "C_free" in o else None
        written += _save(figures.fig_beverloo(table, o["k_with_C_fixed"]["value"], ck), out_dir, "fig6_beverloo")
    written += _save(figures.fig_flow_rate(main_runs), out_dir, "fig7_flow_rate")
    fr = summary["across_runs"].get("friction_series")
    if fr and fr.get("best_rule"):
        rule = fr["best_rule"]
        fits_ = {n: v["mu_I"] for n, v in fr["rules"][rule]["per_run"].items()}
        fruns = [r for r in runs if r.name in fr["runs"]]
        written += _save(figures.fig_friction(fruns, fits_, rule), out_dir, "fig8_friction")
    if rep.snapshots:
        written += _save(figures.fig_slice(rep), out_dir, "grains_slice")
    if rep.orifice_profile is not None:
        written += _save(figures.fig_orifice_profile(rep), out_dir, "orifice_profile")
    doc = _jsonable(dict(summary, skipped=[{"path": p, "reason": r} for p, r in skipped],
                         figures=[os.path.relpath(p, out_dir) for p in written]))
    _atomic_text(os.path.join(out_dir, "summary.json"), json.dumps(doc, indent=1))
    _atomic_text(os.path.join(out_dir, "report.md"), report.markdown(summary, skipped))
    print(f"wrote {len(written)} figure files, summary.json and report.md to {out_dir}")
    return doc


def quick(runs_dir: str, latest: bool = True) -> int:
    from . import fits, theory
    from .io import RunError, load_run
    candidates = []
    if os.path.exists(os.path.join(runs_dir, "meta.json")):
        candidates = [runs_dir]
    else:
        for name in os.listdir(runs_dir):
            d = os.path.join(runs_dir, name)
            if os.path.exists(os.path.join(d, "meta.json")):
                candidates.append(d)
    if not candidates:
        print(f"no run under {runs_dir}", file=sys.stderr)
        return 1
    candidates.sort(key=lambda d: os.path.getmtime(os.path.join(d, "meta.json")))
    chosen = candidates[-1:] if latest else candidates
    rc = 0
    for d in chosen:
        try:
            run = load_run(d)
        except RunError as exc:
            print(f"{d}: {exc}", file=sys.stderr)
            rc = 1
            continue
        q = fits.run_plateau(run)
        silo = run.silo()
        qb = theory.beverloo(silo)
        print(f"{run.name}: {run.summary['grains']} grains, rho_b = {run.bulk_density:.1f} kg/m^3, "
              f"Q = {q.value:.4e} +- {q.stderr:.1e} kg/s ({q.note}); Q_Beverloo (C = pi sqrt2/8, k = 1.72) = "
              f"{qb:.4e} kg/s; Q/Q_Beverloo = {q.value / qb:.3f}; rho_o/rho_b = "
              f"{run.summary.get('orifice_density_ratio', float('nan')):.3f}; wall time {run.meta.get('wall_time_s', 0):.0f} s")
    return rc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="silo-analysis", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("analyse", help="figures, summary.json and report.md from every complete run")
    a.add_argument("runs_dir")
    a.add_argument("--out", default="results/analysis")
    q = sub.add_parser("quick", help="print Q and Q/Q_Beverloo of a run")
    q.add_argument("runs_dir")
    q.add_argument("--latest", action="store_true", help="only the most recent run")
    args = ap.parse_args(argv)
    if args.cmd == "analyse":
        analyse(args.runs_dir, args.out)
        return 0
    return quick(args.runs_dir, args.latest)


if __name__ == "__main__":
    sys.exit(main())
