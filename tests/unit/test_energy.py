"""The energy budget's powers against synthetic cumulative terms whose derivatives are known."""
import numpy as np
import pytest

from analysis import energy
from analysis.io import load_run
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
    if contact:
        cols.update({"dissipation_normal_damping_yade_J": 0.5 * wd, "dissipation_shear_damping_yade_J": 0.2 * wd,
                     "dissipation_friction_yade_J": 0.31 * wd})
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


def test_approach_comparison_sums_the_contact_terms(tmp_path):
    run, _ = energy_run(str(tmp_path / "c"), contact=True)
    cmp_ = energy.approach_comparison(run)
    assert cmp_["relative_difference"] == pytest.approx(0.01, rel=1e-6)
    assert cmp_["approach2_J"] == pytest.approx(float(run.timeseries["dissipated_cum_J"].iloc[-1]))
    run, _ = energy_run(str(tmp_path / "n"))
    assert energy.approach_comparison(run) == {}
