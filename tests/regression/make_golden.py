"""Regenerate the golden spreads of the precision scene (tests/regression/precision.py).

    make golden            (20 steady-flow runs of 0.5 s, two at a time: about an hour)

Runs are kept in results/scratch/golden, so an interrupted regeneration resumes.  Writes
``golden/precision.json``: how it was measured (scene, seeds, window, code version, schema
digest), each seed's numbers, and per quantity the mean, sample sd and relative sd, with
the change each check can detect.  The regression tests read only this file and refuse it
when the scene or the schema differ.
"""
import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
from precision import (FAMILY_ALPHA, GOLDEN, GOLDEN_SEEDS, LONG_SEEDS, PRECISION_SCENE, QUANTITIES,  # noqa: E402
                       TIER_SEEDS, detectable, run_seeds, schema_digest, stats, z_fail)
from scenes import REPO  # noqa: E402


def code_version() -> str:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "yade_scripts"], cwd=REPO, capture_output=True,
                               text=True).stdout.strip()
        return rev + ("+uncommitted yade_scripts changes" if dirty else "")
    except OSError:
        return "unknown"


def main():
    root = os.path.join(REPO, "results", "scratch", "golden")
    os.makedirs(root, exist_ok=True)
    folders = run_seeds(root, GOLDEN_SEEDS, jobs=int(os.environ.get("JOBS", "2")))
    rows = [stats(f) for f in folders]
    for r in rows:
        print(r, flush=True)
    ng = len(rows)
    quantities = {}
    for q in QUANTITIES:
        v = np.array([r[q] for r in rows], float)
        mean, sd = float(v.mean()), float(v.std(ddof=1))
        quantities[q] = {"mean": mean, "sd": sd, "relative_sd": abs(sd / mean),
                         "detectable_change_tier": detectable(abs(sd / mean), len(TIER_SEEDS), ng),
                         "detectable_change_long": detectable(abs(sd / mean), len(LONG_SEEDS), ng)}
    commits = sorted({r["code_commit"] for r in rows})
    doc = {"source": "tests/regression/make_golden.py (make golden)", "code_version": code_version(),
           "run_code_commits": commits,
           "run_code_note": ("runs kept in results/scratch/golden from an earlier regeneration are reused when their "
                             "parameters are this scene's; each run's commit is in its row"),
           "schema_digest": schema_digest(), "scene": PRECISION_SCENE, "seeds": list(GOLDEN_SEEDS), "n": ng,
           "window": "steady window of each 0.5-s run (MSER-5 transient cut, measure/steady.py)",
           "z_fail": z_fail(ng), "family_false_alarm_rate": FAMILY_ALPHA,
           "runs": rows, "quantities": quantities}
    with open(GOLDEN, "w") as fh:
        json.dump(doc, fh, indent=1)
    for q, v in quantities.items():
        print(f"{q}: {v['mean']:.5g} +- {v['sd']:.2g} (sd {100 * v['relative_sd']:.2f} %); detects "
              f"{100 * v['detectable_change_tier']:.1f} % (tier, n = {len(TIER_SEEDS)}), "
              f"{100 * v['detectable_change_long']:.1f} % (long, n = {len(LONG_SEEDS)})")
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":
    main()
