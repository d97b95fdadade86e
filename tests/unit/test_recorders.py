"""The recorders of a sample against the output schema (no YADE: ``sim.recorders`` reads the scene
only through the sample's probe).

* every column group of timeseries.csv is filled by exactly one recorder, and each recorder's
  groups exist in its table;
* the table writer refuses a row with a column missing or one the schema does not declare
  (a missing key used to become a NaN column without a word);
* a recorder's part over two halves of the grains, reduced, gives its part over all of them:
  the property a decomposed (MPI) scene needs to run the same recorders on each worker.
"""
import os
import types

import numpy as np
import pytest

from yade_scripts.contract import schema
from yade_scripts.contract.params import SiloParams
from yade_scripts.contract.runfiles import write_table
from yade_scripts.sim import recorders
from yade_scripts.sim.recorders import EnergyRecorder, FeedRecorder, MassRecorder, PressureRecorder, Sample


def test_every_group_of_the_time_series_has_exactly_one_recorder():
    owners = {}
    for rec in recorders.RECORDERS:
        for g in rec.groups:
            rec.table.group(g)                       # a group the table does not have raises KeyError
            owners.setdefault((rec.table.file, g), []).append(type(rec).__name__)
    for g in schema.TIMESERIES.groups:
        assert len(owners.get((schema.TIMESERIES.file, g.name), [])) == 1, (g.name, owners)
    assert all(len(v) == 1 for v in owners.values()), owners


def test_the_recorders_on_for_a_run_follow_the_schema_switches():
    lean = SiloParams(log_energy=False, log_pressure=False, contact_dissipation=False, feed=False,
                      log_orifice_profile=False, snapshot_times=(), slice_interval=0.0)
    cols = [c for r in recorders.active(lean) for c in r.columns()]
    assert cols == schema.TIMESERIES.columns(lean)
    full = SiloParams(feed=True, contact_dissipation=True)
    cols = sorted(c for r in recorders.active(full) for c in r.columns())
    assert cols == sorted(schema.TIMESERIES.columns(full))


def _row(p):
    return {c: 1.0 for c in schema.TIMESERIES.columns(p)}


def test_the_table_writer_refuses_a_missing_or_an_unknown_column(tmp_path):
    p = SiloParams()
    write_table(str(tmp_path), schema.TIMESERIES, p, [_row(p)])       # the full row is written
    missing = _row(p)
    del missing["base_force_N"]
    with pytest.raises(ValueError, match=r"missing \['base_force_N'\]"):
        write_table(str(tmp_path), schema.TIMESERIES, p, [missing])
    unknown = dict(_row(p), coordination=3.0)
    with pytest.raises(ValueError, match=r"unknown \['coordination'\]"):
        write_table(str(tmp_path), schema.TIMESERIES, p, [unknown])
    assert os.listdir(tmp_path) == ["timeseries.csv"]     # no temporary file left behind


class _Probe:
    """A stand-in for ``sim.probes``: fixed facet forces and grain stresses."""

    def __init__(self, szz, nfacets):
        self.szz, self.nfacets = dict(szz), nfacets

    def facet_forces(self, ids):
        return np.array([[0.1 * i, -0.2 * i, -0.3 * i] for i in ids], float).reshape(-1, 3)

    def body_stresses_zz(self, ids):
        return [self.szz[i] for i in ids]


def _sample(rng, ids, t=0.1):
    n = len(ids)
    pos = rng.uniform(-0.005, 0.01, (n, 3))
    vel, ang = rng.normal(0, 0.1, (n, 3)), rng.normal(0, 10, (n, 3))
    contacts = {"normal": rng.uniform(), "shear": rng.uniform(), "normal_all": 2.0, "shear_all": 1.0,
                "max_overlap": rng.uniform(), "base_contacts": 3, "base_seam_doubles": 0, "wall_contacts": 5,
                "wall_seam_doubles": 1}
    szz = {i: -rng.uniform(10, 100) for i in ids}
    return Sample(t, list(ids), pos, vel, ang, pos[:, 2] > 0, contacts, _Probe(szz, 4))


def _halves(s):
    k = len(s.ids) // 2
    parts = []
    for sl in (slice(0, k), slice(k, None)):
        half = Sample(s.t, s.ids[sl], s.pos[sl], s.vel[sl], s.ang[sl], s.inside[sl], s.contacts, s.probe)
        parts.append(half)
    return parts


def _fake_run(p):
    geo = types.SimpleNamespace(side_ids=[10, 11], side_normals=np.array([[1.0, 0.0], [0.0, 1.0]]),
                                side_band=[0, 1], band_edges=[0.0, 0.004, 0.008], base_ids=[12], plug_ids=[])
    return types.SimpleNamespace(p=p, geo=geo, inertia=1e-12, bulk_density=1500.0)


@pytest.mark.parametrize("rec", [MassRecorder(), FeedRecorder(), EnergyRecorder()], ids=lambda r: type(r).__name__)
def test_parts_over_two_halves_reduce_to_the_part_over_all_grains(rec):
    rng = np.random.default_rng(4)
    s = _sample(rng, range(40))
    run = _fake_run(SiloParams(feed=True))
    whole = rec.part(run, s)
    a, b = _halves(s)
    pa, pb = rec.part(run, a), rec.part(run, b)
    if isinstance(rec, EnergyRecorder):          # contacts belong to one part only (a worker's own)
        pb = dict(pb, normal=0.0, shear=0.0, normal_all=0.0, shear_all=0.0, max_overlap=0.0)
    reduced = rec.reduce([pa, pb])
    assert set(reduced) == set(whole)
    for k, v in whole.items():
        np.testing.assert_allclose(np.asarray(reduced[k], float), np.asarray(v, float), rtol=1e-12, err_msg=k)


def test_the_pressure_part_reduces_over_grains_and_the_row_has_the_group_columns():
    rng = np.random.default_rng(5)
    s = _sample(rng, range(40))
    p = SiloParams()
    run = _fake_run(p)
    rec = PressureRecorder()
    whole = rec.part(run, s)
    a, b = _halves(s)
    pb = rec.part(run, b)
    pb.update({k: 0 for k in rec.COUNTS}, band_force=[0.0, 0.0], base_fz=0.0, wall_fz=0.0)   # the master's facets once
    reduced = rec.reduce([rec.part(run, a), pb])
    for k in ("band_szz", "bottom_szz", "vz_inside", "grains_inside"):
        np.testing.assert_allclose(np.asarray(reduced[k], float), np.asarray(whole[k], float), rtol=1e-12, err_msg=k)
    run.band_rows, run.plane = [], types.SimpleNamespace(momentum_z_out=0.0)
    row = rec.row(run, s, whole)
    assert sorted(row) == sorted(schema.TIMESERIES.group("pressure"))
    assert len(run.band_rows) == 2 and all(sorted(r) == sorted(schema.WALL_BANDS.columns()) for r in run.band_rows)
