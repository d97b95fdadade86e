"""Committed packings: a settled packing as a small file, and its cache entry rebuilt from it.

    yade -n -j 1 -x yade_scripts/tools/packings.py export results/cache/packing-<key>.yade.gz [out_dir]
    yade -n -j 1 -x yade_scripts/tools/packings.py restore results/packings/packing-<key>.npz [cache_dir]

A cached packing (``sim/packing.py``) is YADE's whole saved scene, about 1 kB per grain gzipped
(36 MB for the 38 000 grains of the Ds = 30 mm silo): too large to commit.  ``export`` keeps what
defines it, each grain's centre (float64) and radius and the packing note, in a compressed npz of
about 25 B per grain (``results/packings/``, default out_dir).

``restore`` rebuilds the scene the fill builds: ``sim.packing``'s own pour scene (the same floor,
side wall, materials and engines), its random cloud replaced by the stored grains at rest; then
the grains find their contact forces again at the fill's settle damping until the kinetic energy
per grain is below ``settle_kinetic_energy``, and the scene is saved as the cache entry of the same
packing key, its note marked ``restored`` (with the displacements of the grains while they
re-settled: on a 367-grain packing the median grain moved 5e-5 d, the 99th percentile 1 % d, the
largest, a grain on the free surface, 8 % d).  What the npz does not hold is the contacts' shear history, so a run from a restored
packing starts from the same grains, not from the same bit-for-bit state.  A packing whose key
no longer matches (``FILL_VERSION`` or a packing field changed since it was exported) is refused:
it is not the packing the current code would build.

Exit status: 0 done, 2 refused (bad file, key mismatch, cache entry already there).
"""
import json
import os
import sys

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(
    sys.argv[0] if sys.argv and sys.argv[0].endswith(".py") else __file__))))
try:                                 # PYTHONPATH holds the repository under make and the drivers
    import yade_scripts              # noqa: F401
except ImportError:
    sys.path.insert(0, REPO_ROOT)

import numpy as np  # noqa: E402
from yade.wrapper import Omega  # noqa: E402

from yade_scripts.contract.params import SiloParams  # noqa: E402
from yade_scripts.contract.paths import results_path  # noqa: E402
from yade_scripts.contract.runfiles import atomic_write_bytes, atomic_write_text, npz_bytes  # noqa: E402
from yade_scripts.sim import packing, probes, scene  # noqa: E402

O = Omega()
PACKINGS_DIR = results_path("packings", root=REPO_ROOT)
CACHE_DIR = results_path("cache", root=REPO_ROOT)


class Refused(Exception):
    pass


def _key_of(path: str, suffix: str) -> str:
    base = os.path.basename(path)
    if not (base.startswith("packing-") and base.endswith(suffix)):
        raise Refused(f"{path}: not a packing file (packing-<key>{suffix})")
    return base[len("packing-"):-len(suffix)]


def export(path: str, out_dir: str = PACKINGS_DIR) -> str:
    """The grains of a cached packing (``packing-<key>.yade.gz`` and its note) as ``packing-<key>.npz``."""
    key = _key_of(path, ".yade.gz")
    note = packing.packing_note(path)
    if note.get("packing_key") != key:
        raise Refused(f"{path}: its note is for packing {note.get('packing_key')!r}, not {key!r}")
    O.load(path)
    ids = probes.grain_ids()
    pos, _, _ = probes.grain_state(ids)
    radius = np.array([O.bodies[i].shape.radius for i in ids])
    if len(ids) != note["grains"]:
        raise Refused(f"{path}: {len(ids)} grains in the scene, {note['grains']} in its note")
    os.makedirs(out_dir, exist_ok=True)
    out = os.path.join(out_dir, f"packing-{key}.npz")
    atomic_write_bytes(out, npz_bytes({"position_m": pos, "radius_m": radius, "note": np.array(json.dumps(note))}))
    print(f"[packings] {len(ids)} grains of {os.path.basename(path)} -> {out} "
          f"({os.path.getsize(out) / 1e6:.2f} MB)", flush=True)
    return out


def read(path: str) -> tuple:
    """(positions [m], radii [m], note) of an exported packing; Refused for a file that is not one."""
    try:
        with np.load(path, allow_pickle=False) as z:
            pos, radius, note = np.asarray(z["position_m"], float), np.asarray(z["radius_m"], float), json.loads(str(z["note"]))
    except (OSError, ValueError, KeyError) as exc:
        raise Refused(f"{path}: not a readable packing file ({exc})") from None
    if pos.ndim != 2 or pos.shape[1] != 3 or len(radius) != len(pos) or len(pos) != note.get("grains"):
        raise Refused(f"{path}: {pos.shape} positions and {len(radius)} radii for {note.get('grains')} grains")
    if not np.all(np.isfinite(pos)):
        raise Refused(f"{path}: non-finite grain positions")
    return pos, radius, note


def restore(path: str, cache_dir: str = CACHE_DIR) -> str:
    """The cache entry ``<cache_dir>/packing-<key>.yade.gz`` rebuilt from an exported packing."""
    key = _key_of(path, ".npz")
    pos, radius, note = read(path)
    p = SiloParams(**note["parameters"])
    if p.packing_key() != key or note.get("packing_key") != key:
        raise Refused(f"{path}: exported as packing {key}, but its parameters give {p.packing_key()} with the "
                      "fill version of this checkout (FILL_VERSION or a packing field changed): refill instead")
    if not np.allclose(radius, p.grain_radius, rtol=1e-9):
        raise Refused(f"{path}: grain radii {radius.min():.4g}-{radius.max():.4g} m, the parameters say {p.grain_radius:g} m")
    target = packing.packing_path(p, cache_dir)
    if os.path.exists(target):
        raise Refused(f"{target} exists: nothing to restore")
    packing._pour_cloud(p)                       # the fill's own scene: floor, side wall, engines (and a cloud)
    cloud = probes.grain_ids()
    material = O.bodies[cloud[0]].material
    for i in cloud:
        O.bodies.erase(i)
    ids = [scene.add_grain(p, tuple(x), material) for x in pos]
    ke = packing.settle(p, ids, p.settle_damping, p.settle_max_time, "restore")
    now, _, _ = probes.grain_state(ids)
    shift = np.linalg.norm(now - pos, axis=1) / p.grain_diameter
    moved = float(shift.max()) * p.grain_diameter
    os.makedirs(cache_dir, exist_ok=True)
    note = dict(note, restored={"from": os.path.relpath(path, REPO_ROOT), "max_displacement_m": moved,
                                "max_displacement_over_d": moved / p.grain_diameter,
                                "median_displacement_over_d": float(np.median(shift)),
                                "p99_displacement_over_d": float(np.percentile(shift, 99)),
                                "kinetic_energy_per_grain_J": ke,
                                "note": "grains placed at their stored centres at rest and re-settled; the "
                                        "contacts' shear history was not stored"})
    # the note first, the scene last: a packing is cached only when both exist (sim.packing), and a restore
    # that dies before the scene leaves a note alone, which the next restore or fill overwrites
    atomic_write_text(target.replace(".yade.gz", ".json"), json.dumps(note, indent=1))
    tmp = target + f".tmp-{os.getpid()}.yade.gz"
    O.save(tmp)
    os.replace(tmp, target)
    print(f"[packings] restored {len(ids)} grains -> {target} (moves while re-settling: median "
          f"{np.median(shift):.1e} d, 99th percentile {np.percentile(shift, 99):.1e} d, largest {shift.max():.1e} d)",
          flush=True)
    return target


def main(argv: list) -> int:
    if len(argv) not in (2, 3) or argv[0] not in ("export", "restore"):
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    try:
        if argv[0] == "export":
            export(*argv[1:])
        else:
            restore(*argv[1:])
    except Refused as exc:
        print(f"[packings] refused: {exc}", file=sys.stderr, flush=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
