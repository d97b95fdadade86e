"""Velocity and packing fraction by radius on the orifice plane (the paper's Appendix C)."""
from __future__ import annotations

import math

import numpy as np


class OrificeProfile:
    """Accumulates the grain centres in a slab of height d on the orifice plane, by ring."""

    def __init__(self, orifice_diameter: float, orifice_shape: str, grain_diameter: float):
        half = 0.5 * orifice_diameter
        self.rmax = half * (math.sqrt(2) if orifice_shape == "square" else 1.0)
        nbins = max(4, int(round(self.rmax / (0.5 * grain_diameter))))
        self.edges = np.linspace(0.0, self.rmax, nbins + 1)
        self.sum_v = np.zeros(nbins)
        self.count = np.zeros(nbins)
        self.samples = 0
        self.grain_diameter = grain_diameter
        self.per_sample: list = []    # (time, sum_v per ring, count per ring): block errors of rho_o

    def add(self, pos, vel, t: float = float("nan")) -> None:
        d, nbins = self.grain_diameter, len(self.sum_v)
        sel = np.abs(pos[:, 2]) < 0.5 * d
        rr = np.hypot(pos[sel, 0], pos[sel, 1])
        k = np.clip(np.searchsorted(self.edges, rr, side="right") - 1, 0, nbins - 1)
        inside = rr < self.rmax
        sv, cnt = np.zeros(nbins), np.zeros(nbins)
        np.add.at(sv, k[inside], -vel[sel, 2][inside])
        np.add.at(cnt, k[inside], 1.0)
        self.sum_v += sv
        self.count += cnt
        self.samples += 1
        self.per_sample.append((t, sv, cnt))

    def sample_arrays(self) -> dict:
        """The per-sample ring sums (``schema.SNAPSHOTS`` keys ``orifice_ring_*``)."""
        if not self.per_sample:
            return {}
        return {"orifice_ring_times": np.array([x[0] for x in self.per_sample]),
                "orifice_ring_sum_v": np.array([x[1] for x in self.per_sample]),
                "orifice_ring_count": np.array([x[2] for x in self.per_sample]),
                "orifice_ring_edges": self.edges.copy()}

    def rows(self) -> list:
        """Rows of ``orifice_profile.csv`` (dicts by the schema's column names)."""
        e, d = self.edges, self.grain_diameter
        area_bin = math.pi * (e[1:] ** 2 - e[:-1] ** 2)
        v = np.divide(self.sum_v, self.count, out=np.zeros_like(self.sum_v), where=self.count > 0)
        phi = self.count * (math.pi / 6 * d ** 3) / (area_bin * d * max(self.samples, 1))
        return [{"r_low_m": float(a), "r_high_m": float(b), "velocity_z_down_m_per_s": float(vv),
                 "packing_fraction": float(ph), "grain_samples": int(c)}
                for a, b, vv, ph, c in zip(e[:-1], e[1:], v, phi, self.count)]
