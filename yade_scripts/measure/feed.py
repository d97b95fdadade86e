"""Steady flow at constant head: where a grain that left is put back (numpy only).

A grain removed below the orifice is put back at rest at a random horizontal position
inside the silo, just above the grains under it: at the lowest height where it touches
none of them, plus ``gap``.  For a new sphere of radius r at (x, y) and a grain j at
horizontal distance rho_j < 2r that height is z_j + sqrt((2r)^2 - rho_j^2); the new grain
goes gap above the highest of these (or gap above the floor where no grain is under it).
So no inserted grain overlaps any grain (tolerance 0: the overlap is zero by construction,
checked by ``overlaps``), the free surface is followed wherever it is, cratered or not,
and the grain falls only ``gap`` (an impact speed of sqrt(2 g gap)).

Where even the lowest free height would put the grain's top above ``ceiling`` (the top of
the side wall), another position is drawn; after ``tries`` draws the insertion fails with
an error that names the head and the rate (the silo cannot take the grains back).
"""
from __future__ import annotations

import copy
import math

import numpy as np


class FeedError(RuntimeError):
    """No room to put a grain back under the top of the side wall."""


def free_height(x: float, y: float, pos, radius: float) -> float:
    """Lowest centre height at (x, y) where a sphere of ``radius`` overlaps none of ``pos`` (and the floor)."""
    d2 = (2.0 * radius) ** 2
    rho2 = (pos[:, 0] - x) ** 2 + (pos[:, 1] - y) ** 2
    under = rho2 < d2
    if not under.any():
        return radius
    return float(max(radius, np.max(pos[under, 2] + np.sqrt(d2 - rho2[under]))))


def place(rng, pos, n: int, *, radius: float, inner_radius: float, gap: float, ceiling: float,
          tries: int = 200, heights=None) -> np.ndarray:
    """Positions (n, 3) for n grains put back above the grains ``pos``; raises FeedError.

    ``inner_radius``: the largest distance from the axis a centre may have (the wall's
    inradius less a grain radius).  Grains placed earlier in the same call count as grains.

    ``heights``: for a column held elsewhere (the subdomains of ``yade_scripts.parallel``), a function
    giving ``free_height`` over the column's grains at each of an (m, 2) array of horizontal positions;
    ``pos`` then holds no grain.  The candidates are drawn as without it (from a copy of ``rng``, asked
    for in batches), and ``rng`` is advanced by the draws used: the positions and the generator's state
    are those of the call that holds the column's grains in ``pos``.
    """
    pos = np.asarray(pos, float).reshape(-1, 3)
    if heights is not None:
        return _place_asking(rng, pos, n, radius, inner_radius, gap, ceiling, tries, heights)
    out = np.empty((n, 3))
    for k in range(n):
        for _ in range(tries):
            rr = inner_radius * math.sqrt(rng.random())
            th = 2.0 * math.pi * rng.random()
            x, y = rr * math.cos(th), rr * math.sin(th)
            z = free_height(x, y, pos, radius) + gap
            if z + radius <= ceiling:
                break
        else:
            raise FeedError(_no_room(ceiling, pos, radius, tries))
        out[k] = (x, y, z)
        pos = np.vstack([pos, out[k]])
    return out


def _no_room(ceiling, pos, radius, tries, surface=None) -> str:
    if surface is None:
        surface = np.max(pos[:, 2]) + radius if len(pos) else 0.0
    return (f"no room to put a grain back under the top of the side wall at {ceiling:.4g} m "
            f"(the surface is at about {surface:.4g} m) after {tries} random positions")


def _place_asking(rng, placed, n, radius, inner_radius, gap, ceiling, tries, heights) -> np.ndarray:
    """``place`` with the column's free heights asked for in batches of candidates (see ``place``)."""
    ahead = copy.deepcopy(rng)          # draws candidates ahead; ``rng`` replays the ones used
    xy = np.empty((0, 2))
    col = np.empty(0)
    used = 0

    def candidate(j):
        nonlocal xy, col
        while j >= len(xy):
            batch = []
            for _ in range(2 * n + 4):
                rr = inner_radius * math.sqrt(ahead.random())
                th = 2.0 * math.pi * ahead.random()
                batch.append((rr * math.cos(th), rr * math.sin(th)))
            batch = np.array(batch)
            xy = np.vstack([xy, batch])
            col = np.concatenate([col, np.asarray(heights(batch), float)])
        return xy[j, 0], xy[j, 1], col[j]

    out = np.empty((n, 3))
    for k in range(n):
        for _ in range(tries):
            x, y, h = candidate(used)
            used += 1
            z = max(h, free_height(x, y, placed, radius)) + gap
            if z + radius <= ceiling:
                break
        else:
            raise FeedError(_no_room(ceiling, placed, radius, tries, surface=float(np.max(col)) if len(col) else None))
        out[k] = (x, y, z)
        placed = np.vstack([placed, out[k]])
    for _ in range(used):
        rng.random()
        rng.random()
    return out


def overlaps(new, pos, radius: float) -> float:
    """Largest overlap [m] of the spheres ``new`` with ``pos`` (and with each other); 0 when none."""
    new, pos = np.asarray(new, float).reshape(-1, 3), np.asarray(pos, float).reshape(-1, 3)
    worst = 0.0
    for k in range(len(new)):
        others = np.vstack([pos, new[:k], new[k + 1:]])
        if len(others):
            dist = np.sqrt(((others - new[k]) ** 2).sum(axis=1))
            worst = max(worst, float(np.max(2.0 * radius - dist)))
    return max(worst, 0.0)
