"""Regression tier: the paper's definitions on the baseline discharge.

The system of the energy balance is the grains above the orifice plane; forces on the
base and the wall must hold the weight; the wall and its contacts carry over from the
fill into the discharge.
"""
import math

import numpy as np
import pytest

from analysis.runs.io import load_run  # noqa: F401  (the fixtures load runs)

pytestmark = pytest.mark.yade


def test_the_settled_weight_is_held_by_base_plug_and_wall(baseline):
    """Static balance with the plug in: base + plug + wall vertical force = weight, within 0.5 %."""
    m = baseline.measured
    support = m["settled_base_force_N"] + m["settled_wall_force_z_N"]
    assert support == pytest.approx(m["weight_N"], rel=0.005), m


def test_the_wall_and_its_contacts_carry_over_from_the_fill(baseline):
    """The side wall is the fill's, with its contacts: it holds (or pulls) part of the weight at once.

    A wall rebuilt at the plug switch starts with no tangential springs, so its vertical
    force is nearly zero; here it is measured at several per cent of the weight.
    """
    m = baseline.measured
    assert m["wall_contacts_kept"] == 1
    assert abs(m["settled_wall_force_z_N"]) > 0.02 * m["weight_N"], m


def test_kinetic_energy_out_is_the_sum_over_the_crossings(baseline):
    ts, c = baseline.timeseries, baseline.crossings
    kin = float(np.sum(c["direction"] * (c["kinetic_translational_J"] + c["kinetic_rotational_J"])))
    assert ts["kinetic_out_cum_J"].iloc[-1] == pytest.approx(kin, rel=1e-6)
    mom = float(np.sum(c["direction"] * c["mass_kg"] * c["vz_m_per_s"]))
    assert ts["momentum_z_out_cum_kg_m_per_s"].iloc[-1] == pytest.approx(mom, rel=1e-6)
    assert (ts["discharged_mass_kg"].iloc[-1] == pytest.approx(float(np.sum(c["direction"] * c["mass_kg"])), rel=1e-9))
    # the paper's system: what leaves it is far less than what falls to the removal plane
    assert ts["kinetic_out_cum_J"].iloc[-1] < 0.6 * ts["kinetic_removed_cum_J"].iloc[-1]


def test_momentum_balance_during_the_discharge(baseline):
    """M g = F_base + F_wall - dP/dt - (momentum carried out)/dt, on average over the discharge.

    The forces are instantaneous samples, so the residual is noisy (about 7 % of M g per
    sample here); the tolerance is four standard errors of its mean from eight blocks of
    samples, measured on this run.
    """
    ts = baseline.timeseries[baseline.timeseries["time_s"] > 0]
    g = baseline.params.gravity
    t = ts["time_s"].to_numpy()
    span = t[-1] - t[0]
    dp = (ts["momentum_z_inside_kg_m_per_s"].iloc[-1] - ts["momentum_z_inside_kg_m_per_s"].iloc[0]) / span
    dpi = (ts["momentum_z_out_cum_kg_m_per_s"].iloc[-1] - ts["momentum_z_out_cum_kg_m_per_s"].iloc[0]) / span
    resid = (ts["base_force_N"] + ts["wall_force_z_N"] - ts["mass_inside_kg"] * g).to_numpy()
    mg = float(np.mean(ts["mass_inside_kg"]) * g)
    blocks = np.array([b.mean() for b in np.array_split(resid, 8)])
    se = blocks.std(ddof=1) / math.sqrt(len(blocks))
    balance = resid.mean() - dp - dpi
    assert abs(balance) < 4 * se, (balance / mg, se / mg)
    assert se < 0.03 * mg        # the test can see a 12 % error in the force balance


def test_seam_doubles_are_counted_and_do_not_inflate_the_force_totals(baseline):
    """Grains on the shared edge of two coplanar facets touch both: counted every sample.

    Whatever their share, the base and wall forces must still add up to the weight when
    the grains are at rest (the static balance above): a double contact shares the load, it
    does not add to it.
    """
    ts = baseline.timeseries[baseline.timeseries["time_s"] > 0]
    base, dbl = ts["base_contacts"].to_numpy(), ts["base_seam_doubles"].to_numpy()
    wall, wdbl = ts["wall_contacts"].to_numpy(), ts["wall_seam_doubles"].to_numpy()
    assert np.all(base > 0) and np.all(wall > 0)
    assert np.all((dbl >= 0) & (dbl < base)) and np.all((wdbl >= 0) & (wdbl < wall))
    assert dbl.sum() > 0            # a triangulated base has seams, and grains rest on them
