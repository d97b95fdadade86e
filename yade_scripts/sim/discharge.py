"""The discharge: open the plug, step, sample, write the run folder (YADE's Python).

``DischargeRun`` steps the scene and, every sample interval, keeps the ledgers of the flow
(crossings of the orifice plane, removals, put-backs) and asks the recorders
(``sim.recorders``) for one row of the time series; the loop (``advance``) checks the stop
rules of ``sim.loop`` and the checkpoint schedule.  A run mode (``parallel.mpi_run``,
``parallel.reference``) changes the hooks ``_step``, ``_erase``, ``_put_back``,
``checkpoint_due`` and ``loop_ended``, never the loop.  It fits nothing: every fitted number
(plateau Q, rho_o/rho_b, ...) is computed by the ``analysis`` package from the files.
"""
from __future__ import annotations

import math
import os
import time

import numpy as np
from yade.minieigenHP import Vector3
from yade.wrapper import Omega, VTKRecorder

from ..contract import ParameterError, schema
from ..contract.runfiles import atomic_write_bytes, npz_bytes, write_meta, write_progress, write_table
from ..measure import feed, guard
from ..measure.column import bulk_density, core_packing_fraction, free_surface_height, packing_fraction_profile
from ..measure.crossings import PlaneLedger
from ..measure.energy import EnergyBalance, grain_energies
from ..measure.guard import SimulationUnstable
from ..measure.pressure import downward_force
from ..measure.profile import OrificeProfile
from ..measure.removals import RemovalLedger, leaving
from ..measure.resolution import ResolutionLedger, flags as resolution_flags
from ..measure.steady import steady_flow_rate
from . import probes, recorders, scene, sidecar
from .loop import Interrupt, progress_line, stop_reason
from .packing import packing_note, settle
from .recorders import EnergyRecorder, Sample

O = Omega()
#: the re-seat's kinetic-energy target under a surcharge, in settle_kinetic_energy (the lid's load sets a
#: column ringing that the static balances would read)
LID_SETTLE_FACTOR = 0.1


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
        self.recorders = recorders.active(p)
        self.interrupt = Interrupt()                      # the run script's signal handler sets it
        # the scene and the settled column
        self.geo = scene.SiloGeometry(p)
        self.ids: list[int] = []
        self.top0 = 0.0
        self.wall_contacts_kept = False
        self._build_scene()
        try:          # at the discharge's step: a step past the stable range shows here first
            # under a surcharge the column settles under P As: to a tenth of the kinetic energy, so that the lid
            # and the base hold the load as at rest (the static balances of the regression tier, 0.5 %)
            target = p.settle_kinetic_energy * (LID_SETTLE_FACTOR if p.surcharge else 1.0)
            self.reseat_ke = settle(p, self.ids, p.settle_damping, p.settle_max_time, "re-seat on base", progress=False,
                                    target=target)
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
        self.lid_start = None                             # the lid when the plug opens: height, kinetic energy
        self.surcharge_statics: dict = {}                 # the settled lid's force balance (meta["surcharge"])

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
        if p.surcharge:                # the lid on the free surface: the re-seat settles the column under P
            geo.add_lid(wall_mat, self.top0)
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
        """Record crossings and removals, then one row of every time series from the recorders
        (``sim.recorders``), then run the guard."""
        p = self.p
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
        if self.plane.net_out > self.last_exit[1]:
            self.last_exit = (t, self.plane.net_out)
        s = Sample(t, self.ids, pos, vel, ang, inside, self._contacts(inside, vel), probes)   # every run: its resolution
        row = {}
        for rec in self.recorders:
            row.update(rec.record(self, s))
        if not self.rows:
            schema.TIMESERIES.check_row(row, p)      # a recorder that misses its columns fails at sample 0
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
        keep = np.ones(len(pos), bool)
        keep[idx] = False
        new = feed.place(self.rng, pos[keep & inside], len(idx), **self._feed_room())
        pos, vel, ang, inside = pos.copy(), vel.copy(), ang.copy(), inside.copy()
        for k, xyz in zip(idx, new):
            self._reinsert(t, self.ids[k], xyz)
            pos[k], vel[k], ang[k], inside[k] = xyz, 0.0, 0.0, True
        return pos, vel, ang, inside

    def _feed_room(self) -> dict:
        """Where ``feed.place`` may put a grain back: inside the wall, under its top."""
        r = self.p.grain_radius
        return {"radius": r, "inner_radius": self.geo.wall_inradius - 1.02 * r, "gap": self.p.feed_gap,
                "ceiling": self.geo.band_edges[-1]}

    def _reinsert(self, t, i: int, xyz) -> None:
        """Grain ``i`` put back at ``xyz``: moved there, in the system again, its potential energy brought in."""
        p, m = self.p, self.p.grain_mass
        self._move_grain(i, xyz)
        self.plane.enter(i, float(xyz[2]))
        u = m * p.gravity * float(xyz[2])
        self.potential_in += u
        self.insertions.append({"time_s": t, "grain_id": i, "mass_kg": m, "x_m": float(xyz[0]),
                                "y_m": float(xyz[1]), "z_m": float(xyz[2]), "potential_energy_J": u})

    def _move_grain(self, i: int, xyz) -> None:
        """Steady flow: grain ``i`` put back at rest at ``xyz``, its contacts erased first."""
        for inter in O.interactions.withBody(i):
            O.interactions.erase(inter.id1, inter.id2)
        st = O.bodies[i].state
        st.pos, st.vel, st.angVel = Vector3(*xyz), Vector3(0, 0, 0), Vector3(0, 0, 0)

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

    def _dt_text(self) -> str:
        return f"dt = {O.dt:.3e} s ({O.dt / self.p.rayleigh_time:.2f} t_R)"

    def _guard_positions(self, t, pos) -> None:
        p = self.p
        guard.check_positions(pos, t, self._dt_text(), wall_circumradius=self.geo.wall_circumradius,
                              grain_radius=p.grain_radius, orifice_halfspan=self._guard_halfspan(), column_top=self.top0,
                              grain_diameter=p.grain_diameter)

    def _guard_halfspan(self) -> float:
        """The guard's orifice: half its widest span, and 1 %."""
        p = self.p
        return 0.5 * p.orifice_diameter * (math.sqrt(2) if p.orifice_shape == "square" else 1.0) * 1.01

    def _guard(self, t, pos, row) -> None:
        """Stop with a clear error instead of producing silent garbage (measure.guard); the positions
        were checked at the start of the sample."""
        p = self.p
        dt = self._dt_text()
        if p.log_energy:
            work = row["gravity_work_all_cum_J"]            # the work done on the grains: W_g, and the lid's
            if "lid_work_cum_J" in row:
                work = work + row["lid_work_cum_J"]
            self.resolution.add_energy(row["dissipated_all_cum_J"], work)
            guard.check_overlap(row["max_overlap_m"], t, dt, grain_diameter=p.grain_diameter,
                                max_fraction=p.max_overlap_fraction)
            guard.check_energy(row["dissipated_all_cum_J"], work, t, dt,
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
        pos, vel, ang = probes.grain_state(self.ids)
        u0, _, _ = grain_energies(pos, vel, ang, p.grain_mass, self.inertia, p.gravity)
        if self.geo.lid_id is not None:         # the lid's start: its work and kinetic energy count from here
            z, vz, f_grains = probes.lid_state(self.geo.lid_id, self.geo.lid_load())
            self.lid_start = (z, 0.5 * p.lid_mass * vz * vz)
            self.surcharge_statics = {"pressure_Pa": p.surcharge_pressure, "load_N": p.surcharge_force,
                                      "lid_mass_kg": p.lid_mass, "settled_lid_grain_force_N": f_grains,
                                      "lid_height_at_open_m": z}
        self.plane = PlaneLedger(self.ids, pos[:, 2], p.grain_mass, self.inertia, p.gravity)
        self.energy, self.energy_all = EnergyBalance(u0), EnergyBalance(u0)
        if p.log_energy:
            inside = pos[:, 2] > 0.0
            first = EnergyRecorder().record(self, Sample(0.0, self.ids, pos, vel, ang, inside, self._contacts(inside), probes))
            self.energy.set_reference(first)
            self.energy_all.set_reference(first)    # the same grains and contacts at the start
        self.settled_forces = {"weight_N": self.mass0 * p.gravity,
                               "settled_base_force_N": downward_force(probes.facet_forces(self.geo.base_ids + self.geo.plug_ids)[:, 2]),
                               "settled_wall_force_z_N": downward_force(probes.facet_forces(self.geo.side_ids)[:, 2])}
        self.base_dissipation = self.yade_dissipation()
        self.geo.open_plug()
        print(f"[discharge] plug open: {self.n0} grains, rho_b = {self.bulk_density:.1f} kg/m^3", flush=True)
        self.t_open, self.it_open = O.time, O.iter
        self.sample(0.0)

    def lid_row(self, probe) -> dict:
        """The lid's columns now (``schema`` group ``lid``): height, velocity, the grains' force on it, the
        load's work since the plug opened, its kinetic energy."""
        p = self.p
        z, vz, f_grains = probe.lid_state(self.geo.lid_id, self.geo.lid_load())
        return {"lid_height_m": z, "lid_velocity_z_m_per_s": vz, "lid_grain_force_N": f_grains,
                "lid_work_cum_J": p.surcharge_force * (self.lid_start[0] - z),
                "lid_kinetic_J": 0.5 * p.lid_mass * vz * vz}

    def lid_input(self, probe) -> float:
        """What the lid gave the grains since the plug opened: the load's work less the lid's kinetic energy
        gained [J]; 0.0 without a lid (the balances as they were, bit for bit)."""
        if self.lid_start is None:
            return 0.0
        r = self.lid_row(probe)
        return r["lid_work_cum_J"] - (r["lid_kinetic_J"] - self.lid_start[1])

    def yade_dissipation(self) -> tuple:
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
                                                      "discharge_time_s": O.time - self.t_open,
                                                      **self.checkpoint_info()})
        self.dissipation_offset = tuple(a + b for a, b in zip(self.dissipation_offset, before))
        self.geo.apply_lid_load()                 # O.load does not keep permanent forces
        self.checkpoint_count += 1
        self.checkpoint_time += time.time() - c0
        self.checkpoint_bytes = checkpointer.size_bytes()
        self._start_timing()

    #: the run mode a checkpoint records, and the one ``resume`` accepts (``yade_scripts.parallel``: "mpi")
    MODE = "serial"
    #: the run mode's own code, digested into its checkpoints' key beside the scene's (``checkpoint.CODE``)
    CODE = ()

    def checkpoint_info(self) -> dict:
        """What a checkpoint's pointer records of the run mode (an MPI run adds its ranks)."""
        return {"mode": self.MODE}

    def advance(self, progress_every: float = 10.0, checkpointer=None) -> str:
        """Step and sample from where the run stands (the plug open) to a stop rule or a signal.

        The loop is the library's; a run mode changes its hooks: ``_step`` (one sample interval),
        ``sample``, ``report_progress``, ``checkpoint_due`` and ``loop_ended``."""
        self._start_timing()
        self._w_segment = self._w_stretch = self._last_progress = time.time()
        self._steps_stretch = O.iter
        try:
            while True:
                self._step()
                t = O.time - self.t_open
                ps = time.time()
                self.sample(t)
                self.python_time += time.time() - ps
                frac = 1.0 - self.rows[-1]["grains_inside"] / self.n0
                if time.time() - self._last_progress > progress_every:
                    self.report_progress(t, frac)
                reason = stop_reason(self, t, frac)
                if reason is None and self.checkpoint_due(checkpointer):
                    reason = "signal"
                if reason is not None:
                    return reason
        finally:
            self.loop_ended()

    def report_progress(self, t: float, frac: float) -> None:
        """The progress line and ``progress.json`` (every ``progress_every`` seconds of wall time)."""
        now = self._last_progress = time.time()
        write_progress(self.out_dir, self._w_stretch, time_s=t, iter=O.iter, discharged=frac)
        print(progress_line(self, t, frac, now), flush=True)

    def checkpoint_due(self, checkpointer) -> bool:
        """The checkpoint schedule (every ``checkpoint_interval`` of discharge time) and the stop signal:
        True when the run stops on a signal.  With a schedule the run stops at its next scheduled
        checkpoint, so the resumed run is the same computation as an uninterrupted one; without one it
        checkpoints at once."""
        p, sig = self.p, self.interrupt.signum
        every = int(round(p.checkpoint_interval / p.sample_interval)) if p.checkpoint_interval > 0 else 0
        scheduled = bool(every) and checkpointer is not None and (len(self.rows) - 1) % every == 0
        if scheduled:
            self.checkpoint(checkpointer, reason="interval" if sig is None else f"signal {sig}")
        if sig is not None and (scheduled or not every):
            if checkpointer is not None and not every:
                self.checkpoint(checkpointer, reason=f"signal {sig}")
            return True
        return False

    def loop_ended(self) -> None:
        """The stretch's wall time, steps and engine times (also when the loop ended on an error)."""
        self.wall_time += time.time() - self._w_segment
        self.steps = O.iter - self.it_open
        self._stop_timing()
        O.timingEnabled = False

    def sim_iter(self) -> int:
        return O.iter

    def steady_estimate(self):
        """The steady Q so far (measure.steady), None before 40 samples."""
        if len(self.rows) < 40:
            return None
        return steady_flow_rate([r["time_s"] for r in self.rows], [r["discharged_mass_kg"] for r in self.rows])

    def steady_error(self) -> float:
        """Relative standard error of the steady Q so far (inf until it can be quoted)."""
        est = self.steady_estimate()
        return est.relative_error if est is not None and est.enough else float("inf")

    # -------------------------------------------------------------- state
    #: what the DischargeRun keeps between samples; everything a resumed run needs
    STATE = ("rows", "band_rows", "snapshots", "removals", "profile", "plane", "energy", "energy_all",
             "base_dissipation", "dissipation_offset", "last_t", "settled_forces", "engine_times", "python_time",
             "wall_time", "steps", "ids", "top0", "wall_contacts_kept", "n0", "mass0", "column", "bulk_density",
             "reseat_ke", "t_open", "it_open", "geo", "checkpoint_count", "checkpoint_time", "resumes",
             "insertions", "potential_in", "rng", "last_exit", "resolution", "lid_start", "surcharge_statics")

    def state(self) -> dict:
        return {k: getattr(self, k) for k in self.STATE}

    @classmethod
    def check_mode(cls, cur: dict, out_dir: str) -> None:
        """Refuses the checkpoint ``cur`` of another run mode (serial or MPI), naming both."""
        mode = cur.get("mode", "serial")
        if mode != cls.MODE:
            name = {"mpi": "an MPI run (mpi=1 under mpiexec)", "serial": "a serial run (one process, without mpi=1)"}
            raise ParameterError(f"{out_dir} holds a checkpoint of {name.get(mode, mode)} and this is "
                                 f"{name.get(cls.MODE, cls.MODE)}: resume it as it was run, or pass resume=0 to start "
                                 "afresh")

    @classmethod
    def resume(cls, p, out_dir: str, checkpointer, cur: dict, timing: bool = False) -> "DischargeRun":
        """The run as it stood at the checkpoint ``cur`` (its scene loaded into O)."""
        cls.check_mode(cur, out_dir)
        self = cls.__new__(cls)
        self.p, self.out_dir, self.packing, self.timing = p, out_dir, None, timing
        self.inertia = 0.4 * p.grain_mass * p.grain_radius ** 2
        self.chunk = max(1, int(round(p.sample_interval / p.timestep)))
        self.recorders = recorders.active(p)
        self.interrupt = Interrupt()
        for k, v in checkpointer.load(cur).items():
            setattr(self, k, v)
        self.geo.apply_lid_load()                 # O.load does not keep permanent forces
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
        if self.surcharge_statics:
            meta["surcharge"] = dict(self.surcharge_statics)
        write_meta(out, meta)
