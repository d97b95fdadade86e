"""A worker's share of a sample under ``yade.mpy``: what it owns, read where it is (YADE's Python, ranks > 0).

The master (``mpi_run.MpiDischargeRun``) holds the ledgers and writes the run folder; the grains stay
on the workers that own them, and no scene is merged during the discharge.  At each sample the master
asks every worker, in rank order, for

* ``events``: the number and id sums of the grains it owns (no grain lost or doubled between
  subdomains), the few positions that decide the stability guard (``guard.position_extremes``), the
  grains whose side of the orifice plane changed since the last sample with their height then, and
  the grains below the removal plane.  The height at the last sample travels with the grain in
  ``State.refPos``, which mpy sends with a body it moves to another subdomain and which no engine
  writes (``mpi_probe/ref_pos_travels.py``): the owner of a grain now knows where it was, whoever
  owned it then;
* ``heights`` (steady flow): the free height over the grains it owns at each of the put-back's
  candidate positions (``feed.place``'s ``heights``: the column's is the largest of the workers');
* ``parts``: after the removals and put-backs of the sample, each recorder's part
  (``sim.recorders``) over the grains it owns and the contacts it counts, the resolution
  indicators' part, and the grains the file records want.

A contact between grains of two workers exists on both (mpy computes it twice); it is counted on
the lower rank only.  A grain-wall contact exists only on the grain's owner.  So every sum is over
each grain and each contact once, and the master's reduction (in rank order) is the serial sum up
to the order of its additions.
"""
from __future__ import annotations

import traceback
from types import SimpleNamespace

import numpy as np
from yade import mpy as mp
from yade.wrapper import Sphere

from ..measure import guard
from ..measure.feed import free_height
from ..measure.resolution import contact_part
from ..sim import probes, recorders
from ..sim.recorders import FileRecorder, Sample

O = mp.O
#: what a worker keeps between samples: the run's parameters and geometry (sent once by the master)
CFG: dict = {}


def configure(p, cfg: dict) -> None:
    """The worker's run: the master's geometry (facet ids, normals, bands), time step and overlap rule."""
    CFG.clear()
    CFG.update(cfg)
    CFG["run"] = SimpleNamespace(p=p, geo=SimpleNamespace(**cfg["geo"]))
    CFG["recorders"] = tuple(r for r in recorders.active(p) if not isinstance(r, FileRecorder))


def local_grains() -> tuple[list, list, set]:
    """(the grains this rank owns, ascending; the other grains it holds, its mirrors; the mirrors owned
    by a lower rank, whose contacts with this rank's grains that rank counts)."""
    owned, mirrors, lower = [], [], set()
    me = mp.rank
    for b in O.bodies:
        if b is None or not isinstance(b.shape, Sphere):
            continue
        if b.subdomain == me:
            owned.append(b.id)
        else:
            mirrors.append(b.id)
            if b.subdomain < me:
                lower.add(b.id)
    return owned, mirrors, lower


def events() -> dict:
    """Phase 1 (read only, then the heights kept on the grains): count, guard rows, crossings, removals."""
    p = CFG["run"].p
    owned, _, _ = local_grains()
    pos, vel, ang = probes.grain_state(owned)
    ids = np.asarray(owned, dtype=np.int64)
    bodies = O.bodies
    z_prev = np.array([bodies[i].state.refPos[2] for i in owned], dtype=float)
    changed = np.nonzero((pos[:, 2] > 0.0) != (z_prev > 0.0))[0]
    gone = np.nonzero(pos[:, 2] < -p.removal_depth)[0]
    out = {"count": (len(owned), sum(owned), sum(i * i for i in owned)),
           "extremes": guard.position_extremes(pos, grain_radius=p.grain_radius, orifice_halfspan=CFG["halfspan"]),
           "changed": (ids[changed], pos[changed], vel[changed], ang[changed], z_prev[changed]),
           "gone": (ids[gone], pos[gone], vel[gone], ang[gone])}
    for i in owned:
        st = bodies[i].state
        st.refPos = st.pos
    return out


def heights(xy, radius: float) -> np.ndarray:
    """The free height over this rank's grains above the orifice plane at each (x, y) of ``xy``."""
    owned, _, _ = local_grains()
    pos, _, _ = probes.grain_state(owned)
    pos = pos[pos[:, 2] > 0.0]
    return np.array([free_height(float(x), float(y), pos, radius) for x, y in xy], dtype=float)


class WorkerProbe:
    """``probes`` as a worker sees the scene: its own grains' share of the force on each facet."""

    @staticmethod
    def facet_forces(ids) -> np.ndarray:
        out = np.zeros((len(ids), 3))
        synced = False
        for k, i in enumerate(ids):
            if i < len(O.bodies) and O.bodies[i] is not None:
                f = O.forces.f(i, sync=not synced)      # the first read synchronises the threads' containers
                synced = True
                out[k] = (f[0], f[1], f[2])
        return out

    @staticmethod
    def body_stresses_zz(ids) -> list:
        return probes.body_stresses_zz(ids)        # an owned grain's contacts are all on its owner


def parts(t: float, want) -> dict:
    """Phase 3 (after this sample's removals and put-backs): every row recorder's part, the resolution
    part and, where ``want`` says so, the grains a file record reads (ids, positions, velocities)."""
    run = CFG["run"]
    p = run.p
    owned, mirrors, lower = local_grains()
    held = owned + mirrors
    pos_h, vel_h, ang_h = probes.grain_state(held)
    n = len(owned)
    pos, vel, ang = pos_h[:n], vel_h[:n], ang_h[:n]
    inside = pos[:, 2] > 0.0
    share = {i: (1.0 if z > 0.0 else 0.0) for i, z in zip(held, pos_h[:, 2].tolist())}
    index = {i: k for k, i in enumerate(held)}
    c = probes.contact_energies(share, CFG["plane_of"] if p.log_pressure else None, index=index, vel=vel_h,
                                overlap_from_force=CFG["overlap_from_force"], skip=lower)
    r = c.pop("resolution")
    m = p.grain_mass
    res = contact_part(r["delta"], r["kno"], r["vn"], np.where(r["wall"], m, 0.5 * m), r["wall"], CFG["dt"])
    s = Sample(t, owned, pos, vel, ang, inside, c, WorkerProbe)
    out = {"parts": [rec.part(run, s) for rec in CFG["recorders"]], "resolution": res, "n_in": s.n_in,
           "exchange": exchange_counts(n, len(mirrors))}
    if want:
        sel = np.ones(n, bool) if want == "all" else np.abs(pos[:, 2]) < 0.5 * p.grain_diameter
        out["grains"] = (np.asarray(owned, dtype=np.int64)[sel], pos[sel], vel[sel])
    return out


#: what mpy sends of a grain to each neighbour subdomain every step: position, velocity, angular velocity
#: (3 doubles each) and orientation (4) [bytes]
STATE_BYTES = 13 * 8


def exchange_counts(owned: int, mirrors: int) -> dict:
    """This rank's share of the decomposition now: grains owned, mirrors held, and the bytes of state it
    sends its neighbours every step (``STATE_BYTES`` per grain of ``O.subD.intersections[k]``, k another
    worker)."""
    sent = sum(len(ids) for k, ids in enumerate(O.subD.intersections) if k not in (0, mp.rank))
    return {"owned": owned, "mirrors": mirrors, "state_bytes_per_step": STATE_BYTES * sent}


def answer(fn, *args):
    """``fn(*args)``, or the traceback of its error: the master raises it, and the worker waits on."""
    try:
        return fn(*args)
    except Exception:
        return {"error": traceback.format_exc()}
