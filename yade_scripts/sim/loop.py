"""The discharge loop's rules: when a run stops, and what it shows while it runs (YADE's Python).

``STOP_RULES`` is the one table of the stop criteria, checked in its order after every sample;
their names are the stop reasons of a complete run (``schema.STOP_REASONS``).  A signal is not a
rule: ``Interrupt`` holds it (the run script's SIGTERM handler sets it; the run reads it at its
checkpoint schedule, ``DischargeRun.checkpoint_due``).
"""
from __future__ import annotations

from ..contract import schema
from ..measure.steady import MIN_BLOCK_S, MIN_BLOCKS, time_to_target


class Interrupt:
    """A signal received, or None: the run checkpoints at its next scheduled sample and stops."""

    def __init__(self):
        self.signum = None


#: the lid's height [grain diameters] where a forced discharge stops: the lid meets no wall, base included
LID_DOWN_DIAMETERS = 2.0

#: (stop reason, test of the run at discharge time t [s] with discharged fraction frac), in the order checked
STOP_RULES = (
    ("discharged_fraction", lambda run, t, frac: frac >= run.p.stop_discharged_fraction - 1e-12),
    ("stop_time", lambda run, t, frac: t >= run.p.stop_time - 1e-12),
    ("empty", lambda run, t, frac: not run.ids),
    # an arch: nothing crossed the orifice for clog_time
    ("clogged", lambda run, t, frac: run.p.clog_time > 0 and t - run.last_exit[0] >= run.p.clog_time - 1e-12),
    # the surcharge's lid has come down to LID_DOWN_DIAMETERS above the base (a facet it cannot cross)
    ("lid_down", lambda run, t, frac: run.rows and "lid_height_m" in run.rows[-1]
     and run.rows[-1]["lid_height_m"] < LID_DOWN_DIAMETERS * run.p.grain_diameter),
    # the steady Q's standard error, every 20 samples
    ("relative_error", lambda run, t, frac: run.p.stop_relative_error > 0 and len(run.rows) % 20 == 0
     and run.steady_error() <= run.p.stop_relative_error),
)
assert sorted(name for name, _ in STOP_RULES) == sorted(schema.STOP_REASONS), "STOP_RULES must name schema.STOP_REASONS"


def stop_reason(run, t: float, frac: float):
    """The name of the first rule of ``STOP_RULES`` that holds, or None."""
    for name, holds in STOP_RULES:
        if holds(run, t, frac):
            return name
    return None


#: the share of the discharge so far over which the progress line reads the flow rate now
RECENT_SHARE = 0.2


def recent_fraction_rate(run, t: float, frac: float):
    """d(discharged fraction)/dt [1/s] over the last ``RECENT_SHARE`` of the discharge's time so far (at least
    the last 5 samples), or None before 5 samples or while nothing flows.  The mean since the opening would hold
    the start-up, and a column under a surcharge speeds up as it drains: the mean rate overstated the time left
    3-fold (a 2-kPa row said 109 min at 25 % and took 36)."""
    rows = run.rows
    if len(rows) < 5 or t <= 0.0:
        return None
    i = len(rows) - 5
    while i > 0 and rows[i - 1]["time_s"] >= (1.0 - RECENT_SHARE) * t:
        i -= 1
    dt = t - rows[i]["time_s"]
    dfrac = frac - (1.0 - rows[i]["grains_inside"] / run.n0)
    return dfrac / dt if dt > 0.0 and dfrac > 0.0 else None


def progress_line(run, t: float, frac: float, now: float) -> str:
    """``[discharge] t = ...``: how far the run is, its speed and the time it still needs (a free discharge: at
    its flow rate now, ``recent_fraction_rate``; steady flow: until its error reaches the target)."""
    p = run.p
    spent = run.wall_time + now - run._w_segment     # since the opening, resumed segments included
    rate_now = recent_fraction_rate(run, t, frac)
    sim_left = (p.stop_discharged_fraction - frac) / rate_now if rate_now else \
        t * (p.stop_discharged_fraction - frac) / max(frac, 1e-9)
    eta = spent / max(t, 1e-9) * max(0.0, min(sim_left, p.stop_time - t))
    rate = (run.sim_iter() - run._steps_stretch) / max(now - run._w_stretch, 1e-9)
    if p.feed:       # steady flow: the fraction means nothing; show the flow rate so far
        q = run.steady_estimate()
        t_end = min(p.stop_time, time_to_target(q, t, p.sample_interval, p.stop_relative_error))
        eta = spent * max(0.0, (t_end - t) / max(t, 1e-9))
        what = (f"exits {run.plane.net_out}  Q = {1e3 * q.mean:.3f} g/s +- {100 * q.relative_error:.1f} %"
                if q is not None and q.enough else
                f"exits {run.plane.net_out}  Q: no error before {MIN_BLOCKS} blocks of {1e3 * MIN_BLOCK_S:g} ms")
    else:
        what = f"discharged {100 * frac:5.1f} %"
    return (f"[discharge] t = {t:.3f} s  {what}  {run.resolution.progress_text()}  "
            f"{run.grain_steps_per_second(spent, partial=True):.2e} grain-steps/s  "
            f"{rate:.0f} steps/s  ETA {eta / 60:.1f} min")
