"""Minimal: does ``State.refPos`` travel with a grain that mpy moves from one subdomain to another?

mpy:  mpiexec --allow-run-as-root --oversubscribe -n 3 yade -n -x ref_pos_travels.py

Grains fall in a column split into two slabs along z (worker 2 above worker 1), every fifth grain
given to the other slab's worker, so mpy's median filter moves them to the worker of their slab at its
reallocations (``REALLOCATE_FREQUENCY = 1``).  Each owner writes a
marker (the grain's id, and the step at which it wrote it) into ``refPos`` of the grains it owns,
after the split, between two ``mpirun`` chunks; the next chunks move part of them to the other
worker.  Then every worker checks the markers of the grains it owns now, and the master checks them
again on the merged scene.  Prints ``RESULT`` lines; exits 1 where a marker was lost.
"""
import sys

from yade import mpy as mp
from yade.minieigenHP import Vector3

mp.REALLOCATE_FREQUENCY = 1
O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()], verletDist=0.01,
                                                    avoidSelfInteractionMask=0b100, label="collider"),
             InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom()], [Ip2_FrictMat_FrictMat_FrictPhys()],
                             [Law2_ScGeom_FrictPhys_CundallStrack()]),
             NewtonIntegrator(damping=0.0, gravity=(0, 0, -10), label="newton")]
floor = [O.bodies.append(facet(v, mask=0b111)) for v in (((-2, -2, 0), (2, -2, 0), (2, 2, 0)),
                                                        ((-2, -2, 0), (2, 2, 0), (-2, 2, 0)))]
ids = [O.bodies.append(sphere((x * 0.3 - 0.6, y * 0.3 - 0.6, 0.3 + 0.25 * z), 0.1, mask=0b011))
       for x in range(5) for y in range(5) for z in range(12)]
O.dt = 0.3 * PWaveTimeStep()
if mp.numThreads != 3:
    print("RESULT needs 3 ranks (a master and two workers)")
    sys.exit(2)
zmid = sorted(O.bodies[i].state.pos[2] for i in ids)[len(ids) // 2]
for k, i in enumerate(ids):       # by slab, every fifth grain on the wrong side: the median filter moves them
    below = O.bodies[i].state.pos[2] < zmid
    O.bodies[i].subdomain = (1 if below else 2) if k % 5 else (2 if below else 1)
for f in floor:
    O.bodies[f].subdomain = 0
mp.mpirun(1)                        # the split, one step


def owned():
    return [b for b in O.bodies if b is not None and isinstance(b.shape, Sphere) and b.subdomain == mp.rank]


marked = {}
if mp.rank > 0:
    for b in owned():
        b.state.refPos = Vector3(b.id, mp.rank, O.iter)       # the owner's marker
        marked[b.id] = mp.rank
mp.mpirun(3000)                     # the grains fall; the misplaced ones move to their slab's worker
bad, moved = [], 0
if mp.rank > 0:
    for b in owned():
        rp = b.state.refPos
        if int(round(rp[0])) != b.id or int(round(rp[1])) not in (1, 2):
            bad.append((b.id, tuple(rp)))
        elif int(round(rp[1])) != mp.rank:
            moved += 1
all_bad = mp.comm.gather(bad, root=0)
all_moved = mp.comm.gather(moved, root=0)
mp.mergeScene()
if mp.rank == 0:
    merged_bad = [(i, tuple(O.bodies[i].state.refPos)) for i in ids
                  if int(round(O.bodies[i].state.refPos[0])) != i]
    lost = sum(len(b) for b in all_bad)
    print(f"RESULT refPos: {sum(all_moved)} grains changed owner after their owner marked them; "
          f"{lost} owned grains with a lost marker {all_bad[1][:3] + all_bad[2][:3]}; "
          f"{len(merged_bad)} lost on the merged scene {merged_bad[:3]}")
    sys.exit(1 if lost or merged_bad or not sum(all_moved) else 0)
