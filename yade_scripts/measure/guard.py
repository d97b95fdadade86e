"""Stability guard of a discharge (numpy only, so it is unit-tested without YADE).

Each check raises ``SimulationUnstable`` with the cause, the time and the time step,
instead of letting a run write silent garbage.
"""
from __future__ import annotations

import math

import numpy as np


class SimulationUnstable(RuntimeError):
    """The stability guard stopped the run; the message names the cause and the time step."""


def check_positions(pos, t: float, dt_text: str, *, wall_circumradius: float, grain_radius: float,
                    orifice_halfspan: float, column_top: float, grain_diameter: float) -> None:
    """Grains inside the walls, through the base only at the orifice, none flying away."""
    pos = np.asarray(pos, dtype=float)
    if not np.all(np.isfinite(pos)):
        raise SimulationUnstable(f"non-finite grain positions at t = {t:.4f} s; {dt_text}")
    if not pos.size:
        return
    rxy = np.hypot(pos[:, 0], pos[:, 1])
    worst = float(rxy.max())
    if worst > wall_circumradius + grain_radius:
        raise SimulationUnstable(f"a grain is outside the silo wall (r = {worst * 1e3:.3f} mm > "
                                 f"{(wall_circumradius + grain_radius) * 1e3:.3f} mm) at t = {t:.4f} s; {dt_text}")
    # a grain that went through the plate sits just under it, away from the hole; grains that
    # left through the orifice may drift outwards below the base, but only once they are lower
    through = (pos[:, 2] < 0.0) & (pos[:, 2] > -grain_radius) & (rxy > orifice_halfspan + 2 * grain_radius)
    if through.any():
        raise SimulationUnstable(f"{int(through.sum())} grain(s) crossed the base outside the orifice at "
                                 f"t = {t:.4f} s; {dt_text}")
    top = float(pos[:, 2].max())
    if top > column_top + 20 * grain_diameter:
        raise SimulationUnstable(f"a grain flew to z = {top * 1e3:.1f} mm, far above the column top "
                                 f"{column_top * 1e3:.1f} mm, at t = {t:.4f} s (energy blow-up); {dt_text}")


def position_extremes(pos, *, grain_radius: float, orifice_halfspan: float) -> np.ndarray:
    """The few rows of ``pos`` that decide ``check_positions``: the first non-finite one, or else the
    grain farthest from the axis, every grain through the base outside the orifice and the highest
    grain.  ``check_positions`` of them says what it says of ``pos`` (the same error and message), so a
    decomposed scene's owners send these rows instead of their grains (``yade_scripts.parallel``)."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 3)
    if not pos.size:
        return pos
    bad = ~np.all(np.isfinite(pos), axis=1)
    if bad.any():
        return pos[np.nonzero(bad)[0][:1]]
    rxy = np.hypot(pos[:, 0], pos[:, 1])
    through = (pos[:, 2] < 0.0) & (pos[:, 2] > -grain_radius) & (rxy > orifice_halfspan + 2 * grain_radius)
    keep = np.zeros(len(pos), bool)
    keep[[int(np.argmax(rxy)), int(np.argmax(pos[:, 2]))]] = True
    return pos[keep | through]


def check_overlap(max_overlap: float, t: float, dt_text: str, *, grain_diameter: float, max_fraction: float) -> None:
    if not math.isfinite(max_overlap) or max_overlap > max_fraction * grain_diameter:
        raise SimulationUnstable(f"overlap {max_overlap / grain_diameter:.3f} d exceeds max_overlap_fraction = "
                                 f"{max_fraction} at t = {t:.4f} s; {dt_text}")


def check_energy(dissipated: float, gravity_work: float, t: float, dt_text: str, *, tolerance: float,
                 stored: float = 0.0) -> None:
    """Dissipation by the balance (Approach 2) must not be negative: energy appeared from nowhere.

    Allowed: ``tolerance`` of the gravity work, a tenth of the elastic energy ``stored`` in
    the contacts (sampled between steps, it fluctuates by a fraction of itself: measured
    up to 5 % with e = 1, mu = 0) and 1e-9 J.
    """
    floor = -tolerance * abs(gravity_work) - 0.1 * abs(stored) - 1e-9
    if not math.isfinite(dissipated) or dissipated < floor:
        raise SimulationUnstable(f"energy grows without a source: dissipation {dissipated:.3e} J < {floor:.3e} J "
                                 f"(gravity work {gravity_work:.3e} J) at t = {t:.4f} s; {dt_text}")
