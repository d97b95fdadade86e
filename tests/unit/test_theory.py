"""The model's equations against closed forms, quadrature and the paper's numbers."""
import math
import warnings

import numpy as np
import pytest
from scipy.integrate import quad

from analysis.model import theory
from analysis.model.theory import ModelParams, Silo

PAPER_SILO = dict(silo_diameter=30e-3, grain_diameter=1e-3, bulk_density=1475.0, gravity=9.81)


def test_B_for_the_papers_delta_is_0_2510():
    td = 0.204
    tphi = math.sin(math.atan(td))
    assert theory.walters_B(td, tphi) == pytest.approx(0.2510, abs=5e-5)
    assert ModelParams().B_value == pytest.approx(0.2510, abs=5e-5)


def test_jenike_rule_picks_the_smaller_locus():
    s = math.sin(math.atan(0.204))
    assert theory.jenike_tan_phi(0.5, 0.204) == pytest.approx(s)
    assert theory.jenike_tan_phi(0.1, 0.204) == 0.1


def test_B_refuses_a_wall_rougher_than_the_material():
    with pytest.raises(ValueError, match="tan_phi = 0.3 exceeds tan_delta = 0.2"):
        theory.walters_B(0.2, 0.3)


@pytest.mark.parametrize("do, expected", [(6e-3, 3.0748e-3), (8e-3, 8.0186e-3), (10e-3, 1.60058e-2)])
def test_beverloo_numbers_of_the_theory_notes(do, expected):
    silo = Silo(orifice_diameter=do, **PAPER_SILO)
    assert theory.beverloo(silo) == pytest.approx(expected, rel=2e-4)


def test_square_orifice_prefactor():
    silo = Silo(orifice_diameter=6e-3, orifice_shape="square", **PAPER_SILO)
    expected = math.sqrt(2) / 2 * 1475 * math.sqrt(9.81) * (6e-3 - 1.72e-3) ** 2.5
    assert theory.beverloo(silo) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("height", [1e-9, 1e-6, 1e-4, 1e-3, 0.03, 0.3, 3.0])
def test_mean_sigma_rr_equals_quadrature_of_sigma_rr(height):
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    B, tphi = 0.2510, 0.1999
    integral = quad(lambda zz: float(theory.walters_sigma_rr(zz, silo, B, tphi)), 0.0, height, epsabs=0, epsrel=1e-12)[0]
    assert float(theory.mean_sigma_rr(height, silo, B, tphi)) == pytest.approx(integral / height, rel=1e-9)


def test_mean_sigma_rr_small_z_is_not_cancelled():
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    z = np.array([1e-12, 1e-10])
    # limit: g rho_b Ds/(4 tan phi) * x/2 with x = 4Bz/Ds  ->  g rho_b B z / (2 tan phi)
    expected = 9.81 * 1475 * 0.25 * z / (2 * 0.2)
    np.testing.assert_allclose(theory.mean_sigma_rr(z, silo, 0.25, 0.2), expected, rtol=1e-8)  # next term: x/3


def test_bracket_closed_form_matches_the_braced_term_of_diff():
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    p = ModelParams()
    z = np.linspace(1e-4, 0.3, 50)
    B, tphi = p.B_value, p.tan_phi_value
    F_direct = theory.bracket_measured(z, theory.mean_sigma_rr(z, silo, B, tphi), theory.base_pressure(z, silo, B), silo, p)
    np.testing.assert_allclose(theory.bracket_walters(z, silo, p), F_direct, rtol=1e-10, atol=1e-15)


def test_inviscid_limit_gives_torricelli():
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    p = ModelParams(mu_I=0.0)
    m = np.linspace(1e-3, 0.3, 20)
    q = theory.flow_rate(m, silo, p, warn=False)
    v_out = q / (p.rho_ratio * silo.bulk_density * silo.orifice_area(p.k))
    np.testing.assert_allclose(v_out, np.sqrt(2 * 9.81 * silo.column_height(m)), rtol=1e-12)


@pytest.mark.parametrize("do", [3e-3, 6e-3, 8e-3, 10e-3, 12e-3])
@pytest.mark.parametrize("shape", ["circle", "square"])
def test_asymptote_is_beverloo_when_muI_tanphi_half_alpha_and_B_quarter(do, shape):
    silo = Silo(orifice_diameter=do, orifice_shape=shape, **PAPER_SILO)
    p = ModelParams(mu_I=0.2, tan_phi=0.2, alpha=2.5, B=0.25, rho_ratio=0.5)
    q = theory.asymptotic_flow_rate(silo.mass(np.array([0.1, 0.5, 5.0])), silo, p)
    np.testing.assert_allclose(q, theory.beverloo(silo), rtol=1e-12)
    # and the full ODE approaches it for a tall column
    assert theory.flow_rate(silo.mass(30 * silo.silo_diameter), silo, p) == pytest.approx(theory.beverloo(silo), rel=1e-9)


def test_ode_matches_quadrature_and_ends_at_the_right_height():
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    p = ModelParams()
    m0 = float(silo.mass(10 * silo.silo_diameter))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = theory.solve_discharge(m0, silo, p, rtol=1e-10)
    assert sol.stopped and not sol.no_flow
    assert sol.z_stop == 0.0
    pick = [50, 150, 300]
    tq = theory.discharge_time_by_quadrature(sol.mass[pick], m0, silo, p)
    np.testing.assert_allclose(sol.t[pick], tq, rtol=1e-5)
    assert np.all(np.isfinite(sol.flow_rate))


def test_flow_stops_where_F_vanishes_and_reports_the_mass_left():
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    # strong converging-zone dissipation: b < 0 < a, F < 0 for low columns, > 0 for tall ones
    p = ModelParams(mu_I=0.1, tan_phi=0.2, alpha=10.0, B=0.25)
    a, b = theory.bracket_coefficients(silo, p)
    assert a > 0 and b < 0
    x_star = float(__import__("scipy.optimize", fromlist=["brentq"]).brentq(lambda x: a * x + b * (1 - math.exp(-x)), 1e-6, 100))
    z_star = x_star * silo.silo_diameter / (4 * p.B_value)
    m0 = float(silo.mass(10 * silo.silo_diameter))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = theory.solve_discharge(m0, silo, p)
    assert sol.stopped and not sol.no_flow
    assert sol.z_stop == pytest.approx(z_star, rel=1e-6)
    assert sol.mass[-1] == pytest.approx(float(silo.mass(z_star)), rel=1e-5)
    assert np.all(np.isfinite(sol.flow_rate)) and sol.flow_rate[-1] < 1e-3 * sol.flow_rate[0]
    low = theory.flow_rate(silo.mass(0.5 * z_star), silo, p, warn=False)
    assert low == 0.0


def test_no_flow_when_F_is_negative_at_the_start():
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    p = ModelParams(mu_I=0.1, tan_phi=0.2, alpha=10.0, B=0.25)
    sol = theory.solve_discharge(float(silo.mass(1e-3)), silo, p)
    assert sol.no_flow and sol.mass[-1] == pytest.approx(float(silo.mass(1e-3)))


def test_papers_literal_alpha_reading_stops_everything():
    """Taking the text's 'alpha^-1 = tan phi' literally (alpha = 5) nothing flows (theory notes)."""
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    p = ModelParams(mu_I=0.2, alpha=1 / 0.2)
    z = np.linspace(1e-3, 0.3, 100)
    assert np.all(theory.bracket_walters(z, silo, p) < 0)


def test_warns_when_there_is_no_plateau():
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    with pytest.warns(UserWarning, match="no plateau"):
        theory.flow_rate(0.1, silo, ModelParams(mu_I=0.1))


def test_low_friction_rules():
    base = ModelParams()
    fixed = theory.apply_low_friction_rule(base, 0.1, "fixed")
    assert fixed.tan_phi_value == pytest.approx(base.tan_phi_value) and fixed.alpha == base.alpha
    tp = theory.apply_low_friction_rule(base, 0.1, "tanphi_equals_muI")
    assert tp.tan_phi_value == 0.1 and tp.alpha == base.alpha and tp.B_value == pytest.approx(theory.walters_B(0.204, 0.1))
    linked = theory.apply_low_friction_rule(base, 0.1, "all_linked")
    assert linked.alpha == pytest.approx(5.0) and linked.tan_phi_value == 0.1
    with pytest.raises(ValueError, match="rule = 'nope'"):
        theory.apply_low_friction_rule(base, 0.1, "nope")


def test_Q_squared_is_affine_in_muI():
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    m = float(silo.mass(0.2))
    mus = np.array([0.05, 0.1, 0.15, 0.2])
    q2 = np.array([theory.flow_rate(m, silo, ModelParams(mu_I=mu, tan_phi=0.2), warn=False) ** 2 for mu in mus])
    coef = np.polyfit(mus, q2, 1)
    np.testing.assert_allclose(np.polyval(coef, mus), q2, rtol=1e-10)


def test_dissipation_terms_add_up():
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    m = np.linspace(0.01, 0.2, 5)
    tot, t1, t2 = theory.dissipated_power_per_flow(m, silo, ModelParams(), terms=True)
    np.testing.assert_allclose(tot, t1 + t2)
    assert np.all(t1 > 0) and np.all(t2 > 0)


def test_bad_geometry_is_refused_with_the_value():
    with pytest.raises(ValueError, match="orifice_diameter = 0.04 m must be smaller"):
        Silo(silo_diameter=0.03, orifice_diameter=0.04)
    with pytest.raises(ValueError, match="Do - k d"):
        Silo(silo_diameter=0.03, orifice_diameter=1.5e-3).effective_orifice(1.72)


def test_the_papers_numbers_are_in_one_place():
    P = theory.PAPER
    assert (P.k, P.k_stderr, P.tan_delta, P.mu_I, P.alpha, P.rho_ratio) == (1.72, 0.02, 0.204, 0.2, 2.5, 0.55)
    assert P.C == pytest.approx(math.pi * math.sqrt(2) / 8) and P.Q_6mm_kg_per_s == 3.12e-3
    assert (P.bulk_density, P.silo_diameter) == (1475.0, 30e-3)
    m = ModelParams()
    assert (m.mu_I, m.alpha, m.tan_delta, m.k) == (P.mu_I, P.alpha, P.tan_delta, P.k)
    with pytest.raises(Exception):
        P.k = 1.5       # frozen


def test_beverloo_for_one_silo_is_the_array_formula():
    do = np.array([4e-3, 6e-3, 1.5e-3])
    q = theory.beverloo_array(do, 1e-3, 1475.0, theory.C_CIRCLE, 1.72, 9.81)
    for d_o, qi in zip(do, q):
        assert theory.beverloo(Silo(orifice_diameter=d_o, **PAPER_SILO)) == qi
    assert q[-1] == 0.0        # Do < k d: nothing flows


def test_silo_from_params_takes_geometry_from_the_run_and_the_measured_bulk_density():
    from yade_scripts.contract.params import SiloParams
    p = SiloParams(orifice_diameter=4e-3, orifice_shape="square")
    s = Silo.from_params(p, 1500.0)
    assert (s.silo_diameter, s.orifice_diameter, s.grain_diameter, s.gravity, s.orifice_shape, s.bulk_density) == (
        p.silo_diameter, 4e-3, p.grain_diameter, p.gravity, "square", 1500.0)


@pytest.mark.parametrize("height", [1e-9, 1e-6, 1e-3, 0.01, 0.015, 0.02, 0.03, 0.06, 0.3, 3.0])
def test_layer_mean_sigma_zz_equals_quadrature_over_the_bottom_Rs(height):
    """Mean of Walters' sigma_zz over depths max(z - Rs, 0)..z (Rs = 15 mm: the whole column below it)."""
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    B = 0.2510
    lo = max(height - 0.015, 0.0)
    integral = quad(lambda zz: float(theory.walters_sigma_zz(zz, silo, B)), lo, height, epsabs=0, epsrel=1e-12)[0]
    assert float(theory.layer_mean_sigma_zz(height, silo, B)) == pytest.approx(integral / (height - lo), rel=1e-9)


def test_layer_mean_sigma_zz_limits_and_the_notes_numbers():
    silo = Silo(orifice_diameter=6e-3, **PAPER_SILO)
    B, tphi = 0.2510, 0.1999
    z = np.array([1e-12, 1e-10, 1e-3, 0.01])
    # below Rs it is the column mean: <s_rr> tan(phi)/B (both are Walters' shape averaged over 0..z)
    np.testing.assert_allclose(theory.layer_mean_sigma_zz(z, silo, B),
                               theory.mean_sigma_rr(z, silo, B, tphi) * tphi / B, rtol=1e-12)
    np.testing.assert_allclose(theory.layer_mean_sigma_zz(z[:2], silo, B), 9.81 * 1475 * z[:2] / 2, rtol=1e-8)
    # theory notes: below the base value by 17 % at z = Ds and 5 % at z = 2 Ds
    ds = silo.silo_diameter
    r1 = float(theory.layer_mean_sigma_zz(ds, silo, B) / theory.base_pressure(ds, silo, B))
    r2 = float(theory.layer_mean_sigma_zz(2 * ds, silo, B) / theory.base_pressure(2 * ds, silo, B))
    assert r1 == pytest.approx(0.83, abs=0.005) and r2 == pytest.approx(0.95, abs=0.005)
    # a tall column: the layer sits where sigma_zz has saturated
    assert float(theory.layer_mean_sigma_zz(100 * ds, silo, B)) == pytest.approx(9.81 * 1475 * ds / (4 * B), rel=1e-12)
    # a thinner layer tends to the base value
    assert float(theory.layer_mean_sigma_zz(ds, silo, B, layer=1e-7)) == pytest.approx(
        float(theory.base_pressure(ds, silo, B)), rel=1e-5)
    with pytest.raises(ValueError, match="layer"):
        theory.layer_mean_sigma_zz(ds, silo, B, layer=0.0)
