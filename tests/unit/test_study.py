"""Study tables: every row is a valid parameter set; complete runs are not rerun."""
import glob
import json
import os

import pytest

from yade_scripts import study

TABLES = sorted(glob.glob(os.path.join(os.path.dirname(study.__file__), "studies", "*.table")))


@pytest.mark.parametrize("table", TABLES, ids=os.path.basename)
def test_every_row_is_valid_and_keeps_ds_over_2_5_do(table):
    header, rows = study.read_table(table)
    assert rows and "description" in header
    names = set()
    for row in rows:
        p = study.row_params(row)
        assert p.silo_diameter >= 2.5 * p.orifice_diameter
        names.add(p.name)
    assert len(names) == len(rows), "two rows would write the same run folder"


def test_orifice_pilot_rows_share_one_packing():
    rows = study.read_table([t for t in TABLES if t.endswith("orifice-pilot.table")][0])[1]
    assert len({study.row_params(r).packing_key() for r in rows}) == 1


def test_status_tells_complete_from_interrupted(tmp_path):
    p = study.row_params({"orifice_diameter": "4e-3", "silo_diameter": "10e-3"})
    assert study.status(str(tmp_path), p) == "missing"
    os.makedirs(tmp_path / p.name)
    (tmp_path / p.name / "meta.json").write_text(json.dumps({"status": "interrupted"}))
    assert study.status(str(tmp_path), p) == "interrupted"
    (tmp_path / p.name / "meta.json").write_text(json.dumps({"status": "complete"}))
    assert study.status(str(tmp_path), p) == "complete"
