"""The settled column: bulk density."""
from __future__ import annotations

import numpy as np


def bulk_density(z, *, top: float, grain_diameter: float, grain_mass: float, silo_area: float) -> float:
    """rho_b: grain mass with centres in [2d, top - 2d] over that slab's volume [kg/m^3].

    The whole column [0, top] where it is too short for that slab.
    """
    d = grain_diameter
    lo, hi = 2 * d, top - 2 * d
    if hi - lo < 2 * d:
        lo, hi = 0.0, top
    z = np.asarray(z, float)
    n = np.sum((z >= lo) & (z < hi))
    return float(n * grain_mass / (silo_area * (hi - lo)))
