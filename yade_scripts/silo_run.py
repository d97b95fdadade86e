"""Fill, settle and discharge a flat-bottom silo; write its time series to results/.

Run headless by YADE::

    yade -n -j 2 -x yade_scripts/silo_run.py [name=value ...] [results_dir=results/runs]

``name=value`` sets any field of ``SiloParams`` (SI units, e.g. ``orifice_diameter=6e-3``).
Under ``yade-batch`` the same script reads its row through YADE's table idiom
(``readParamsFromTable``), so a single run and a study row share one parameter object.

What a run writes, in ``<results_dir>/<run name>/`` (every file written atomically):

* ``meta.json``       every parameter, YADE version/features, git commit, threads, time
                      step, times, grain count, summary numbers and ``status``; the status is
                      ``complete`` only when the discharge reached its stop criterion.
* ``timeseries.csv``  one row per ``sample_interval`` of simulated time (columns with units).
* ``wall_bands.csv``  wall normal stress per ring of side facets, per sample.
* ``exits.csv``       one row per discharged grain: time, mass, kinetic energies, height.
* ``orifice_profile.csv``  v_z(r) and packing fraction(r) at the orifice plane.
* ``snapshots.npz``   grain positions and velocities at ``snapshot_times``.

The settled packing is cached in ``<results_dir>/../cache/packing-<key>.yade.gz``; the key
(``SiloParams.packing_key``) holds everything that defines it, so runs that differ in
orifice, duration, time step or logging reuse it.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import signal
import socket
import subprocess
import sys
import time
import warnings

import numpy as np

_HERE = os.path.dirname(os.path.abspath(sys.argv[0] if sys.argv and sys.argv[0].endswith(".py") else __file__))
if not os.path.isfile(os.path.join(_HERE, "silo_params.py")):      # yade-batch may run a copy
    _HERE = os.environ.get("SILO_DEM_SCRIPTS", _HERE)
sys.path.insert(0, _HERE)

from silo_params import ParameterError, SiloParams  # noqa: E402

import yade  # noqa: E402
from yade import utils  # noqa: E402
from yade.wrapper import Omega, VTKRecorder  # noqa: E402

import silo_guard as guard  # noqa: E402
import silo_scene as scene  # noqa: E402
from silo_guard import SimulationUnstable  # noqa: E402

O = Omega()
REPO_ROOT = os.path.dirname(_HERE)
SCHEMA_VERSION = 1


# ---------------------------------------------------------------------------- I/O helpers
def atomic_write_text(path: str, text: str) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def write_csv(path: str, header: list[str], rows) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([f"{v:.9g}" if isinstance(v, float) else v for v in r])
    atomic_write_text(path, buf.getvalue())


def git_state() -> dict:
    def run(*args):
        return subprocess.run(["git", "-C", REPO_ROOT, *args], capture_output=True, text=True, timeout=10)
    try:
        head = run("rev-parse", "HEAD")
        dirty = run("status", "--porcelain", "--untracked-files=no")
        if head.returncode != 0:
            return {"commit": None, "dirty": None}
        return {"commit": head.stdout.strip(), "dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def iso_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


# ---------------------------------------------------------------------------- parameters
def params_from_command_line(argv: list[str]) -> tuple[SiloParams, dict]:
    """``name=value`` words -> SiloParams; table rows (yade-batch) override defaults too.

    Returns the parameters and the run options that are not physics
    (``results_dir``, ``cache_dir``, ``timing=1`` for YADE's per-engine timing,
    ``fill_only=1`` to build the cached packing and stop).
    """
    options = {"results_dir": os.path.join(REPO_ROOT, "results", "runs"), "cache_dir": None, "timing": "0",
               "fill_only": "0"}
    values: dict = {}
    for word in argv:
        if "=" not in word:
            raise ParameterError(f"argument {word!r} is not of the form name=value")
        key, raw = word.split("=", 1)
        if key in options:
            options[key] = raw
            continue
        try:
            values[key] = json.loads(raw)
        except json.JSONDecodeError:
            values[key] = raw
    if os.environ.get("YADE_BATCH") or os.environ.get("PARAM_TABLE"):   # a yade-batch job (table:line)
        from yade.utils import readParamsFromTable
        defaults = {k: v for k, v in SiloParams().to_dict().items()}
        defaults.update(values)
        defaults.update({k: (v if v is not None else "") for k, v in options.items()})
        readParamsFromTable(noTableOk=True, **{k: (json.dumps(v) if isinstance(v, (list, tuple)) else v)
                                               for k, v in defaults.items()})
        from yade.params import table      # created by readParamsFromTable
        values = {}
        for k in SiloParams().to_dict():
            v = getattr(table, k)
            if isinstance(v, str) and v.startswith("["):
                v = json.loads(v)
            values[k] = v
        for k in options:
            if getattr(table, k, ""):
                options[k] = getattr(table, k)
    params = SiloParams.from_dict(values)
    if options["cache_dir"] is None:
        options["cache_dir"] = os.path.join(os.path.dirname(os.path.abspath(options["results_dir"])), "cache")
    return params, options


# ---------------------------------------------------------------------------- sums over grains
def grain_ids():
    return [b.id for b in O.bodies if isinstance(b.shape, yade.wrapper.Sphere)]


def kinetic_energy_per_grain(ids) -> float:
    return utils.kineticEnergy() / max(1, len(ids))


def column_state(p, ids):
    """Positions and velocities of the grains as arrays (one pass in Python)."""
    n = len(ids)
    pos = np.empty((n, 3)); vel = np.empty((n, 3)); ang = np.empty((n, 3))
    for k, i in enumerate(ids):
        s = O.bodies[i].state
        pos[k] = s.pos; vel[k] = s.vel; ang[k] = s.angVel
    return pos, vel, ang


# ---------------------------------------------------------------------------- fill and settle
def settle(p, ids, damping: float, max_time: float, label: str, progress=True) -> float:
    """Run until the kinetic energy per grain is below ``settle_kinetic_energy``."""
    O.engines[3].damping = damping  # NewtonIntegrator, see silo_scene.make_engines
    chunk = max(50, int(round(0.005 / O.dt)))
    t0, w0 = O.time, time.time()
    while True:
        O.run(chunk, True)
        ke = kinetic_energy_per_grain(ids)
        if progress:
            print(f"[settle:{label}] t = {O.time - t0:.3f} s  KE/grain = {ke:.2e} J  "
                  f"(target {p.settle_kinetic_energy:.1e})  wall {time.time() - w0:.0f} s", flush=True)
        if ke < p.settle_kinetic_energy and O.time - t0 > 0.01:
            return ke
        if O.time - t0 > max_time:
            raise RuntimeError(f"settling ({label}) did not reach KE/grain < {p.settle_kinetic_energy:g} J within "
                               f"settle_max_time = {max_time:g} s (KE/grain = {ke:.3e} J)")


def build_packing(p, path: str) -> dict:
    """Pour a random cloud on a flat floor, settle, cut the column at fill_height, settle again."""
    O.reset()
    O.dt = p.settle_timestep_fraction * p.rayleigh_time
    grain_mat, wall_mat = scene.make_materials(p)
    geo = scene.SiloGeometry(p)
    geo.add_floor(wall_mat)
    r = p.grain_radius
    v_grain = math.pi / 6 * p.grain_diameter ** 3
    n_needed = 0.60 * p.silo_area * p.fill_height / v_grain
    n_pour = int(math.ceil(p.fill_overshoot * n_needed))
    cloud_fraction = 0.25                                 # loose, so placement is easy
    r_in = geo.wall_inradius - r * 1.02
    cloud_height = n_pour * v_grain / (cloud_fraction * math.pi * r_in ** 2)
    geo.add_side_wall(cloud_height + 4 * p.grain_diameter, wall_mat)
    from yade import pack
    sp = pack.SpherePack()
    n_box = int(n_pour * 4 / math.pi * 1.05) + 10
    sp.makeCloud((-r_in, -r_in, 1.05 * r), (r_in, r_in, 1.05 * r + cloud_height), rMean=r, rRelFuzz=0,
                 num=n_box, seed=p.fill_seed)
    placed = 0
    for centre, rad in sp:
        if centre[0] ** 2 + centre[1] ** 2 <= r_in ** 2 and placed < n_pour:
            scene.add_grain(p, centre, grain_mat)
            placed += 1
    O.engines = scene.make_engines(p, grain_mat, wall_mat, damping=p.settle_damping, floor=True)
    ids = grain_ids()
    print(f"[fill] poured {len(ids)} grains (cloud {cloud_height * 1e3:.1f} mm tall), target "
          f"column {p.fill_height * 1e3:.1f} mm", flush=True)
    settle(p, ids, p.settle_damping, p.settle_max_time, "pour")
    # cut the column flat at fill_height (centres above z0 - r go)
    cut = [i for i in ids if O.bodies[i].state.pos[2] > p.fill_height - r]
    for i in cut:
        O.bodies.erase(i)
    ids = grain_ids()
    top = max(O.bodies[i].state.pos[2] for i in ids) + r
    if top < p.fill_height - 2 * p.grain_diameter:
        raise RuntimeError(f"the poured grains settled to {top * 1e3:.2f} mm, below fill_height = "
                           f"{p.fill_height * 1e3:.2f} mm: raise fill_overshoot (now {p.fill_overshoot})")
    settle(p, ids, p.settle_damping, p.settle_max_time, "after cut")
    pos, _, _ = column_state(p, ids)
    leak = int(np.sum(pos[:, 2] < -0.1 * r))
    if leak:
        raise RuntimeError(f"{leak} grains are below the floor after settling: the container leaks")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + f".tmp-{os.getpid()}.yade.gz"
    O.save(tmp)
    os.replace(tmp, path)
    info = {"packing_key": p.packing_key(), "grains": len(ids), "poured": placed,
            "settled_time_s": O.time, "parameters": {k: getattr(p, k) for k in p.PACKING_FIELDS}}
    atomic_write_text(path.replace(".yade.gz", ".json"), json.dumps(info, indent=1))
    return info


def packing_path(p, cache_dir: str) -> str:
    return os.path.join(cache_dir, f"packing-{p.packing_key()}.yade.gz")


def load_or_build_packing(p, cache_dir: str) -> tuple[str, bool]:
    path = packing_path(p, cache_dir)
    if os.path.exists(path) and os.path.exists(path.replace(".yade.gz", ".json")):
        return path, True
    print(f"[fill] no cached packing {os.path.basename(path)}: filling and settling", flush=True)
    build_packing(p, path)
    return path, False


# ---------------------------------------------------------------------------- the discharge
class DischargeRun:
    """Holds the scene of one discharge and the records it produces."""

    def __init__(self, p: SiloParams, out_dir: str, packing: str, timing: bool = False):
        self.p, self.out_dir, self.packing, self.timing = p, out_dir, packing, timing
        self.engine_times = None
        self.rows: list[list] = []
        self.band_rows: list[list] = []
        self.exits: list[list] = []
        self.snapshots: dict[str, np.ndarray] = {}
        self.profile_sum_v = None
        self.profile_count = None
        self.profile_samples = 0
        self.kinetic_out = 0.0          # kinetic energy carried out by removed grains [J]
        self.potential_at_exit = 0.0    # their potential energy where they were removed [J]

    # -------------------------------------------------------------- scene
    def prepare(self) -> None:
        p = self.p
        O.load(self.packing)
        O.dt = p.timestep
        self.grain_mat, self.wall_mat = 0, 1   # order of silo_scene.make_materials
        # rebuild the walls: the floor becomes the holed base plus its plug, side rings as asked
        for b in list(O.bodies):
            if not isinstance(b.shape, yade.wrapper.Sphere):
                O.bodies.erase(b.id)
        self.geo = geo = scene.SiloGeometry(p)
        self.ids = grain_ids()
        pos, _, _ = column_state(p, self.ids)
        self.top0 = float(pos[:, 2].max() + p.grain_radius)
        geo.add_side_wall(self.top0 + 2 * p.grain_diameter, self.wall_mat)
        geo.add_base_and_plug(self.wall_mat)
        extra = []
        if p.vtk_interval > 0:
            vtk_dir = os.path.join(self.out_dir, "vtk")
            os.makedirs(vtk_dir, exist_ok=True)
            extra.append(VTKRecorder(fileName=os.path.join(vtk_dir, "silo-"), recorders=["spheres", "velocity", "facets"],
                                     iterPeriod=max(1, int(round(p.vtk_interval / p.timestep)))))
        O.engines = scene.make_engines(p, self.grain_mat, self.wall_mat, damping=0.0, floor=False,
                                       contact_dissipation=p.contact_dissipation, extra=extra)
        self.law = O.engines[2].lawDispatcher.functors[0]
        # re-seat on the new base (stiffness R* = r instead of the floor's) to the settling
        # criterion, with the settling damping; numerical damping is then off for the discharge
        self.reseat_ke = settle(p, self.ids, p.settle_damping, p.settle_max_time, "re-seat on base", progress=False)
        O.engines[3].damping = 0.0
        pos, _, _ = column_state(p, self.ids)
        if np.any(pos[:, 2] < -0.1 * p.grain_radius):
            raise RuntimeError("grains crossed the plug before discharge: the plug leaks")
        self.n0 = len(self.ids)
        self.mass0 = self.n0 * p.grain_mass
        self.bulk_density = self._bulk_density(pos)
        self.fill_height = self.mass0 / (self.bulk_density * p.silo_area)

    def _bulk_density(self, pos) -> float:
        """rho_b: grain mass with centres in [2d, top - 2d] over that slab's volume."""
        p = self.p
        lo, hi = 2 * p.grain_diameter, self.top0 - 2 * p.grain_diameter
        if hi - lo < 2 * p.grain_diameter:
            lo, hi = 0.0, self.top0
        n = np.sum((pos[:, 2] >= lo) & (pos[:, 2] < hi))
        return float(n * p.grain_mass / (p.silo_area * (hi - lo)))

    # -------------------------------------------------------------- sampling
    def sample(self, t: float) -> None:
        """Remove grains that left, record one row of every time series, run the guard."""
        p, r, m = self.p, self.p.grain_radius, self.p.grain_mass
        inertia = 0.4 * m * r * r
        pos, vel, ang = column_state(p, self.ids)
        gone = pos[:, 2] < -p.removal_depth
        if gone.any():
            for k in np.nonzero(gone)[0]:
                v2, w2 = float(vel[k] @ vel[k]), float(ang[k] @ ang[k])
                self.exits.append([t, m, 0.5 * m * v2, 0.5 * inertia * w2, float(pos[k, 2])])
                self.kinetic_out += self.exits[-1][2] + self.exits[-1][3]        # running totals:
                self.potential_at_exit += m * p.gravity * self.exits[-1][4]      # no re-sum per sample
                O.bodies.erase(self.ids[k])
            keep = ~gone
            self.ids = [i for i, kp in zip(self.ids, keep) if kp]
            pos, vel, ang = pos[keep], vel[keep], ang[keep]
        n_in = len(self.ids)
        row = {"time_s": t, "mass_inside_kg": n_in * m, "grains_inside": n_in,
               "discharged_mass_kg": (self.n0 - n_in) * m}
        if p.log_energy:
            row.update(self._energies(t, pos, vel, ang))
        if p.log_pressure:
            row.update(self._pressures(t, pos, n_in * m))
        if p.contact_dissipation:
            row.update({"dissipation_normal_damping_yade_J": self.law.normDampDissip - self.base_dissip[0],
                        "dissipation_shear_damping_yade_J": self.law.shearDampDissip - self.base_dissip[1],
                        "dissipation_friction_yade_J": self.law.frictionDissipation - self.base_dissip[2]})
        frac = 1.0 - n_in / self.n0
        lo, hi = p.profile_window
        if p.log_orifice_profile and lo <= frac <= hi:
            self._profile(pos, vel)
        for ts in p.snapshot_times:
            key = f"t{ts:.4f}"
            if key not in self.snapshots and t >= ts - 0.5 * p.sample_interval:
                self.snapshots[key] = np.hstack([pos, vel]).astype(np.float32)
        self._guard(t, pos, row)
        self.rows.append(row)

    def _energies(self, t, pos, vel, ang) -> dict:
        p, m, r = self.p, self.p.grain_mass, self.p.grain_radius
        inertia = 0.4 * m * r * r
        u_grav = float(m * p.gravity * pos[:, 2].sum())
        k_trans = float(0.5 * m * np.einsum("ij,ij->", vel, vel))
        k_rot = float(0.5 * inertia * np.einsum("ij,ij->", ang, ang))
        e_norm = float(self.law.normElastEnergy()) if O.interactions.countReal() else 0.0
        e_shear, max_overlap = 0.0, 0.0
        for i in O.interactions:
            if not i.isReal:
                continue
            ph = i.phys
            if ph.ks > 0:
                fs = ph.shearForce
                e_shear += (fs[0] ** 2 + fs[1] ** 2 + fs[2] ** 2) / (2.0 * ph.ks)
            max_overlap = max(max_overlap, i.geom.penetrationDepth)
        w_out, u_exit = self.kinetic_out, self.potential_at_exit
        # gravity work on the grains while inside: U(0) - U_inside(t) - U of grains at exit
        w_grav = self.u0 - u_grav - u_exit
        e_in = k_trans + k_rot + e_norm + e_shear
        w_diss = w_grav - w_out - (e_in - self.e_in0) if hasattr(self, "e_in0") else 0.0
        return {"potential_energy_J": u_grav, "kinetic_translational_J": k_trans,
                "kinetic_rotational_J": k_rot, "elastic_normal_J": e_norm, "elastic_tangential_J": e_shear,
                "gravity_work_cum_J": w_grav, "kinetic_out_cum_J": w_out, "dissipated_cum_J": w_diss,
                "max_overlap_m": max_overlap}

    def _pressures(self, t, pos, mass_inside) -> dict:
        p, geo = self.p, self.geo
        nb = len(geo.band_edges) - 1
        band_force = [0.0] * nb
        for fid, (nx, ny), b in zip(geo.side_ids, geo.side_normals, geo.side_band):
            f = O.forces.f(fid, sync=True)
            band_force[b] += f[0] * nx + f[1] * ny
        base_fz = 0.0
        for fid in geo.base_ids:
            base_fz -= O.forces.f(fid, sync=True)[2]
        for fid in geo.plug_ids:
            base_fz -= O.forces.f(fid, sync=True)[2]
        circ = 2 * math.pi * p.silo_radius
        for b in range(nb):
            h = geo.band_edges[b + 1] - geo.band_edges[b]
            self.band_rows.append([t, geo.band_edges[b], geo.band_edges[b + 1], band_force[b] / (circ * h)])
        z_col = mass_inside / (self.bulk_density * p.silo_area)
        base_area = p.silo_area - (0.0 if geo.plug_ids else p.orifice_area)
        # mean vertical stress in the grains from the base to Rs (Love-Weber sum per body)
        stresses = utils.bodyStressTensors()
        vol = 4.0 / 3.0 * math.pi * p.grain_radius ** 3
        szz = 0.0
        for k, i in enumerate(self.ids):
            z = pos[k, 2]
            if 0.0 <= z < p.silo_radius:
                szz += stresses[i][2, 2]
        height = min(p.silo_radius, max(z_col, p.grain_diameter))
        return {"column_height_m": z_col,
                "wall_sigma_rr_mean_Pa": sum(band_force) / (circ * max(z_col, p.grain_diameter)),
                "base_sigma_zz_Pa": base_fz / base_area,
                "bottom_sigma_zz_grains_Pa": -szz * vol / (p.silo_area * height)}

    def _profile(self, pos, vel) -> None:
        p = self.p
        half = 0.5 * p.orifice_diameter
        rmax = half * (math.sqrt(2) if p.orifice_shape == "square" else 1.0)
        nbins = max(4, int(round(rmax / (0.5 * p.grain_diameter))))
        if self.profile_sum_v is None:
            self.profile_edges = np.linspace(0.0, rmax, nbins + 1)
            self.profile_sum_v = np.zeros(nbins); self.profile_count = np.zeros(nbins)
        sel = np.abs(pos[:, 2]) < 0.5 * p.grain_diameter
        rr = np.hypot(pos[sel, 0], pos[sel, 1])
        k = np.clip(np.searchsorted(self.profile_edges, rr, side="right") - 1, 0, nbins - 1)
        inside = rr < rmax
        np.add.at(self.profile_sum_v, k[inside], -vel[sel, 2][inside])
        np.add.at(self.profile_count, k[inside], 1.0)
        self.profile_samples += 1

    def _guard(self, t, pos, row) -> None:
        """Stop with a clear error instead of producing silent garbage (silo_guard)."""
        p = self.p
        dt = f"dt = {O.dt:.3e} s ({O.dt / p.rayleigh_time:.2f} t_R)"
        half = 0.5 * p.orifice_diameter * (math.sqrt(2) if p.orifice_shape == "square" else 1.0)
        guard.check_positions(pos, t, dt, wall_circumradius=self.geo.wall_circumradius, grain_radius=p.grain_radius,
                              orifice_halfspan=half * 1.01, column_top=self.top0, grain_diameter=p.grain_diameter)
        if p.log_energy:
            guard.check_overlap(row["max_overlap_m"], t, dt, grain_diameter=p.grain_diameter,
                                max_fraction=p.max_overlap_fraction)
            guard.check_energy(row["dissipated_cum_J"], row["gravity_work_cum_J"], t, dt,
                               tolerance=p.energy_growth_tolerance)

    # -------------------------------------------------------------- run
    def run(self, progress_every: float = 10.0) -> str:
        p = self.p
        pos, vel, ang = column_state(p, self.ids)
        self.u0 = float(p.grain_mass * p.gravity * pos[:, 2].sum())
        if p.log_energy:
            e = self._energies(0.0, pos, vel, ang)
            self.e_in0 = e["kinetic_translational_J"] + e["kinetic_rotational_J"] + e["elastic_normal_J"] + e["elastic_tangential_J"]
        self.base_dissip = (self.law.normDampDissip, self.law.shearDampDissip, self.law.frictionDissipation)
        self.geo.open_plug()
        if self.timing:
            O.timingEnabled = True
            for e in O.engines:
                e.execTime, e.execCount = 0, 0
        t_open, it_open = O.time, O.iter
        self.python_time = 0.0
        chunk = max(1, int(round(p.sample_interval / O.dt)))
        self.sample(0.0)
        w0 = last = time.time()
        reason = "running"
        while True:
            O.run(chunk, True)
            t = O.time - t_open
            ps = time.time()
            self.sample(t)
            self.python_time += time.time() - ps
            frac = 1.0 - len(self.ids) / self.n0
            now = time.time()
            if now - last > progress_every:
                last = now
                steps = O.iter - it_open
                gsps = sum(row["grains_inside"] for row in self.rows) * chunk / (now - w0)
                eta = (now - w0) * max(0.0, min((p.stop_discharged_fraction - frac) / max(frac, 1e-9),
                                                (p.stop_time - t) / max(t, 1e-9)))
                print(f"[discharge] t = {t:.3f} s  discharged {100 * frac:5.1f} %  {gsps:.2e} grain-steps/s  "
                      f"{steps / (now - w0):.0f} steps/s  ETA {eta / 60:.1f} min", flush=True)
            if frac >= p.stop_discharged_fraction - 1e-12:
                reason = "discharged_fraction"
                break
            if t >= p.stop_time - 1e-12:
                reason = "stop_time"
                break
            if not self.ids:
                reason = "empty"
                break
        self.wall_time = time.time() - w0
        self.steps = O.iter - it_open
        if self.timing:
            self.engine_times = {(e.label or type(e).__name__): e.execTime * 1e-9 for e in O.engines}
            O.timingEnabled = False
        return reason

    # -------------------------------------------------------------- outputs
    def timeseries_header(self) -> list[str]:
        cols = ["time_s", "mass_inside_kg", "grains_inside", "discharged_mass_kg", "mass_flow_rate_kg_per_s"]
        if self.p.log_energy:
            cols += ["potential_energy_J", "kinetic_translational_J", "kinetic_rotational_J", "elastic_normal_J",
                     "elastic_tangential_J", "gravity_work_cum_J", "kinetic_out_cum_J", "dissipated_cum_J",
                     "max_overlap_m"]
        if self.p.log_pressure:
            cols += ["column_height_m", "wall_sigma_rr_mean_Pa", "base_sigma_zz_Pa", "bottom_sigma_zz_grains_Pa"]
        if self.p.contact_dissipation:
            cols += ["dissipation_normal_damping_yade_J", "dissipation_shear_damping_yade_J",
                     "dissipation_friction_yade_J"]
        return cols

    def write(self, status: str, meta: dict) -> None:
        p, out = self.p, self.out_dir
        t = np.array([r["time_s"] for r in self.rows])
        dm = np.array([r["discharged_mass_kg"] for r in self.rows])
        q = np.gradient(dm, t) if len(t) > 1 else np.zeros_like(t)
        for r, qi in zip(self.rows, q):
            r["mass_flow_rate_kg_per_s"] = float(qi)
        header = self.timeseries_header()
        write_csv(os.path.join(out, "timeseries.csv"), header, ([r.get(c, float("nan")) for c in header] for r in self.rows))
        if p.log_pressure:
            write_csv(os.path.join(out, "wall_bands.csv"), ["time_s", "band_z_low_m", "band_z_high_m", "wall_sigma_rr_Pa"],
                      self.band_rows)
        write_csv(os.path.join(out, "exits.csv"),
                  ["time_s", "mass_kg", "kinetic_translational_J", "kinetic_rotational_J", "z_m"], self.exits)
        summary = self.summary()
        if p.log_orifice_profile and self.profile_sum_v is not None:
            edges = self.profile_edges
            area_bin = math.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
            v = np.divide(self.profile_sum_v, self.profile_count, out=np.zeros_like(self.profile_sum_v),
                          where=self.profile_count > 0)
            phi = self.profile_count * (math.pi / 6 * p.grain_diameter ** 3) / (area_bin * p.grain_diameter * self.profile_samples)
            write_csv(os.path.join(out, "orifice_profile.csv"),
                      ["r_low_m", "r_high_m", "velocity_z_down_m_per_s", "packing_fraction", "grain_samples"],
                      [[float(a), float(b), float(vv), float(ph), int(c)]
                       for a, b, vv, ph, c in zip(edges[:-1], edges[1:], v, phi, self.profile_count)])
            inside = edges[1:] <= 0.5 * p.orifice_diameter + 1e-12
            v_mean = float(np.sum(v[inside] * area_bin[inside]) / p.orifice_area) if p.orifice_shape == "circle" else float("nan")
            if summary.get("plateau_flow_rate_kg_per_s") and v_mean > 0:
                rho_o = summary["plateau_flow_rate_kg_per_s"] / (v_mean * p.orifice_area)
                summary.update({"orifice_mean_velocity_m_per_s": v_mean, "orifice_density_kg_per_m3": rho_o,
                                "orifice_density_ratio": rho_o / self.bulk_density})
        if self.snapshots:
            buf = io.BytesIO()
            np.savez_compressed(buf, **self.snapshots, columns=np.array(["x_m", "y_m", "z_m", "vx_m_per_s", "vy_m_per_s", "vz_m_per_s"]))
            tmp = os.path.join(out, f"snapshots.npz.tmp-{os.getpid()}")
            with open(tmp, "wb") as fh:
                fh.write(buf.getvalue())
            os.replace(tmp, os.path.join(out, "snapshots.npz"))
        meta.update({"status": status, "summary": summary, "end_time": iso_now()})
        atomic_write_text(os.path.join(out, "meta.json"), json.dumps(meta, indent=1, default=float))

    def summary(self) -> dict:
        """Quick numbers for the log and the sidecar (the analysis package refits them)."""
        p = self.p
        out = {"grains": self.n0, "initial_mass_kg": self.mass0, "bulk_density_kg_per_m3": self.bulk_density,
               "fill_height_m": self.fill_height, "column_top_m": self.top0, "reseat_ke_per_grain_J": self.reseat_ke}
        t = np.array([r["time_s"] for r in self.rows])
        frac = np.array([r["discharged_mass_kg"] for r in self.rows]) / self.mass0
        lo, hi = p.profile_window
        sel = (frac >= lo) & (frac <= hi)
        if sel.sum() >= 3:
            slope = np.polyfit(t[sel], frac[sel] * self.mass0, 1)[0]
            out["plateau_flow_rate_kg_per_s"] = float(slope)
            out["plateau_window_discharged_fraction"] = [lo, hi]
        return out


# ---------------------------------------------------------------------------- main
def run_from_params(p: SiloParams, options: dict) -> tuple[str, dict]:
    out_dir = os.path.join(options["results_dir"], p.name)
    os.makedirs(out_dir, exist_ok=True)
    meta = {"schema_version": SCHEMA_VERSION, "status": "running", "run_name": p.name,
            "parameters": p.to_dict(),
            "derived": {"rayleigh_time_s": p.rayleigh_time, "timestep_s": p.timestep,
                        "damping_ratio": p.damping_ratio, "grain_mass_kg": p.grain_mass,
                        "silo_area_m2": p.silo_area, "orifice_area_m2": p.orifice_area,
                        "packing_key": p.packing_key()},
            "yade": {"version": yade.config.version, "revision": yade.config.revision,
                     "features": list(yade.config.features)},
            "python": sys.version.split()[0], "numpy": np.__version__,
            "git": git_state(), "threads": O.numThreads,
            "host": socket.gethostname(), "platform": platform.platform(),
            "seed": p.fill_seed, "start_time": iso_now(), "command": sys.argv}
    atomic_write_text(os.path.join(out_dir, "meta.json"), json.dumps(meta, indent=1))
    w0 = time.time()
    run = None
    status = "failed"
    try:
        packing, cached = load_or_build_packing(p, options["cache_dir"])
        meta.update({"packing_file": os.path.relpath(packing, REPO_ROOT), "packing_reused": cached,
                     "fill_wall_time_s": time.time() - w0})
        run = DischargeRun(p, out_dir, packing, timing=str(options.get("timing", "0")).lower() in ("1", "true", "yes"))
        run.prepare()
        meta["grains"] = run.n0
        reason = run.run()
        meta.update({"stop_reason": reason, "steps": run.steps, "discharge_wall_time_s": run.wall_time,
                     "python_sampling_time_s": run.python_time, "engine_times_s": run.engine_times,
                     "grain_steps_per_s": sum(r["grains_inside"] for r in run.rows[1:]) * max(1, int(round(p.sample_interval / O.dt))) / max(run.wall_time, 1e-9)})
        status = "complete" if reason in ("discharged_fraction", "stop_time", "empty") else "interrupted"
    except KeyboardInterrupt:
        status = "interrupted"
        meta["error"] = "interrupted by a signal"
        raise
    except SimulationUnstable as exc:
        status = "unstable"
        meta["error"] = str(exc)
        raise
    except Exception as exc:
        meta["error"] = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        meta["wall_time_s"] = time.time() - w0
        if run is not None and hasattr(run, "n0"):
            run.write(status, meta)
        else:
            meta.update({"status": status, "end_time": iso_now()})
            atomic_write_text(os.path.join(out_dir, "meta.json"), json.dumps(meta, indent=1, default=float))
    return out_dir, meta


def beverloo(p: SiloParams, rho_b: float, k: float = 1.72) -> float:
    """Q = C rho_b sqrt(g) (Do - k d)^{5/2}, C = pi sqrt(2)/8 (circle) or sqrt(2)/2 (square)."""
    c = math.sqrt(2) / 2 if p.orifice_shape == "square" else math.pi * math.sqrt(2) / 8
    return c * rho_b * math.sqrt(p.gravity) * max(p.orifice_diameter - k * p.grain_diameter, 0.0) ** 2.5


def _terminate(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGTERM, _terminate)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("ignore")
            warnings.simplefilter("always", UserWarning)
            p, options = params_from_command_line(argv)
        for w in caught:
            print(f"[params] warning: {w.message}", flush=True)
    except ParameterError as exc:
        print(f"[params] error: {exc}", file=sys.stderr, flush=True)
        return 2
    print(f"[params] run {p.name}: Ds = {p.silo_diameter * 1e3:g} mm, Do = {p.orifice_diameter * 1e3:g} mm "
          f"({p.orifice_shape}), z0 = {p.fill_height * 1e3:g} mm, dt = {p.timestep:.3e} s "
          f"({p.timestep_fraction:g} t_R), threads = {O.numThreads}", flush=True)
    if str(options["fill_only"]) == "1":
        path, cached = load_or_build_packing(p, options["cache_dir"])
        print(f"[fill] packing {'reused' if cached else 'built'}: {path}", flush=True)
        return 0
    try:
        out_dir, meta = run_from_params(p, options)
    except SimulationUnstable as exc:
        print(f"[guard] run stopped: {exc}", file=sys.stderr, flush=True)
        return 3
    s = meta["summary"]
    q = s.get("plateau_flow_rate_kg_per_s", float("nan"))
    qb = beverloo(p, s["bulk_density_kg_per_m3"])
    print(f"[result] {meta['status']}: {s['grains']} grains, rho_b = {s['bulk_density_kg_per_m3']:.1f} kg/m^3, "
          f"Q = {q:.4e} kg/s, Q_Beverloo(C = pi sqrt2/8, k = 1.72) = {qb:.4e} kg/s, Q/Q_Beverloo = {q / qb:.3f}; "
          f"discharge wall time {meta.get('discharge_wall_time_s', float('nan')):.0f} s "
          f"({meta.get('grain_steps_per_s', float('nan')):.2e} grain-steps/s) -> {os.path.relpath(out_dir)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
