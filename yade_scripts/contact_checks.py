"""Checks that the scene's contact model is the paper's (Appendix A), run by YADE.

    yade -n -j 1 -x yade_scripts/contact_checks.py [name=value ...]

Prints one line ``CONTACT_CHECKS {json}`` with
* the restitution of a head-on grain-grain collision at 0.5 m/s (the paper's e),
  at the run's time step and at a tenth of it;
* the same for a grain dropped on the base facet (wall contact);
* the overlap of a grain resting on the base against Hertz with R* = r, and the
  grain-grain and grain-wall stiffness coefficients against k_n of the paper.
The regression tests compare them with the parameter object.
"""
import json
import math
import os
import sys

try:                                 # PYTHONPATH holds the repository under make and the tests
    import yade_scripts              # noqa: F401
except ImportError:
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0]))))

from yade.minieigenHP import Vector3  # noqa: E402
from yade.wrapper import Omega  # noqa: E402

from yade_scripts.contract import SiloParams  # noqa: E402
from yade_scripts.contract.words import split_words  # noqa: E402
from yade_scripts.sim import probes, scene  # noqa: E402

O = Omega()


def _scene(p, dt, gravity):
    O.reset()
    O.dt = dt
    g, w = scene.make_materials(p)
    O.engines = scene.make_engines(p, g, w, damping=0.0)
    if not gravity:
        scene.engine("newton").gravity = (0, 0, 0)
    return g, w


def _collide(separating, max_steps=100000):
    """Step until the contact has ended and ``separating()``; return k_n0 seen during contact."""
    kno = None
    for _ in range(max_steps):
        O.run(1, True)
        real = [i for i in O.interactions if i.isReal]
        if real and kno is None:
            kno = real[0].phys.kno
        if not real and separating():
            return kno
    raise RuntimeError(f"the collision did not end within {max_steps} steps")


def head_on(p, dt, speed=0.5):
    g, w = _scene(p, dt, gravity=False)
    r = p.grain_radius
    a = scene.add_grain(p, (0, 0, 0), g)
    b = scene.add_grain(p, (2 * r + 0.2 * r, 0, 0), g)
    O.bodies[a].state.vel = Vector3(speed / 2, 0, 0)
    O.bodies[b].state.vel = Vector3(-speed / 2, 0, 0)
    kno = _collide(lambda: O.bodies[b].state.vel[0] - O.bodies[a].state.vel[0] > 0)
    e = (O.bodies[b].state.vel[0] - O.bodies[a].state.vel[0]) / speed
    return e, kno


def _over_one_base_facet(p, geo):
    """A point of the annular base well inside one facet (a point on an edge touches two)."""
    rad = 0.5 * (0.5 * p.orifice_diameter + geo.wall_inradius)
    ang = 0.3 * 2 * math.pi / p.wall_segments
    return rad * math.cos(ang), rad * math.sin(ang)


def wall_drop(p, dt, speed=0.5):
    g, w = _scene(p, dt, gravity=False)
    geo = scene.SiloGeometry(p)
    geo.add_base_and_plug(w)
    r = p.grain_radius
    x, y = _over_one_base_facet(p, geo)
    a = scene.add_grain(p, (x, y, 1.2 * r), g)
    O.bodies[a].state.vel = Vector3(0, 0, -speed)
    kno = _collide(lambda: O.bodies[a].state.vel[2] > 0)
    return O.bodies[a].state.vel[2] / speed, kno


def shear_energy_of_a_sheared_contact(p, speed=0.01, steps=10):
    """Two grains pressed together and sheared at a constant rate, both moving as prescribed.

    While the contact sticks, YADE's shear force is the elastic spring plus the viscous
    dashpot; the stored energy is the spring's alone.  Returns the accessor's tangential
    energy, |F_s,elastic|^2 / (2 k_s) and |F_s|^2 / (2 k_s).
    """
    _scene(p, p.timestep, gravity=False)
    g = scene.material_id(scene.GRAIN_MATERIAL)
    r = p.grain_radius
    a = scene.add_grain(p, (0, 0, 0), g)
    b = scene.add_grain(p, (2 * r - 0.005 * r, 0, 0), g)
    for i in (a, b):
        O.bodies[i].state.blockedDOFs = "xyzXYZ"
    O.bodies[b].state.vel = Vector3(0, speed, 0)
    O.run(steps, True)
    inter = [i for i in O.interactions if i.isReal][0]
    ph = inter.phys
    if ph.isSliding:
        raise RuntimeError("the sheared contact slid: shorten the shear or raise the overlap")
    elastic = ph.shearElastic.squaredNorm() / (2 * ph.ks)
    total = ph.shearForce.squaredNorm() / (2 * ph.ks)
    return probes.contact_energies({a: 1.0, b: 1.0})["shear_all"], elastic, total


def resting_overlap(p):
    g, w = _scene(p, p.timestep, gravity=True)
    scene.engine("newton").damping = 0.5
    geo = scene.SiloGeometry(p)
    geo.add_base_and_plug(w)
    r = p.grain_radius
    x, y = _over_one_base_facet(p, geo)
    a = scene.add_grain(p, (x, y, r), g)
    O.run(40000, True)
    contacts = [i for i in O.interactions if i.isReal]
    return r - O.bodies[a].state.pos[2], len(contacts)


def main(argv):
    values, _ = split_words(argv, {})
    p = SiloParams.from_dict(values)
    e_star = p.young_modulus / (2 * (1 - p.poisson_ratio ** 2))
    out = {"restitution_target": p.restitution, "timestep_s": p.timestep}
    out["grain_restitution"], kno_gg = head_on(p, p.timestep)
    out["grain_restitution_fine_dt"], _ = head_on(p, 0.1 * p.timestep)
    out["wall_restitution"], kno_gw = wall_drop(p, p.timestep)
    delta, n = resting_overlap(p)
    out["resting_overlap_m"] = delta
    out["resting_contacts"] = n
    mg = p.grain_mass * p.gravity
    out["resting_overlap_hertz_Rstar_r_m"] = (mg / (4.0 / 3.0 * e_star * math.sqrt(p.grain_radius))) ** (2 / 3)
    out["resting_overlap_hertz_Rstar_2r3_m"] = (mg / (4.0 / 3.0 * e_star * math.sqrt(2 * p.grain_radius / 3))) ** (2 / 3)
    # k_n of the paper (F = k_n delta^{3/2}): sqrt(d)/3 Y/(1 - nu^2) for two grains (R* = d/4)
    out["kn_grain_paper"] = math.sqrt(p.grain_diameter) / 3 * p.young_modulus / (1 - p.poisson_ratio ** 2)
    out["kn_grain_yade"] = kno_gg
    out["kn_wall_expected"] = 4.0 / 3.0 * e_star * math.sqrt(p.grain_radius)
    out["kn_wall_yade"] = kno_gw
    out["shear_energy_accessor_J"], out["shear_energy_elastic_J"], out["shear_energy_total_force_J"] = \
        shear_energy_of_a_sheared_contact(p.replace(friction_grain=1.0, friction_wall=1.0))
    print("CONTACT_CHECKS " + json.dumps(out), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
