"""Regression tier: frictionless short discharges of the test scene in YADE, where the energy balance (Approach 2)
can be held against YADE's own dashpot work (Approach 1): without a lid, with the surcharge's lid, and with
elastic grains.  Apart from test_discharge.py so that the xdist workers share the tier (these do not need the
baseline discharge).  Their packings are the committed ones (``packings/``, restored into the tier's cache):
a frictionless fill takes minutes, its restore seconds.  Tolerances are stated beside each test.
"""
import math
import os

import numpy as np
import pytest

from scenes import COMMITTED_PACKINGS, discharge, restore_packing

from analysis.measures.energy import approach_comparison, surcharge_work
from analysis.runs.io import load_run

pytestmark = pytest.mark.yade

FRICTIONLESS, ELASTIC = COMMITTED_PACKINGS["frictionless"], COMMITTED_PACKINGS["elastic"]


@pytest.fixture(scope="module", autouse=True)
def committed_packings(workdir):
    """The frictionless and the elastic packing in the tier's cache, restored from the committed files."""
    for name in ("frictionless", "elastic"):
        restore_packing(name, os.path.join(workdir, "cache"))


def test_energy_balance_mu0_approach2_equals_yade_damping(workdir):
    """mu = 0: the balance (Approach 2) and YADE's accumulated dashpot work (Approach 1) agree.

    Tolerance 2 %: YADE's counters integrate F.v per step while Approach 2 differences
    sampled energies; measured 0.58 % on this scene over 0.05 s of discharge and 0.6 % over 0.1 s (0.3 % in
    the yade-notes, longer run).  Over 0.05 s the dissipation is already 55 % of the gravity work, so a term
    left out or counted twice misses by far more than 2 %; the shorter run costs a third of the longer one.
    """
    run = load_run(discharge(os.path.join(workdir, "runs"), "mu0", **FRICTIONLESS,
                             contact_dissipation=True, stop_time=0.05))
    assert run.meta["packing_reused"], "the committed frictionless packing was not used"
    c = approach_comparison(run)
    assert c["friction_J"] == pytest.approx(0.0, abs=1e-12)
    assert c["approach2_J"] > 0.05 * c["gravity_work_J"]
    assert abs(c["relative_difference"]) < 0.02, c


def test_a_surcharge_lid_rests_on_the_grains_with_its_load_and_its_work_closes_the_balance(workdir):
    """P = 2 kPa on the mu = 0 scene of the test above (its packing): the settled lid is held by the
    grains with its load P As, the base holds weight + load, and Approach 2 with the lid's work W_P
    agrees with YADE's dashpot work to the same 2 % as without a lid.  W_P is several times W_g here,
    so leaving it out (or counting it twice) misses by far more than 2 %.  The static balances: the lid
    0.1 % (measured 0.009 % and 0.03 % on two packings of this scene; the lid's own weight, if it were
    left out of the load, is 0.7 % of P As here), base and wall the base's own 0.5 % (test_physics;
    measured 0.03 % and 0.13 %; the load, left out, is 92 % of what they hold; the lid's weight counted twice,
    0.64 %, only just).  The logged work is the
    grains' force on the lid integrated over its descent to 5 % (trapezoids over 2.5-ms samples of a force
    that rattles between them: measured 0.5 % and 2.1 % on the two packings, 0.08 % at 1 kPa with friction)."""
    p = 2.0e3
    run = load_run(discharge(os.path.join(workdir, "runs"), "lid", **FRICTIONLESS,
                             contact_dissipation=True, stop_time=0.05, surcharge_pressure=p, timestep_fraction=0.25))
    assert run.meta["packing_reused"], "the committed frictionless packing was not used"
    s, m = run.meta["surcharge"], run.measured
    assert s["load_N"] == pytest.approx(p * math.pi * (0.5 * run.params.silo_diameter) ** 2, rel=1e-12)
    assert s["settled_lid_grain_force_N"] == pytest.approx(s["load_N"], rel=0.001), s
    assert m["settled_base_force_N"] + m["settled_wall_force_z_N"] == pytest.approx(m["weight_N"] + s["load_N"], rel=0.005), (m, s)
    ts = run.timeseries
    assert (ts["lid_grain_force_N"] > 0).all(), "the lid left the grains"
    assert np.all(np.diff(ts["lid_height_m"]) < 0), "the lid must come down as the column empties"
    f, z = ts["lid_grain_force_N"].to_numpy(), ts["lid_height_m"].to_numpy()
    work = float(np.sum(0.5 * (f[1:] + f[:-1]) * -np.diff(z)))
    assert work == pytest.approx(float(surcharge_work(run).iloc[-1]), rel=0.05)
    c = approach_comparison(run)
    w_p = float(ts["lid_work_cum_J"].iloc[-1])
    assert w_p > 2 * c["gravity_work_all_J"], (w_p, c)
    assert abs(c["relative_difference"]) < 0.02, c


def test_elastic_frictionless_grains_dissipate_nearly_nothing(workdir):
    """mu = 0 and e = 1: no dissipative force remains, so both balances must close to ~0.

    Every grain of the simulation: |W_d| < 0.2 % of the gravity work (measured 0.027 % and
    0.012 % at dt = 0.3 t_R, the leapfrog scheme's error).  The system above the orifice
    plane also exchanges work with the grains just below it through contacts across the
    plane, which its balance (the paper's) counts in W_d: measured 5.5 % of its W_g with
    2.5 ms samples and 8.2 % with 0.5 ms samples (so not the reconstruction of the
    crossings); its tolerance is 15 %, far below W_out (43 % of W_g here), whose omission it
    must catch.  A missing or double-counted term exceeds either tolerance.
    """
    run = load_run(discharge(os.path.join(workdir, "runs"), "elastic", **ELASTIC, stop_time=0.1))
    assert run.meta["packing_reused"], "the committed elastic packing was not used"
    ts = run.timeseries
    wg, wd = ts["gravity_work_all_cum_J"].iloc[-1], ts["dissipated_all_cum_J"].iloc[-1]
    assert wg > 0
    assert abs(wd) < 0.002 * wg, (wd, wg)
    wg, wd, wout = ts["gravity_work_cum_J"].iloc[-1], ts["dissipated_cum_J"].iloc[-1], ts["kinetic_out_cum_J"].iloc[-1]
    assert wout > 0.1 * wg                  # grains did cross the plane, carrying energy out
    assert abs(wd) < 0.15 * wg, (wd, wg)
