"""The regression tier's committed packings are this code's packings (no YADE).

A fill-version or packing-field change gives the test scenes new keys; the frictionless tests would then
fill again (minutes each) instead of restoring: this fails first and names ``make test-packings``."""
import glob
import os
import sys

REGRESSION = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "regression")
sys.path.insert(0, REGRESSION)
import scenes  # noqa: E402


def test_every_committed_scene_has_a_packing_of_this_codes_key():
    missing = [name for name in scenes.COMMITTED_PACKINGS if not os.path.exists(scenes.committed_packing_file(name))]
    assert not missing, f"no committed packing of this code for {missing}: run `make test-packings`"


def test_no_committed_packing_is_left_of_another_key():
    wanted = {scenes.committed_packing_file(name) for name in scenes.COMMITTED_PACKINGS}
    extra = sorted(set(glob.glob(os.path.join(scenes.PACKINGS_DIR, "packing-*.npz"))) - wanted)
    assert not extra, f"committed packings of no current scene: {extra} (`make test-packings` removes them)"


def test_the_keys_differ_with_the_physics_they_are_filled_with():
    keys = {name: scenes.packing_key(**fields) for name, fields in scenes.COMMITTED_PACKINGS.items()}
    assert len(set(keys.values())) == len(keys), keys
    assert scenes.packing_key() not in keys.values()
