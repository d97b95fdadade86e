"""The mean of a steady signal and its standard error: start-up transient, correlation time, blocks (numpy only).

Used by the run (to stop on a target relative standard error) and by ``analysis.measures.fits``
(every steady quantity: Q, rho_o/rho_b, W_d/Q, pressures), so both give the same number.

1. Start-up transient: MSER-5 (White 1997).  The series is cut into batches of 5 samples;
   the truncation is the batch index d (within the first half) that minimises
   sum_{i>d} (Y_i - mean_{>d})^2 / (n - d)^2 over the batch means Y.
2. Integrated autocorrelation time of the rest, tau = 1 + 2 sum_{k=1}^{M} rho_k, with Sokal's
   window: M is the smallest lag with M >= 5 tau(M) [samples].
3. Blocks of at least 5 tau samples and at least 1/MAX_BLOCKS of the window (so there are at
   most 20 blocks: the blocking analysis of the steady bench showed the standard error still
   growing past 5 tau, by 1.1-1.5x at 40-sample blocks, from slow fluctuations that the
   autocorrelation of the per-sample exits does not resolve); the mean of the block means is
   the mean of the window, its standard error sd(block means) / sqrt(blocks).  With fewer
   than ``min_blocks`` blocks the error is not trusted (``enough`` is False).
4. A flow rate's blocks are also at least MIN_BLOCK_S of simulated time long: over the twelve
   long runs of the steady bench the error from 12.5-ms blocks was a median 1.15x (0.9-1.5x)
   below that from 100-ms blocks and within 5 % of it from 50-ms ones.  Without it a short
   window had 12-ms blocks, and a run stopping on a target error stopped on an underestimate
   (the head study's first H = 2 Ds row: a quoted 1.9 % after 0.2 s, 463 exits).  So a
   flow rate's error is quoted from 10 x 50 ms = 0.5 s of steady flow on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MSER_BATCH = 5
BLOCK_TAUS = 5.0
MIN_BLOCKS = 10
MAX_BLOCKS = 20
MIN_BLOCK_S = 0.05       # a flow rate's blocks: at least this much simulated time [s]


@dataclass(frozen=True)
class SteadyMean:
    mean: float
    stderr: float
    start: int            # first sample of the steady window (after the transient)
    tau: float            # integrated autocorrelation time [samples]
    block: int            # block length [samples]
    blocks: int
    enough: bool          # blocks >= MIN_BLOCKS: the error can be quoted

    @property
    def relative_error(self) -> float:
        return abs(self.stderr / self.mean) if self.mean else float("inf")

    def block_indices(self, n: int) -> list:
        """The sample indices of each block of a series of ``n`` values (the oldest remainder after
        the transient is left out, as ``steady_mean`` does)."""
        first = n - self.blocks * self.block
        return [range(first + k * self.block, first + (k + 1) * self.block) for k in range(self.blocks)]


def mser_start(y, batch: int = MSER_BATCH) -> int:
    """First sample after the start-up transient (MSER-batch rule)."""
    y = np.asarray(y, float)
    nb = len(y) // batch
    if nb < 4:
        return 0
    means = y[:nb * batch].reshape(nb, batch).mean(axis=1)
    best, best_d = math.inf, 0
    for d in range(nb // 2):
        rest = means[d:]
        score = float(((rest - rest.mean()) ** 2).sum()) / (len(rest) ** 2)
        if score < best:
            best, best_d = score, d
    return best_d * batch


def autocorrelation_time(y) -> float:
    """Integrated autocorrelation time [samples] with Sokal's self-consistent window (>= 1)."""
    y = np.asarray(y, float)
    n = len(y)
    if n < 4:
        return 1.0
    x = y - y.mean()
    var = float(x @ x) / n
    if var == 0.0:
        return 1.0
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n] / (var * n)
    tau = 1.0
    for m in range(1, n // 2):
        tau += 2.0 * acf[m]
        if m >= BLOCK_TAUS * tau:
            break
    return max(1.0, float(tau))


def steady_mean(y, start: int | None = None, min_blocks: int = MIN_BLOCKS, min_block: int = 1) -> SteadyMean:
    """Mean and standard error of the steady part of ``y`` (one value per sample); blocks of at
    least ``min_block`` samples besides the rules above."""
    y = np.asarray(y, float)
    if len(y) < 2:
        raise ValueError(f"a steady mean needs at least 2 samples, got {len(y)}")
    start = mser_start(y) if start is None else int(start)
    rest = y[start:]
    tau = autocorrelation_time(rest)
    block = max(1, int(min_block), int(math.ceil(BLOCK_TAUS * tau)), len(rest) // MAX_BLOCKS)
    nb = len(rest) // block
    if nb < 2:
        return SteadyMean(float(rest.mean()), float("inf"), start, tau, block, nb, False)
    means = rest[len(rest) - nb * block:].reshape(nb, block).mean(axis=1)   # drop the oldest remainder
    return SteadyMean(float(rest.mean()), float(means.std(ddof=1) / math.sqrt(nb)), start, tau, block, nb,
                      nb >= min_blocks)


def steady_flow_rate(t, discharged_mass, start: int | None = None, min_block_s: float = MIN_BLOCK_S) -> SteadyMean:
    """Q from a sampled cumulative discharged mass: the steady mean of its increments / sample interval,
    in blocks of at least ``min_block_s`` of simulated time."""
    t, m = np.asarray(t, float), np.asarray(discharged_mass, float)
    if len(t) < 3:
        raise ValueError("a steady flow rate needs at least 3 samples")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ValueError("sample times must increase")
    return steady_mean(np.diff(m) / dt, start, min_block=int(math.ceil(min_block_s / float(np.median(dt)) - 1e-9)))


def time_to_target(est: SteadyMean | None, t_now: float, sample_interval: float, target: float,
                   min_block_s: float = MIN_BLOCK_S) -> float:
    """Simulated time [s] at which a steady flow rate's relative error is expected to reach ``target``
    (the progress line's ETA of a run that stops on it): no sooner than MIN_BLOCKS blocks after the
    start-up transient (blocks of ``min_block_s``, or of the estimate's own block when its correlation
    time made them longer), and with the error of the estimate so far (``est``, ``steady_flow_rate``)
    falling as 1 / sqrt(steady time).  ``target`` <= 0 or no flow (an infinite relative error):
    infinity (the run stops on its stop_time instead).  The steady window starts at sample
    ``est.start`` (the first sample is at t = 0, increment i spans samples i and i + 1)."""
    if target <= 0:
        return math.inf
    if est is None:
        return MIN_BLOCKS * min_block_s
    start = est.start * sample_interval
    t_min = start + MIN_BLOCKS * max(min_block_s, est.block * sample_interval)
    if not est.enough:
        return t_min
    if not math.isfinite(est.relative_error):
        return math.inf
    return max(t_min, start + (t_now - start) * (est.relative_error / target) ** 2)
