"""Minimal: facets whose groupMask lacks bit 1 are invisible to mpy's workers (grains fall through).
serial: yade -n -x min_mask.py MASK      mpy: mpiexec --allow-run-as-root --oversubscribe -n 3 yade -n -x min_mask.py MASK
MASK = 6 (the project's WALL_MASK 0b110: fails under mpy) or 7 (0b111: works).  Spheres carry 0b011."""
import sys
from yade import mpy as mp
wall_mask = int(sys.argv[1]) if len(sys.argv) > 1 else 6
O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()], verletDist=0.01, avoidSelfInteractionMask=0b100, label="collider"),
             InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom()], [Ip2_FrictMat_FrictMat_FrictPhys()], [Law2_ScGeom_FrictPhys_CundallStrack()]),
             NewtonIntegrator(damping=0.3, gravity=(0, 0, -10), label="newton")]
floor = [O.bodies.append(facet(v, mask=wall_mask)) for v in (((-2, -2, 0), (2, -2, 0), (2, 2, 0)), ((-2, -2, 0), (2, 2, 0), (-2, 2, 0)))]
ids = [O.bodies.append(sphere((x * 0.3 - 1.2, y * 0.3 - 1.2, 0.2), 0.1, mask=0b011)) for x in range(9) for y in range(9)]
O.dt = 0.3 * PWaveTimeStep()
if mp.numThreads > 1:
    for i in ids:
        O.bodies[i].subdomain = 1 + int(O.bodies[i].state.pos[0] > 0) % (mp.numThreads - 1)
    mp.mpirun(3000)
else:
    O.run(3000, True)
mine = [b for b in O.bodies if isinstance(b.shape, Sphere) and (mp.numThreads == 1 or b.subdomain == mp.rank)]
zmin = min([b.state.pos[2] for b in mine] or [9.0])
zmin = mp.comm.allreduce(zmin, op=mp.MPI.MIN) if mp.numThreads > 1 else zmin
fz = O.forces.f(floor[0])[2] + O.forces.f(floor[1])[2]   # master: the total (mp.ACCUMULATE_FORCES is True by default)
fzw = mp.comm.allreduce(fz if mp.rank > 0 else 0.0) if mp.numThreads > 1 else fz   # sum of the workers' partials
if mp.rank == 0:
    print(f"RESULT np={mp.numThreads} wall_mask={wall_mask:#05b}: lowest sphere z = {zmin:.3f} (radius 0.1; < 0 means it fell through), "
          f"floor force z on master = {fz:.3f}, sum of workers' partials = {fzw:.3f}, weight = {sum(O.bodies[i].state.mass for i in ids) * 10 if mp.numThreads == 1 else 'n/a'}")
