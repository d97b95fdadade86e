"""A committed packing (``yade_scripts/tools/packings.py``): exported small, restored to the same grains.

A tiny packing (Ds 10 mm, z0 5 mm, about 430 grains) is filled, exported to an npz, restored into
another cache and discharged from there; a file that is not a packing and one whose parameters no
longer give its key are refused.  The fill is the golden fill of ``FILL_VERSION`` too: its grains
must equal ``golden/fill.npz`` byte for byte (one thread), so a change to the fill code that moves
a grain fails here and must raise ``FILL_VERSION`` (which orphans the committed packings, honestly).
About 40 s on one core on a fast day.
"""
import json
import os

import numpy as np
import pytest

from scenes import run_yade

from yade_scripts.contract import SiloParams
from yade_scripts.contract.words import to_words

pytestmark = pytest.mark.yade

SCENE = {"silo_diameter": 10.0e-3, "orifice_diameter": 6.0e-3, "fill_height": 5.0e-3, "feed": True,
         "stop_time": 0.02, "profile_window": [0.02, 1.0], "snapshot_times": [], "slice_interval": 0.0,
         "log_pressure": False}
TOOL = os.path.join("tools", "packings.py")


def _words(**over):
    return to_words(SiloParams.from_dict(dict(SCENE, **over)), only_changed=True)


def _ok(proc):
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("packings")
    cache = root / "cache"
    _ok(run_yade("silo_run.py", _words() + [f"cache_dir={cache}", "fill_only=1", f"results_dir={root / 'runs'}"]))
    key = SiloParams.from_dict(SCENE).packing_key()
    _ok(run_yade(TOOL, ["export", str(cache / f"packing-{key}.yade.gz"), str(root / "committed")]))
    return root, key


GOLDEN_FILL = os.path.join(os.path.dirname(os.path.abspath(__file__)), "golden", "fill.npz")


def test_the_fill_of_this_fill_version_is_the_golden_fill_byte_for_byte(exported):
    """The packing key holds ``FILL_VERSION``, not the fill code's text: this is what keeps the two honest.
    Regenerate the golden only together with a new FILL_VERSION: copy the exported npz of this fixture."""
    from yade_scripts.contract.params import FILL_VERSION
    root, key = exported
    with np.load(root / "committed" / f"packing-{key}.npz") as z, np.load(GOLDEN_FILL) as g:
        golden_note = json.loads(str(g["note"]))
        assert golden_note["packing_key"] == key, (
            f"the golden fill is of packing {golden_note['packing_key']}, this scene's key is {key} "
            f"(FILL_VERSION {FILL_VERSION}): regenerate the golden with the new fill version")
        assert z["position_m"].shape == g["position_m"].shape, "another number of grains than the golden fill"
        assert z["position_m"].tobytes() == g["position_m"].tobytes(), (
            f"the fill moved grains (largest {np.abs(z['position_m'] - g['position_m']).max():.3e} m): the fill code "
            f"changed what it builds, so raise FILL_VERSION (now {FILL_VERSION}) and regenerate the golden")
        assert z["radius_m"].tobytes() == g["radius_m"].tobytes()


def test_an_exported_packing_is_small_and_holds_every_grain(exported):
    root, key = exported
    npz = root / "committed" / f"packing-{key}.npz"
    with open(root / "cache" / f"packing-{key}.json") as fh:
        note = json.load(fh)
    z = np.load(npz)
    assert z["position_m"].shape == (note["grains"], 3) and json.loads(str(z["note"])) == note
    assert os.path.getsize(npz) < 40 * note["grains"]                     # bytes per grain
    assert os.path.getsize(npz) < 0.2 * os.path.getsize(root / "cache" / f"packing-{key}.yade.gz")


def test_a_restored_packing_is_the_same_grains_and_a_run_starts_from_it(exported):
    root, key = exported
    npz = root / "committed" / f"packing-{key}.npz"
    fresh = root / "fresh_cache"
    _ok(run_yade(TOOL, ["restore", str(npz), str(fresh)]))
    with open(fresh / f"packing-{key}.json") as fh:
        note = json.load(fh)
    r = note["restored"]
    # the grains re-settle where they were: the bulk does not move, a free-surface grain may roll a little
    assert r["median_displacement_over_d"] < 1e-3 and r["p99_displacement_over_d"] < 0.05
    assert r["max_displacement_over_d"] < 0.25
    assert r["kinetic_energy_per_grain_J"] < SiloParams.from_dict(SCENE).settle_kinetic_energy
    proc = _ok(run_yade("silo_run.py", _words() + [f"cache_dir={fresh}", f"results_dir={root / 'runs'}"]))
    assert "no cached packing" not in proc.stdout                          # it used the restored one
    with open(root / "runs" / SiloParams.from_dict(SCENE).name / "meta.json") as fh:
        meta = json.load(fh)
    assert meta["status"] == "complete" and meta["grains"] == note["grains"] and meta["packing_reused"] is True
    again = run_yade(TOOL, ["restore", str(npz), str(fresh)])              # never overwrites a cache entry
    assert again.returncode == 2 and "exists" in again.stderr


def test_a_file_that_is_not_a_packing_or_not_this_codes_packing_is_refused(exported):
    root, key = exported
    bad = root / f"packing-{key}.npz"
    bad.write_bytes(b"not an npz")
    proc = run_yade(TOOL, ["restore", str(bad), str(root / "c2")])
    assert proc.returncode == 2 and "not a readable packing file" in proc.stderr
    z = np.load(root / "committed" / f"packing-{key}.npz")
    note = json.loads(str(z["note"]))
    note["parameters"]["friction_grain"] = 0.4                            # no longer the packing of its key
    other = root / "other" / f"packing-{key}.npz"
    other.parent.mkdir()
    np.savez_compressed(other, position_m=z["position_m"], radius_m=z["radius_m"], note=np.array(json.dumps(note)))
    proc = run_yade(TOOL, ["restore", str(other), str(root / "c3")])
    assert proc.returncode == 2 and "refill instead" in proc.stderr
    assert not os.path.exists(root / "c3" / f"packing-{key}.yade.gz")
