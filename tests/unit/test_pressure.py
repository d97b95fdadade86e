"""Pressures against Walters (base stress, bottom layer, K(z), the three tan(delta) fits) and the series refusal."""
import math

import numpy as np
import pytest

from analysis.measures import fits, pressure, steadiness
from analysis.report import report
from analysis.model import theory
from analysis.runs.io import find_runs, load_run
from synthetic import RHO_B, write_run


def _walters(tan_delta, mu_wall=0.5):
    tphi = theory.jenike_tan_phi(mu_wall, tan_delta)
    return theory.walters_B(tan_delta, tphi), tphi


# ------------------------------------------------------------------------------ base stress
def test_base_stress_ratios_are_the_factors_the_data_were_made_with(tmp_path):
    run = load_run(write_run(str(tmp_path / "p"), pressures=theory.PAPER.tan_delta, pressure_noise=0.0,
                             pressure_scale={"base": 1.1, "bottom": 0.9, "wall": 1.25}))
    cmp_ = pressure.base_stress_comparison(run, (0.15, 0.75))
    assert cmp_["base_force_per_silo_area_Pa"]["mean_ratio"] == pytest.approx(1.1, rel=1e-6)
    assert cmp_["bottom_sigma_zz_grains_Pa"]["mean_ratio"] == pytest.approx(0.9, rel=1e-6)
    assert cmp_["wall_sigma_rr_mean_Pa"]["mean_ratio"] == pytest.approx(1.25, rel=1e-6)
    B, tphi = _walters(theory.PAPER.tan_delta)
    assert cmp_["B"] == pytest.approx(B) and cmp_["tan_phi"] == pytest.approx(tphi)
    assert cmp_["base_force_per_silo_area_Pa"]["samples"] > 100
    with pytest.raises(ValueError, match="no pressure columns"):
        pressure.base_stress_comparison(load_run(write_run(str(tmp_path / "n"))), (0.15, 0.75))


def test_the_bottom_layer_is_compared_with_walters_over_the_same_layer_not_the_base_value(tmp_path):
    """Exact Walters data: the grains' layer mean matches the layer-mean theory, and is below eq-szzo."""
    run = load_run(write_run(str(tmp_path / "p"), pressures=0.204, pressure_noise=0.0))
    ts = run.timeseries
    silo = run.silo()
    B, _ = _walters(0.204)
    z = silo.column_height(ts["mass_inside_kg"])
    assert (ts["bottom_sigma_zz_grains_Pa"] < theory.base_pressure(z, silo, B) * (1 + 1e-9)).all()
    cmp_ = pressure.base_stress_comparison(run, (0.15, 0.75))
    assert cmp_["bottom_sigma_zz_grains_Pa"]["mean_ratio"] == pytest.approx(1.0, rel=1e-6)


# ------------------------------------------------------------------------------ K(z)
@pytest.mark.parametrize("tan_delta", [0.204, 0.3])
def test_local_pressure_ratio_is_B_over_tan_phi_at_every_band(tmp_path, tan_delta):
    run = load_run(write_run(str(tmp_path / "k"), pressures=tan_delta, pressure_noise=0.02, seed=4))
    B, tphi = _walters(tan_delta)
    k = pressure.local_pressure_ratio(run, (0.15, 0.75))
    assert len(k) >= 3 and (k["band_z_high_m"] <= run.initial_column_height).all()
    np.testing.assert_allclose(k["K"], B / tphi, rtol=0.02)
    assert pressure.walters_K(run, tan_delta) == pytest.approx(B / tphi)
    s = pressure.pressure_ratio_summary(run, (0.15, 0.75), tan_delta)
    assert s["K_mean_over_walters"] == pytest.approx(1.0, abs=0.01)


def test_local_pressure_ratio_follows_the_grains_sigma_zz_and_needs_the_bands(tmp_path):
    run = load_run(write_run(str(tmp_path / "k"), pressures=0.204, pressure_noise=0.0, pressure_scale={"band_zz": 0.8}))
    s = pressure.pressure_ratio_summary(run, (0.15, 0.75))
    assert s["K_mean"] == pytest.approx(s["K_walters"] / 0.8, rel=1e-6)
    with pytest.raises(ValueError, match="no wall_bands.csv"):
        pressure.local_pressure_ratio(load_run(write_run(str(tmp_path / "n"))), (0.15, 0.75))


# ------------------------------------------------------------------------------ tan(delta) three ways
@pytest.mark.parametrize("which", [("wall", "base"), ("wall",), ("base",)])
def test_each_tan_delta_fit_recovers_the_value(tmp_path, which):
    run = load_run(write_run(str(tmp_path / "p"), pressures=0.3, seed=3))
    est = fits.fit_tan_delta([run], pressures=which)
    assert est.value == pytest.approx(0.3, abs=max(3 * est.stderr, 0.01))
    assert est.is_fit and est.at_bound is None


def test_a_pressure_walters_cannot_fit_puts_its_tan_delta_at_the_bound(tmp_path):
    """<s_rr> 20 times Walters' largest: no tan(delta) reaches it, the wall-alone fit sits at the bound."""
    run = load_run(write_run(str(tmp_path / "p"), pressures=0.3, seed=3, pressure_scale={"wall": 20.0}))
    est = fits.fit_tan_delta([run], pressures=("wall",))
    assert est.at_bound == "upper" and not est.is_fit
    assert fits.fit_tan_delta([run], pressures=("base",)).is_fit
    s = report.run_summary(run)
    assert s["tan_delta_fits"]["wall"]["at_bound"] == "upper" and s["tan_delta_fits"]["wall"]["is_fit"] is False
    assert s["tan_delta_fits"]["base"]["at_bound"] is None and s["tan_delta_fits"]["base"]["is_fit"] is True
    text = report.markdown({"runs": {"p": s}, "across_runs": {}}, [])
    assert "At the fit's bound: `p` (⟨σrr⟩ alone" in text
    with pytest.raises(ValueError, match="pressures"):
        fits.fit_tan_delta([run], pressures=("bottom",))


# ------------------------------------------------------------------------------ steadiness and series refusal
def test_block_flow_rates_of_a_known_M_of_t():
    t = np.arange(0, 0.5001, 2.5e-3)
    m = np.where(t < 0.25, 1e-3 * t, 1e-3 * 0.25 + 3e-3 * (t - 0.25))
    width, q = steadiness.block_flow_rates(t, m)
    assert width == pytest.approx(0.05) and len(q) == 10
    np.testing.assert_allclose(q, [1e-3] * 5 + [3e-3] * 5, rtol=1e-9)
    width, q = steadiness.block_flow_rates(t[:40], m[:40])      # 0.0975 s: one block of 0.0975 s
    assert len(q) == 1 and width == pytest.approx(0.0975)
    assert len(steadiness.block_flow_rates(t[:10], m[:10])[1]) == 0


def test_steadiness_criteria_with_known_answers():
    t = np.arange(0, 1.0001, 2.5e-3)
    steady = steadiness.flow_steadiness(t, 2e-3 * t, fits.Estimate(2e-3, 1e-5))
    assert steady.intermittent == [] and steady.too_short == [] and steady.cv == pytest.approx(0, abs=1e-9)
    # one block in twenty flows at a tenth of the others: CV small (0.2) but the block is below 0.25 x the median
    rate = np.where((t >= 0.5) & (t < 0.55), 2e-4, 2e-3)
    m = np.concatenate([[0], np.cumsum(rate[:-1] * np.diff(t))])
    st = steadiness.flow_steadiness(t, m)
    assert st.cv < steadiness.MAX_BLOCK_CV and st.min_over_median < 0.25
    assert len(st.intermittent) == 1 and "0.10 x the median block flow rate (limit 0.25)" in st.intermittent[0]
    # the relative error condition and the short window
    assert "relative standard error of Q is 20.0 %" in steadiness.flow_steadiness(t, 2e-3 * t, fits.Estimate(2e-3, 4e-4)).too_short[0]
    short = steadiness.flow_steadiness(t[:61], 2e-3 * t[:61])
    assert short.too_short and "holds 3 blocks of 0.05 s (need 4)" in short.too_short[0]


def intermittent_run(folder, q=2e-3, m0=5e-3, period=0.2, seed=0, orifice=6e-3):
    """Flows at 2 Q for half of each period, then stops: the mean Q is q, the flow intermittent."""
    t = np.arange(0, 0.9 * m0 / q, 2.5e-3)
    rate = np.where((t % period) < period / 2, 2 * q, 0.0)
    mass = m0 - np.concatenate([[0], np.cumsum(rate[:-1] * np.diff(t))])
    return write_run(folder, q=q, m0=m0, t=t, mass=mass, seed=seed, orifice=orifice)


@pytest.mark.parametrize("seed", range(5))
def test_a_steady_noisy_run_is_accepted_and_an_intermittent_one_refused(tmp_path, seed):
    steady = report.run_summary(load_run(write_run(str(tmp_path / "s"), noise=4e-6, seed=seed)))
    assert steady["series_refusal"] == [], steady["flow_steadiness"]
    assert 0.05 < steady["flow_steadiness"]["cv"] < steadiness.MAX_BLOCK_CV
    bursty = report.run_summary(load_run(intermittent_run(str(tmp_path / "i"), seed=seed)))
    assert not bursty["clogged"] and "Q_kg_per_s" in bursty
    assert bursty["series_refusal"] and all("intermittent" in r for r in bursty["series_refusal"])
    assert bursty["flow_steadiness"]["cv"] > 0.8          # alternate blocks at 2 Q and 0: CV about 1


def test_a_short_run_is_refused(tmp_path):
    s = report.run_summary(load_run(write_run(str(tmp_path / "short"), m0=0.4e-3)))
    assert "Q_kg_per_s" in s and any("too short" in r for r in s["series_refusal"])


def test_the_series_fits_refuse_intermittent_and_short_runs_by_name(tmp_path):
    root = tmp_path / "runs"
    for do in (5e-3, 6e-3, 7e-3):
        q = theory.beverloo(theory.Silo(20e-3, do, 1e-3, RHO_B))
        write_run(str(root / f"Do{do * 1e3:g}"), q=q, m0=8e-3, orifice=do, seed=int(do * 1e4))
    intermittent_run(str(root / "Do4_bursts"), q=1e-3, m0=8e-3, orifice=4e-3)
    write_run(str(root / "Do5.5_short"), q=3e-3, m0=0.5e-3, orifice=5.5e-3)
    runs, _ = find_runs(str(root))
    summary = report.build_summary(runs)
    series = summary["across_runs"]["orifice_series"]
    assert sorted(series["runs"]) == ["Do5", "Do6", "Do7"]
    assert set(series["refused"]) == {"Do4_bursts", "Do5.5_short"}
    assert "intermittent" in series["refused"]["Do4_bursts"][0]
    assert any("too short" in r for r in series["refused"]["Do5.5_short"])
    assert series["k_with_C_fixed"]["value"] == pytest.approx(theory.PAPER.k, abs=1e-3)
    assert set(summary["refused_runs"]) == {"Do4_bursts", "Do5.5_short"}
    text = report.markdown(summary, [])
    assert "## Runs refused by the series fits" in text and "- `Do4_bursts`: flow intermittent" in text
    assert "Refused from this series' fits: `Do4_bursts`" in text
    assert not math.isnan(summary["series_refusal_criteria"]["max_relative_se"])
