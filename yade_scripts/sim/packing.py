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


def settle(p, ids, damping: float, max_time: float, label: str, progress: bool = True,
           target: float | None = None) -> float:
    """Run until the kinetic energy per grain is below ``target`` (default
    ``settle_kinetic_energy``); return it."""
    target = p.settle_kinetic_energy if target is None else target
    scene.engine("newton").damping = damping
    chunk = max(50, int(round(0.005 / O.dt)))
    t0, w0 = O.time, time.time()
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


def build_packing(p, path: str) -> dict:
    """Pour a random cloud on a flat floor, settle, cut the column at fill_height, settle again.

    As in the paper, the grains pour without numerical damping (``pour_damping`` = 0):
    the packing's structure forms under the contact law alone.  Only once the kinetic
    energy per grain is below ``structure_kinetic_energy`` may ``settle_damping`` speed
    up the last approach to rest (``settle_kinetic_energy``).
    """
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
    ids = probes.grain_ids()
    print(f"[fill] poured {len(ids)} grains (cloud {cloud_height * 1e3:.1f} mm tall), target "
          f"column {p.fill_height * 1e3:.1f} mm", flush=True)
    t_pour, w_pour, it_pour = O.time, time.time(), O.iter
    settle(p, ids, p.pour_damping, p.settle_max_time, "pour", target=p.structure_kinetic_energy)
    t_structure, w_structure, it_structure = O.time, time.time(), O.iter
    settle(p, ids, p.settle_damping, p.settle_max_time, "settle")
    w_settled, it_settled = time.time(), O.iter
    wall_before_cut = _wall_support(geo)
    # cut the column flat at fill_height (centres above z0 - r go)
    for i in [i for i in ids if O.bodies[i].state.pos[2] > p.fill_height - r]:
        O.bodies.erase(i)
    ids = probes.grain_ids()
    top = max(O.bodies[i].state.pos[2] for i in ids) + r
    if top < p.fill_height - 2 * p.grain_diameter:
        raise RuntimeError(f"the poured grains settled to {top * 1e3:.2f} mm, below fill_height = "
                           f"{p.fill_height * 1e3:.2f} mm: raise fill_overshoot (now {p.fill_overshoot})")
    settle(p, ids, p.settle_damping, p.settle_max_time, "after cut")
    w_cut, it_cut = time.time(), O.iter
    pos, _, _ = probes.grain_state(ids)
    leak = int(np.sum(pos[:, 2] < -0.1 * r))
    if leak:
        raise RuntimeError(f"{leak} grains are below the floor after settling: the container leaks")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + f".tmp-{os.getpid()}.yade.gz"
    O.save(tmp)
    os.replace(tmp, path)
    info = {"packing_key": p.packing_key(), "grains": len(ids), "poured": placed,
            "pour_time_s": t_structure - t_pour, "settled_time_s": O.time,
            "side_band_edges_m": list(geo.band_edges),
            "phase_wall_time_s": {"place": w_pour - w_place, "pour": w_structure - w_pour,
                                  "settle": w_settled - w_structure, "after_cut": w_cut - w_settled},
            "phase_steps": {"pour": it_structure - it_pour, "settle": it_settled - it_structure,
                            "after_cut": it_cut - it_settled},
            "wall_support_before_cut_N": wall_before_cut, "wall_support_N": _wall_support(geo),
            "parameters": {k: getattr(p, k) for k in p.PACKING_FIELDS}}
    atomic_write_text(path.replace(".yade.gz", ".json"), json.dumps(info, indent=1))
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
    build_packing(p, path)
    return path, False
