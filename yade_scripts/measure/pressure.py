"""Stresses on the walls and in the grains, from forces and per-grain stresses as arrays.

* Wall: the normal force on each band of side facets over the band's area, and the
  column average: the whole lateral force over circumference x column height.
* Base: the vertical force on the base and the plug, over the area they cover (the
  annulus As - Ao once the plug is out: the stress on the base) and over As (the
  cross-section mean that Walters' base value stands for).
* Bottom grains: the mean vertical stress in the grains whose centre lies between the
  base and Rs (Love-Weber: sum of the grains' stress x volume over the layer's volume).

Sums run in facet or grain order, so a run repeats bit for bit.
"""
from __future__ import annotations

import math

import numpy as np


def band_normal_forces(forces, normals, band, nbands: int) -> list:
    """Outward normal force on each band [N]; rows: facets (force x, y; normal x, y; band index)."""
    forces, normals = np.asarray(forces, float), np.asarray(normals, float)
    fn = forces[:, 0] * normals[:, 0] + forces[:, 1] * normals[:, 1]
    out = [0.0] * nbands
    for b, v in zip(band, fn.tolist()):
        out[b] += v
    return out


def downward_force(fz) -> float:
    """Downward force of the grains on facets [N] from the facets' z forces (minus their sum).

    On the base it is the load the base carries; on the side wall, the friction that holds the
    grains up (a negative value: the wall pulls them down).
    """
    total = 0.0
    for v in fz:
        total -= float(v)
    return total


def band_stresses(band_force, band_edges, silo_radius: float) -> list:
    """Normal stress on each band [Pa]: its force over 2 pi Rs x its height."""
    circ = 2 * math.pi * silo_radius
    return [f / (circ * (band_edges[b + 1] - band_edges[b])) for b, f in enumerate(band_force)]


def bottom_stress_sum(z, szz, silo_radius: float) -> float:
    """Sum of the (tension-positive) sigma_zz of the grains with 0 <= z < Rs: a part that adds over grains."""
    total = 0.0
    for zi, s in zip(z, szz):
        if 0.0 <= zi < silo_radius:
            total += s
    return total


def bottom_sigma_zz_of_sum(total: float, *, grain_volume: float, silo_radius: float, silo_area: float,
                           column_height: float, grain_diameter: float) -> float:
    """Compressive mean sigma_zz [Pa] of the bottom layer from ``bottom_stress_sum``."""
    height = min(silo_radius, max(column_height, grain_diameter))
    return -total * grain_volume / (silo_area * height)


def bottom_sigma_zz(z, szz, *, grain_volume: float, silo_radius: float, silo_area: float,
                    column_height: float, grain_diameter: float) -> float:
    """Compressive mean sigma_zz [Pa] of the grains with 0 <= z < Rs (tension-positive ``szz``)."""
    return bottom_sigma_zz_of_sum(bottom_stress_sum(z, szz, silo_radius), grain_volume=grain_volume,
                                  silo_radius=silo_radius, silo_area=silo_area, column_height=column_height,
                                  grain_diameter=grain_diameter)


def band_stress_sums(z, szz, band_edges) -> list:
    """Sum of the grains' sigma_zz in each band [lo, hi) of centre heights: a part that adds over grains."""
    z, szz = np.asarray(z, float), np.asarray(szz, float)
    return [szz[(z >= lo) & (z < hi)].sum() for lo, hi in zip(band_edges[:-1], band_edges[1:])]


def band_grain_stresses_of_sums(sums, band_edges, *, grain_volume: float, silo_area: float) -> list:
    """Compressive mean sigma_zz [Pa] in each band from ``band_stress_sums``."""
    return [float(-s * grain_volume / (silo_area * (hi - lo))) for s, lo, hi in zip(sums, band_edges[:-1], band_edges[1:])]


def band_grain_stresses(z, szz, band_edges, *, grain_volume: float, silo_area: float) -> list:
    """Compressive mean sigma_zz [Pa] of the grains whose centre is in each band [lo, hi)."""
    return band_grain_stresses_of_sums(band_stress_sums(z, szz, band_edges), band_edges, grain_volume=grain_volume,
                                       silo_area=silo_area)


def pressure_row(band_force, base_fz: float, bottom_szz: float, *, column_height: float, silo_radius: float,
                 base_area: float, silo_area: float, grain_diameter: float) -> dict:
    """The stresses of one time-series row of the pressure group (the schema's column names)."""
    circ = 2 * math.pi * silo_radius
    return {"column_height_m": column_height,
            "wall_sigma_rr_mean_Pa": sum(band_force) / (circ * max(column_height, grain_diameter)),
            "base_sigma_zz_annulus_Pa": base_fz / base_area,
            "base_force_per_silo_area_Pa": base_fz / silo_area,
            "bottom_sigma_zz_grains_Pa": bottom_szz,
            "base_force_N": base_fz}
