"""Read-only probes of a running scene: grain states, forces, contact energies (YADE's Python).

Nothing here changes the scene, so this file is not part of the fill's code digest
(``contract.params.FILL_CODE``): editing a probe never invalidates a cached packing.
"""
from __future__ import annotations

import math

import numpy as np
from yade import utils  # YADE's Python only
from yade.wrapper import Omega, Sphere

from . import scene

O = Omega()


def body_stresses_zz(ids) -> list:
    """sigma_zz of each grain ``ids`` (YADE's Love-Weber stress in the solid, tension positive)."""
    stresses = utils.bodyStressTensors()
    return [stresses[i][2, 2] for i in ids]


def grain_ids() -> list:
    return [b.id for b in O.bodies if isinstance(b.shape, Sphere)]


def grain_state(ids):
    """Positions, velocities and angular velocities of the grains ``ids`` as (n, 3) arrays.

    Components are read by index into one list of tuples: six times faster than assigning
    YADE's Vector3 into numpy rows (8.6 against 52 ms for 2086 grains, measured here).
    """
    bodies, rows = O.bodies, []
    for i in ids:
        s = bodies[i].state
        p, v, w = s.pos, s.vel, s.angVel
        rows.append((p[0], p[1], p[2], v[0], v[1], v[2], w[0], w[1], w[2]))
    out = np.array(rows, dtype=float).reshape(-1, 9)
    return out[:, 0:3], out[:, 3:6], out[:, 6:9]


def facet_forces(ids):
    """Forces on the bodies ``ids`` as an (n, 3) array (synchronised across threads)."""
    forces, rows = O.forces, []
    for k, i in enumerate(ids):
        f = forces.f(i, sync=(k == 0))      # one synchronisation serves every read
        rows.append((f[0], f[1], f[2]))
    return np.array(rows, dtype=float).reshape(-1, 3)


def lid_state(lid_id: int, load: float) -> tuple[float, float, float]:
    """The surcharge's lid: (height, vertical velocity, upward force of the grains on it) [m, m/s, N].

    YADE's force on the lid holds its permanent force (``-load`` along z, ``SiloGeometry.apply_lid_load``)
    besides its contacts; the grains' part is the rest."""
    st = O.bodies[lid_id].state
    fz = O.forces.f(lid_id, sync=True)[2]
    return float(st.pos[2]), float(st.vel[2]), float(fz + load)


def contact_pairs() -> np.ndarray:
    """(id1, id2) of every real contact, in container order, as an (n, 2) integer array."""
    return np.array([(i.id1, i.id2) for i in O.interactions.all(True)], dtype=np.int64).reshape(-1, 2)


def contact_energies(share: dict, plane_of: dict | None = None, index: dict | None = None, vel=None,
                     overlap_from_force: bool = False, skip: set | None = None) -> dict:
    """Elastic energies and the largest overlap over the real contacts [J, m].

    ``share`` maps a grain id to 1.0 when the grain belongs to the system and 0.0 when
    not; a grain-grain contact counts for the mean of its two grains' shares, a
    grain-wall contact for its grain's.  Returns the totals over every contact
    (``normal_all``, ``shear_all``) and the system's (``normal``, ``shear``).  With
    ``plane_of`` (facet id -> plane) it also counts the grain-base and grain-side-wall
    contacts and the seam doubles among them: the extra contacts of a grain that touches
    two facets of one plane at once (across the shared edge of coplanar triangles).  The
    normal energy of a Hertz contact is 0.4 kn0 delta^{5/2} (as the law's own
    ``normElastEnergy``), the tangential one |F_s,elastic|^2 / (2 k_s), with the elastic
    part of the shear force (the viscous part stores nothing).

    With ``index`` (grain id -> row of ``vel``, the grains' velocities) it also returns the
    arrays ``measure.resolution`` needs (``resolution``: overlap, kno, normal relative speed,
    grain-wall mask of every real contact; the walls do not move).

    With ``overlap_from_force`` the overlap comes from the Hertz law's elastic normal force,
    delta = (|F_n + F_viscous| / kn0)^(2/3) (the law stores ``normalForce`` as the elastic force
    less the dashpot's), instead of ``ScGeom.penetrationDepth``, which YADE does not serialise: a
    scene merged from MPI subdomains (``yade_scripts.parallel``) has it 0.  On 2812 grains given
    random velocities the two agree to 4e-15 per contact (without the viscous part: 0.8 % low in
    the normal energy, up to 8x off in single colliding contacts).

    With ``skip`` (grain ids) the contacts of those grains are left out: on a subdomain of a decomposed
    scene, the mirrors of grains owned by a lower rank, whose contacts with this rank's grains that rank
    counts (``yade_scripts.parallel``: each contact once over the ranks).
    """
    normal_all = shear_all = normal = shear = max_overlap = 0.0      # summed in contact order, as before
    per_plane: dict = {}                  # (grain, plane) -> contacts
    get = share.get
    res = [] if index is not None else None
    for i in O.interactions.all(True):    # the real ones only, in container order
        id1, id2 = i.id1, i.id2
        if skip is not None and (id1 in skip or id2 in skip):
            continue
        if plane_of is not None:
            pl = plane_of.get(id1)
            if pl is not None:
                per_plane[(id2, pl)] = per_plane.get((id2, pl), 0) + 1
            pl = plane_of.get(id2)
            if pl is not None:
                per_plane[(id1, pl)] = per_plane.get((id1, pl), 0) + 1
        ph = i.phys
        if overlap_from_force:       # the law stores the elastic force less the viscous one: add it back
            f, v = ph.normalForce, ph.normalViscous
            fn = math.sqrt((f[0] + v[0]) ** 2 + (f[1] + v[1]) ** 2 + (f[2] + v[2]) ** 2)
            delta = (fn / ph.kno) ** (2.0 / 3.0) if fn > 0 else 0.0
        else:
            delta = i.geom.penetrationDepth
        en = 0.4 * ph.kno * delta ** 2.5 if delta > 0 else 0.0
        es = 0.0
        ks = ph.ks
        if ks > 0:
            fs = ph.shearElastic
            es = (fs[0] ** 2 + fs[1] ** 2 + fs[2] ** 2) / (2.0 * ks)
        a, b = get(id1), get(id2)
        w = (a + b) / 2 if a is not None and b is not None else (a if a is not None else (b or 0.0))
        normal_all += en
        shear_all += es
        normal += w * en
        shear += w * es
        if delta > max_overlap:
            max_overlap = delta
        if res is not None and delta > 0:
            n = i.geom.normal
            res.append((index.get(id1, -1), index.get(id2, -1), n[0], n[1], n[2], delta, ph.kno))
    out = {"normal_all": normal_all, "shear_all": shear_all, "normal": normal, "shear": shear,
           "max_overlap": max_overlap}
    if plane_of is not None:
        out.update({"base_contacts": 0, "base_seam_doubles": 0, "wall_contacts": 0, "wall_seam_doubles": 0})
        for (_, pl), n in per_plane.items():
            kind = "base" if pl == "base" else "wall"
            out[f"{kind}_contacts"] += n
            out[f"{kind}_seam_doubles"] += n - 1          # a grain on one plane should touch it once
    if res is not None:
        out["resolution"] = _resolution_arrays(res, vel)
    return out


def _resolution_arrays(res: list, vel) -> dict:
    """Per contact: overlap, kno, normal relative speed, grain-wall (a row of -1: not a grain)."""
    a = np.array(res, dtype=float).reshape(-1, 7)
    i1, i2 = a[:, 0].astype(int), a[:, 1].astype(int)
    v = np.vstack([np.asarray(vel, float).reshape(-1, 3), np.zeros((1, 3))])   # row -1: a wall at rest
    vn = np.einsum("ij,ij->i", v[i1] - v[i2], a[:, 2:5])
    return {"delta": a[:, 5], "kno": a[:, 6], "vn": vn, "wall": (i1 < 0) | (i2 < 0)}


def contact_dissipation() -> tuple[float, float, float]:
    """YADE's own accumulators (Approach 1): normal dashpot, shear dashpot, friction [J].

    Meaningful only when the law was built with ``calcEnergy=True``
    (``make_engines(contact_dissipation=True)``).
    """
    law = scene.engine("law")
    return law.normDampDissip, law.shearDampDissip, law.frictionDissipation
