"""Minimal: mp.bodyErase() before the first mp.mpirun() fails; plain O.bodies.erase() on every rank works then.
mpiexec --allow-run-as-root --oversubscribe -n 3 yade -n -x min_erase_before_split.py [plain]"""
import sys
from yade import mpy as mp
plug = [O.bodies.append(facet(((-1, -1, 0), (1, -1, 0), (0, 1, 0)), mask=0b111))]
floor = [O.bodies.append(facet(((-3, -3, -1), (3, -3, -1), (0, 3, -1)), mask=0b111))]
ids = [O.bodies.append(sphere((x * 0.3 - 0.3, 0, 0.15), 0.1, mask=0b011)) for x in range(3)]
for k, i in enumerate(ids):
    O.bodies[i].subdomain = 1 + k % (mp.numThreads - 1)
O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()], verletDist=0.01, label="collider"),
             InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom()], [Ip2_FrictMat_FrictMat_FrictPhys()], [Law2_ScGeom_FrictPhys_CundallStrack()]),
             NewtonIntegrator(damping=0.3, gravity=(0, 0, -10), label="newton")]   # no time stepper: one dt on every rank
O.dt = 1e-4
if "plain" in sys.argv:
    O.bodies.erase(plug[0])            # the scene is not split yet: every rank erases its own copy
else:
    mp.bodyErase(plug)                 # AttributeError: 'Omega' object has no attribute 'subD'
mp.mpirun(2000)
mine = [b for b in O.bodies if isinstance(b.shape, Sphere) and b.subdomain == mp.rank]
zmin = mp.comm.allreduce(min([b.state.pos[2] for b in mine] or [9.0]), op=mp.MPI.MIN)
if mp.rank == 0:
    print(f"RESULT lowest sphere z = {zmin:.3f} (0.100 = resting on the plug; lower = falling through the opened hole)")
