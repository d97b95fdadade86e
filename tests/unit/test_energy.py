"""The energy budget's powers against synthetic cumulative terms whose derivatives are known."""
import numpy as np
import pytest

from analysis.measures import energy
from analysis.runs.io import load_run
from synthetic import write_run

Q, M0 = 2e-3, 5e-3


def energy_run(folder, omega=0.0, contact=False):
    """Quadratic cumulative terms (and, with ``omega``, an oscillating elastic energy).

    W_d is what closes the balance K_in' = W_g' - W_out' + W_el' - W_d', W_el' = -E_el'.
    Returns the run and the exact powers.
    """
    t = np.arange(0, 0.9 * M0 / Q, 2.5e-3)
    wg, wg_dot = 4e-5 * t + 3e-6 * t ** 2, 4e-5 + 6e-6 * t
    wout, wout_dot = 5e-6 * t + 1e-6 * t ** 2, 5e-6 + 2e-6 * t
    kt, kt_dot = 2e-7 + 1e-7 * t - 2e-8 * t ** 2, 1e-7 - 4e-8 * t
    kr, kr_dot = 1e-8 + 3e-9 * t, 3e-9 + 0 * t
    en, en_dot = 1e-7 - 2e-8 * t + 1e-9 * t ** 2, -2e-8 + 2e-9 * t
    et, et_dot = 3e-8 + 1e-9 * t, 1e-9 + 0 * t
    if omega:
        en, en_dot = en + 1e-8 * np.sin(omega * t), en_dot + 1e-8 * omega * np.cos(omega * t)
    k_in, e_el = kt + kr, en + et
    wd = wg - wout - (e_el - e_el[0]) - (k_in - k_in[0])
    wd_dot = wg_dot - wout_dot - (en_dot + et_dot) - (kt_dot + kr_dot)
    cols = {"potential_energy_J": 1e-4 * (1 - t / t[-1]), "kinetic_translational_J": kt, "kinetic_rotational_J": kr,
            "elastic_normal_J": en, "elastic_tangential_J": et, "gravity_work_cum_J": wg, "kinetic_out_cum_J": wout,
            "dissipated_cum_J": wd, "max_overlap_m": 1e-6 + 0 * t}
    # every grain of the simulation: the jet below the plane adds gravity work, 10 % of it dissipated
    jet = 2e-5 * t
    wd_all = wd + 0.1 * jet
    cols.update({"gravity_work_all_cum_J": wg + jet, "kinetic_removed_cum_J": wout + 0.9 * jet,
                 "dissipated_all_cum_J": wd_all})
    if contact:     # Approach 1 sees every contact: 1 % above the all-grains balance
        cols.update({"dissipation_normal_damping_yade_J": 0.5 * wd_all, "dissipation_shear_damping_yade_J": 0.2 * wd_all,
                     "dissipation_friction_yade_J": 0.31 * wd_all})
    run = load_run(write_run(folder, q=Q, m0=M0, t=t, mass=M0 - Q * t, columns=cols, log_energy=True,
                             contact_dissipation=contact))
    exact = {"flow_rate_kg_per_s": Q + 0 * t, "gravity_power_W": wg_dot, "outflow_power_W": wout_dot,
             "elastic_power_W": -(en_dot + et_dot), "kinetic_power_W": kt_dot + kr_dot, "dissipated_power_W": wd_dot}
    return run, exact


def test_powers_are_the_derivatives_of_quadratic_terms(tmp_path):
    run, exact = energy_run(str(tmp_path / "q"))
    pw = energy.powers(run)
    np.testing.assert_allclose(pw["time_s"], run.timeseries["time_s"])
    np.testing.assert_allclose(pw["mass_inside_kg"], run.timeseries["mass_inside_kg"])
    for col, want in exact.items():
        # a quadratic is differentiated exactly by the order-2 Savitzky-Golay filter; the rest is CSV rounding
        np.testing.assert_allclose(pw[col], want, rtol=1e-5, atol=1e-7 * np.max(np.abs(want)), err_msg=col)
    scale = float(np.max(np.abs(exact["gravity_power_W"])))
    assert np.max(np.abs(pw["closure_residual_W"])) < 1e-6 * scale


def test_powers_follow_an_oscillating_elastic_energy(tmp_path):
    """E_el with a 1 Hz wiggle: away from the ends the 50 ms filter follows it within its smoothing error.

    The filter's slope attenuates a sine by 1 - (omega h)^2/10 to leading order (half-width
    h = 25 ms): 0.25 % at 1 Hz; the tolerance is 1 % of the largest power.
    """
    run, exact = energy_run(str(tmp_path / "s"), omega=2 * np.pi * 1.0)
    pw = energy.powers(run)
    inner = slice(10, -10)      # half a filter window from each end
    for col in ("elastic_power_W", "dissipated_power_W"):
        err = np.max(np.abs(pw[col].to_numpy()[inner] - exact[col][inner])) / np.max(np.abs(exact[col]))
        assert err < 0.01, f"{col}: relative error {err:.3g}"
    # the filter is linear, so the balance closes whatever the smoothing error
    assert np.max(np.abs(pw["closure_residual_W"])) < 1e-6 * float(np.max(np.abs(exact["gravity_power_W"])))


def test_approach_comparison_sums_the_contact_terms_against_the_all_grains_balance(tmp_path):
    run, _ = energy_run(str(tmp_path / "c"), contact=True)
    cmp_ = energy.approach_comparison(run)
    ts = run.timeseries
    assert cmp_["relative_difference"] == pytest.approx(0.01, rel=1e-6)
    assert cmp_["approach2_J"] == pytest.approx(float(ts["dissipated_all_cum_J"].iloc[-1]))
    assert cmp_["approach2_plane_J"] == pytest.approx(float(ts["dissipated_cum_J"].iloc[-1]))
    assert cmp_["approach2_J"] > cmp_["approach2_plane_J"]     # the jet below the plane dissipates too
    assert cmp_["gravity_work_all_J"] == pytest.approx(float(ts["gravity_work_all_cum_J"].iloc[-1]))
    run, _ = energy_run(str(tmp_path / "n"))
    assert energy.approach_comparison(run) == {}


def test_work_fractions_of_the_plane_system_and_of_all_grains(tmp_path):
    run, _ = energy_run(str(tmp_path / "w"))
    ts = run.timeseries
    wf = energy.work_fractions(run)
    wg, wd, wout = (float(ts[c].iloc[-1]) for c in ("gravity_work_cum_J", "dissipated_cum_J", "kinetic_out_cum_J"))
    assert wf["dissipated_over_gravity_work"] == pytest.approx(wd / wg)
    assert wf["kinetic_out_over_gravity_work"] == pytest.approx(wout / wg)
    wga, wda = float(ts["gravity_work_all_cum_J"].iloc[-1]), float(ts["dissipated_all_cum_J"].iloc[-1])
    assert wf["dissipated_all_over_gravity_work_all"] == pytest.approx(wda / wga)
    assert energy.work_fractions(load_run(write_run(str(tmp_path / "off")))) == {}


def test_the_synthetic_writer_is_consistent_grain_by_grain(tmp_path):
    """crossings.csv, removals.csv and the time series agree: the checks a real run must also pass."""
    run = load_run(write_run(str(tmp_path / "g"), noise=2e-6, log_energy=True, pressures=0.204,
                             contact_dissipation=True))
    ts, c, rm, p = run.timeseries, run.crossings, run.removals, run.params
    assert (c["direction"] == -1).any() and set(c["direction"]) == {-1, 1}
    # kinetic energy and momentum carried across the plane: running sums of the crossing rows
    for i in (100, 400, len(ts) - 1):
        tt = ts["time_s"].iloc[i]
        rows = c[c["time_s"] <= tt]
        ke = float((rows["direction"] * (rows["kinetic_translational_J"] + rows["kinetic_rotational_J"])).sum())
        assert ts["kinetic_out_cum_J"].iloc[i] == pytest.approx(ke, rel=1e-6)
        pz = float((rows["direction"] * rows["mass_kg"] * rows["vz_m_per_s"]).sum())
        assert ts["momentum_z_out_cum_kg_m_per_s"].iloc[i] == pytest.approx(pz, rel=1e-6)
        removed = rm[rm["time_s"] <= tt]
        assert ts["grains_in_flight"].iloc[i] == rows["direction"].sum() - len(removed)
        assert ts["kinetic_removed_cum_J"].iloc[i] == pytest.approx(
            float((removed["kinetic_translational_J"] + removed["kinetic_rotational_J"]).sum()), rel=1e-6)
        # the net crossed mass is the discharged mass within one grain
        assert abs(float((rows["direction"] * rows["mass_kg"]).sum()) - ts["discharged_mass_kg"].iloc[i]) <= p.grain_mass
    assert (rm["z_m"] <= -p.removal_depth).all()
    # the base force, the wall force and the weight balance the system's momentum
    dp = np.gradient(ts["momentum_z_inside_kg_m_per_s"] + ts["momentum_z_out_cum_kg_m_per_s"], ts["time_s"])
    np.testing.assert_allclose(ts["base_force_N"] + ts["wall_force_z_N"] - ts["mass_inside_kg"] * p.gravity, dp,
                               atol=1e-6 * float(ts["base_force_N"].max()))
    np.testing.assert_allclose(ts["base_force_per_silo_area_Pa"] * p.silo_area, ts["base_force_N"], rtol=1e-7)
    np.testing.assert_allclose(ts["base_sigma_zz_annulus_Pa"] * (p.silo_area - p.orifice_area), ts["base_force_N"],
                               rtol=1e-7)
    # the all-grains balance exceeds the plane system's by the jet's share
    assert (ts["dissipated_all_cum_J"] >= ts["dissipated_cum_J"] - 1e-15).all()
    np.testing.assert_allclose(ts["dissipation_normal_damping_yade_J"] + ts["dissipation_shear_damping_yade_J"]
                               + ts["dissipation_friction_yade_J"], ts["dissipated_all_cum_J"], rtol=1e-7)
