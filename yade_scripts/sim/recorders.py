"""Recorders: what a discharge logs, one recorder per column group of ``contract/schema.py`` (YADE's Python).

Every sample the run (``sim.discharge.DischargeRun``) builds one ``Sample`` (the grains in the run's
order, which of them are in the system, and the sample's pass over the contacts) and asks each
recorder that is on for its part of the row.  A recorder works in three steps:

* ``part(run, s)``: what it needs, computed over the grains and contacts of ``s`` only (sums,
  counts, maxima): a worker of a decomposed scene can compute it over the grains it owns;
* ``reduce(parts)``: the parts put together (sums, the keys of ``MAXIMA`` by their largest
  value); one part is returned as it is, so a serial run is unchanged to the last bit;
* ``row(run, s, total)``: the group's columns, from the reduced part and the run's ledgers
  (crossings, removals, put-backs), which only the master holds.

``RECORDERS`` is the table of contents of a row.  A new logged quantity is one recorder here and
its column group in ``schema.py``: the table writer refuses a row with a column missing or
undeclared, and ``test_recorders`` checks that the recorders cover the schema's groups.
Records that are files of their own (the orifice profile, snapshots and slices) are recorders
too: ``collect`` keeps what the run writes at its end.
"""
from __future__ import annotations

import math

import numpy as np

from ..contract import schema
from ..measure.energy import energies_of_sums, energy_sums
from ..measure.pressure import (band_grain_stresses_of_sums, band_normal_forces, band_stress_sums, band_stresses,
                                bottom_sigma_zz_of_sum, bottom_stress_sum, downward_force, pressure_row)


class Sample:
    """One sample as the recorders see it.

    ``pos``, ``vel``, ``ang``: the grains of ``ids`` (after this sample's removals and
    put-backs); ``inside``: which are in the system (above the orifice plane);
    ``contacts``: the sample's one pass over the contacts (``DischargeRun._contacts``);
    ``probe``: what reads the scene beyond that (``sim.probes``: facet forces, the grains' stresses,
    the real contacts' pairs), so this module needs no YADE and a test can give a stand-in.
    """

    __slots__ = ("t", "ids", "pos", "vel", "ang", "inside", "n_in", "contacts", "probe")

    def __init__(self, t, ids, pos, vel, ang, inside, contacts, probe):
        self.t, self.ids, self.pos, self.vel, self.ang, self.inside = t, ids, pos, vel, ang, inside
        self.n_in = int(inside.sum())
        self.contacts, self.probe = contacts, probe


class Recorder:
    """One or more column groups of one table (``table``, ``groups``)."""

    table = schema.TIMESERIES
    groups: tuple = ()
    #: keys of the part reduced by their largest value (the others are summed)
    MAXIMA: tuple = ()

    def on(self, p) -> bool:
        return all(self.table.group_on(g, p) for g in self.groups)

    def columns(self) -> tuple:
        return tuple(c for g in self.groups for c in self.table.group(g))

    def part(self, run, s: Sample) -> dict:
        return {}

    def reduce(self, parts: list) -> dict:
        if len(parts) == 1:
            return dict(parts[0])
        out = {}
        for k in parts[0]:
            vals = [q[k] for q in parts]
            if k in self.MAXIMA:
                out[k] = max(vals)
            else:
                out[k] = vals[0]
                for v in vals[1:]:
                    out[k] = np.add(out[k], v) if isinstance(out[k], (list, np.ndarray)) else out[k] + v
        return out

    def row(self, run, s: Sample, total: dict) -> dict:
        raise NotImplementedError

    def record(self, run, s: Sample) -> dict:
        """This recorder's columns of the sample's row (serial: one part)."""
        return self.row(run, s, self.reduce([self.part(run, s)]))


class MassRecorder(Recorder):
    """The system's mass, the discharged mass (the crossing ledger's net count), grains in flight."""

    groups = ("mass",)

    def part(self, run, s):
        return {"grains": len(s.ids), "grains_inside": s.n_in}

    def row(self, run, s, total):
        m, n_in = run.p.grain_mass, total["grains_inside"]
        return {"time_s": s.t, "mass_inside_kg": n_in * m, "grains_inside": n_in,
                "discharged_mass_kg": run.plane.net_out * m, "grains_in_flight": total["grains"] - n_in}


class FeedRecorder(Recorder):
    """Steady flow: W_in and the grains put back (the run's ledger), the surface's height."""

    groups = ("feed",)
    MAXIMA = ("top",)

    def part(self, run, s):
        return {"top": s.pos[s.inside, 2].max() if s.n_in else -math.inf, "grains_inside": s.n_in}

    def row(self, run, s, total):
        top = float(total["top"] + run.p.grain_radius) if total["grains_inside"] else 0.0
        return {"potential_in_cum_J": run.potential_in, "grains_put_back": len(run.insertions),
                "surface_height_m": top}


class EnergyRecorder(Recorder):
    """The two balances: the system above the orifice plane (energy) and every grain (energy_all)."""

    groups = ("energy", "energy_all")
    MAXIMA = ("max_overlap",)

    def part(self, run, s):
        c = s.contacts
        return {"inside": energy_sums(s.pos[s.inside], s.vel[s.inside], s.ang[s.inside]),
                "all": energy_sums(s.pos, s.vel, s.ang),
                "normal": c["normal"], "shear": c["shear"], "normal_all": c["normal_all"],
                "shear_all": c["shear_all"], "max_overlap": c["max_overlap"]}

    def reduce(self, parts):
        if len(parts) == 1:
            return dict(parts[0])
        out = super().reduce([{k: v for k, v in q.items() if k not in ("inside", "all")} for q in parts])
        for k in ("inside", "all"):
            out[k] = tuple(sum(q[k][j] for q in parts) for j in range(3))
        return out

    def row(self, run, s, total):
        p = run.p
        lid = run.lid_input(s.probe)           # the surcharge's work on the grains (0.0 without a lid)
        u, k_trans, k_rot = energies_of_sums(total["inside"], p.grain_mass, run.inertia, p.gravity)
        row = run.energy.row(u, k_trans, k_rot, total["normal"], total["shear"], total["max_overlap"],
                             run.plane.kinetic_out, 0.0,      # crossings are at z = 0: no potential leaves
                             potential_in=run.potential_in, work_in=lid)
        u_a, kt_a, kr_a = energies_of_sums(total["all"], p.grain_mass, run.inertia, p.gravity)
        all_ = run.energy_all.row(u_a, kt_a, kr_a, total["normal_all"], total["shear_all"], total["max_overlap"],
                                  run.removals.kinetic_out, run.removals.potential_at_exit,
                                  potential_in=run.potential_in, work_in=lid)
        row.update({"gravity_work_all_cum_J": all_["gravity_work_cum_J"],
                    "kinetic_removed_cum_J": all_["kinetic_out_cum_J"],
                    "dissipated_all_cum_J": all_["dissipated_cum_J"]})
        return row


class LidRecorder(Recorder):
    """The surcharge's lid (``surcharge_pressure`` > 0): its height, velocity, the grains' force on it, the
    load's work and its kinetic energy.  One body, read on the master (``DischargeRun.lid_row``)."""

    groups = ("lid",)

    def row(self, run, s, total):
        return run.lid_row(s.probe)


class PressureRecorder(Recorder):
    """Wall, base and bottom-grain stresses, the vertical momentum, the wall and base contacts; the
    wall bands (``wall_bands.csv``) of the same sample go to ``run.band_rows``."""

    groups = ("pressure",)
    COUNTS = ("base_contacts", "base_seam_doubles", "wall_contacts", "wall_seam_doubles")

    def part(self, run, s):
        geo = run.geo
        side = s.probe.facet_forces(geo.side_ids)
        szz = s.probe.body_stresses_zz(s.ids)
        z = s.pos[:, 2]
        return {"band_force": band_normal_forces(side, geo.side_normals, geo.side_band, len(geo.band_edges) - 1),
                "base_fz": downward_force(s.probe.facet_forces(geo.base_ids + geo.plug_ids)[:, 2]),
                "wall_fz": downward_force(side[:, 2]),        # the grains push the wall down: it holds them up
                "band_szz": band_stress_sums(z, szz, geo.band_edges),
                "bottom_szz": bottom_stress_sum(z, szz, run.p.silo_radius),
                "vz_inside": s.vel[s.inside, 2].sum(), "grains_inside": s.n_in,
                **{k: s.contacts[k] for k in self.COUNTS}}

    def row(self, run, s, total):
        p, geo = run.p, run.geo
        vol = 4.0 / 3.0 * math.pi * p.grain_radius ** 3
        grains_band = band_grain_stresses_of_sums(total["band_szz"], geo.band_edges, grain_volume=vol,
                                                  silo_area=p.silo_area)
        for b, sigma in enumerate(band_stresses(total["band_force"], geo.band_edges, p.silo_radius)):
            run.band_rows.append({"time_s": s.t, "band_z_low_m": geo.band_edges[b],
                                  "band_z_high_m": geo.band_edges[b + 1], "wall_sigma_rr_Pa": sigma,
                                  "grains_sigma_zz_Pa": grains_band[b]})
        z_col = total["grains_inside"] * p.grain_mass / (run.bulk_density * p.silo_area)
        bottom = bottom_sigma_zz_of_sum(total["bottom_szz"], grain_volume=vol, silo_radius=p.silo_radius,
                                        silo_area=p.silo_area, column_height=z_col, grain_diameter=p.grain_diameter)
        base_area = p.silo_area - (0.0 if geo.plug_ids else p.orifice_area)
        row = pressure_row(total["band_force"], total["base_fz"], bottom, column_height=z_col,
                           silo_radius=p.silo_radius, base_area=base_area, silo_area=p.silo_area,
                           grain_diameter=p.grain_diameter)
        row.update({k: total[k] for k in self.COUNTS})
        row.update({"wall_force_z_N": total["wall_fz"],
                    "momentum_z_inside_kg_m_per_s": float(p.grain_mass * total["vz_inside"]),
                    "momentum_z_out_cum_kg_m_per_s": run.plane.momentum_z_out})
        return row


class ContactDissipationRecorder(Recorder):
    """YADE's own dissipation accumulators (Approach 1), since the plug opened."""

    groups = ("contact_dissipation",)

    def row(self, run, s, total):
        now, base = run.yade_dissipation(), run.base_dissipation
        return {"dissipation_normal_damping_yade_J": now[0] - base[0],
                "dissipation_shear_damping_yade_J": now[1] - base[1],
                "dissipation_friction_yade_J": now[2] - base[2]}


class FileRecorder(Recorder):
    """A record that is a file of its own: nothing in the row, ``collect`` keeps what the run writes."""

    def record(self, run, s):
        self.collect(run, s)
        return {}

    def collect(self, run, s: Sample) -> None:
        raise NotImplementedError

    def wants(self, run, t: float):
        """Which grains ``collect`` reads at the sample at ``t``: ``"slab"`` (those within half a grain
        diameter of the orifice plane), ``"all"`` or ``None``; a decomposed scene gathers only those
        (``yade_scripts.parallel``), in the run's grain order."""
        return "all"


class OrificeProfileRecorder(FileRecorder):
    """The velocity and packing-fraction profile across the orifice (``orifice_profile.csv``, its rings
    per sample in ``snapshots.npz``), within ``profile_window`` of discharged fraction."""

    table = schema.ORIFICE_PROFILE

    def on(self, p):
        return bool(p.log_orifice_profile)

    def collect(self, run, s):
        if self.wants(run, s.t):
            run.profile.add(s.pos, s.vel, s.t)      # reads the grains within d/2 of the plane only

    def wants(self, run, t):
        p = run.p
        frac = run.plane.net_out / run.n0           # discharged fraction (past 1 in steady flow)
        lo, hi = p.profile_window
        return "slab" if lo <= frac and (frac <= hi or p.feed) else None    # steady flow: every sample past lo


class SnapshotRecorder(FileRecorder):
    """Positions and velocities at ``snapshot_times``, and the axial slice every ``slice_interval``
    (``snapshots.npz``)."""

    table = None

    def on(self, p):
        return bool(p.snapshot_times) or p.slice_interval > 0

    def collect(self, run, s):
        p, t, pos, vel = run.p, s.t, s.pos, s.vel
        for key in self._snapshots_due(run, t):
            run.snapshots[key] = np.hstack([pos, vel]).astype(np.float32)
        if self._slice_due(run, t):
            times = run.snapshots.get("slice_times", np.zeros((0, 2)))
            sel = np.abs(pos[:, 1]) < p.slice_half_width
            run.snapshots[f"slice_{len(times):04d}"] = np.column_stack(
                [pos[sel, 0], pos[sel, 2], np.linalg.norm(vel[sel], axis=1)]).astype(np.float32)
            run.snapshots["slice_times"] = np.vstack([times, [t, s.n_in * p.grain_mass]])

    def wants(self, run, t):
        return "all" if self._snapshots_due(run, t) or self._slice_due(run, t) else None

    @staticmethod
    def _snapshots_due(run, t) -> list:
        p = run.p
        return [f"t{ts:.4f}" for ts in p.snapshot_times
                if f"t{ts:.4f}" not in run.snapshots and t >= ts - 0.5 * p.sample_interval]

    @staticmethod
    def _slice_due(run, t) -> bool:
        p = run.p
        if p.slice_interval <= 0:
            return False
        times = run.snapshots.get("slice_times", np.zeros((0, 2)))
        return t >= len(times) * p.slice_interval - 0.5 * p.sample_interval


#: the recorders of a sample, in the order they run (the table of contents of a row)
RECORDERS = (MassRecorder(), FeedRecorder(), EnergyRecorder(), LidRecorder(), PressureRecorder(), ContactDissipationRecorder(),
             OrificeProfileRecorder(), SnapshotRecorder())


def active(p) -> tuple:
    """The recorders that are on for a run with ``p``."""
    return tuple(r for r in RECORDERS if r.on(p))
