"""Ratios and medians of the speed bench's rows: within one repeat first, then the median over repeats."""
from __future__ import annotations

import numpy as np


def number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def median(rows, case, group, key="grain_steps_per_s"):
    v = [float(r[key]) for r in rows if r.get("case") == case and r.get("group") == group and number(r.get(key))]
    return float(np.median(v)) if v else float("nan")


def paired_ratio(rows, case, ref, group, key="grain_steps_per_s"):
    """Median over repeats of case/ref, each ratio within one repeat; (median, min, max, n)."""
    by = {}
    for r in rows:
        if r.get("group") == group and number(r.get(key)):
            by.setdefault(r.get("repeat"), {})[r["case"]] = float(r[key])
    ratios = [d[case] / d[ref] for d in by.values() if case in d and ref in d and d[ref] > 0]
    if not ratios:
        return float("nan"), float("nan"), float("nan"), 0
    return float(np.median(ratios)), float(min(ratios)), float(max(ratios)), len(ratios)


def median_of(rows, key) -> float:
    """Median of ``key`` over the rows that have it (NaN when none does)."""
    v = [r[key] for r in rows if key in r]
    return float(np.median(v)) if v else float("nan")


def fmt(v, digits=3):
    return f"{v:.{digits}g}" if isinstance(v, float) and np.isfinite(v) else "-"
