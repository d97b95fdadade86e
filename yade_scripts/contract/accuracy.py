"""Where a run is accurate: the thresholds of its resolution indicators (standard library only).

Shared by the parameter check (``params``: a step the bench shows to be inaccurate is refused
before YADE starts) and by the run's own indicators (``measure.resolution``: a complete run
past a threshold is flagged).  Every number here comes from the time-step bench on steady
flow (``results/benchmarks/steady/README.md``, ``python -m analysis.drivers.steady_bench``):
the errors there in Q, rho_o/rho_b and W_d/Q against the finest step.
"""
from __future__ import annotations

import math

#: the error a run within the thresholds keeps (Q, rho_o/rho_b, W_d/Q; relative, against the converged
#: step): 3 %, since the paper's own step (0.3 t_R, our default) is already 2.3 +- 1.0 % below the
#: converged Q (the mean of two runs at 0.1 t_R) and 1.7 +- 0.6 % below its rho_o/rho_b
ACCURACY = 0.03
#: Hertz: t_c = HERTZ_DURATION * peak overlap / impact speed (Johnson 1985, eq. 11.24)
HERTZ_DURATION = 2.94
#: steps per contact below which a sampled contact counts as under-resolved
COUNT_BELOW_STEPS = 10.0
#: a complete run past any of these is flagged (``measure.resolution.flags``).  From the steady bench
#: (Ds 12.5 mm, Do 6 mm, head 10 mm, e = 0.95, mu = 0.5; errors against 0.1 t_R, replicate sd 0.7 %):
#: 0.2 t_R (19 steps at the fastest contact) -0.5 %, 0.3 t_R (13 steps) -2.3 %, 0.5 t_R (7.8 steps)
#: -4.7 +- 1.2 % and 0.7 t_R (5.5 steps) -3.4 +- 1.4 % in Q; so the accurate range ends between 13
#: and 7.8 steps.  7 and 20 MPa at 0.3 t_R (overlap 1.19 and 0.86 % d): within 3 %.  Energy growth:
#: elastic frictionless grains show 4.5e-4 of W_g at 0.3 t_R (results/benchmarks/README.md, free-discharge bench).
THRESHOLDS = {
    "min_steps_per_contact": 10.0,     # fewest steps per contact seen, grain-grain or grain-wall
    "max_overlap_fraction": 0.0125,    # largest overlap / d (the softest grain measured: 1.19 %)
    "max_energy_growth": 5.0e-4,       # largest -W_d / |W_g|
    "fraction_under_steps": 0.01,      # share of sampled contacts under COUNT_BELOW_STEPS steps
}
#: the parameter check: the step must give at least MIN_STEPS_AT_REFERENCE steps per Hertz
#: collision at the reference speed REFERENCE_SPEED_FACTOR * sqrt(g Do): the fastest contacts the
#: bench saw were 0.23-0.26 m/s at Do = 6 mm, sqrt(g Do) = 0.243 m/s.  10 steps there is
#: timestep_fraction <= 0.39 for the paper's grains at Do = 6 mm
REFERENCE_SPEED_FACTOR = 1.0
MIN_STEPS_AT_REFERENCE = 10.0
#: what the bench measured past the limit (for the refusal's message)
MEASURED_PAST_LIMIT = ("Q 4.7 +- 1.2 % below the converged step at 0.5 t_R and 3.4 +- 1.4 % at 0.7 t_R; a grain "
                       "blew out of the column at 1.5 t_R; results/benchmarks/steady/README.md")


def hertz_steps(speed: float, *, grain_mass: float, grain_radius: float, young_modulus: float,
                poisson_ratio: float, dt: float, wall: bool = False) -> float:
    """Steps per Hertz collision of two grains (or of a grain and a wall of the same material).

    t_c = 2.94 (15 m* / (16 E* sqrt(R*)))^0.4 v^-0.2 with E* = Y / (2 (1 - nu^2)), R* = r/2 and
    m* = m/2 grain-grain, R* = r and m* = m grain-wall.
    """
    if speed <= 0 or dt <= 0:
        raise ValueError(f"speed ({speed}) and dt ({dt}) must be positive")
    e_star = young_modulus / (2.0 * (1.0 - poisson_ratio ** 2))
    r_star, m_star = (grain_radius, grain_mass) if wall else (0.5 * grain_radius, 0.5 * grain_mass)
    tc = HERTZ_DURATION * (15.0 * m_star / (16.0 * e_star * math.sqrt(r_star))) ** 0.4 * speed ** -0.2
    return tc / dt
