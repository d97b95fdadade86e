"""Probe: how much of a large scene's per-step cost is the order of YADE's interaction container?

    yade -n -j 1 -x yade_scripts/tools/container_order.py SCENE.yade.gz [STEPS] [LATER_STEPS]

Loads a saved scene (a cached packing or a run's checkpoint), times ``STEPS`` steps as loaded,
then clears every interaction so that the collider recreates them all at once in its sweep order
(the contacts lose their shear history: a measurement, not a protocol), and times ``STEPS`` steps
again at once and after each of ``LATER_STEPS`` more steps, to see how fast the advantage decays
as the grains move.  Prints one line per measurement: wall time per step, grain-steps/s and
YADE's per-engine times.  Findings: ``results/benchmarks/speed/container-order.md``.
"""
import sys
import time

from yade import timing
from yade.wrapper import Omega, Sphere

O = Omega()


def grains() -> int:
    return sum(1 for b in O.bodies if b is not None and isinstance(b.shape, Sphere))


def measure(label: str, steps: int) -> None:
    O.run(40, True)                 # the collider's first run after a change is not timed
    timing.reset()
    wall = time.time()
    O.run(steps, True)
    wall = time.time() - wall
    n, real = grains(), O.interactions.countReal()
    engines = " ".join(f"{e.label or type(e).__name__}={e.execTime * 1e-9:.2f}s" for e in O.engines
                       if e.execTime * 1e-9 > 0.05)
    print(f"{label:14s} grains {n} real {real} entries {len(O.interactions)} "
          f"wall/step {1e3 * wall / steps:.1f} ms  grain-steps/s {n * steps / wall:.3g}  {engines}", flush=True)


def main(argv) -> None:
    if len(argv) < 2:
        raise SystemExit(__doc__)
    path = argv[1]
    steps = int(argv[2]) if len(argv) > 2 else 100
    later = [int(s) for s in argv[3].split(",")] if len(argv) > 3 else [300, 1000]
    O.load(path)
    O.timingEnabled = True
    measure("as loaded", steps)
    O.interactions.clear()
    measure("recreated", steps)
    done = 40 + steps
    for n in later:
        O.run(max(0, n - done), True)
        done = max(done, n)
        measure(f"recreated+{done}", steps)
        done += 40 + steps


main(sys.argv)
