"""The ledger of grains removed below the removal plane: rows of ``removals.csv`` and running totals."""
from __future__ import annotations

import numpy as np


class RemovalLedger:
    """Every removed grain once, with the energies it took out of the simulation.

    Running totals are kept as grains are recorded, so a sample never re-sums the
    whole ledger (the cost stays linear in the run length).
    """

    def __init__(self, mass: float, inertia: float, gravity: float):
        self.mass, self.inertia, self.gravity = mass, inertia, gravity
        self.rows: list[list] = []       # [time_s, mass_kg, kinetic_translational_J, kinetic_rotational_J, z_m]
        self.kinetic_out = 0.0           # kinetic energy carried out [J]
        self.potential_at_exit = 0.0     # their potential energy where they were removed [J]

    def record(self, t: float, pos, vel, ang) -> None:
        """Record the grains whose rows are given (one row per grain, in grain order)."""
        m, g = self.mass, self.gravity
        for k in range(len(pos)):
            v2, w2 = float(vel[k] @ vel[k]), float(ang[k] @ ang[k])
            row = [t, m, 0.5 * m * v2, 0.5 * self.inertia * w2, float(pos[k, 2])]
            self.rows.append(row)
            self.kinetic_out += row[2] + row[3]
            self.potential_at_exit += m * g * row[4]

    def __len__(self) -> int:
        return len(self.rows)


def leaving(pos, removal_depth: float) -> np.ndarray:
    """Mask of the grains below the removal plane z = -removal_depth."""
    return pos[:, 2] < -removal_depth
