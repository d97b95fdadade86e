"""The packing term of Q and its check on held-out fills -> results/benchmarks/errors/.

    silo-analysis error-model [--golden tests/regression/golden/precision.json] [--out DIR]

Reads the independent fills of the precision scene (the golden file of the regression tier: one
steady-flow run per fill seed, each with Q and its in-run error), sets the packing term on the
calibration seeds (``analysis.measures.errors.CALIBRATION_SEEDS``), and checks it on the held-out seeds:
how often a held-out fill lies within one and two errors of the calibration mean, with and without
the term (Clopper-Pearson intervals), and how often held-out pairs lie within one and two combined
errors.  Writes ``README.md`` (the tables) and ``coverage.json``.  No simulation is run.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from analysis.drivers import prog
from analysis.measures import errors
from analysis.paths import BENCHMARKS, REPO

GOLDEN = os.path.join(REPO, "tests", "regression", "golden", "precision.json")
OUT = os.path.join(BENCHMARKS, "errors")


def load(golden: str) -> dict:
    """{seed: (Q, in-run error)} of the golden file (SystemExit naming the file when it cannot be read)."""
    try:
        with open(golden) as fh:
            doc = json.load(fh)
        return {int(r["seed"]): (float(r["Q_kg_per_s"]), float(r["Q_stderr_in_run"])) for r in doc["runs"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SystemExit(f"{golden}: not a golden precision file ({type(exc).__name__}: {exc})") from None


def measure(runs: dict) -> dict:
    part = lambda seeds: ([runs[s][0] for s in seeds], [runs[s][1] for s in seeds])
    missing = [s for s in errors.CALIBRATION_SEEDS + errors.HELD_OUT_SEEDS if s not in runs]
    if missing:
        raise SystemExit(f"the golden file lacks fill seeds {missing}")
    cal, held = part(errors.CALIBRATION_SEEDS), part(errors.HELD_OUT_SEEDS)
    term = errors.estimate_packing_term(*cal, source="calibration seeds")
    every = errors.estimate_packing_term(*part(errors.CALIBRATION_SEEDS + errors.HELD_OUT_SEEDS))
    rel = np.array(cal[1] + held[1]) / np.array(cal[0] + held[0])
    spread = np.array(cal[0] + held[0])
    return {"packing_term": term.as_dict(), "held_out_alone": errors.estimate_packing_term(*held).as_dict(),
            "all_fills": every.as_dict(), "median_in_run_relative_error": float(np.median(rel)),
            "relative_sd_between_fills": float(np.std(spread, ddof=1) / np.mean(spread)),
            "coverage": errors.coverage(cal, held, term.relative),
            "calibration_seeds": list(errors.CALIBRATION_SEEDS), "held_out_seeds": list(errors.HELD_OUT_SEEDS)}


def render(m: dict) -> str:
    t, h, a = m["packing_term"], m["held_out_alone"], m["all_fills"]
    pct = lambda x: f"{100 * x:.2f} %"
    lines = ["# What Q's error holds: the packing term", "",
             "Measured by `python -m analysis.drivers.error_model` from the independent fills of the precision "
             "scene (`tests/regression/golden/precision.json`: Ds = 12.5 mm, Do = 6 mm, z0 = 12.5 mm, steady flow "
             "for 0.5 s, about 1600 grains, one fill seed per run; a new seed changes the packing and the sequence "
             "of insertion points).", "",
             f"- Fills spread {pct(m['relative_sd_between_fills'])} in Q (sd over {a['n']} fills) against a median "
             f"in-run error of {pct(m['median_in_run_relative_error'])}.",
             f"- **Packing term** (REML, relative sd beyond each run's in-run error), set on fill seeds "
             f"{m['calibration_seeds'][0]}–{m['calibration_seeds'][-1]}: **{pct(t['relative'])}** "
             f"(68 % interval {pct(t['interval_68'][0])}–{pct(t['interval_68'][1])}). "
             "`analysis/measures/errors.py` `PACKING_TERM` holds it and the report adds it to every row's Q error.",
             f"- The held-out seeds {m['held_out_seeds'][0]}–{m['held_out_seeds'][-1]} alone give "
             f"{pct(h['relative'])} ({pct(h['interval_68'][0])}–{pct(h['interval_68'][1])}); all {a['n']} fills "
             f"{pct(a['relative'])} ({pct(a['interval_68'][0])}–{pct(a['interval_68'][1])}).", "",
             "## Coverage on the held-out fills", "",
             "Each held-out fill against the calibration fills' mean (independent draws: Clopper–Pearson intervals), "
             "and every pair of held-out fills against each other (45 pairs of 10 fills: they share fills, so no "
             "interval). Expected for errors that hold what they should: 68.3 % within one error, 95.4 % within two.", "",
             "| errors | within 1 | 68 % interval | within 2 | 68 % interval | pairs within 1 | pairs within 2 |",
             "|---|---|---|---|---|---|---|"]
    for name, row in m["coverage"].items():
        w1, w2 = row["within_1"], row["within_2"]
        lines.append(f"| {name} ({pct(row['term'])}) | {w1['hits']}/{row['n']} | "
                     f"{w1['interval_68'][0]:.2f}–{w1['interval_68'][1]:.2f} | {w2['hits']}/{row['n']} | "
                     f"{w2['interval_68'][0]:.2f}–{w2['interval_68'][1]:.2f} | {w1['pairs_fraction']:.2f} | "
                     f"{w2['pairs_fraction']:.2f} |")
    lines += ["", "What this says and what it cannot: with the term, held-out pairs fall within one and two combined "
              "errors about as often as they should; without it, too seldom within one. Ten held-out fills cannot "
              "tell 7/10 from 68 % either way: the single-fill coverage is the same with and without the term, "
              "and its intervals are wide. The term is measured on this small silo; the report applies it to the "
              "paper's silo (Ds = 30 mm) as a relative term, an assumption that independent fills there would test.",
              ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=prog("error-model"), description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--golden", default=GOLDEN)
    ap.add_argument("--out", default=OUT)
    args = ap.parse_args(argv)
    m = measure(load(args.golden))
    try:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "coverage.json"), "w") as fh:
            json.dump(m, fh, indent=1)
        with open(os.path.join(args.out, "README.md"), "w") as fh:
            fh.write(render(m))
    except OSError as exc:
        print(f"[errors] cannot write {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(f"[errors] packing term {100 * m['packing_term']['relative']:.2f} % -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
