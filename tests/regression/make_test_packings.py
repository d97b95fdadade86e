"""Rewrite the committed packings of the regression tier (``packings/``, ``scenes.COMMITTED_PACKINGS``).

    make test-packings     (a frictionless and an elastic fill of the test scene: about 4 minutes)

Each scene is filled (``fill_only=1``, one thread) into a fresh cache and exported to
``packings/packing-<key>.npz``; files of other keys (a fill version or a packing field that has
changed since) are removed.  The unit tier checks that a file of this code's key is there for every scene.
"""
import glob
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from scenes import COMMITTED_PACKINGS, PACKINGS_DIR, committed_packing_file, packing_key, run_yade, scene_words  # noqa: E402


def _ok(proc, what):
    if proc.returncode != 0:
        sys.exit(f"{what} failed (rc {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")


def main():
    os.makedirs(PACKINGS_DIR, exist_ok=True)
    wanted = {committed_packing_file(name) for name in COMMITTED_PACKINGS}
    with tempfile.TemporaryDirectory() as root:
        for name, fields in COMMITTED_PACKINGS.items():
            cache = os.path.join(root, "cache")
            words = scene_words(name, **fields) + ["fill_only=1", f"cache_dir={cache}", f"results_dir={root}/runs"]
            _ok(run_yade("silo_run.py", words, timeout=900), f"the {name} fill")
            key = packing_key(**fields)
            _ok(run_yade(os.path.join("tools", "packings.py"),
                         ["export", os.path.join(cache, f"packing-{key}.yade.gz"), PACKINGS_DIR]), f"the {name} export")
            print(f"[test-packings] {name}: packing-{key}.npz", flush=True)
    for stale in sorted(set(glob.glob(os.path.join(PACKINGS_DIR, "packing-*.npz"))) - wanted):
        os.remove(stale)
        print(f"[test-packings] removed {os.path.basename(stale)} (not a packing of this code)", flush=True)


if __name__ == "__main__":
    main()
