"""Read-only probes of a running scene: grain states, forces, contact energies (YADE's Python).

Nothing here changes the scene, so this file is not part of the fill's code digest
(``contract.params.FILL_CODE``): editing a probe never invalidates a cached packing.
"""
from __future__ import annotations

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
    """Positions, velocities and angular velocities of the grains ``ids`` as (n, 3) arrays."""
    n = len(ids)
    pos = np.empty((n, 3)); vel = np.empty((n, 3)); ang = np.empty((n, 3))
    for k, i in enumerate(ids):
        s = O.bodies[i].state
        pos[k] = s.pos; vel[k] = s.vel; ang[k] = s.angVel
    return pos, vel, ang


def facet_forces(ids):
    """Forces on the bodies ``ids`` as an (n, 3) array (synchronised across threads)."""
    out = np.empty((len(ids), 3))
    for k, i in enumerate(ids):
        out[k] = O.forces.f(i, sync=True)
    return out


# ---------------------------------------------------------------------------- contact law accessors
def contact_energies(share: dict, plane_of: dict | None = None) -> dict:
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
    """
    out = {"normal_all": 0.0, "shear_all": 0.0, "normal": 0.0, "shear": 0.0, "max_overlap": 0.0}
    per_plane: dict = {}                  # (grain, plane) -> contacts
    for i in O.interactions:
        if not i.isReal:
            continue
        if plane_of is not None:
            for f, g in ((i.id1, i.id2), (i.id2, i.id1)):
                pl = plane_of.get(f)
                if pl is not None:
                    per_plane[(g, pl)] = per_plane.get((g, pl), 0) + 1
        ph, delta = i.phys, i.geom.penetrationDepth
        en = 0.4 * ph.kno * delta ** 2.5 if delta > 0 else 0.0
        es = 0.0
        if ph.ks > 0:
            fs = ph.shearElastic
            es = (fs[0] ** 2 + fs[1] ** 2 + fs[2] ** 2) / (2.0 * ph.ks)
        a, b = share.get(i.id1), share.get(i.id2)
        w = (a + b) / 2 if a is not None and b is not None else (a if a is not None else (b or 0.0))
        out["normal_all"] += en
        out["shear_all"] += es
        out["normal"] += w * en
        out["shear"] += w * es
        if delta > out["max_overlap"]:
            out["max_overlap"] = delta
    if plane_of is not None:
        out.update({"base_contacts": 0, "base_seam_doubles": 0, "wall_contacts": 0, "wall_seam_doubles": 0})
        for (_, pl), n in per_plane.items():
            kind = "base" if pl == "base" else "wall"
            out[f"{kind}_contacts"] += n
            out[f"{kind}_seam_doubles"] += n - 1          # a grain on one plane should touch it once
    return out


def contact_dissipation() -> tuple[float, float, float]:
    """YADE's own accumulators (Approach 1): normal dashpot, shear dashpot, friction [J].

    Meaningful only when the law was built with ``calcEnergy=True``
    (``make_engines(contact_dissipation=True)``).
    """
    law = scene.engine("law")
    return law.normDampDissip, law.shearDampDissip, law.frictionDissipation
