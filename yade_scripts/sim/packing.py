"""The settled packing: pour, settle, cut flat, settle again, and cache it (YADE's Python).

A packing is defined by the fields ``SiloParams.PACKING_FIELDS`` and stored as
``<cache_dir>/packing-<packing_key>.yade.gz`` with a JSON note beside it, so runs that
differ only in the orifice, duration, time step or logging start from the same grains.
"""
from __future__ import annotations

import json
import math
import os
import time

import numpy as np
from yade import pack, utils
from yade.wrapper import Omega

from ..contract.runfiles import atomic_write_text
from ..measure.pressure import downward_force
from . import probes, scene

O = Omega()


class FillInterrupted(KeyboardInterrupt):
    """A signal stopped the fill after it wrote a checkpoint (the next run resumes from it)."""


#: set by the run script's SIGTERM handler; a fill checkpoints at its next check and stops
FILL_STOP = {"signal": None}


def settle(p, ids, damping: float, max_time: float, label: str, progress: bool = True,
           target: float | None = None, t0: float | None = None, checkpoint=None) -> float:
    """Run until the kinetic energy per grain is below ``target`` (default
    ``settle_kinetic_energy``); return it.

    ``t0``: the simulated time the phase started (a resumed phase keeps its own);
    ``checkpoint``: called after every check (it may write a checkpoint and reload it).
    """
    target = p.settle_kinetic_energy if target is None else target
    scene.engine("newton").damping = damping
    chunk = max(50, int(round(0.005 / O.dt)))
    t0 = O.time if t0 is None else t0
    w0 = time.time()
    while True:
        O.run(chunk, True)
        ke = utils.kineticEnergy() / max(1, len(ids))
        if progress:
            print(f"[settle:{label}] t = {O.time - t0:.3f} s  KE/grain = {ke:.2e} J  "
                  f"(target {target:.1e})  damping {damping:g}  wall {time.time() - w0:.0f} s", flush=True)
        if ke < target and O.time - t0 > 0.01:
            return ke
        if O.time - t0 > max_time:
            raise RuntimeError(f"settling ({label}) did not reach KE/grain < {target:g} J within "
                               f"settle_max_time = {max_time:g} s (KE/grain = {ke:.3e} J)")
        if checkpoint is not None:
            checkpoint()


def _pour_cloud(p) -> dict:
    """A fresh scene: floor, side wall, the random cloud of grains, the engines; the fill's state."""
    w_place = time.time()
    O.reset()
    O.dt = p.settle_timestep_fraction * p.rayleigh_time
    grain_mat, wall_mat = scene.make_materials(p)
    geo = scene.SiloGeometry(p)
    geo.add_floor(wall_mat)
    r = p.grain_radius
    v_grain = math.pi / 6 * p.grain_diameter ** 3
    n_needed = 0.60 * p.silo_area * p.fill_height / v_grain
    n_pour = int(math.ceil(p.fill_overshoot * n_needed))
    cloud_fraction = p.pour_cloud_fraction                # loose, so placement is easy
    r_in = geo.wall_inradius - r * 1.02
    cloud_height = n_pour * v_grain / (cloud_fraction * math.pi * r_in ** 2)
    geo.add_side_wall(cloud_height + 4 * p.grain_diameter, wall_mat)
    sp = pack.SpherePack()
    n_box = int(n_pour * 4 / math.pi * 1.05) + 10
    sp.makeCloud((-r_in, -r_in, 1.05 * r), (r_in, r_in, 1.05 * r + cloud_height), rMean=r, rRelFuzz=0,
                 num=n_box, seed=p.fill_seed)
    placed = 0
    for centre, rad in sp:
        if centre[0] ** 2 + centre[1] ** 2 <= r_in ** 2 and placed < n_pour:
            scene.add_grain(p, centre, grain_mat)
            placed += 1
    if placed < n_pour:
        raise RuntimeError(f"the random cloud holds {placed} of the {n_pour} grains to pour: lower "
                           f"pour_cloud_fraction (now {p.pour_cloud_fraction:g})")
    O.engines = scene.make_engines(p, grain_mat, wall_mat, damping=p.pour_damping)
    print(f"[fill] poured {placed} grains (cloud {cloud_height * 1e3:.1f} mm tall), target "
          f"column {p.fill_height * 1e3:.1f} mm", flush=True)
    return {"phase": "pour", "t0": O.time, "placed": placed, "geo": geo, "wall_before_cut": None,
            "t_pour": O.time, "t_structure": None, "wall": {"place": time.time() - w_place},
            "steps": {}, "it0": O.iter, "resumes": []}


def _phase_done(st: dict, name: str, nxt: str, w0: float) -> None:
    st["wall"][name] = st["wall"].get(name, 0.0) + time.time() - w0
    st["steps"][name] = O.iter - st["it0"]
    st.update(phase=nxt, t0=O.time, it0=O.iter)


def build_packing(p, path: str, checkpointer=None) -> dict:
    """Pour a random cloud on a flat floor, settle, cut the column at fill_height, settle again.

    As in the paper, the grains pour without numerical damping (``pour_damping`` = 0):
    the packing's structure forms under the contact law alone.  Only once the kinetic
    energy per grain is below ``structure_kinetic_energy`` may ``settle_damping`` speed
    up the last approach to rest (``settle_kinetic_energy``).

    With ``checkpointer`` (``sim.checkpoint``) the fill writes a checkpoint every
    ``fill_checkpoint_interval`` of simulated time (and on SIGTERM, then it stops with
    FillInterrupted), reloads it, and a fill that finds one resumes from it.
    """
    st = None
    if checkpointer is not None:
        cur = checkpointer.current()
        if cur is not None:
            checkpointer.check(cur)
            st = checkpointer.load(cur)
            st["resumes"].append({"checkpoint": cur["dir"], "phase": st["phase"]})
            print(f"[fill] resume from {cur['dir']} ({st['phase']}, t = {O.time:.4f} s)", flush=True)
    if st is None:
        st = _pour_cloud(p)
    every = max(1, int(round(p.fill_checkpoint_interval / 0.005))) if p.fill_checkpoint_interval > 0 else 0
    chunks = {"n": 0}

    def checkpoint():
        # on a signal the fill goes on to its next scheduled checkpoint (at once without a schedule), so a
        # resumed fill is the same computation as an uninterrupted one
        chunks["n"] += 1
        sig = FILL_STOP["signal"]
        scheduled = bool(every) and chunks["n"] % every == 0
        if checkpointer is None or not (scheduled or (sig is not None and not every)):
            return
        state, _ = checkpointer.save(st, {"phase": f"fill:{st['phase']}", "reason": f"signal {sig}" if sig else "interval"})
        st.clear()
        st.update(state)
        if sig is not None:
            raise FillInterrupted(f"signal {sig}: the fill wrote a checkpoint in {checkpointer.folder}")

    r = p.grain_radius
    ids = probes.grain_ids()
    geo = st["geo"]
    if st["phase"] == "pour":
        w0 = time.time()
        settle(p, ids, p.pour_damping, p.settle_max_time, "pour", target=p.structure_kinetic_energy, t0=st["t0"],
               checkpoint=checkpoint)
        st["t_structure"] = O.time
        _phase_done(st, "pour", "settle", w0)
    if st["phase"] == "settle":
        w0 = time.time()
        settle(p, ids, p.settle_damping, p.settle_max_time, "settle", t0=st["t0"], checkpoint=checkpoint)
        st["wall_before_cut"] = _wall_support(geo)
        # cut the column flat at fill_height (centres above z0 - r go)
        for i in [i for i in ids if O.bodies[i].state.pos[2] > p.fill_height - r]:
            O.bodies.erase(i)
        ids = probes.grain_ids()
        top = max(O.bodies[i].state.pos[2] for i in ids) + r
        if top < p.fill_height - 2 * p.grain_diameter:
            raise RuntimeError(f"the poured grains settled to {top * 1e3:.2f} mm, below fill_height = "
                               f"{p.fill_height * 1e3:.2f} mm: raise fill_overshoot (now {p.fill_overshoot})")
        _phase_done(st, "settle", "after_cut", w0)
    if st["phase"] == "after_cut":
        w0 = time.time()
        settle(p, ids, p.settle_damping, p.settle_max_time, "after cut", t0=st["t0"], checkpoint=checkpoint)
        _phase_done(st, "after_cut", "done", w0)
    pos, _, _ = probes.grain_state(ids)
    leak = int(np.sum(pos[:, 2] < -0.1 * r))
    if leak:
        raise RuntimeError(f"{leak} grains are below the floor after settling: the container leaks")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + f".tmp-{os.getpid()}.yade.gz"
    O.save(tmp)
    os.replace(tmp, path)
    info = {"packing_key": p.packing_key(), "grains": len(ids), "poured": st["placed"],
            "pour_time_s": st["t_structure"] - st["t_pour"], "settled_time_s": O.time,
            "side_band_edges_m": list(geo.band_edges),
            "phase_wall_time_s": dict(st["wall"]), "phase_steps": dict(st["steps"]), "resumes": st["resumes"],
            "wall_support_before_cut_N": st["wall_before_cut"], "wall_support_N": _wall_support(geo),
            "parameters": {k: getattr(p, k) for k in p.PACKING_FIELDS}}
    atomic_write_text(path.replace(".yade.gz", ".json"), json.dumps(info, indent=1))
    if checkpointer is not None:
        checkpointer.remove()
    return info


def _wall_support(geo) -> float:
    """Upward force of the side wall on the grains [N] (friction; from the last step's forces)."""
    return downward_force(probes.facet_forces(geo.side_ids)[:, 2])


def packing_path(p, cache_dir: str) -> str:
    return os.path.join(cache_dir, f"packing-{p.packing_key()}.yade.gz")


def packing_note(path: str) -> dict:
    """The JSON note written beside a packing file."""
    with open(path.replace(".yade.gz", ".json")) as fh:
        return json.load(fh)


def load_or_build_packing(p, cache_dir: str) -> tuple[str, bool]:
    """Path of the cached packing of ``p`` (built first when missing) and whether it was cached."""
    path = packing_path(p, cache_dir)
    if os.path.exists(path) and os.path.exists(path.replace(".yade.gz", ".json")):
        return path, True
    print(f"[fill] no cached packing {os.path.basename(path)}: filling and settling", flush=True)
    from ..contract.params import FILL_VERSION
    from .checkpoint import STATE_VERSION, Checkpointer
    from ..contract import schema
    key = {"schema_version": schema.SCHEMA_VERSION, "state_version": STATE_VERSION,
           "parameters": {k: getattr(p, k) for k in p.PACKING_FIELDS}, "fill_version": FILL_VERSION}
    build_packing(p, path, Checkpointer(path.replace(".yade.gz", ".partial"), key))
    return path, False
