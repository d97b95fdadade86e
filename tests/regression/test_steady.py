"""Steady flow at constant head (feed): no grain lost or doubled, and the energy balance closes with W_in.

Frictionless elastic grains (mu = 0, e = 1: every joule of gravity work must reappear) in the
small scene of test_checkpoint.py, 0.1 s of steady flow.  Measured on this scene: the balance
of every grain closes to 0.03 % of the gravity work in a free discharge (results/benchmarks),
while the potential energy brought in by the grains put back (W_in) is about as large as the
gravity work itself, so a balance that forgot W_in would miss by ~100 %.
"""
import os

import numpy as np
import pytest

from test_checkpoint import SMALL, finish, start

from analysis.runs.io import load_run

pytestmark = pytest.mark.yade


@pytest.fixture(scope="module")
def elastic(tmp_path_factory):
    root = tmp_path_factory.mktemp("steady")
    over = {k: v for k, v in SMALL.items() if k != "checkpoint_interval"}
    rc, out = finish(start(str(root / "runs"), str(root / "cache"), name="elastic",
                           **dict(over, stop_time=0.1, restitution=1.0, friction_grain=0.0, friction_wall=0.0,
                                  pour_damping=0.3, checkpoint_interval=0.0)))
    assert rc == 0, out[-3000:]
    return load_run(os.path.join(root, "runs", "elastic"))


def test_every_grain_is_inside_or_in_flight_and_the_ones_that_left_came_back(elastic):
    ts, n0 = elastic.timeseries, elastic.measured["grains"]
    assert np.all(ts["grains_inside"] + ts["grains_in_flight"] == n0)           # none lost, none doubled
    assert ts["grains_put_back"].iloc[-1] == len(elastic.insertions) == len(elastic.removals) > 20
    out = int(elastic.crossings["direction"].sum())
    assert out == len(elastic.removals) + ts["grains_in_flight"].iloc[-1]      # every exit is removed or in flight
    assert np.all(elastic.insertions["z_m"] > 0.5 * elastic.params.fill_height)


def test_the_balance_of_every_grain_closes_with_the_energy_brought_in(elastic):
    ts = elastic.timeseries
    wg, wd, w_in = (float(ts[c].iloc[-1]) for c in ("gravity_work_all_cum_J", "dissipated_all_cum_J",
                                                      "potential_in_cum_J"))
    assert w_in > 0.5 * wg                     # W_in matters: forgetting it would miss by about W_in / W_g
    assert abs(wd) < 5e-3 * wg, f"W_d / W_g = {wd / wg:.2e} for elastic frictionless grains"


def test_grains_put_back_do_not_overlap(elastic):
    # zero overlap by construction (tests/unit/test_feed_steady.py); a grain dropped from 0.25 mm onto
    # the surface overlaps no more than the flowing grains do (< 1 % of d here)
    assert elastic.timeseries["max_overlap_m"].max() < 0.01 * elastic.params.grain_diameter
