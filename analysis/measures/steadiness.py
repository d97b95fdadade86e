"""Is a run's flow steady enough to enter a series fit?  Its plateau window in blocks, and the reasons to
keep it out: intermittent flow (the block flow rates vary too much, or a block nearly stops) or a
window too short for a quoted error (``analysis.report.per_run.series_refusal`` reads them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from yade_scripts.measure.steady import steady_flow_rate

from analysis.measures.fits import Estimate, plateau_window
from analysis.runs.io import Run

#: series refusal criteria (``flow_steadiness``, used by ``analysis.report.per_run.series_refusal``): the plateau window
#: is cut into the largest number of equal consecutive blocks of at least BLOCK_S seconds.
BLOCK_S = 0.05
MAX_BLOCK_CV = 0.4             # intermittent: coefficient of variation of the block flow rates above this
MIN_BLOCK_OVER_MEDIAN = 0.25   # intermittent: a block flowing at less than this times the median block
MIN_BLOCKS = 4                 # too short: fewer blocks of BLOCK_S in the plateau window
MAX_RELATIVE_SE = 0.10         # too short: the plateau Q's standard error above this fraction of Q


@dataclass
class Steadiness:
    """The block flow rates of a window and the reasons, if any, to keep the run out of a series fit."""

    block_s: float                # duration of one block [s] (>= BLOCK_S)
    flow_rates: np.ndarray        # Q of each block [kg/s] (slope of M(t) in the block)
    cv: float                     # sample std / mean of the block flow rates (NaN with < 2 blocks)
    min_over_median: float        # smallest block Q / median block Q
    intermittent: list            # reasons (text) the flow is intermittent
    too_short: list               # reasons (text) the window is too short

    def as_dict(self) -> dict:
        return {"block_s": self.block_s, "blocks": int(len(self.flow_rates)), "cv": self.cv,
                "min_over_median": self.min_over_median, "intermittent": self.intermittent,
                "too_short": self.too_short}


def block_flow_rates(t, discharged, block_s: float = BLOCK_S):
    """(block duration, Q per block): the window [t0, t_end] in n = floor(T / block_s) equal blocks.

    Each block's Q is the slope of a straight line through its samples (3 or more; the end
    points' difference quotient with 2).  No blocks when the window is shorter than block_s.
    """
    t, discharged = np.asarray(t, float), np.asarray(discharged, float)
    if len(t) < 2:
        return block_s, np.array([])
    span = float(t[-1] - t[0])
    n = int(math.floor(span / block_s + 1e-9))
    if n < 1:
        return block_s, np.array([])
    width = span / n
    edges = t[0] + width * np.arange(n + 1)
    edges[-1] = t[-1]
    q = []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (t >= a - 1e-12) & (t <= b + 1e-12)
        ti, mi = t[sel], discharged[sel]
        if len(ti) >= 3:
            q.append(float(np.polyfit(ti, mi, 1)[0]))
        elif len(ti) == 2:
            q.append(float((mi[1] - mi[0]) / (ti[1] - ti[0])))
        else:
            q.append(float("nan"))
    return width, np.array(q)


def flow_steadiness(t, discharged, q: Estimate | None = None, block_s: float = BLOCK_S,
                    max_cv: float = MAX_BLOCK_CV, min_over_median: float = MIN_BLOCK_OVER_MEDIAN,
                    min_blocks: int = MIN_BLOCKS, max_relative_se: float = MAX_RELATIVE_SE) -> Steadiness:
    """Is the flow over this window steady and long enough for a series fit?

    Intermittent when the coefficient of variation (sample std / mean) of the block flow
    rates exceeds ``max_cv`` or a block flows at less than ``min_over_median`` times the
    median block; too short when the window holds fewer than ``min_blocks`` blocks of
    ``block_s`` or when ``q`` (the plateau fit) has a relative standard error above
    ``max_relative_se`` (or none).
    """
    width, qb = block_flow_rates(t, discharged, block_s)
    ok = qb[np.isfinite(qb)]
    cv = float(np.std(ok, ddof=1) / np.mean(ok)) if len(ok) >= 2 and np.mean(ok) > 0 else float("nan")
    med = float(np.median(ok)) if len(ok) else float("nan")
    ratio = float(np.min(ok) / med) if len(ok) and med > 0 else float("nan")
    intermittent, short = [], []
    if len(ok) >= 2 and not (math.isfinite(cv) and cv <= max_cv):
        intermittent.append(f"flow intermittent: the block flow rates ({len(ok)} blocks of {width:.3g} s) vary "
                            f"with a coefficient of variation of {cv:.2f} (limit {max_cv:g})")
    if len(ok) >= 2 and not (math.isfinite(ratio) and ratio >= min_over_median):
        k = int(np.argmin(ok)) if math.isfinite(ratio) else 0
        intermittent.append(f"flow intermittent: block {k + 1} of {len(ok)} flowed at {ratio:.2f} x the median "
                            f"block flow rate (limit {min_over_median:g})")
    if len(ok) < min_blocks:
        span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
        short.append(f"steady window too short: {span:.3g} s holds {len(ok)} blocks of {block_s:g} s "
                     f"(need {min_blocks})")
    if q is not None:
        rel = abs(q.stderr / q.value) if q.value and math.isfinite(q.stderr) else float("nan")
        if not (math.isfinite(rel) and rel <= max_relative_se):
            short.append("steady window too short: the relative standard error of Q is "
                         + (f"{100 * rel:.1f} %" if math.isfinite(rel) else "undefined")
                         + f" (limit {100 * max_relative_se:g} %)")
    return Steadiness(width, qb, cv, ratio, intermittent, short)


def run_steadiness(run: Run, window=None, q: Estimate | None = None) -> Steadiness:
    """``flow_steadiness`` of a run over its plateau window (``plateau_window`` when not given)."""
    ts = run.timeseries
    if run.params.feed:            # steady flow: the exits after the start-up transient
        t, out = ts["time_s"].to_numpy(), ts["discharged_mass_kg"].to_numpy()
        start = steady_flow_rate(t, out).start
        return flow_steadiness(t[start:], out[start:], q)
    window = plateau_window(run) if window is None else window
    frac = 1.0 - ts["mass_inside_kg"].to_numpy() / run.initial_mass
    sel = (frac >= window[0]) & (frac <= window[1])
    return flow_steadiness(ts["time_s"].to_numpy()[sel], (run.initial_mass - ts["mass_inside_kg"]).to_numpy()[sel], q)
