"""What a flow rate's error holds: the in-run error and the packing-to-packing term.

A run's Q error (``fits``/``steady``: blocks of one run) is the spread of Q *within* that run: it
knows nothing of the packing the run started from.  Independent packings of one scene spread
more than their in-run errors say; the excess is the packing term, a relative standard deviation
``tau`` with Var(Q_i) = s_i^2 + (tau Q)^2.  It is estimated here by restricted maximum likelihood
(REML: the mean is a nuisance parameter) from independent fills, and checked on fills that played
no part in setting it (``coverage``).

``PACKING_TERM`` is the value the report applies to every row.  Rows that share one packing share
its term: a mean over them does not average it down, and a fit over them sees it as one common
offset (``covariance``, ``shared=True``), or, as the other bound, as independent per row.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PackingTerm", "PACKING_TERM", "estimate_packing_term", "estimate_packing_term_rows", "total_stderr", "covariance",
           "coverage", "binomial_interval", "mean_over_packings"]

#: the precision scene's golden fills (tests/regression/golden/precision.json) that set the term; the
#: others (31-40) are held out to check it
CALIBRATION_SEEDS = tuple(range(1, 11))
HELD_OUT_SEEDS = tuple(range(31, 41))


@dataclass(frozen=True)
class PackingTerm:
    """A relative packing term with its 68 % (profile likelihood) interval and where it comes from."""
    relative: float
    lower: float
    upper: float
    n: int
    source: str

    def as_dict(self) -> dict:
        """For summary.json; an upper end the data do not bound (inf) as None."""
        upper = self.upper if math.isfinite(self.upper) else None
        return {"relative": self.relative, "interval_68": [self.lower, upper], "n": self.n, "source": self.source}


#: the packing term the report applies: REML over the calibration seeds of the precision scene (Ds = 12.5 mm,
#: Do = 6 mm, steady flow, about 1600 grains; ``tests/unit/test_errors.py`` recomputes it from the golden file).
#: A new fill seed changes the packing and, in steady flow, the sequence of insertion points: the term holds
#: both.  Applied to other silos as a relative term: at Ds = 30 mm the orifice region (the grains that set Q)
#: is as large, but that it transfers is an assumption until independent fills of that silo test it.
PACKING_TERM = PackingTerm(relative=0.0133, lower=0.0041, upper=0.0219, n=10,
                           source="REML over fill seeds 1-10 of the precision scene (tests/regression/golden/precision.json)")


def _reml(y: np.ndarray, e: np.ndarray, tau: float) -> tuple[float, float, float]:
    """(-log restricted likelihood, weighted mean, its standard error) of values ``y`` (relative) with
    errors ``e`` and the extra relative spread ``tau``."""
    var = e ** 2 + tau ** 2
    w = 1.0 / var
    mu = float(np.sum(w * y) / np.sum(w))
    nll = 0.5 * float(np.sum(np.log(var) + w * (y - mu) ** 2) + math.log(np.sum(w)))
    return nll, mu, float(1.0 / math.sqrt(np.sum(w)))


def estimate_packing_term(values, stderrs, source: str = "") -> PackingTerm:
    """The relative packing term of independent packings' Q (``values``) with their in-run errors.

    Values are taken relative to their mean; ``tau`` maximises the restricted likelihood on a grid
    (0 to 3 times the relative spread, 2001 points), and its 68 % interval is where -log L is within
    0.5 of its least (the lower end 0 when tau = 0 is inside; the upper end inf where the interval
    reaches the grid's end: the data do not bound it)."""
    q, s = np.asarray(values, float), np.asarray(stderrs, float)
    if len(q) < 3 or np.any(~np.isfinite(q)) or np.any(~(s > 0)):
        raise ValueError(f"need 3 or more values with positive finite errors, got {len(q)}")
    return estimate_packing_term_rows(q, s, [0] * len(q), list(range(len(q))), source)


def _reml_rows(y: np.ndarray, e: np.ndarray, X: np.ndarray, member: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """-log restricted likelihood at each tau of ``taus``, of values ``y`` (relative) with errors ``e``, fixed
    effects ``X`` (one mean per group) and a common offset of variance tau^2 shared by the rows of one packing
    (``member``: packings x rows, 1 where the row is of that packing).

    V = diag(e^2) + tau^2 sum_p 1_p 1_p^T is block-diagonal by packing, each block a diagonal plus one rank-one
    term: V^-1 = W - sum_p c_p (W 1_p)(W 1_p)^T with W = diag(1/e^2) and c_p = tau^2 / (1 + tau^2 S_p), S_p the
    sum of W over the block (Sherman-Morrison), and log det V = sum log e^2 + sum_p log(1 + tau^2 S_p)
    (the determinant lemma).  O(rows) a tau instead of a dense inverse."""
    w = 1.0 / e ** 2
    S = member @ w                                   # per packing: sum of weights
    MX = member @ (w[:, None] * X)                   # per packing and group: sum of w x
    My = member @ (w * y)                            # per packing: sum of w y
    t2 = np.asarray(taus, float)[:, None] ** 2
    c = t2 / (1.0 + t2 * S)                          # taus x packings
    A = (X.T * w) @ X - np.einsum("tp,pg,ph->tgh", c, MX, MX)
    b = (X.T * w) @ y - np.einsum("tp,pg,p->tg", c, MX, My)
    yy = float(np.sum(w * y * y)) - c @ (My * My)
    beta = np.linalg.solve(A, b[..., None])[..., 0]
    logdet_V = float(np.sum(np.log(e ** 2))) + np.sum(np.log1p(t2 * S), axis=1)
    return 0.5 * (logdet_V + np.linalg.slogdet(A)[1] + yy - np.sum(beta * b, axis=1))


def estimate_packing_term_rows(values, stderrs, groups, packings, source: str = "") -> PackingTerm:
    """One relative packing term over rows of several groups (orifice sizes), each group with a mean of its own,
    where rows of one packing (one fill, whatever the orifice) share one offset: the covariance of
    ``covariance(shared=True)``.  Each group is taken relative to its mean; tau maximises the restricted
    likelihood on a grid as in ``estimate_packing_term`` (which is this with one group and a packing per row).
    Needs two packings or more, and two degrees of freedom (rows less groups)."""
    q, s = np.asarray(values, float), np.asarray(stderrs, float)
    groups, packings = list(groups), list(packings)
    if not (len(q) == len(s) == len(groups) == len(packings)) or np.any(~np.isfinite(q)) or np.any(~(s > 0)):
        raise ValueError(f"need values with positive finite errors, a group and a packing each; got {len(q)} "
                         f"values, {len(s)} errors, {len(groups)} groups, {len(packings)} packings")
    names = list(dict.fromkeys(groups))
    if len(q) - len(names) < 2 or len(set(packings)) < 2:
        raise ValueError(f"need 2 or more degrees of freedom (rows less groups) over 2 or more packings, got "
                         f"{len(q)} rows in {len(names)} group(s) on {len(set(packings))} packing(s)")
    X = np.array([[1.0 if g == name else 0.0 for name in names] for g in groups])
    means = np.array([np.mean(q[X[:, k] > 0]) for k in range(len(names))])
    scale = X @ means
    y, e = q / scale, s / scale
    member = np.array([[1.0 if p == name else 0.0 for p in packings] for name in dict.fromkeys(packings)])
    spread = max(float(np.std(y[X[:, k] > 0], ddof=1)) for k in range(len(names)) if np.sum(X[:, k]) > 1) \
        if any(np.sum(X, axis=0) > 1) else 0.0
    top = 3.0 * max(spread, float(np.max(e)))
    grid = np.linspace(0.0, top, 2001)
    nll = _reml_rows(y, e, X, member, grid)
    best = int(np.argmin(nll))
    inside = grid[nll <= nll[best] + 0.5]
    upper = float("inf") if inside.max() >= grid[-1] else float(inside.max())
    return PackingTerm(float(grid[best]), float(inside.min()), upper, len(q), source)


def total_stderr(q, stderr, term: float):
    """sqrt(s^2 + (term q)^2): a row's error with the packing term (arrays or numbers)."""
    return np.hypot(np.asarray(stderr, float), term * np.asarray(q, float))


def covariance(q, stderr, packings, term: float, shared: bool = True) -> np.ndarray:
    """The covariance of rows' Q: in-run errors on the diagonal, plus the packing term, common to the rows
    of one packing (``shared``) or independent per row."""
    q, s = np.asarray(q, float), np.asarray(stderr, float)
    cov = np.diag(s ** 2)
    packings = list(packings)
    for i in range(len(q)):
        for j in range(len(q)):
            if i == j or (shared and packings[i] == packings[j]):
                cov[i, j] += term ** 2 * q[i] * q[j]
    return cov


def mean_over_packings(q, stderr, packings, term: float) -> tuple[float, float, float | None]:
    """(mean, its error, chi^2 between the rows) of rows of one quantity: the weighted mean with the full
    covariance (rows of one packing share its term), its error, and the rows' chi^2 about it (None for one row)."""
    q = np.asarray(q, float)
    cov = covariance(q, stderr, packings, term, shared=True)
    inv = np.linalg.inv(cov)
    ones = np.ones(len(q))
    var = 1.0 / float(ones @ inv @ ones)
    mean = var * float(ones @ inv @ q)
    r = q - mean
    return mean, math.sqrt(var), (float(r @ inv @ r) if len(q) > 1 else None)


def binomial_interval(k: int, n: int, level: float = 0.68) -> tuple[float, float]:
    """Clopper-Pearson interval of a fraction k/n at ``level``."""
    from scipy.stats import beta
    a = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return lo, hi


def coverage(calibration, held_out, term: float) -> dict:
    """How often held-out fills fall within one and two errors, with and without the packing term.

    ``calibration`` and ``held_out``: (values, in-run errors).  Each held-out value is set against the
    calibration fills' weighted mean (independent draws: binomial intervals apply); every pair of held-out
    values against each other (pairs share values: a description, no interval)."""
    (qc, sc), (qh, sh) = [tuple(np.asarray(x, float) for x in part) for part in (calibration, held_out)]
    scale = float(np.mean(qc))
    out = {}
    for name, t in (("in-run error only", 0.0), ("with the packing term", term)):
        _, mu, se_mu = _reml(qc / scale, sc / scale, t)
        z = (qh / scale - mu) / np.sqrt((sh / scale) ** 2 + t ** 2 + se_mu ** 2)
        n = len(z)
        pairs = [abs(qh[i] - qh[j]) / math.sqrt(sh[i] ** 2 + sh[j] ** 2 + 2 * (t * scale) ** 2)
                 for i in range(n) for j in range(i + 1, n)]
        row = {"term": t, "n": n, "pairs": len(pairs)}
        for k, expected in ((1, 0.6827), (2, 0.9545)):
            hits = int(np.sum(np.abs(z) <= k))
            row[f"within_{k}"] = {"hits": hits, "fraction": hits / n, "interval_68": binomial_interval(hits, n),
                                  "interval_95": binomial_interval(hits, n, 0.95), "expected": expected,
                                  "pairs_fraction": float(np.mean(np.array(pairs) <= k))}
        out[name] = row
    return out
