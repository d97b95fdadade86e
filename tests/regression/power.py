"""What the precision checks catch: changes of known size and the changes a developer might make.

    make regression-power      (about an hour on two cores; runs kept, a rerun resumes)

Each case runs the precision scene (precision.py) with one change, on the tier's seeds
(n = 2) or the longer target's (n = 5), and applies the same check as the tests (|z| > z_fail
against golden/precision.json).  Cases: unchanged code (tier and long), gravity x 1.21
(Q x 1.10 by Q ~ sqrt(g)) on the tier, gravity x 1.1025 (Q x 1.05) on the long target,
friction 0.5 -> 0.45, restitution 0.95 -> 0.9, the time step x 1.5, and the wall contact
radius 2r/3 (YADE's default, hertzian=False) instead of r, each on the tier.  Unchanged code
is also checked in repeated runs without new runs: each disjoint pair (and each disjoint group
of the longer target's size) of golden seeds against the other golden seeds.  Writes results/benchmarks/regression_power/{power.csv,README.md}.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
from precision import (LONG_SEEDS, QUANTITIES, TIER_SEEDS, detectable, load_golden, power, run_seeds,  # noqa: E402
                       stats, z_fail, z_scores)
from scenes import REPO  # noqa: E402

OUT = os.path.join(REPO, "results", "benchmarks", "regression_power")
def _rev() -> str:
    import subprocess
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout
    return out.strip() or "unknown"


#: runs are kept per commit: a rerun resumes, a new commit measures afresh
ROOT = os.environ.get("SILO_POWER_ROOT") or os.path.join(REPO, "results", "scratch", "regression_power", _rev())

#: name -> (folder tag, seeds, parameter changes, source patch or None, expected relative change of Q or None);
#: cases with one tag share their runs (the long target reuses the tier's two seeds, as in `make test`)
CASES = {
    "unchanged (tier)": ("unchanged", TIER_SEEDS, {}, None, 0.0),
    "gravity x 1.21 (tier)": ("g1.21", TIER_SEEDS, {"gravity": 9.81 * 1.21}, None, 0.10),
    "unchanged (long)": ("unchanged", LONG_SEEDS, {}, None, 0.0),
    "gravity x 1.1025 (tier)": ("g1.1025", TIER_SEEDS, {"gravity": 9.81 * 1.1025}, None, 0.05),
    "gravity x 1.1025 (long)": ("g1.1025", LONG_SEEDS, {"gravity": 9.81 * 1.1025}, None, 0.05),
    "friction 0.45 (tier)": ("mu0.45", TIER_SEEDS, {"friction_grain": 0.45, "friction_wall": 0.45}, None, None),
    "time step x 1.5 (tier)": ("dt1.5", TIER_SEEDS, {"timestep_fraction": 0.45, "accept_inaccurate_timestep": True}, None, None),
    "restitution 0.9 (tier)": ("e0.9", TIER_SEEDS, {"restitution": 0.9}, None, None),
    "wall contact radius 2r/3 (tier)": ("wall2r3", TIER_SEEDS, {},
                                        ("yade_scripts/sim/scene.py", "hertzian=True", "hertzian=False"), None),
}


def patched_repo(tag: str, patch) -> str:
    """A copy of the YADE scripts with one source change (the developer's edit), for one case."""
    path, old, new = patch
    dest = os.path.join(ROOT, "src-" + tag)
    if os.path.exists(dest):
        shutil.rmtree(dest)
    shutil.copytree(os.path.join(REPO, "yade_scripts"), os.path.join(dest, "yade_scripts"),
                    ignore=shutil.ignore_patterns("__pycache__"))
    target = os.path.join(dest, path)
    with open(target) as fh:
        text = fh.read()
    if old not in text:
        raise RuntimeError(f"patch for {tag}: {old!r} not found in {path}")
    with open(target, "w") as fh:
        fh.write(text.replace(old, new))
    return dest


def main():
    golden = load_golden()
    gq = golden["quantities"]
    limit = z_fail(golden["n"])
    os.makedirs(OUT, exist_ok=True)
    rows = []
    # unchanged code in repeated runs: each disjoint group of golden seeds (as many as the tier's, then
    # as many as the longer target's) against the other golden seeds
    runs = golden["runs"]
    repeat = []
    for size in (len(TIER_SEEDS), len(LONG_SEEDS)):
        for k in range(0, len(runs) - size + 1, size):
            group, rest = runs[k:k + size], runs[:k] + runs[k + size:]
            sub = {"n": len(rest), "quantities": {q: {"mean": float(np.mean([r[q] for r in rest])),
                                                      "sd": float(np.std([r[q] for r in rest], ddof=1))}
                                                  for q in QUANTITIES}}
            zs = z_scores(group, sub)
            repeat.append(dict({q: zs[q][1] for q in QUANTITIES}, n=size, ng=len(rest)))
    for name, (tag, seeds, changes, patch, expected) in CASES.items():
        repo = patched_repo(tag, patch) if patch else None       # (rewritten each time: same bytes)
        folders = run_seeds(ROOT, seeds, tag=tag, jobs=2, repo=repo, **changes)
        per_seed = [stats(f) for f in folders]
        zs = z_scores(per_seed, golden)
        row = {"case": name, "n": len(seeds), "seeds": " ".join(map(str, seeds)),
               "expected_Q_change": expected if expected is not None else float("nan"),
               "wall_time_s_per_run": float(np.median([r["wall_time_s"] or np.nan for r in per_seed]))}
        for q in QUANTITIES:
            mean, z = zs[q]
            row[f"{q}_change"] = mean / gq[q]["mean"] - 1.0
            row[f"{q}_z"] = z
        row["Q_fails"] = abs(row["Q_kg_per_s_z"]) > limit
        row["any_fails"] = any(abs(row[f"{q}_z"]) > limit for q in QUANTITIES)
        rows.append(row)
        print(json.dumps(row), flush=True)
        write(rows, repeat, golden)         # after every case: an interrupted demo keeps what it measured


def write(rows, repeat, golden):
    import pandas as pd
    df = pd.DataFrame(rows)
    df.to_csv(os.path.join(OUT, "power.csv"), index=False, float_format="%.5g")
    gq = golden["quantities"]
    limit = z_fail(golden["n"])
    lines = ["# What the precision checks catch", "",
             "Generated by `make regression-power` (tests/regression/power.py); the checks are "
             f"tests/regression/test_precision.py (tier, n = {len(TIER_SEEDS)} seeds; the longer target, n = {len(LONG_SEEDS)}), "
             f"each failing at |z| > {limit:.2f} (Student's t, {golden['n'] - 1} dof, 1 % family-wise false alarms "
             f"over the five quantities) against the golden spread of {golden['n']} seeds "
             f"(golden/precision.json, code {golden.get('code_version')}).", "",
             "## Golden spread (one 0.5-s steady-flow run per seed) and what each check can detect", "",
             f"| quantity | golden mean | sd (%) | detected with 95 % by the tier (n = {len(TIER_SEEDS)}) | "
             f"by the long target (n = {len(LONG_SEEDS)}) "
             "| P(catch 10 %), tier | P(catch 5 %), long |", "|---|---|---|---|---|---|---|"]
    for q in QUANTITIES:
        g = gq[q]
        lines.append(f"| {q} | {g['mean']:.5g} | {100 * g['relative_sd']:.2f} | {100 * detectable(g['relative_sd'], len(TIER_SEEDS), golden['n']):.1f} % "
                     f"| {100 * detectable(g['relative_sd'], len(LONG_SEEDS), golden['n']):.1f} % | {power(0.10, g['relative_sd'], len(TIER_SEEDS), golden['n']):.3f} "
                     f"| {power(0.05, g['relative_sd'], len(LONG_SEEDS), golden['n']):.3f} |")
    lines += ["", "## Cases (change of the mean against the golden mean, z in brackets; **bold** fails)", "",
              "| case | n | expected dQ | " + " | ".join(QUANTITIES) + " | caught by Q | caught by any |",
              "|---|---|---|" + "---|" * len(QUANTITIES) + "---|---|"]
    for r in rows:
        cells = []
        for q in QUANTITIES:
            c = f"{100 * r[q + '_change']:+.1f} % ({r[q + '_z']:+.1f})"
            cells.append(f"**{c}**" if abs(r[q + "_z"]) > limit else c)
        exp = "" if math.isnan(r["expected_Q_change"]) else f"{100 * r['expected_Q_change']:+.0f} %"
        lines.append(f"| {r['case']} | {r['n']} | {exp} | " + " | ".join(cells)
                     + f" | {'yes' if r['Q_fails'] else 'no'} | {'yes' if r['any_fails'] else 'no'} |")
    lines += ["", "## Unchanged code in repeated runs (no new runs)", "",
              "Each disjoint group of golden seeds (of the tier's size, then the longer target's) checked against "
              "the other golden seeds (z per quantity; the limit is z_fail of the remaining seeds):", ""]
    for k, zr in enumerate(repeat):
        lim = z_fail(zr["ng"])
        lines.append(f"- group {k + 1} (n = {zr['n']} against {zr['ng']}): " + ", ".join(f"{q} {zr[q]:+.2f}" for q in QUANTITIES)
                     + ("  (fails)" if any(abs(zr[q]) > lim for q in QUANTITIES) else "  (passes)"))
    with open(os.path.join(OUT, "README.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print(f"wrote {OUT}/README.md and power.csv")


if __name__ == "__main__":
    main()
