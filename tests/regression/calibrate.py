"""The speed calibration of the YADE tier (run by YADE): a fixed amount of contact work, timed.

    yade -n -j 1 -x tests/regression/calibrate.py

1000 grains of the paper's material (d = 1 mm) on a cubic lattice, 0.1 % overlapping their
neighbours, in a box of six walls under gravity, Hertz-Mindlin at 0.3 t_R: 300 steps to warm up,
then 1500 timed.  Prints one line of JSON: ``{"grain_steps_per_s": ...}``.  A few seconds on this
machine; ``budget.py`` turns the figure into the tier's time factor.
"""
import json
import math
import time

from yade import utils
from yade.wrapper import (Bo1_Sphere_Aabb, Bo1_Wall_Aabb, ForceResetter, FrictMat, Ig2_Sphere_Sphere_ScGeom,
                          Ig2_Wall_Sphere_ScGeom, InsertionSortCollider, InteractionLoop,
                          Ip2_FrictMat_FrictMat_MindlinPhys, Law2_ScGeom_MindlinPhys_Mindlin, NewtonIntegrator, Omega)

O = Omega()
d, rho, young, nu = 1e-3, 2500.0, 70e6, 0.25
n_side, steps, warm = 10, 1500, 300
mat = O.materials.append(FrictMat(young=young, poisson=nu, density=rho, frictionAngle=math.atan(0.5)))
a = 0.999 * d
for i in range(n_side):
    for j in range(n_side):
        for k in range(n_side):
            O.bodies.append(utils.sphere(((i + 0.5) * a, (j + 0.5) * a, (k + 0.5) * a), d / 2, material=mat))
side = n_side * a
for axis in range(3):
    for pos in (0.0, side if axis < 2 else 3 * side):
        O.bodies.append(utils.wall(pos, axis=axis, material=mat))
O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()], verletDist=0.15 * d),
             InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()],
                             [Ip2_FrictMat_FrictMat_MindlinPhys(betan=0.0149, betas=0.0149)],
                             [Law2_ScGeom_MindlinPhys_Mindlin()]),
             NewtonIntegrator(damping=0.0, gravity=(0, 0, -9.81))]
shear = young / (2 * (1 + nu))
O.dt = 0.3 * math.pi * d / 2 * math.sqrt(rho / shear) / (0.1631 * nu + 0.8766)
O.run(warm, True)
t0 = time.time()
O.run(steps, True)
wall = time.time() - t0
print(json.dumps({"grain_steps_per_s": n_side ** 3 * steps / wall, "wall_s": wall,
                  "contacts": sum(1 for i in O.interactions if i.isReal)}), flush=True)
