"""The system of the paper's energy balance: the grains above the orifice plane z = 0.

A grain belongs to the system while its centre is above the plane.  Membership is
checked at every sample; a grain whose side changed since the previous sample crossed
the plane in between, and its crossing is reconstructed from its state at this sample
by going back along a free-flight parabola (z'' = -g, no contact force) to z = 0:

    z(tau) = z + v_z tau - g tau^2 / 2 = 0,  tau in [-T, 0]   (T: the sample interval)
    v(tau) = v - g tau e_z,  omega unchanged.

Below the orifice plane a grain is in flight, mostly without contacts, so this is exact
for most grains and cheap (no per-step Python).  Where no such root exists in [-T, 0]
(contacts acted), the crossing time is interpolated linearly between the two samples'
heights and the velocity is the sample's, corrected for gravity over that time; the row
says which method was used.  A grain that crosses down and back up between two samples
is never seen to cross: it stays in the system, counted once.  A grain seen below and
later above again re-enters: its crossing has direction -1 and its kinetic energy comes
back into the system.
"""
from __future__ import annotations

import math

import numpy as np

BALLISTIC, LINEAR = 1, 0


def crossing_offset(z: float, vz: float, z_prev: float, interval: float, gravity: float) -> tuple[float, int]:
    """tau <= 0 since the crossing of z = 0, and the method used (BALLISTIC or LINEAR)."""
    disc = vz * vz + 2.0 * gravity * z
    if disc >= 0.0:
        s = math.sqrt(disc)
        roots = [r for r in ((vz - s) / gravity, (vz + s) / gravity) if -interval <= r <= 0.0]
        if roots:
            return max(roots), BALLISTIC                 # the most recent crossing
    frac = z / (z - z_prev) if z != z_prev else 1.0     # linear in z between the two samples
    return -interval * min(max(frac, 0.0), 1.0), LINEAR


class PlaneLedger:
    """Which grains are in the system, and every crossing of the orifice plane once.

    Running totals (kinetic energy and vertical momentum carried across, net mass out)
    are kept as crossings are recorded, so a sample never re-sums the ledger.
    """

    def __init__(self, ids, z, mass: float, inertia: float, gravity: float):
        self.mass, self.inertia, self.gravity = mass, inertia, gravity
        self.inside = {int(i): bool(zz > 0.0) for i, zz in zip(ids, z)}
        self.z_prev = {int(i): float(zz) for i, zz in zip(ids, z)}
        self.rows: list[dict] = []
        self.kinetic_out = 0.0           # sum of direction x kinetic energy at the crossing [J]
        self.momentum_z_out = 0.0        # sum of direction x m v_z at the crossing [kg m/s]
        self.net_out = 0                 # crossings out minus crossings back in

    def update(self, t: float, interval: float, ids, pos, vel, ang) -> np.ndarray:
        """Record the crossings since the previous sample; return the mask of grains inside now."""
        now = pos[:, 2] > 0.0
        for k, i in enumerate(ids):
            i = int(i)
            was = self.inside.get(i)
            z = float(pos[k, 2])
            if was is not None and was != bool(now[k]):
                self._cross(t, interval, i, was, pos[k], vel[k], ang[k], self.z_prev[i])
            self.inside[i] = bool(now[k])
            self.z_prev[i] = z
        return now

    def record_changed(self, t: float, interval: float, ids, pos, vel, ang, z_prev) -> None:
        """Record the crossings of the grains ``ids`` only, each with its height at the previous sample.

        For a decomposed scene (``yade_scripts.parallel``), where the owners of the grains find the ones
        whose side changed and keep the previous heights on the grains themselves: given those grains in
        ascending id order, the rows and running totals are the ones ``update`` records from every grain.
        The previous heights of the other grains are not kept here then (``z_prev`` goes stale).
        """
        now = pos[:, 2] > 0.0
        for k, i in enumerate(ids):
            i = int(i)
            was = self.inside.get(i)
            if was is None:
                raise ValueError(f"grain {i} crossed the orifice plane but is not in the ledger")
            if was != bool(now[k]):
                self._cross(t, interval, i, was, pos[k], vel[k], ang[k], float(z_prev[k]))
            self.inside[i] = bool(now[k])

    def _cross(self, t, interval, i, was, x, v, w, z_prev) -> None:
        """One crossing of grain ``i`` (position ``x``, velocity ``v``, angular velocity ``w`` now)."""
        m, g = self.mass, self.gravity
        tau, method = crossing_offset(float(x[2]), float(v[2]), z_prev, interval, g)
        vx, vy = float(v[0]), float(v[1])
        vz = float(v[2]) - g * tau
        direction = 1 if was else -1
        kt = 0.5 * m * (vx * vx + vy * vy + vz * vz)
        kr = 0.5 * self.inertia * float(w @ w)
        self.rows.append({"time_s": t + tau, "grain_id": i, "direction": direction, "mass_kg": m,
                          "kinetic_translational_J": kt, "kinetic_rotational_J": kr,
                          "vx_m_per_s": vx, "vy_m_per_s": vy, "vz_m_per_s": vz,
                          "x_m": float(x[0]) + vx * tau, "y_m": float(x[1]) + vy * tau,
                          "ballistic": method})
        self.kinetic_out += direction * (kt + kr)
        self.momentum_z_out += direction * m * vz
        self.net_out += direction

    def enter(self, i: int, z: float) -> None:
        """A grain put back above the plane (steady flow): inside from now on, no crossing recorded."""
        if z <= 0.0:
            raise ValueError(f"grain {i} put back at z = {z:g} m, not above the orifice plane")
        self.inside[int(i)] = True
        self.z_prev[int(i)] = float(z)

    def forget(self, ids) -> None:
        """Grains removed from the simulation (they are outside the system already)."""
        for i in ids:
            i = int(i)
            if self.inside.pop(i, False):
                raise ValueError(f"grain {i} was removed while still above the orifice plane")
            self.z_prev.pop(i, None)
