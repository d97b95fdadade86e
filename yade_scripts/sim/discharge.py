"""The discharge: open the plug, step, sample, write the run folder (YADE's Python).

``DischargeRun`` only steps the scene, gathers arrays from it, hands them to the
measurement functions of ``yade_scripts.measure`` and writes what they return in the
schema of ``yade_scripts.contract.schema``.  It fits nothing: every fitted number
(plateau Q, rho_o/rho_b, ...) is computed by the ``analysis`` package from the files.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time

import numpy as np
from yade.minieigenHP import Vector3
from yade.wrapper import Omega, VTKRecorder

from ..contract import schema
from ..contract import identity
from ..contract.runfiles import atomic_write_bytes, npz_bytes, wall_time_lost, write_meta, write_progress, write_table
from ..measure import feed, guard
from ..measure.resolution import ResolutionLedger, flags as resolution_flags
from ..measure.steady import MIN_BLOCK_S, MIN_BLOCKS, steady_flow_rate, time_to_target
from ..measure.column import bulk_density, core_packing_fraction, free_surface_height, packing_fraction_profile
from ..measure.crossings import PlaneLedger
from ..measure.energy import EnergyBalance, grain_energies
from ..measure.removals import RemovalLedger, leaving
from ..measure.guard import SimulationUnstable
from ..measure.pressure import (band_grain_stresses, band_normal_forces, band_stresses, bottom_sigma_zz,
                                downward_force, pressure_row)
from ..measure.profile import OrificeProfile
from . import probes, scene, sidecar
from .checkpoint import Checkpointer, make_key
from .packing import load_or_build_packing, packing_note, settle

O = Omega()
#: set by the run script's SIGTERM handler; the discharge checkpoints and stops at the next sample
STOP = {"signal": None, "discharging": False}


class DischargeRun:
    """The scene of one discharge, from the cached packing, and the records it produces.

    The constructor loads the packing, replaces its floor by the holed base and plug
    (the side wall and its contacts carry over), re-seats the grains and measures the
    settled column; ``run`` opens the plug and discharges; ``write`` writes the run
    folder.  The system of the energy balance is the grains above the orifice plane
    (``measure.crossings``); the grains below it fall until they are removed at
    z = -removal_depth, and a second balance over every grain of the simulation is kept
    for comparison with YADE's own counters.
    """

    #: overlaps from the contact forces (a scene merged from MPI subdomains has no ScGeom overlaps)
    OVERLAP_FROM_FORCE = False

    def __init__(self, p, out_dir: str, packing: str, timing: bool = False):
        self.p, self.out_dir, self.packing, self.timing = p, out_dir, packing, timing
        r, m = p.grain_radius, p.grain_mass
        self.inertia = 0.4 * m * r * r
        self.chunk = max(1, int(round(p.sample_interval / p.timestep)))
        # records
        self.rows: list[dict] = []
        self.band_rows: list[dict] = []
        self.snapshots: dict[str, np.ndarray] = {}
        self.removals = RemovalLedger(m, self.inertia, p.gravity)
        self.profile = OrificeProfile(p.orifice_diameter, p.orifice_shape, p.grain_diameter)
        self.plane: PlaneLedger | None = None            # set when the plug opens
        self.energy: EnergyBalance | None = None          # the system above the orifice plane
        self.energy_all: EnergyBalance | None = None      # every grain of the simulation
        self.base_dissipation = (0.0, 0.0, 0.0)           # YADE's accumulators when the plug opens
        self.dissipation_offset = (0.0, 0.0, 0.0)         # their values before the last checkpoint reload
        self.last_t = 0.0
        self.last_exit = (0.0, 0)           # (time, net exits) when the count last grew: the clog stop
        self.settled_forces: dict = {}                    # weight and its supports, plug in
        # timing
        self.engine_times: dict | None = None
        self.python_time = 0.0
        self.wall_time = 0.0
        self.steps = 0
        self.t_open = self.it_open = 0
        self.checkpoint_count, self.checkpoint_time, self.checkpoint_bytes = 0, 0.0, 0
        self.resumes: list = []                           # one entry per resume from a checkpoint
        self.insertions: list[dict] = []                  # steady flow: grains put back
        self.potential_in = 0.0                           # their potential energy (W_in) [J]
        self.rng = np.random.default_rng([p.fill_seed, 12] + ([p.feed_seed] if p.feed_seed else []))   # where they are put
        self.resolution = ResolutionLedger(p.timestep, p.grain_diameter)   # how well contacts are resolved
        # the scene and the settled column
        self.geo = scene.SiloGeometry(p)
        self.ids: list[int] = []
        self.top0 = 0.0
        self.wall_contacts_kept = False
        self._build_scene()
        try:          # at the discharge's step: a step past the stable range shows here first
            self.reseat_ke = settle(p, self.ids, p.settle_damping, p.settle_max_time, "re-seat on base", progress=False)
        except RuntimeError as exc:
            raise SimulationUnstable(f"re-seating on the holed base did not settle at dt = {O.dt:.3e} s "
                                     f"({O.dt / p.rayleigh_time:.2f} t_R): {exc}") from None
        scene.engine("newton").damping = 0.0
        pos, _, _ = probes.grain_state(self.ids)
        if np.any(pos[:, 2] < -0.1 * r):
            raise RuntimeError("grains crossed the plug before discharge: the plug leaks")
        self.n0 = len(self.ids)
        self.mass0 = self.n0 * m
        self.column = self._measure_column(pos)
        self.bulk_density = self.column["bulk_density_kg_per_m3"]

    # -------------------------------------------------------------- scene
    def _build_scene(self) -> None:
        """The packing's floor becomes the holed base plus its plug; its side wall stays."""
        p, geo = self.p, self.geo
        O.load(self.packing)
        O.dt = p.timestep
        grain_mat, wall_mat = scene.material_id(scene.GRAIN_MATERIAL), scene.material_id(scene.WALL_MATERIAL)
        self.ids = probes.grain_ids()
        pos, _, _ = probes.grain_state(self.ids)
        self.top0 = float(pos[:, 2].max() + p.grain_radius)
        note = packing_note(self.packing)
        kept = geo.adopt_side_wall(note["side_band_edges_m"], keep_below=self.top0 + 2 * p.grain_diameter)
        self.wall_contacts_kept = kept > 0
        geo.add_base_and_plug(wall_mat)
        extra = []
        if p.vtk_interval > 0:
            vtk_dir = os.path.join(self.out_dir, schema.VTK_DIR)
            os.makedirs(vtk_dir, exist_ok=True)
            extra.append(VTKRecorder(fileName=os.path.join(vtk_dir, "silo-"), recorders=["spheres", "velocity", "facets"],
                                     iterPeriod=max(1, int(round(p.vtk_interval / p.timestep)))))
        # re-seat on the new base (the floor's stiffness: a grain hardly moves) with the settling
        # damping; numerical damping is then off for the discharge.  New engines keep the
        # interactions (O.interactions belongs to the scene, not to the engines).
        O.engines = scene.make_engines(p, grain_mat, wall_mat, damping=0.0,
                                       contact_dissipation=p.contact_dissipation, extra=extra)

    def _measure_column(self, pos) -> dict:
        """The settled column: the paper's rho_b from the free surface, the slab rho_b, phi."""
        p = self.p
        centres, phi = packing_fraction_profile(pos[:, 2], grain_radius=p.grain_radius, silo_area=p.silo_area,
                                                top=self.top0, dz=0.25 * p.grain_diameter)
        surface, _ = free_surface_height(centres, phi, grain_diameter=p.grain_diameter)
        rho_b = self.mass0 / (p.silo_area * surface)
        try:
            core = core_packing_fraction(pos, grain_radius=p.grain_radius, silo_radius=p.silo_radius, surface=surface,
                                         grain_diameter=p.grain_diameter)
        except ValueError:
            core = float("nan")
        return {"free_surface_height_m": surface, "bulk_density_kg_per_m3": rho_b,
                "bulk_density_slab_kg_per_m3": bulk_density(pos[:, 2], top=self.top0, grain_diameter=p.grain_diameter,
                                                            grain_mass=p.grain_mass, silo_area=p.silo_area),
                "bulk_packing_fraction": rho_b / p.grain_density, "core_packing_fraction": core,
                "fill_height_m": surface}

    # -------------------------------------------------------------- sampling
    def sample(self, t: float) -> None:
        """Record crossings and removals, one row of every time series, run the guard."""
        p, m = self.p, self.p.grain_mass
        pos, vel, ang = probes.grain_state(self.ids)
        self._guard_positions(t, pos)       # before the feed: a grain that flew away is an instability
        inside = self.plane.update(t, t - self.last_t, self.ids, pos, vel, ang)
        self.last_t = t
        gone = leaving(pos, p.removal_depth)
        if gone.any():
            idx = np.nonzero(gone)[0]
            self.removals.record(t, pos[gone], vel[gone], ang[gone])
            self.plane.forget([self.ids[k] for k in idx])
            if p.feed:
                pos, vel, ang, inside = self._put_back(t, idx, pos, vel, ang, inside)
            else:
                self._erase([self.ids[k] for k in idx])
                keep = ~gone
                self.ids = [i for i, kp in zip(self.ids, keep) if kp]
                pos, vel, ang, inside = pos[keep], vel[keep], ang[keep], inside[keep]
        n_in = int(inside.sum())
        if self.plane.net_out > self.last_exit[1]:
            self.last_exit = (t, self.plane.net_out)
        row = {"time_s": t, "mass_inside_kg": n_in * m, "grains_inside": n_in,
               "discharged_mass_kg": self.plane.net_out * m, "grains_in_flight": len(self.ids) - n_in}
        if p.feed:
            row.update({"potential_in_cum_J": self.potential_in, "grains_put_back": len(self.insertions),
                        "surface_height_m": float(pos[inside, 2].max() + p.grain_radius) if n_in else 0.0})
        contacts = self._contacts(inside, vel)        # every run measures its resolution from them
        if p.log_energy:
            row.update(self._energy_rows(pos, vel, ang, inside, contacts))
        if p.log_pressure:
            row.update(self._pressure_row(t, pos, vel, inside, n_in * m, contacts))
        if p.contact_dissipation:
            now = self._yade_dissipation()
            row.update({"dissipation_normal_damping_yade_J": now[0] - self.base_dissipation[0],
                        "dissipation_shear_damping_yade_J": now[1] - self.base_dissipation[1],
                        "dissipation_friction_yade_J": now[2] - self.base_dissipation[2]})
        frac = self.plane.net_out / self.n0           # discharged fraction (past 1 in steady flow)
        lo, hi = p.profile_window
        if p.log_orifice_profile and lo <= frac and (frac <= hi or p.feed):   # steady flow: every sample past lo
            self.profile.add(pos, vel, t)
        for ts in p.snapshot_times:
            key = f"t{ts:.4f}"
            if key not in self.snapshots and t >= ts - 0.5 * p.sample_interval:
                self.snapshots[key] = np.hstack([pos, vel]).astype(np.float32)
        if p.slice_interval > 0:
            times = self.snapshots.get("slice_times", np.zeros((0, 2)))
            if t >= len(times) * p.slice_interval - 0.5 * p.sample_interval:
                sel = np.abs(pos[:, 1]) < p.slice_half_width
                self.snapshots[f"slice_{len(times):04d}"] = np.column_stack(
                    [pos[sel, 0], pos[sel, 2], np.linalg.norm(vel[sel], axis=1)]).astype(np.float32)
                self.snapshots["slice_times"] = np.vstack([times, [t, n_in * m]])
        self._guard(t, pos, row)
        self.rows.append(row)

    def _erase(self, ids) -> None:
        """Remove the grains ``ids`` from the scene (the MPI run mode, ``yade_scripts.parallel``, on every rank)."""
        for i in ids:
            O.bodies.erase(i)

    def _step(self) -> None:
        """The steps of one sample interval (the MPI run mode steps its subdomains and merges them here)."""
        O.run(self.chunk, True)

    def _put_back(self, t, idx, pos, vel, ang, inside):
        """Steady flow: the removed grains ``idx`` go back at rest onto the surface (measure.feed).

        The body is reused: its contacts are erased, then it is moved and stopped.  Returns
        the sample's arrays with those grains where they now are (inside the system).
        """
        p, m, r = self.p, self.p.grain_mass, self.p.grain_radius
        keep = np.ones(len(pos), bool)
        keep[idx] = False
        new = feed.place(self.rng, pos[keep & inside], len(idx), radius=r,
                         inner_radius=self.geo.wall_inradius - 1.02 * r, gap=p.feed_gap,
                         ceiling=self.geo.band_edges[-1])
        pos, vel, ang, inside = pos.copy(), vel.copy(), ang.copy(), inside.copy()
        for k, xyz in zip(idx, new):
            i = self.ids[k]
            for inter in O.interactions.withBody(i):
                O.interactions.erase(inter.id1, inter.id2)
            st = O.bodies[i].state
            st.pos, st.vel, st.angVel = Vector3(*xyz), Vector3(0, 0, 0), Vector3(0, 0, 0)
            self.plane.enter(i, float(xyz[2]))
            u = m * p.gravity * float(xyz[2])
            self.potential_in += u
            self.insertions.append({"time_s": t, "grain_id": i, "mass_kg": m, "x_m": float(xyz[0]),
                                    "y_m": float(xyz[1]), "z_m": float(xyz[2]), "potential_energy_J": u})
            pos[k], vel[k], ang[k], inside[k] = xyz, 0.0, 0.0, True
        return pos, vel, ang, inside

    def _contacts(self, inside, vel=None) -> dict:
        """Contact energies (system and all) and base/wall contact counts, one pass over contacts.

        With ``vel`` (the grains' velocities, in ``self.ids`` order) the sample's contacts also
        go into the resolution ledger (``measure.resolution``).
        """
        share = {i: (1.0 if ins else 0.0) for i, ins in zip(self.ids, inside.tolist())}
        index = {i: k for k, i in enumerate(self.ids)} if vel is not None else None
        c = probes.contact_energies(share, self.geo.plane_of if self.p.log_pressure else None, index=index, vel=vel,
                                    overlap_from_force=self.OVERLAP_FROM_FORCE)
        if vel is not None:
            r = c.pop("resolution")
            m = self.p.grain_mass
            self.resolution.add_contacts(r["delta"], r["kno"], r["vn"], np.where(r["wall"], m, 0.5 * m), r["wall"])
        return c

    def _energy_rows(self, pos, vel, ang, inside, c) -> dict:
        """The energy group (the system above the plane) and the energy_all group."""
        p = self.p
        u, k_trans, k_rot = grain_energies(pos[inside], vel[inside], ang[inside], p.grain_mass, self.inertia, p.gravity)
        row = self.energy.row(u, k_trans, k_rot, c["normal"], c["shear"], c["max_overlap"],
                              self.plane.kinetic_out, 0.0,      # crossings are at z = 0: no potential leaves
                              potential_in=self.potential_in)
        u_a, kt_a, kr_a = grain_energies(pos, vel, ang, p.grain_mass, self.inertia, p.gravity)
        all_ = self.energy_all.row(u_a, kt_a, kr_a, c["normal_all"], c["shear_all"], c["max_overlap"],
                                   self.removals.kinetic_out, self.removals.potential_at_exit,
                                   potential_in=self.potential_in)
        row.update({"gravity_work_all_cum_J": all_["gravity_work_cum_J"],
                    "kinetic_removed_cum_J": all_["kinetic_out_cum_J"],
                    "dissipated_all_cum_J": all_["dissipated_cum_J"]})
        return row

    def _pressure_row(self, t, pos, vel, inside, mass_inside, contacts) -> dict:
        p, geo = self.p, self.geo
        nb = len(geo.band_edges) - 1
        side = probes.facet_forces(geo.side_ids)
        band_force = band_normal_forces(side, geo.side_normals, geo.side_band, nb)
        base_fz = downward_force(probes.facet_forces(geo.base_ids + geo.plug_ids)[:, 2])
        wall_fz = downward_force(side[:, 2])        # the grains push the wall down: it holds them up
        szz = probes.body_stresses_zz(self.ids)
        vol = 4.0 / 3.0 * math.pi * p.grain_radius ** 3
        grains_band = band_grain_stresses(pos[:, 2], szz, geo.band_edges, grain_volume=vol, silo_area=p.silo_area)
        for b, s in enumerate(band_stresses(band_force, geo.band_edges, p.silo_radius)):
            self.band_rows.append({"time_s": t, "band_z_low_m": geo.band_edges[b],
                                   "band_z_high_m": geo.band_edges[b + 1], "wall_sigma_rr_Pa": s,
                                   "grains_sigma_zz_Pa": grains_band[b]})
        z_col = mass_inside / (self.bulk_density * p.silo_area)
        bottom = bottom_sigma_zz(pos[:, 2], szz, grain_volume=vol, silo_radius=p.silo_radius, silo_area=p.silo_area,
                                 column_height=z_col, grain_diameter=p.grain_diameter)
        base_area = p.silo_area - (0.0 if geo.plug_ids else p.orifice_area)
        row = pressure_row(band_force, base_fz, bottom, column_height=z_col, silo_radius=p.silo_radius,
                           base_area=base_area, silo_area=p.silo_area, grain_diameter=p.grain_diameter)
        row.update({k: contacts[k] for k in ("base_contacts", "base_seam_doubles", "wall_contacts",
                                             "wall_seam_doubles")})
        row.update({"wall_force_z_N": wall_fz,
                    "momentum_z_inside_kg_m_per_s": float(p.grain_mass * vel[inside, 2].sum()),
                    "momentum_z_out_cum_kg_m_per_s": self.plane.momentum_z_out})
        return row

    def _dt_text(self) -> str:
        return f"dt = {O.dt:.3e} s ({O.dt / self.p.rayleigh_time:.2f} t_R)"

    def _guard_positions(self, t, pos) -> None:
        p = self.p
        half = 0.5 * p.orifice_diameter * (math.sqrt(2) if p.orifice_shape == "square" else 1.0)
        guard.check_positions(pos, t, self._dt_text(), wall_circumradius=self.geo.wall_circumradius,
                              grain_radius=p.grain_radius, orifice_halfspan=half * 1.01, column_top=self.top0,
                              grain_diameter=p.grain_diameter)

    def _guard(self, t, pos, row) -> None:
        """Stop with a clear error instead of producing silent garbage (measure.guard); the positions
        were checked at the start of the sample."""
        p = self.p
        dt = self._dt_text()
        if p.log_energy:
            self.resolution.add_energy(row["dissipated_all_cum_J"], row["gravity_work_all_cum_J"])
            guard.check_overlap(row["max_overlap_m"], t, dt, grain_diameter=p.grain_diameter,
                                max_fraction=p.max_overlap_fraction)
            guard.check_energy(row["dissipated_all_cum_J"], row["gravity_work_all_cum_J"], t, dt,
                               tolerance=p.energy_growth_tolerance,
                               stored=row["elastic_normal_J"] + row["elastic_tangential_J"])

    # -------------------------------------------------------------- run
    def run(self, progress_every: float = 10.0, checkpointer=None) -> str:
        """Open the plug and discharge to a stop criterion; return the schema's stop reason."""
        self.open_plug()
        return self.advance(progress_every, checkpointer)

    def open_plug(self) -> None:
        """Start the ledgers and balances on the settled column, open the plug, take sample 0."""
        p = self.p
        STOP["discharging"] = True         # from here a SIGTERM checkpoints at the next sample
        pos, vel, ang = probes.grain_state(self.ids)
        u0, _, _ = grain_energies(pos, vel, ang, p.grain_mass, self.inertia, p.gravity)
        self.plane = PlaneLedger(self.ids, pos[:, 2], p.grain_mass, self.inertia, p.gravity)
        self.energy, self.energy_all = EnergyBalance(u0), EnergyBalance(u0)
        if p.log_energy:
            inside = pos[:, 2] > 0.0
            first = self._energy_rows(pos, vel, ang, inside, self._contacts(inside))
            self.energy.set_reference(first)
            self.energy_all.set_reference(first)    # the same grains and contacts at the start
        self.settled_forces = {"weight_N": self.mass0 * p.gravity,
                               "settled_base_force_N": downward_force(probes.facet_forces(self.geo.base_ids + self.geo.plug_ids)[:, 2]),
                               "settled_wall_force_z_N": downward_force(probes.facet_forces(self.geo.side_ids)[:, 2])}
        self.base_dissipation = self._yade_dissipation()
        self.geo.open_plug()
        print(f"[discharge] plug open: {self.n0} grains, rho_b = {self.bulk_density:.1f} kg/m^3", flush=True)
        self.t_open, self.it_open = O.time, O.iter
        self.sample(0.0)

    def _yade_dissipation(self) -> tuple:
        """YADE's Approach-1 accumulators, continued across checkpoint reloads (O.load resets them)."""
        now = probes.contact_dissipation()
        return tuple(a + b for a, b in zip(self.dissipation_offset, now))

    def _start_timing(self) -> None:
        if self.timing:
            O.timingEnabled = True
            for e in O.engines:
                e.execTime, e.execCount = 0, 0

    def _stop_timing(self) -> None:
        """Add the engines' times since ``_start_timing`` (a reload restarts YADE's counters)."""
        if self.timing:
            times = self.engine_times or {}
            for e in O.engines:
                k = e.label or type(e).__name__
                times[k] = times.get(k, 0.0) + e.execTime * 1e-9
            self.engine_times = times

    def checkpoint(self, checkpointer, reason: str = "interval") -> None:
        """Write the scene and this run's state; carry on from what was written (see sim.checkpoint)."""
        c0 = time.time()
        self._stop_timing()
        before = probes.contact_dissipation()
        self.wall_time += c0 - self._w_segment
        self._w_segment = c0
        state, cur = checkpointer.save(self.state(), {"phase": "discharge", "reason": reason,
                                                      "samples": len(self.rows),
                                                      "discharge_time_s": O.time - self.t_open})
        self.dissipation_offset = tuple(a + b for a, b in zip(self.dissipation_offset, before))
        self.checkpoint_count += 1
        self.checkpoint_time += time.time() - c0
        self.checkpoint_bytes = checkpointer.size_bytes()
        self._start_timing()

    def advance(self, progress_every: float = 10.0, checkpointer=None) -> str:
        """Step and sample from where the run stands (the plug open) to a stop criterion or a signal."""
        p = self.p
        every = int(round(p.checkpoint_interval / p.sample_interval)) if p.checkpoint_interval > 0 else 0
        self._start_timing()
        STOP["discharging"] = True
        self._w_segment = w0 = last = time.time()
        steps0 = O.iter
        while True:
            self._step()
            t = O.time - self.t_open
            ps = time.time()
            self.sample(t)
            self.python_time += time.time() - ps
            frac = 1.0 - self.rows[-1]["grains_inside"] / self.n0
            now = time.time()
            if now - last > progress_every:
                last = now
                spent = self.wall_time + now - self._w_segment     # since the opening, resumed segments included
                eta = spent * max(0.0, min((p.stop_discharged_fraction - frac) / max(frac, 1e-9),
                                           (p.stop_time - t) / max(t, 1e-9)))
                rate = (O.iter - steps0) / max(now - w0, 1e-9)
                write_progress(self.out_dir, w0, time_s=t, iter=O.iter, discharged=frac)
                if p.feed:       # steady flow: the fraction means nothing; show the flow rate so far
                    q = self._steady_estimate()
                    t_end = min(p.stop_time, time_to_target(q, t, p.sample_interval, p.stop_relative_error))
                    eta = spent * max(0.0, (t_end - t) / max(t, 1e-9))
                    what = (f"exits {self.plane.net_out}  Q = {1e3 * q.mean:.3f} g/s +- {100 * q.relative_error:.1f} %"
                            if q is not None and q.enough else
                            f"exits {self.plane.net_out}  Q: no error before {MIN_BLOCKS} blocks of {1e3 * MIN_BLOCK_S:g} ms")
                else:
                    what = f"discharged {100 * frac:5.1f} %"
                print(f"[discharge] t = {t:.3f} s  {what}  {self.resolution.progress_text()}  "
                      f"{self.grain_steps_per_second(self.wall_time + now - self._w_segment, partial=True):.2e} grain-steps/s  "
                      f"{rate:.0f} steps/s  ETA {eta / 60:.1f} min", flush=True)
            if frac >= p.stop_discharged_fraction - 1e-12:
                reason = "discharged_fraction"
                break
            if t >= p.stop_time - 1e-12:
                reason = "stop_time"
                break
            if not self.ids:
                reason = "empty"
                break
            if p.clog_time > 0 and t - self.last_exit[0] >= p.clog_time - 1e-12:
                reason = "clogged"      # an arch: nothing crossed the orifice for clog_time
                break
            if p.stop_relative_error > 0 and len(self.rows) % 20 == 0 and self._steady_error() <= p.stop_relative_error:
                reason = "relative_error"
                break
            scheduled = bool(every) and checkpointer is not None and (len(self.rows) - 1) % every == 0
            if scheduled:
                self.checkpoint(checkpointer, reason="interval" if STOP["signal"] is None else f"signal {STOP['signal']}")
            if STOP["signal"] is not None and (scheduled or not every):
                # with a schedule the run stops at its next scheduled checkpoint, so the resumed run is the
                # same computation as an uninterrupted one; without one it checkpoints at once
                reason = "signal"
                if checkpointer is not None and not every:
                    self.checkpoint(checkpointer, reason=f"signal {STOP['signal']}")
                break
        STOP["discharging"] = False
        self.wall_time += time.time() - self._w_segment
        self.steps = O.iter - self.it_open
        self._stop_timing()
        O.timingEnabled = False
        return reason

    def _steady_estimate(self):
        """The steady Q so far (measure.steady), None before 40 samples."""
        if len(self.rows) < 40:
            return None
        return steady_flow_rate([r["time_s"] for r in self.rows], [r["discharged_mass_kg"] for r in self.rows])

    def _steady_error(self) -> float:
        """Relative standard error of the steady Q so far (inf until it can be quoted)."""
        est = self._steady_estimate()
        return est.relative_error if est is not None and est.enough else float("inf")

    # -------------------------------------------------------------- state
    #: what the DischargeRun keeps between samples; everything a resumed run needs
    STATE = ("rows", "band_rows", "snapshots", "removals", "profile", "plane", "energy", "energy_all",
             "base_dissipation", "dissipation_offset", "last_t", "settled_forces", "engine_times", "python_time",
             "wall_time", "steps", "ids", "top0", "wall_contacts_kept", "n0", "mass0", "column", "bulk_density",
             "reseat_ke", "t_open", "it_open", "geo", "checkpoint_count", "checkpoint_time", "resumes",
             "insertions", "potential_in", "rng", "last_exit", "resolution")

    def state(self) -> dict:
        return {k: getattr(self, k) for k in self.STATE}

    @classmethod
    def resume(cls, p, out_dir: str, checkpointer, cur: dict, timing: bool = False) -> "DischargeRun":
        """The run as it stood at the checkpoint ``cur`` (its scene loaded into O)."""
        self = cls.__new__(cls)
        self.p, self.out_dir, self.packing, self.timing = p, out_dir, None, timing
        self.inertia = 0.4 * p.grain_mass * p.grain_radius ** 2
        self.chunk = max(1, int(round(p.sample_interval / p.timestep)))
        for k, v in checkpointer.load(cur).items():
            setattr(self, k, v)
        self.checkpoint_bytes = checkpointer.size_bytes()
        return self

    def grain_steps_per_second(self, wall: float | None = None, partial: bool = False) -> float:
        """Grain-steps since the plug opened over the discharge's wall time (of every segment of a resumed run)."""
        wall = self.wall_time if wall is None else wall
        return sum(r["grains_inside"] + r["grains_in_flight"] for r in self.rows[1:]) * self.chunk / max(wall, 1e-9)

    # -------------------------------------------------------------- outputs
    def measured(self) -> dict:
        """The settled column's measurements for ``meta["measured"]`` (schema.MEASURED)."""
        out = {"grains": self.n0, "initial_mass_kg": self.mass0, **self.column, "column_top_m": self.top0,
               "reseat_ke_per_grain_J": self.reseat_ke, "wall_contacts_kept": int(self.wall_contacts_kept)}
        out.update(self.settled_forces)
        return out

    def write(self, status: str, meta: dict) -> None:
        p, out = self.p, self.out_dir
        write_table(out, schema.TIMESERIES, p, self.rows)
        if schema.WALL_BANDS.present(p):
            write_table(out, schema.WALL_BANDS, p, self.band_rows)
        write_table(out, schema.CROSSINGS, p, self.plane.rows if self.plane else [])
        write_table(out, schema.REMOVALS, p, (dict(zip(schema.REMOVALS.columns(), r)) for r in self.removals.rows))
        if schema.INSERTIONS.present(p):
            write_table(out, schema.INSERTIONS, p, self.insertions)
        if schema.ORIFICE_PROFILE.present(p) and self.profile.samples:
            write_table(out, schema.ORIFICE_PROFILE, p, self.profile.rows())
        rings = self.profile.sample_arrays() if schema.ORIFICE_PROFILE.present(p) else {}
        if self.snapshots or rings:
            arrays = dict(self.snapshots, **rings, columns=np.array(schema.SNAPSHOT_COLUMNS),
                          slice_columns=np.array(schema.SLICE_COLUMNS))
            atomic_write_bytes(os.path.join(out, schema.SNAPSHOTS), npz_bytes(arrays))
        res = self.resolution.summary()
        res["flags"] = resolution_flags(res)
        meta.update({"status": status, "measured": self.measured(), "resolution": res,
                     "flagged": bool(res["flags"]), "end_time": sidecar.iso_now()})
        write_meta(out, meta)


# ---------------------------------------------------------------------------- one run
def _read_json(path: str) -> dict:
    try:
        with open(path) as fh:
            out = json.load(fh)
        return out if isinstance(out, dict) else {}
    except (OSError, ValueError):
        return {}


def checkpointer_for(p, out_dir: str) -> Checkpointer:
    return Checkpointer(os.path.join(out_dir, schema.CHECKPOINT_DIR), make_key(p.to_dict()))


def run_from_params(p, options: dict, run_class=None) -> tuple[str, dict]:
    """Fill (or reuse the cached packing), discharge and write ``<results_dir>/<p.name>``.

    A run folder that holds a checkpoint and is not complete resumes from it (``resume=0``
    discards the checkpoint instead); a complete run is run again beside it (``rerun_beside``); a
    folder of another run is refused (``identity.IdentityMismatch``).  ``run_class``
    (default ``DischargeRun``) is the discharge's class: the MPI run mode passes its own.
    """
    run_class = run_class or DischargeRun
    out_dir = os.path.join(options["results_dir"], p.name)
    old_meta = identity.check_folder(out_dir, p, sidecar.engine()) or {}    # another run's folder: refused
    if old_meta.get("status") == schema.COMPLETE:
        return rerun_beside(p, options, out_dir, run_class)
    os.makedirs(out_dir, exist_ok=True)
    ck = checkpointer_for(p, out_dir)
    cur = ck.current()
    if cur is not None and str(options.get("resume", "1")) == "0":
        ck.remove()
        cur = None
    if cur is not None:
        ck.check(cur)                    # refuses a checkpoint of another scene definition
    meta = sidecar.initial_meta(p)
    w0 = time.time()
    timing = str(options.get("timing", "0")).lower() in ("1", "true", "yes")
    run = None
    status = schema.FAILED
    STOP["signal"] = None
    try:
        if cur is not None:
            progress = _read_json(os.path.join(out_dir, schema.PROGRESS))
            write_progress(out_dir, time.time(), time_s=cur["discharge_time_s"], iter=cur["iter"], resumed=True)
            for k in ("start_time", "packing_file", "packing_reused", "fill_wall_time_s", "grains",
                      "first_stretch_threads"):
                if k in old_meta:
                    meta[k] = old_meta[k]
            run = run_class.resume(p, out_dir, ck, cur, timing=timing)
            lost = wall_time_lost(progress, cur["wall_clock"], old_meta.get("resumes") or [], len(run.resumes))
            # each stretch's threads and where it starts on the discharge's wall clock (the checkpoint's, which
            # the run reloaded): the cost of a row resumed across thread counts is their sum of threads x wall
            run.resumes.append({"time": sidecar.iso_now(), "checkpoint": cur["dir"],
                                "discharge_time_s": cur["discharge_time_s"],
                                "wall_time_lost_s": lost, "commit": meta["git"].get("commit"),
                                "threads": meta["threads"], "wall_time_at_resume_s": run.wall_time})
            print(f"[resume] from {cur['dir']} (discharge t = {cur['discharge_time_s']:.4f} s, written {cur['written']}; about "
                  f"{lost:.0f} s of wall time since it was lost)", flush=True)
            # the wall time of the processes before (a kill leaves only this meta to carry it on)
            write_meta(out_dir, dict(meta, resumes=run.resumes, wall_time_s=old_meta.get("wall_time_s", 0.0)))
            reason = run.advance(checkpointer=ck)
        else:
            meta["first_stretch_threads"] = meta["threads"]
            write_meta(out_dir, meta)
            packing, cached = load_or_build_packing(p, options["cache_dir"])
            meta.update({"packing_file": os.path.relpath(packing, sidecar.REPO_ROOT), "packing_reused": cached,
                         "fill_wall_time_s": time.time() - w0})
            run = run_class(p, out_dir, packing, timing=timing)
            meta["grains"] = run.n0
            write_meta(out_dir, meta)            # the packing and the fill's wall time survive a kill
            reason = run.run(checkpointer=ck)
        meta.update({"stop_reason": reason, "steps": run.steps, "discharge_wall_time_s": run.wall_time,
                     "python_sampling_time_s": run.python_time, "engine_times_s": run.engine_times,
                     "grain_steps_per_s": run.grain_steps_per_second(), "resumes": run.resumes,
                     "checkpoints": {"written": run.checkpoint_count, "wall_time_s": run.checkpoint_time,
                                     "bytes": run.checkpoint_bytes}})
        status = schema.COMPLETE if reason in schema.STOP_REASONS else schema.INTERRUPTED
        if status == schema.INTERRUPTED:
            meta["error"] = f"interrupted by signal {STOP['signal']}; resume by running the same command again"
    except KeyboardInterrupt:
        status = schema.INTERRUPTED
        meta["error"] = "interrupted by a signal"
        raise
    except SimulationUnstable as exc:
        status = schema.UNSTABLE
        meta["error"] = str(exc)
        raise
    except Exception as exc:
        meta["error"] = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        meta["wall_time_s"] = time.time() - w0 + old_meta.get("wall_time_s", 0.0) * (cur is not None)
        if run is not None:
            run.write(status, meta)
        else:
            meta.update({"status": status, "end_time": sidecar.iso_now()})
            write_meta(out_dir, meta)
        if status == schema.COMPLETE:
            ck.remove()
    return out_dir, meta


#: where a complete run is run again: ``<results_dir>/RERUN_DIR/<name>``, compared, then removed or kept
RERUN_DIR = ".rerun"


def rerun_beside(p, options: dict, done: str, run_class) -> tuple[str, dict]:
    """Run ``p`` again beside its complete folder ``done``, never over it; compare the two.

    The run goes to ``<results_dir>/.rerun/<name>`` (resumable there like any run).  When every
    file it writes equals the complete folder's, byte for byte (``meta.json`` less
    ``identity.VOLATILE_META_KEYS``), the copy is removed and ``done`` is left as it was;
    otherwise the copy is kept and the files that differ are named."""
    scratch = os.path.join(options["results_dir"], RERUN_DIR)
    copy = os.path.join(scratch, p.name)
    if (_read_json(os.path.join(copy, schema.META)).get("status")) == schema.COMPLETE:
        shutil.rmtree(copy)            # a copy kept from an earlier rerun that differed: this rerun replaces it
    print(f"[run] {done} holds this run, complete: running it again in {scratch}, then comparing "
          "(the complete folder is never written over)", flush=True)
    again, meta = run_from_params(p, dict(options, results_dir=scratch), run_class)
    if meta.get("status") != schema.COMPLETE:
        return again, meta
    differ = differing_files(done, again)
    if differ:
        print(f"[run] the rerun differs from {done} in {', '.join(differ)}: it is kept in {again}", flush=True)
        return again, meta
    print(f"[run] reproduced {done} byte for byte (every file; meta.json less its times, host and "
          "provenance): the rerun is removed", flush=True)
    shutil.rmtree(again)
    os.utime(os.path.join(done, schema.META))      # the latest run is this one (its content is unchanged)
    return done, meta


def stable_meta(meta: dict) -> dict:
    return {k: v for k, v in meta.items() if k not in identity.VOLATILE_META_KEYS}


def differing_files(a: str, b: str) -> list:
    """The files of run folders ``a`` and ``b`` that are not the same (``progress.json`` and the
    checkpoint folder aside; ``meta.json`` compared less its volatile keys)."""
    skip = {schema.PROGRESS, schema.CHECKPOINT_DIR, "vtk"}
    names = sorted((set(os.listdir(a)) | set(os.listdir(b))) - skip)
    out = []
    for name in names:
        fa, fb = os.path.join(a, name), os.path.join(b, name)
        if not (os.path.isfile(fa) and os.path.isfile(fb)):
            out.append(name)
        elif name == schema.META:
            if stable_meta(_read_json(fa)) != stable_meta(_read_json(fb)):
                out.append(name)
        else:
            with open(fa, "rb") as x, open(fb, "rb") as y:
                if x.read() != y.read():
                    out.append(name)
    return out


def print_result(meta: dict, out_dir: str) -> None:
    """The run's own end line: what it measured and how long it took (fits come from analysis)."""
    s = meta["measured"]
    print(f"[result] {meta['status']}: {s['grains']} grains, rho_b = {s['bulk_density_kg_per_m3']:.1f} kg/m^3, "
          f"stop: {meta.get('stop_reason')}; discharge wall time {meta.get('discharge_wall_time_s', float('nan')):.0f} s "
          f"({meta.get('grain_steps_per_s', float('nan')):.2e} grain-steps/s) -> {os.path.relpath(out_dir)}",
          file=sys.stdout, flush=True)
    for why in meta.get("resolution", {}).get("flags", []):
        print(f"[result] FLAGGED (complete, but outside the accurate range): {why}", file=sys.stdout, flush=True)
