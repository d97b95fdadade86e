"""Console command ``silo-analysis``: one front door for the package's commands.

    silo-analysis analyse results/runs --out results/analysis
    silo-analysis quick results/runs --latest       (grains, rho_b, Q +- SE, Q/Q_Beverloo, rho_o/rho_b)
    silo-analysis predict Ds=3m Do=30cm d=4mm z0=10m --out results/predict/big   (the theory, no DEM)
    silo-analysis study orifice --status            (a study's rows; the drivers below launch YADE)
    silo-analysis <driver> --help                   (each driver's own options)

The drivers (study, queue, slurm, costs, bench, speed, stress, steady-bench, mpi-bench,
error-model, migrate, packing-for) are the modules ``analysis.drivers.*``, run with their own
arguments; ``python -m analysis.drivers.<module>`` runs the same.  Inputs written as
``name=value`` (predict, packing-for) take no dashes: ``--Ds 3m`` is refused with ``write Ds=3m``.

Limits: monodisperse spheres only (one grain diameter, no size distributions, no non-spherical
grains); flat-bottomed cylinders with one central orifice (circular or square): no hoppers, no
eccentric or multiple orifices; Hertz-Mindlin contacts with Coulomb friction, no cohesion.

Exit status: 0 done; 1 nothing to report (no run there, the latest run did not finish or its flow
rate cannot be fitted, or ``analyse`` found no run it could use: each run it skipped is named on a
``warning:`` line); 2 a bad argument, folder or file (a missing or unwritable folder, a corrupt or
truncated run file, a word ``predict`` cannot read), with one line on stderr that names it.  A
driver's exit status is its own.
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

from analysis.paths import REPO
from yade_scripts.contract.params import SiloParams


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


#: the figures ``analyse`` draws besides the studies' own (file names without extension)
FIGURES = ("fig3_energy_budget", "fig4_pressures", "fig5_dissipation", "fig7_flow_rate", "fig7_ode_along_discharge",
           "fig_pressure_ratio", "grains_slice", "orifice_profile")


def figure_names() -> tuple:
    """Every figure ``analyse`` draws (file names without extension): ``FIGURES`` and each study's."""
    from analysis import studies
    return FIGURES + tuple(f.name for s in studies.STUDIES for f in s.figures)


def _known_figure_files() -> set:
    """The files ``analyse`` writes in --out, for the stale ones it removes."""
    return ({f"{n}.{ext}" for n in figure_names() for ext in ("png", "pdf")}
            | {"discharge_slice.gif", "discharge_slice.mp4", "discharge_slice_frame.png"})


def _is_default_scene(run) -> bool:
    """The run's parameters are SiloParams' defaults (but for its name)."""
    return run.params.replace(run_name="") == SiloParams()


def _figure_jobs(runs, summary: dict, rep, flagged=()) -> list:
    """(figure name, builder) of every figure these runs give: which figure is drawn from which runs."""
    from analysis import studies
    from analysis.report import figures, report
    from analysis.runs.io import ENERGY_COLUMNS, PRESSURE_COLUMNS
    across = summary["across_runs"]
    overview = next((s for s in studies.STUDIES if s.overview), None)
    main_runs = [r for r in overview.main_series([r for r in runs if not r.params.feed])] if overview else []
    main_fits = report.series_result(across, overview, main_runs) if overview else {}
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
        result = across.get(studies.series_key(study))
        if result and not result.get("fits_skipped"):
            group = [r for r in list(runs) + list(flagged) if r.name in result["runs"]]   # a study's flagged reads too
            jobs += [(f.name, functools.partial(f.draw, group, result, summary, runs)) for f in study.figures]
    along = [r for r in runs if summary["runs"][r.name].get("ode_along_discharge")]
    if along:       # the ODE along the tallest real discharge
        tall = max(along, key=lambda r: r.initial_column_height)
        jobs.append(("fig7_ode_along_discharge",
                     lambda: figures.fig_ode_along_discharge(tall, summary["runs"][tall.name]["ode_along_discharge"])))
    banded = [r for r in runs if r.wall_bands is not None and "pressure_ratio" in summary["runs"][r.name]]
    if banded:      # K(z) of the run with the tallest column
        tallest = max(banded, key=lambda r: r.initial_column_height)
        jobs.append(("fig_pressure_ratio", lambda: figures.fig_pressure_ratio(tallest)))
    if any(k.startswith("t") for k in rep.snapshots or {}):      # whole-scene snapshots, not only slice frames
        jobs.append(("grains_slice", lambda: figures.fig_slice(rep)))
    if rep.orifice_profile is not None:
        jobs.append(("orifice_profile", lambda: figures.fig_orifice_profile(rep)))
    return jobs


def analyse(runs_dir: str, out_dir: str, fps: float = 10.0, frames: int = 60, allow_flagged: bool = False) -> dict:
    """Every figure, summary.json and report.md from the complete runs under ``runs_dir`` into ``out_dir``."""
    from analysis.report import report
    from analysis.runs.io import find_runs
    os.makedirs(out_dir, exist_ok=True)
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        flagged: list = []
        runs, skipped = find_runs(runs_dir, snapshots=True, allow_flagged=allow_flagged, flagged=flagged)
    for path, why in skipped:
        print(f"warning: skipped {path}: {why}", file=sys.stderr)
    if not runs:
        raise SystemExit(f"no complete run under {runs_dir}: run `make run-yade` first")
    summary = report.build_summary(runs, flagged)
    # one representative run: the default scene (make run-yade's) if present, else the one with most grains
    rep = max(runs, key=lambda r: (_is_default_scene(r), r.params.friction_grain == 0.5, r.measured.get("grains", 0)))
    # figures 4, 5 and 7 show the largest series of free discharges of the overview study (and the
    # representative run): they are drawn against M, and a steady row holds one M (its series has fig. 6)
    jobs = _figure_jobs(runs, summary, rep, flagged)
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
    for path in P.write(pred, out_dir) + [_prediction_png(pred, out_dir)]:
        print(f"wrote {path}")
    return 0


def _prediction_png(pred, out_dir: str) -> str:
    """prediction.png of a prediction (``figures.fig_prediction``) in ``out_dir``."""
    import matplotlib.pyplot as plt

    from analysis.report.figures import fig_prediction
    fig = fig_prediction(pred)
    png = os.path.join(out_dir, "prediction.png")
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return png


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


#: the drivers' subcommands: name -> (module of ``analysis.drivers``, its entry function, what it does)
DRIVERS = {
    "study": ("study", "command", "run a study table's rows that are not complete (yade-batch); --status lists them"),
    "queue": ("queue", "main", "a queue of study rows over the cores, one worker per core"),
    "slurm": ("slurm", "main", "submit a study to SLURM as a job array, or its status"),
    "costs": ("costs", "main", "the state and cost of every study row (results/studies/README.md)"),
    "bench": ("bench", "main", "the speed levers, the time step against the error, the stress groups"),
    "speed": ("speed", "main", "the speed benchmark: scenes, levers, threads, fill"),
    "stress": ("stress", "main", "the stability stress test: run | report | all"),
    "steady-bench": ("steady_bench", "main", "run time against error on steady flow: run | report | all"),
    "mpi-bench": ("mpi_bench", "main", "one discharge on several MPI processes against the serial run"),
    "error-model": ("error_model", "main", "the packing term of a flow rate's error from the golden fills"),
    "migrate": ("migrate", "main", "bring committed run folders and packings to the current identity"),
    "packing-for": ("packing_for", "main", "restore the committed packing of a run's name=value words, if any"),
}


def run_driver(name: str, argv) -> int:
    """``silo-analysis <name> ...``: the driver's own entry function on the rest of the command line."""
    import importlib
    module, func, _ = DRIVERS[name]
    rc = getattr(importlib.import_module(f"analysis.drivers.{module}"), func)(list(argv))
    return 0 if rc is None else rc


def version() -> str:
    """The installed distribution's version (``importlib.metadata``), else pyproject.toml's beside the package."""
    from importlib import metadata
    try:
        return metadata.version("silo-dem")
    except metadata.PackageNotFoundError:
        import re
        pyproject = os.path.join(REPO, "pyproject.toml")
        try:
            with open(pyproject) as fh:
                found = re.search(r'^version\s*=\s*"([^"]+)"', fh.read(), re.M)
        except OSError:
            found = None
        return found.group(1) if found else "unknown"


#: the options of ``predict`` (words that are not inputs), and those that take a value
_PREDICT_OPTIONS, _PREDICT_VALUED = ("-h", "--help", "--out"), ("--out",)


def _flag_word(argv) -> str:
    """The refusal of an input word written as a flag (``predict --Ds 3m``: ``write Ds=3m``), or ''."""
    from yade_scripts.contract.words import flag_hint
    words = list(argv[1:])
    skip = False
    for i, word in enumerate(words):
        if skip:
            skip = False
            continue
        if word in _PREDICT_VALUED:
            skip = True
            continue
        if word in _PREDICT_OPTIONS or word.split("=", 1)[0] in _PREDICT_VALUED:
            continue
        hint = flag_hint(words, i)
        if hint:
            return hint
    return ""


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="silo-analysis", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=f"silo-analysis (silo-dem) {version()}")
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="command")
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
    pr.add_argument("inputs", nargs="+", help="e.g. Ds=3m Do=30cm d=4mm z0=10m rho_b=1475kg/m3 mu=0.5 delta=30deg; "
                    "a length, mass, density or angle needs its unit (Ds=3 is refused) unless si=1")
    pr.add_argument("--out", default="results/predict", help="folder for prediction.csv/.json/.png, pressures.csv")
    for name, (_, _, what) in DRIVERS.items():
        sub.add_parser(name, help=what, add_help=False)     # listed here; run by run_driver with its own parser
    return ap


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in DRIVERS:
        return run_driver(argv[0], argv[1:])
    if argv and argv[0] == "predict":
        hint = _flag_word(argv)
        if hint:
            print(f"silo-analysis predict: {hint}", file=sys.stderr)
            return 2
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
