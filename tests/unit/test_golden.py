"""The precision check's arithmetic and its refusal of golden data from another scene or schema."""
import json
import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "regression"))
import precision as P  # noqa: E402


def _golden(tmp_path, **changes):
    doc = {"scene": json.loads(json.dumps(P.PRECISION_SCENE)), "schema_digest": P.schema_digest(), "n": 8,
           "quantities": {q: {"mean": 1.0, "sd": 0.02} for q in P.QUANTITIES}}
    doc.update(changes)
    path = tmp_path / "g.json"
    path.write_text(json.dumps(doc))
    return str(path)


def test_golden_of_this_scene_and_schema_loads(tmp_path):
    assert P.load_golden(_golden(tmp_path))["n"] == 8


def test_golden_of_another_scene_is_refused(tmp_path):
    other = dict(P.PRECISION_SCENE, orifice_diameter=5e-3)
    with pytest.raises(ValueError, match="another scene"):
        P.load_golden(_golden(tmp_path, scene=other))


def test_golden_of_another_schema_is_refused(tmp_path):
    with pytest.raises(ValueError, match="another output schema"):
        P.load_golden(_golden(tmp_path, schema_digest="0123456789abcdef"))


def test_the_committed_golden_file_is_current():
    P.load_golden()          # make golden was run on this scene and schema


def test_z_scores_power_and_detectable_size_agree(tmp_path):
    g = P.load_golden(_golden(tmp_path))
    rows = [{q: 1.05 for q in P.QUANTITIES}, {q: 1.07 for q in P.QUANTITIES}]
    mean, z = P.z_scores(rows, g)["Q_kg_per_s"]
    assert mean == pytest.approx(1.06)
    assert z == pytest.approx(0.06 / (0.02 * (1 / 2 + 1 / 8) ** 0.5))
    # unchanged code: 1 % family-wise over the five quantities, 0.2 % each (Student's t, 7 dof)
    assert P.z_fail(8) == pytest.approx(4.785, abs=2e-3) and P.z_fail(12) == pytest.approx(4.025, abs=2e-3)
    assert P.power(0.0, 0.02, 2, 8) == pytest.approx(0.01 / len(P.QUANTITIES), rel=1e-6)
    size = P.detectable(0.02, 2, 8)
    assert P.power(size, 0.02, 2, 8) == pytest.approx(0.95, abs=1e-6)
    assert P.power(2 * size, 0.02, 2, 8) > 0.999
