"""Reference scenes of the speed bench: YADE's own ceiling and the bare flowing silo.

    yade -n -j N -x yade_scripts/speed_scenes.py scene=box|bare|lever [name=value ...] out=FILE.json

* ``box``: ``grains`` spheres settled in a box of six ``Wall`` bodies, Hertz-Mindlin with
  the paper's material and damping, dt = ``timestep_fraction`` t_R, no facets, no Python in
  the loop: what YADE 2023.02a can do with this contact law at best (a settled packing
  seldom runs the collider, so it is an upper bound for a flowing silo).
* ``bare``: the project's silo (``SiloParams`` words, its cached packing, its scene builder)
  discharging with YADE's engines only: no sampling, no logging, no energy accumulators.
  Grains that fall out are not removed during the timed window (they fly free, a small
  cost), so the number is, if anything, slightly high.
* ``column``: no stepping; the settled packing of ``SiloParams`` (from the cache, built when
  missing) measured: bulk (the paper's rho_b), core and orifice-region packing fractions,
  and the fill's wall time per phase from its note (the fill-cost levers).
* ``lever``: the bare silo with one change of the side wall (``wall_rows``: that many rows of
  tall facets in place of the packing's rings) or of the collider (``verlet``).

``recreate=N`` (bare silo): every N steps of the window, the interaction container is emptied and the
collider rebuilds it in one sweep (one step of 1e-30 s with the integrator off: nothing moves, the
time does not change), each real
contact gets its geometry and physics back (``history=reuse``: the same objects; ``history=copy``: new
objects with the same attributes, allocated in the sweep's order) and its ``iterMadeReal`` shifted by
that step (the contact law tells a fresh contact by it), and a contact the rebuild's step made real is
left to start afresh in the next step, as it would have; the window's time includes the rebuilds
(``recreate_s``).  ``check=1``: before
the window, whether one step after a rebuild gives every contact the force it has one step without it,
bit for bit (``check_max_force_difference_N``, ``check_contacts``).

``checkpoint=1`` (bare silo): after the window, the time and size of one checkpoint of the
scene (``sim.checkpoint``: write, then reload).  ``profile=FILE``: Linux ``perf record`` (CPU-clock
samples of this process, no hardware counters needed) over the timed window only, into FILE
(``analysis.drivers.speed_profile`` splits it by function).  Every case reports the anonymous
memory backed by transparent huge pages at the end of the window (``/proc/self/smaps_rollup``),
so a run with ``GLIBC_TUNABLES=glibc.malloc.hugetlb=1`` shows whether it got any.  Each scene steps ``warm`` steps, then times ``steps`` steps with YADE's engine timing on and
writes one JSON object: grain-steps per second, real contacts, contact candidates,
collider runs, engine times.  Nothing here is used by a discharge run.
"""
import json
import math
import os
import sys
import time

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0] if sys.argv and sys.argv[0].endswith(".py")
                                                             else __file__)))
try:
    import yade_scripts  # noqa: F401
except ImportError:
    sys.path.insert(0, REPO_ROOT)

from yade import utils  # noqa: E402
from yade.wrapper import (Bo1_Sphere_Aabb, Bo1_Wall_Aabb, Facet, ForceResetter, FrictMat,  # noqa: E402
                          Ig2_Sphere_Sphere_ScGeom, Ig2_Wall_Sphere_ScGeom, InsertionSortCollider, InteractionLoop,
                          Ip2_FrictMat_FrictMat_MindlinPhys, Law2_ScGeom_MindlinPhys_Mindlin, NewtonIntegrator,
                          Omega, Sphere)

from yade_scripts.contract import SiloParams  # noqa: E402
from yade_scripts.contract.paths import results_path  # noqa: E402
from yade_scripts.contract.words import split_words  # noqa: E402

O = Omega()
OPTIONS = {"scene": "bare", "grains": "2000", "steps": "4000", "warm": "2000", "out": "", "wall_rows": "0", "checkpoint": "0",
           "verlet": "", "profile": "", "recreate": "0", "history": "reuse", "check": "0", "cache_dir": results_path("cache", root=REPO_ROOT)}


def box(p, n: int, verlet: float) -> None:
    """n grains poured into a square box of six walls and settled with numerical damping."""
    r = p.grain_radius
    side = 12 * p.grain_diameter * math.sqrt(n / 2000.0) ** (2 / 3)   # keeps the column about 14 d tall at 2000
    height = n * math.pi / 6 * p.grain_diameter ** 3 / (0.2 * side * side)   # a cloud makeCloud can fill
    mat = O.materials.append(FrictMat(young=p.young_modulus, poisson=p.poisson_ratio, density=p.grain_density,
                                      frictionAngle=math.atan(p.friction_grain)))
    for axis in range(3):
        for pos in (0.0, side if axis < 2 else 4 * height):
            O.bodies.append(utils.wall(pos, axis=axis, material=mat))
    from yade import pack
    sp = pack.SpherePack()
    sp.makeCloud((r, r, r), (side - r, side - r, height), rMean=r, rRelFuzz=0, num=n, seed=1)
    for c, _ in sp:
        O.bodies.append(utils.sphere(c, r, material=mat))
    b = p.damping_ratio
    O.engines = [ForceResetter(),
                 InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()], verletDist=verlet * r, label="collider"),
                 InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()],
                                 [Ip2_FrictMat_FrictMat_MindlinPhys(betan=b, betas=b)],
                                 [Law2_ScGeom_MindlinPhys_Mindlin()]),
                 NewtonIntegrator(damping=0.5, gravity=(0, 0, -p.gravity), label="newton")]
    O.dt = p.timestep
    while True:
        O.run(2000, True)
        if utils.kineticEnergy() / n < 1e-10:
            break
    O.engines[-1].damping = 0.0


def bare_silo(p, cache_dir: str, wall_rows: int, verlet) -> None:
    """The project's discharge scene, plug open, with YADE's engines only."""
    from yade_scripts.sim import scene
    from yade_scripts.sim.discharge import DischargeRun
    from yade_scripts.sim.packing import load_or_build_packing
    packing, _ = load_or_build_packing(p, cache_dir)
    run = DischargeRun(p, os.devnull, packing)
    geo = run.geo
    if wall_rows > 0:                            # replace the side wall by rows of tall facets
        for fid in geo.side_ids:
            O.bodies.erase(fid)
        h = geo.band_edges[-1]
        geo.side_ids, geo.side_normals, geo.side_band = [], [], []
        geo.p = p.replace(wall_band_height=h / wall_rows)     # the scene builder's own rings, wall_rows of them
        geo.add_side_wall(h, scene.material_id(scene.WALL_MATERIAL))
    if verlet is not None:
        scene.engine("collider").verletDist = verlet * p.grain_radius
    geo.open_plug()
    return run


def column(p, cache_dir: str) -> dict:
    from yade_scripts.measure.column import (core_packing_fraction, free_surface_height,
                                             orifice_region_packing_fraction, packing_fraction_profile)
    from yade_scripts.sim import probes
    from yade_scripts.sim.packing import load_or_build_packing, packing_note
    w0 = time.time()
    packing, cached = load_or_build_packing(p, cache_dir)
    fill_wall = time.time() - w0
    O.load(packing)
    pos, _, _ = probes.grain_state(probes.grain_ids())
    top = float(pos[:, 2].max() + p.grain_radius)
    centres, phi = packing_fraction_profile(pos[:, 2], grain_radius=p.grain_radius, silo_area=p.silo_area, top=top,
                                            dz=0.25 * p.grain_diameter)
    surface, _ = free_surface_height(centres, phi, grain_diameter=p.grain_diameter)
    note = packing_note(packing)
    return {"scene": "column", "packing_key": p.packing_key(), "cached": cached, "fill_wall_s": fill_wall,
            "grains": len(pos), "poured": note["poured"], "phase_wall_time_s": note.get("phase_wall_time_s"),
            "phase_steps": note.get("phase_steps"), "pour_time_s": note["pour_time_s"],
            "bulk_packing_fraction": len(pos) * p.grain_mass / (p.silo_area * surface) / p.grain_density,
            "core_packing_fraction": core_packing_fraction(pos, grain_radius=p.grain_radius, silo_radius=p.silo_radius,
                                                           surface=surface, grain_diameter=p.grain_diameter),
            "orifice_region_packing_fraction": orifice_region_packing_fraction(pos, grain_radius=p.grain_radius,
                                                                               orifice_diameter=p.orifice_diameter)}


def memory_kb() -> dict:
    """Resident and huge-page-backed anonymous memory of this process [kB] (empty where /proc lacks them)."""
    out = {}
    try:
        with open("/proc/self/smaps_rollup") as fh:
            for line in fh:
                key, _, rest = line.partition(":")
                if key in ("Rss", "AnonHugePages"):
                    out[key] = int(rest.split()[0])
    except OSError:
        pass
    return {"rss_kb": out.get("Rss"), "anon_huge_kb": out.get("AnonHugePages")}


def perf_start(path: str):
    """``perf record`` attached to this process (CPU-clock samples), or None without perf or a path."""
    import shutil
    import subprocess
    if not path or not shutil.which("perf"):
        return None
    proc = subprocess.Popen(["perf", "record", "-q", "-e", "cpu-clock", "-F", "499", "-p", str(os.getpid()),
                             "-o", path], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)                       # attached before the window starts
    return proc


def perf_stop(proc) -> None:
    import signal
    if proc is not None:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)


def rebuild_container(history: str) -> int:
    """Empty the interaction container, let the collider rebuild it in one sweep, and give each real
    contact its geometry and physics back (the shear history, the previous normal): returns the number
    of contacts given back.  ``history``: ``reuse`` (the same objects) or ``copy`` (fresh ones)."""
    kept = [(i.id1, i.id2, i.geom, i.phys, i.iterMadeReal) for i in O.interactions if i.isReal]
    it0 = O.iter
    O.interactions.clear()
    newton = [e for e in O.engines if isinstance(e, NewtonIntegrator)][0]
    newton.dead, dt = True, O.dt          # one step without the integrator: the sweep inserts every overlap (the
    O.dt = TINY_DT
    O.step()                              # container is marked dirty); the loop orders each pair as its functor
    newton.dead, O.dt = False, dt         # wants and makes it real (fresh); its forces are reset by the next
    back = 0                              # step's ForceResetter.  Nothing moves and O.time stays; O.iter counts
    #                                       one step more (it cannot be set back)
    shift = O.iter - it0                  # the contact law tells a fresh contact by O.iter == iterMadeReal
    had = {(k[0], k[1]) for k in kept}
    for i in O.interactions:              # a contact the rebuild's step made real is new: it starts afresh in
        if i.isReal and (i.id1, i.id2) not in had and (i.id2, i.id1) not in had:     # the next step
            i.geom, i.phys = None, None
    for id1, id2, geom, phys, made_real in kept:
        try:
            i = O.interactions[id1, id2]
        except IndexError:                # the sweep did not insert the pair
            MISSED["not inserted"] = MISSED.get("not inserted", 0) + 1
            continue
        if i.id1 != id1:                  # inserted in the other order: cannot take a geometry made for this one
            MISSED["swapped"] = MISSED.get("swapped", 0) + 1
            continue
        if history == "copy":
            geom, phys = type(geom)(**geom.dict()), type(phys)(**phys.dict())
        i.geom, i.phys = geom, phys
        i.iterMadeReal = made_real + shift
        _GIVEN_BACK.append((geom, phys))
        back += 1
    return back


#: every geometry and physics object handed back to YADE from Python.  boost::python gives YADE a pointer
#: whose deleter drops a Python reference; YADE drops it inside a step, without the GIL, when the contact
#: ends, and that must never be the last reference (a crash): this list holds one for the process's life.
_GIVEN_BACK = []
#: the rebuild step's time step: far below the resolution of O.time, so the time is not moved (O.time cannot
#: be set back), and positive, which the collider's sweep needs (at 0 it stops finding new contacts)
TINY_DT = 1e-30
#: contacts a rebuild could not give back, by reason (none expected)
MISSED = {}


def contact_forces() -> dict:
    """(id1, id2) -> (normal force, shear force) of every real contact, as tuples."""
    return {(i.id1, i.id2): (tuple(i.phys.normalForce), tuple(i.phys.shearForce)) for i in O.interactions if i.isReal}


def rebuild_check(history: str) -> dict:
    """One step without and one step after a rebuild, from the same state: the largest difference of a
    contact's force between the two (0 if the rebuild keeps every contact's history bit for bit)."""
    O.saveTmp("rebuild-check")
    O.loadTmp("rebuild-check")            # both branches from the saved state (loading rounds nothing away twice)
    O.step()
    plain = contact_forces()
    O.loadTmp("rebuild-check")
    back = rebuild_container(history)
    O.step()
    rebuilt = contact_forces()
    O.loadTmp("rebuild-check")
    common = set(plain) & set(rebuilt)
    worst = max((max(abs(a - b) for a, b in zip(plain[k][0] + plain[k][1], rebuilt[k][0] + rebuilt[k][1]))
                 for k in common), default=float("nan"))
    return {"check_contacts": len(common), "check_only_one_side": len(set(plain) ^ set(rebuilt)), "given_back": back,
            "check_max_force_difference_N": worst}


def grains() -> int:
    return sum(1 for b in O.bodies if isinstance(b.shape, Sphere))


def main(argv) -> int:
    values, opt = split_words(argv, OPTIONS)
    p = SiloParams.from_dict(values)
    verlet = float(opt["verlet"]) if opt["verlet"] else None
    w0 = time.time()
    if opt["scene"] == "column":
        out = column(p, opt["cache_dir"])
        print("SPEED", json.dumps(out), flush=True)
        if opt["out"]:
            with open(opt["out"], "w") as fh:
                json.dump(out, fh)
        return 0
    if opt["scene"] == "box":
        box(p, int(opt["grains"]), verlet if verlet is not None else p.verlet_fraction)
    elif opt["scene"] in ("bare", "lever"):
        run = bare_silo(p, opt["cache_dir"], int(opt["wall_rows"]), verlet)
    else:
        raise SystemExit(f"scene = {opt['scene']!r}: use box, bare or lever")
    setup = time.time() - w0
    if int(opt["warm"]) > 0:              # O.run(0) would run for ever
        O.run(int(opt["warm"]), True)
    O.timingEnabled = True
    for e in O.engines:
        e.execTime, e.execCount = 0, 0
    col = [e for e in O.engines if e.label == "collider"][0]
    runs0 = col.numAction
    check = rebuild_check(opt["history"]) if opt["check"] == "1" else {}
    n0, steps, every = grains(), int(opt["steps"]), int(opt["recreate"])
    perf = perf_start(opt["profile"])
    rebuild_s, rebuilds = 0.0, 0
    t0 = time.time()
    if every > 0:
        for _ in range(steps // every):
            r0 = time.time()
            rebuild_container(opt["history"])
            rebuild_s, rebuilds = rebuild_s + time.time() - r0, rebuilds + 1
            O.run(every, True)
        if steps % every:
            O.run(steps % every, True)
    else:
        O.run(steps, True)
    wall = time.time() - t0
    memory = memory_kb()
    perf_stop(perf)
    n1 = grains()
    out = {"scene": opt["scene"], "threads": O.numThreads, "grains_start": n0, "grains_end": n1, "steps": steps,
           "wall_s": wall, "setup_s": setup, "grain_steps_per_s": 0.5 * (n0 + n1) * steps / wall,
           "real_contacts": sum(1 for i in O.interactions if i.isReal), "candidates": len(O.interactions),
           "facets": sum(1 for b in O.bodies if isinstance(b.shape, Facet)), "collider_runs": col.numAction - runs0,
           "verlet_fraction": col.verletDist / p.grain_radius, "wall_rows": int(opt["wall_rows"]),
           "engine_s": {(e.label or type(e).__name__): e.execTime * 1e-9 for e in O.engines},
           "profiled": perf is not None, "recreate_every": every, "history": opt["history"], "rebuilds": rebuilds,
           "recreate_s": rebuild_s, "rebuild_missed": sum(MISSED.values()), **memory, **check}
    if opt["checkpoint"] == "1" and opt["scene"] != "box":     # the cost of one checkpoint (write + reload)
        import tempfile
        from yade_scripts.sim.checkpoint import Checkpointer, make_key
        with tempfile.TemporaryDirectory() as tmp:
            ck = Checkpointer(tmp, make_key(p.to_dict()))
            c0 = time.time()
            ck.save(run.state())
            out.update({"checkpoint_s": time.time() - c0, "checkpoint_bytes": ck.size_bytes()})
    print("SPEED", json.dumps(out), flush=True)
    if opt["out"]:
        with open(opt["out"], "w") as fh:
            json.dump(out, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
