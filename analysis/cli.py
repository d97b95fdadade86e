"""Console command ``silo-analysis``: the only part of the package that writes files.

    silo-analysis analyse results/runs --out results/analysis
    silo-analysis quick results/runs --latest       (grains, rho_b, Q +- SE, Q/Q_Beverloo, rho_o/rho_b)
    silo-analysis predict Ds=3m Do=30cm d=4mm z0=10m --out results/predict/big   (the theory, no DEM)

Exit status: 0 done; 1 nothing to report (no run there, the latest run did not finish or its flow
rate cannot be fitted, or ``analyse`` found no run it could use: each run it skipped is named on a
``warning:`` line); 2 a bad argument, folder or file (a missing or unwritable folder, a corrupt or
truncated run file, a word ``predict`` cannot read), with one line on stderr that names it.
"""
from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
import tempfile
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


def _fig_beverloo(group, result, summary, runs=()):
    from analysis.report import figures, report
    from analysis import studies
    table = report.orifice_table(group, summary["runs"])
    ck = (result["C_free"]["value"], result["k_free"]["value"]) if "C_free" in result else None
    others = []       # the smaller series, each drawn on its own (fitted apart, never mixed into the main one)
    for o in summary["across_runs"].get(report.series_key(studies.get("orifice")) + "_other") or []:
        t = report.orifice_table([r for r in runs if r.name in o["runs"]], summary["runs"])
        if len(t):
            others.append((t, _series_label(o, runs)))
    return figures.fig_beverloo(table, result["k_with_C_fixed"]["value"], ck, _series_label(result, runs), others)


def _series_label(fits: dict, runs) -> str:
    """A series by its silo, friction and flow mode: 'Ds = 10 mm, μ = 0.5, free'."""
    first = next(r for r in runs if r.name in fits["runs"]) if fits["runs"] else None
    mu = f", μ = {first.params.friction_grain:g}" if first is not None else ""
    mode = {True: ", steady", False: ", free"}.get(fits.get("steady_flow"), "")
    return f"Ds = {fits['silo_diameter_m'] * 1e3:g} mm{mu}{mode}"


def _fig_orifice_profiles(group, result, summary, runs=()):
    from analysis.report import figures
    profiled = [r for r in group if r.orifice_profile is not None]
    if len(profiled) < 2:
        return None
    return figures.fig_orifice_profiles(profiled, {r.name: summary["runs"][r.name].get("orifice_mean_density_ratio")
                                                   for r in profiled})


def _fig_friction(group, result, summary, runs=()):
    from analysis.report import figures
    rule = result.get("best_rule")
    if result.get("steady"):
        return figures.fig_friction_steady(result)
    if not rule:
        return None
    # each run's own mu(I), and only where it is a fit (not at a bound of its fit: ``fits.bound_side``)
    mu_fits = {n: v["mu_I"] for n, v in result["rules"][rule]["per_run"].items() if v.get("is_fit") is True}
    return figures.fig_friction(group, mu_fits, rule)


def _fig_q_of_head(group, result, summary, runs=()):
    """The head study: (a) Q / Q(tallest head) beside the ODE's (and its Q / Q_inf); (b) Q against the head, steady
    and, where there is one, a free discharge of the same silo while its column passes each head;
    (c) W_d/Q against (wd) at each head; (d) the wall's sigma_rr(z) at each head against Walters."""
    import matplotlib.pyplot as plt
    rows = result.get("q_of_head") or []
    if not rows:
        return None
    fig, ax = plt.subplots(2, 2, figsize=(10, 7.5))
    h = np.array([r["head_over_Ds"] for r in rows])
    a = ax[0, 0]
    a.errorbar(h, [r["Q_over_Q_tallest"] for r in rows], yerr=[r["Q_over_Q_tallest_stderr"] for r in rows],
               fmt="o", capsize=3, label="DEM, steady flow: Q / Q(tallest head)")
    a.plot(h, [r["ode_Q_over_Q_ode_tallest"] for r in rows], "s--", label="ODE (Walters): Q / Q(tallest head)")
    a.plot(h, [r["ode_Q_over_Q_inf"] for r in rows], "x:", color="C1", label="ODE (Walters): Q / Q_inf")
    a.set_xlabel("head H / Ds")
    a.set_ylabel("relative flow rate")
    a.set_title("(a) Q against the head, relative")
    a.legend(fontsize=8)
    a = ax[0, 1]
    a.errorbar(h, [1e3 * r["Q_kg_per_s"] for r in rows], yerr=[1e3 * r["Q_stderr_kg_per_s"] for r in rows],
               fmt="o", capsize=3, label="steady flow at head H")
    free_runs = sorted({v["free_run"] for v in result.get("validation") or []})
    ds = group[0].params.silo_diameter
    for name in free_runs:
        f = summary["runs"][name]["flow_at_heads"]
        fh = np.array([x["head_m"] for x in f]) / ds
        fq, fe = np.array([x["Q_kg_per_s"] for x in f]) * 1e3, np.array([x["Q_stderr_kg_per_s"] for x in f]) * 1e3
        a.plot(fh, fq, "-", color="C1", label=f"free discharge, column passing H ({name})")
        a.fill_between(fh, fq - fe, fq + fe, color="C1", alpha=0.25)
    a.set_xlabel("head H / Ds (column height M / (ρb As))")
    a.set_ylabel("Q [g/s]")
    a.set_title("(b) Q against the head")
    a.legend(fontsize=7, loc="lower left")
    a = ax[1, 0]
    wd = [r for r in rows if "wd_J_per_kg" in r]
    if wd:
        hw = [r["head_over_Ds"] for r in wd]
        a.errorbar(hw, [r["wd_J_per_kg"] for r in wd], yerr=[r["wd_stderr_J_per_kg"] for r in wd], fmt="o",
                   capsize=3, label="DEM: W_d / Q (grains above the orifice plane)")
        a.plot(hw, [r["wd_model_J_per_kg"] for r in wd], "s--", label="(wd), Walters, μ(I) = 0.2, α = 2.5")
        mp = [r for r in wd if r.get("wd_over_model_measured_pressures")]
        if mp:
            a.plot([r["head_over_Ds"] for r in mp], [r["wd_J_per_kg"] / r["wd_over_model_measured_pressures"] for r in mp],
                   "^:", label="(wd), measured pressures")
        a.legend(fontsize=8)
    a.set_xlabel("head H / Ds")
    a.set_ylabel("W_d / Q [J/kg]")
    a.set_title("(c) dissipation per mass discharged")
    a = ax[1, 1]
    for i, r in enumerate(rows):
        prof = (summary["runs"][r["run"]].get("steady") or {}).get("wall_profile")
        if not prof:
            continue
        z = 1e3 * np.array(prof["band_z_mid_m"])
        a.errorbar(prof["wall_sigma_rr_Pa"], z, xerr=prof["wall_sigma_rr_stderr_Pa"], fmt="o", ms=3, capsize=2,
                   color=f"C{i}", label=f"H = {r['head_over_Ds']:.2f} Ds")
        a.plot(prof["walters_sigma_rr_Pa"], z, "--", color=f"C{i}")
    a.set_xlabel("wall σrr [Pa]  (points: DEM per band; dashed: Walters)")
    a.set_ylabel("z [mm]")
    a.set_title("(d) wall pressure at each head")
    if a.get_legend_handles_labels()[0]:
        a.legend(fontsize=8)
    else:
        a.text(0.5, 0.5, "no wall pressures logged", ha="center", va="center", transform=a.transAxes)
    fig.suptitle(f"Steady flow at constant head, Ds = {1e3 * ds:g} mm, Do = {1e3 * group[0].params.orifice_diameter:g} mm")
    fig.tight_layout()
    return fig


#: figure name (as in ``studies.Study.figures``, also the file name) -> builder(series runs, the study's
#: across-run results, the whole summary, every run) -> Figure or None
STUDY_FIGURES = {"fig6_beverloo": _fig_beverloo, "fig8_friction": _fig_friction, "fig_q_of_head": _fig_q_of_head,
                 "fig_orifice_profiles": _fig_orifice_profiles}


#: every figure ``analyse`` draws (file names without extension), for the stale ones it removes
FIGURES = ("fig3_energy_budget", "fig4_pressures", "fig5_dissipation", "fig7_flow_rate", "fig7_ode_along_discharge",
           "fig_pressure_ratio", "grains_slice", "orifice_profile") + tuple(STUDY_FIGURES)


def _known_figure_files() -> set:
    return ({f"{n}.{ext}" for n in FIGURES for ext in ("png", "pdf")}
            | {"discharge_slice.gif", "discharge_slice.mp4", "discharge_slice_frame.png"})


def _is_default_scene(run) -> bool:
    """The run's parameters are SiloParams' defaults (but for its name)."""
    from yade_scripts.contract.params import SiloParams
    return run.params.replace(run_name="") == SiloParams()


def _series_result(across: dict, study, group) -> dict:
    """The fits of the series of ``study`` that holds the runs of ``group`` (the main one or a smaller
    silo's, ``report.across_runs``); {} when none does."""
    from analysis.report import report
    names = {r.name for r in group}
    key = report.series_key(study)
    for res in [across.get(key)] + list(across.get(f"{key}_other") or []):
        if res and names & (set(res.get("runs") or []) | set(res.get("refused") or {})):
            return res
    return {}


def analyse(runs_dir: str, out_dir: str, fps: float = 10.0, frames: int = 60, allow_flagged: bool = False) -> dict:
    from analysis.report import figures, report
    from analysis import studies
    from analysis.runs.io import ENERGY_COLUMNS, PRESSURE_COLUMNS, find_runs
    os.makedirs(out_dir, exist_ok=True)
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        runs, skipped = find_runs(runs_dir, snapshots=True, allow_flagged=allow_flagged)
    for path, why in skipped:
        print(f"warning: skipped {path}: {why}", file=sys.stderr)
    if not runs:
        raise SystemExit(f"no complete run under {runs_dir}: run `make run-yade` first")
    summary = report.build_summary(runs)
    across = summary["across_runs"]
    # one representative run: the default scene (make run-yade's) if present, else the one with most grains
    rep = max(runs, key=lambda r: (_is_default_scene(r), r.params.friction_grain == 0.5, r.measured.get("grains", 0)))
    # figures 4, 5 and 7 show the largest series of free discharges of the overview study (and the
    # representative run): they are drawn against M, and a steady row holds one M (its series has fig. 6)
    overview = next((s for s in studies.STUDIES if s.overview), None)
    main_runs = [r for r in overview.main_series([r for r in runs if not r.params.feed])] if overview else []
    main_fits = _series_result(across, overview, main_runs) if overview else {}
    if rep not in main_runs and not rep.params.feed:
        main_runs.insert(0, rep)
    jobs = []       # (figure name, builder); drawn in the order of their names (the paper's numbering)
    if rep.has(ENERGY_COLUMNS):
        jobs.append(("fig3_energy_budget", lambda: figures.fig_energy_budget(rep)))
    press = [r for r in main_runs if r.has(PRESSURE_COLUMNS)]
    if press:
        # each run's own joint fit (drawn where it is one); the series' fit goes into the title only
        td = {r.name: (summary["runs"][r.name].get("tan_delta_fits") or {}).get("joint") for r in press}
        jobs.append(("fig4_pressures", lambda: figures.fig_pressures(press, td, main_fits.get("tan_delta_all_runs"))))
    en = [r for r in main_runs if r.has(ENERGY_COLUMNS)]
    if en:
        mf = {r.name: summary["runs"][r.name].get("dissipation_fit") for r in en}      # each run's own
        jobs.append(("fig5_dissipation",
                     lambda: figures.fig_dissipation(en, mf, main_fits.get("dissipation_fit_all_runs"))))
    flowing = [r for r in main_runs if not summary["runs"][r.name].get("clogged")] or main_runs
    if flowing:
        jobs.append(("fig7_flow_rate", lambda: figures.fig_flow_rate(flowing)))
    for study in studies.STUDIES:
        result = across.get(report.series_key(study))
        if result and not result.get("fits_skipped"):
            group = [r for r in runs if r.name in result["runs"]]
            jobs += [(name, functools.partial(STUDY_FIGURES[name], group, result, summary, runs)) for name in study.figures]
    along = [r for r in runs if summary["runs"][r.name].get("ode_along_discharge")]
    if along:       # the ODE along the tallest real discharge
        tall = max(along, key=lambda r: r.initial_column_height)
        jobs.append(("fig7_ode_along_discharge",
                     lambda: figures.fig_ode_along_discharge(tall, summary["runs"][tall.name]["ode_along_discharge"])))
    banded = [r for r in runs if r.wall_bands is not None and "pressure_ratio" in summary["runs"][r.name]]
    if banded:      # K(z) of the run with the tallest column
        tallest = max(banded, key=lambda r: r.initial_column_height)
        jobs.append(("fig_pressure_ratio", lambda: figures.fig_pressure_ratio(tallest)))
    if rep.snapshots:
        jobs.append(("grains_slice", lambda: figures.fig_slice(rep)))
    if rep.orifice_profile is not None:
        jobs.append(("orifice_profile", lambda: figures.fig_orifice_profile(rep)))
    written = []
    for name, build in sorted(jobs, key=lambda j: j[0]):
        fig = build()
        if fig is not None:
            written += _save(fig, out_dir, name)
    if rep.snapshots and "slice_times" in rep.snapshots:     # the representative run's slice, moving
        from analysis.report.animation import animate
        written += animate(rep, os.path.join(out_dir, "discharge_slice"), fps=fps, frames=frames)
    # a figure this command writes but did not this time (its series lost a run, say) is stale: removed
    stale = [os.path.join(out_dir, f) for f in os.listdir(out_dir) if f in _known_figure_files()
             and os.path.join(out_dir, f) not in written]
    for path in stale:
        os.remove(path)
        print(f"removed {path}: not drawn from these runs", file=sys.stderr)
    doc = _jsonable(dict(summary, skipped=[{"path": p, "reason": r} for p, r in skipped],
                         figures=[os.path.relpath(p, out_dir) for p in written]))
    _atomic_text(os.path.join(out_dir, "summary.json"), json.dumps(doc, indent=1))
    _atomic_text(os.path.join(out_dir, "report.md"), report.markdown(summary, skipped))
    print(f"wrote {len(written)} figure files, summary.json and report.md to {out_dir}")
    return doc


def quick(runs_dir: str, latest: bool = True) -> int:
    """Print the numbers of the latest run (or of every run): the end-of-run summary of ``make run-yade``.

    0 when every run chosen was printed; 1 when there is no run, or one did not finish or its flow rate
    cannot be fitted; 2 when a run's files are bad (each on one line naming the file)."""
    if not os.path.isdir(runs_dir):
        raise InputError(f"{runs_dir}: {'not a folder' if os.path.exists(runs_dir) else 'no such folder'}")
    from analysis.runs.io import RunError, RunIncomplete, load_run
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
        except RunError as exc:         # the message names the file (and line, column and value where known)
            print(f"silo-analysis quick: {exc}", file=sys.stderr)
            rc = max(rc, 1 if isinstance(exc, RunIncomplete) else 2)
            continue
        from analysis.measures import fits      # after the run is read: a refused run is refused before scipy loads
        from analysis.model import theory
        try:
            q = fits.run_plateau(run)
        except ValueError as exc:
            print(f"silo-analysis quick: {d}: {exc}", file=sys.stderr)
            rc = max(rc, 1)
            continue
        silo = run.silo()
        C = theory.C_SQUARE if silo.orifice_shape == "square" else theory.C_CIRCLE
        qb = theory.beverloo(silo, C)
        try:
            ratio = fits.orifice_density(run).ratio
        except ValueError:
            ratio = float("nan")
        wall = run.meta.get("wall_time_s")
        print(f"{run.name}: {run.measured.get('grains')} grains, rho_b = {run.bulk_density:.1f} kg/m^3, "
              f"Q = {q.value:.4e} +- {q.stderr:.1e} kg/s ({q.note}); Q_Beverloo (C = {C:.4f}, k = {theory.PAPER.k:g}) = "
              f"{qb:.4e} kg/s; Q/Q_Beverloo = {q.value / qb:.3f}; rho_o/rho_b = {ratio:.3f}; "
              f"wall time {wall if isinstance(wall, (int, float)) else float('nan'):.0f} s")
    return rc


def _predict_names():
    from analysis.model.predict import CLI_NAMES
    return CLI_NAMES


def _predict_description() -> str:
    return "inputs as name=value with optional units: " + ", ".join(f"{k} ({v[0]})" for k, v in _predict_names().items())


def predict_cmd(words, out_dir: str) -> int:
    """``silo-analysis predict``: echo the inputs as read, print the numbers and warnings, write the files."""
    from analysis.model import predict as P
    from analysis.model.units import UnitError
    try:
        inputs, echo = P.inputs_from_words(words)
    except (P.PredictError, UnitError) as exc:
        print(f"silo-analysis predict: {exc}", file=sys.stderr)
        return 2
    _writable_folder(out_dir)
    try:
        pred = P.predict(inputs)
    except (P.PredictError, UnitError) as exc:
        print(f"silo-analysis predict: {exc}", file=sys.stderr)
        return 2
    print("inputs (SI):")
    print("\n".join(echo))
    print(P.title(inputs))
    print("\n".join(P.report_lines(pred)))
    for path in P.write(pred, out_dir):
        print(f"wrote {path}")
    return 0


# ------------------------------------------------------------------------------ arguments and errors
class InputError(Exception):
    """A bad argument, folder or file: ``main`` prints it as one line and exits with status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (its own print the usage block before them), and a description
    that may be a function, called for ``--help`` only (``predict``'s lists the theory's inputs: importing
    it for every command would cost each of them a second)."""

    def format_help(self):
        if callable(self.description):
            self.description = self.description()
        return super().format_help()

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive integer")
    return value


def _writable_folder(path: str, option: str = "--out") -> None:
    """Make the folder ``path`` (where a command writes) and write a file in it; InputError when either fails
    (checked before the work, so that a bad ``--out`` is told at once)."""
    try:
        os.makedirs(path, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=path)
        os.close(fd)
        os.remove(probe)
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot write there ({exc.strerror or exc})") from None


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="silo-analysis", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("analyse", help="figures, summary.json and report.md from every complete run; in --out, "
                       "the figures it draws but did not draw from these runs are removed (keep one --out per runs dir)")
    a.add_argument("runs_dir")
    a.add_argument("--out", default="results/analysis")
    a.add_argument("--fps", type=_positive_float, default=10.0, help="frame rate of the slice animation")
    a.add_argument("--frames", type=_positive_int, default=60, help="most frames of the slice animation")
    a.add_argument("--allow-flagged", action="store_true",
                   help="use runs that their resolution indicators flagged as inaccurate (listed in the report)")
    q = sub.add_parser("quick", help="print grains, rho_b, Q +- SE, Q_Beverloo, Q/Q_Beverloo, rho_o/rho_b of a run")
    q.add_argument("runs_dir")
    q.add_argument("--latest", action="store_true", help="only the most recent run")
    pr = sub.add_parser("predict", help="Q(M), M(t), Beverloo and pressures from the theory alone (no DEM)",
                        description=_predict_description)
    pr.add_argument("inputs", nargs="+", help="e.g. Ds=3m Do=30cm d=4mm z0=10m rho_b=1475kg/m3 mu=0.5")
    pr.add_argument("--out", default="results/predict", help="folder for prediction.csv/.json/.png, pressures.csv")
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    prog = f"silo-analysis {args.cmd}"
    try:
        if args.cmd == "predict":
            return predict_cmd(args.inputs, args.out)
        if args.cmd == "analyse":
            if not os.path.isdir(args.runs_dir):
                raise InputError(f"{args.runs_dir}: {'not a folder' if os.path.exists(args.runs_dir) else 'no such folder'}")
            _writable_folder(args.out)
            try:
                analyse(args.runs_dir, args.out, fps=args.fps, frames=args.frames, allow_flagged=args.allow_flagged)
            except SystemExit as exc:       # no run it could use (those it skipped are on their warning lines)
                if not isinstance(exc.code, str):
                    raise
                print(f"{prog}: {exc.code}", file=sys.stderr)
                return 1
            return 0
        return quick(args.runs_dir, args.latest)
    except InputError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:                  # a file or folder it could not read or write, by name
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"{prog}: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
