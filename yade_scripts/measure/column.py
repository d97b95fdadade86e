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


def packing_fraction_profile(z, *, grain_radius: float, silo_area: float, top: float, dz: float):
    """Solid fraction phi(z) in horizontal slices of height ``dz`` from 0 to ``top`` + d.

    Each grain contributes the exact volume of its sphere inside each slice, so the
    profile is smooth at any ``dz``.  Returns (slice centres, phi).
    """
    r = grain_radius
    edges = np.arange(0.0, top + 2 * r + dz, dz)
    z = np.asarray(z, float)

    def cap(h):          # volume of the part of a sphere below height h above its bottom
        h = np.clip(h, 0.0, 2 * r)
        return np.pi * h * h * (3 * r - h) / 3.0
    below = cap(edges[None, :] - (z[:, None] - r))          # (grains, edges)
    vol = np.diff(below, axis=1).sum(axis=0)
    return 0.5 * (edges[1:] + edges[:-1]), vol / (silo_area * dz)


def free_surface_height(centres, phi, *, grain_diameter: float) -> tuple[float, float]:
    """(z_s, phi_bulk): the height where phi(z) falls to half its bulk value, from the top.

    phi_bulk is the mean of the profile between 3 d and the first height from the top
    where phi reaches 0.9 of the profile's maximum less 2 d (the wall-ordered layers near
    the base and the loose top are left out); z_s is interpolated linearly.
    """
    centres, phi = np.asarray(centres, float), np.asarray(phi, float)
    d = grain_diameter
    high = np.nonzero(phi >= 0.9 * phi.max())[0]
    upper = centres[high[-1]] - 2 * d
    sel = (centres >= 3 * d) & (centres <= upper)
    if sel.sum() < 3:
        sel = (centres >= 0.5 * d) & (centres <= centres[high[-1]])
    phi_bulk = float(phi[sel].mean())
    half = 0.5 * phi_bulk
    k = len(phi) - 1
    while k > 0 and phi[k] < half:
        k -= 1
    if k == len(phi) - 1:
        raise ValueError("the packing-fraction profile does not fall to half its bulk value: no free surface")
    z0, z1, p0, p1 = centres[k], centres[k + 1], phi[k], phi[k + 1]
    return float(z0 + (p0 - half) / (p0 - p1) * (z1 - z0)), phi_bulk


def core_packing_fraction(pos, *, grain_radius: float, silo_radius: float, surface: float,
                          grain_diameter: float) -> float:
    """Solid fraction of the core: centres with r < Rs - 2d and 2d < z < surface - 2d."""
    d = grain_diameter
    rc, lo, hi = silo_radius - 2 * d, 2 * d, surface - 2 * d
    if rc <= 0 or hi <= lo:
        raise ValueError(f"the column (surface {surface:g} m, Rs {silo_radius:g} m) has no core 2 d from its walls")
    pos = np.asarray(pos, float)
    r = np.hypot(pos[:, 0], pos[:, 1])
    n = np.sum((r < rc) & (pos[:, 2] > lo) & (pos[:, 2] < hi))
    return float(n * 4.0 / 3.0 * np.pi * grain_radius ** 3 / (np.pi * rc * rc * (hi - lo)))


def orifice_region_packing_fraction(pos, *, grain_radius: float, orifice_diameter: float) -> float:
    """Solid fraction above the orifice: centres with r < Do and z < Do (the region the flow drains first).

    The base's own ordered first layer is in it, as it is in what the orifice sees.
    """
    do = orifice_diameter
    pos = np.asarray(pos, float)
    r = np.hypot(pos[:, 0], pos[:, 1])
    n = np.sum((r < do) & (pos[:, 2] < do))
    return float(n * 4.0 / 3.0 * np.pi * grain_radius ** 3 / (np.pi * do * do * do))
