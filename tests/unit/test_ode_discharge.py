"""The ODE along a real discharge (analysis.measures.ode_discharge): Q(H) against [diff], the drop heads, M(t)."""
import math
import re

import numpy as np
import pytest

from synthetic import RHO_B            # the density of the synthetic pressures
from analysis.measures import ode_discharge
from analysis.model import theory

DS, DO = 10e-3, 4e-3


def _free_run(tmp_path, name, t, mass, m0, **kw):
    from synthetic import write_run
    from analysis.runs.io import load_run
    z0 = m0 / (RHO_B * math.pi * 0.25 * DS ** 2)
    return load_run(write_run(str(tmp_path / name), t=t, mass=mass, silo_diameter=DS, orifice=DO, fill_height=z0,
                              measured={"free_surface_height_m": z0, "bulk_density_kg_per_m3": RHO_B,
                                        "initial_mass_kg": m0}, **kw))


def _m0(column_ds=4.2):
    return RHO_B * math.pi * 0.25 * DS ** 2 * column_ds * DS


def test_a_discharge_that_follows_the_ode_drops_where_the_ode_does(tmp_path):
    m0 = _m0()
    silo = theory.Silo(DS, DO, bulk_density=RHO_B)
    sol = theory.solve_discharge(m0, silo, theory.ModelParams())
    t = np.arange(0.0, 0.97 * sol.t[-1], 2.5e-3)
    mass = np.interp(t, sol.t, sol.mass)
    run = _free_run(tmp_path, "ode", t, mass, m0, pressures=theory.PAPER.tan_delta, pressure_noise=0.0)
    out = ode_discharge.along_discharge(run)
    rows = out["rows"]
    assert rows[0]["head_over_Ds"] <= 1.0 and out["reference_window_over_Ds"][1] >= 3.0
    for r in rows:      # the DEM is the ODE: same Q at every head, and the same shape
        assert r["ode_walters_over_dem"] == pytest.approx(1.0, abs=0.01)
        assert r["Q_over_Q_ref"] == pytest.approx(r["ode_walters_over_ref"], abs=0.01)
        if r["head_over_Ds"] >= 2.0:        # lower down Q changes within a band: its block errors grow
            assert r["Q_over_Q_ref_stderr"] < 0.01
    d = out["drop_head_over_Ds"]
    assert d["ode_walters"] is not None and 1.0 < d["ode_walters"] < 3.0
    # the DEM's drop needs 2 standard errors below the level: at most one band lower than the noiseless crossing
    assert d["ode_walters"] - out["band_half_width_Ds"] <= d["dem"] <= d["ode_walters"]
    # against its own tall-column limit the Walters ODE has dropped 5 % higher up than against the window
    assert d["ode_walters_against_Q_inf"] > d["ode_walters"]
    qinf = theory.asymptotic_flow_rate(silo.mass(2.0 * DS), silo, theory.ModelParams())
    at2 = min(rows, key=lambda r: abs(r["head_over_Ds"] - 2.0))
    assert at2["ode_walters_over_Q_inf"] == pytest.approx(theory.flow_rate(silo.mass(2.0 * DS), silo, theory.ModelParams())
                                                          / qinf, abs=0.01)
    times = out["time_to_final_mass_s"]
    assert times["ode_walters"] == pytest.approx(times["dem"], rel=0.01)
    # the measured closure: Walters' sigma_rr and, for sigma_zz^o, its mean over the bottom Rs (not the
    # base value of Walters' closed form), so it has a shape of its own; recomputed here from the closed forms
    p = theory.ModelParams()
    B, tphi = p.B_value, p.tan_phi_value

    def bracket(z):
        return theory.bracket_measured(z, theory.mean_sigma_rr(z, silo, B, tphi), theory.layer_mean_sigma_zz(z, silo, B),
                                       silo, p)
    h = np.array([r["head_over_Ds"] for r in rows])
    z = silo.column_height(mass)
    lo, hi = (x * DS for x in out["reference_window_over_Ds"])
    F_ref = np.mean(bracket(z[(z >= lo) & (z <= hi)]))
    q_m = np.array([theory.flow_rate_from_bracket(np.mean(bracket(z[np.abs(z - x * DS) <= 0.25 * DS])), silo, p)
                    for x in h]) / theory.flow_rate_from_bracket(F_ref, silo, p)   # from each band's mean F
    assert [r["ode_measured_over_ref"] for r in rows] == pytest.approx(q_m, abs=0.005)
    assert d["ode_measured"] == pytest.approx(ode_discharge.drop_head(h, q_m), abs=0.02)
    t_m = theory.discharge_time_by_quadrature(mass[-1], m0, silo, p, bracket=bracket)[0]
    assert times["ode_measured"] == pytest.approx(t_m, rel=0.01)


def test_a_discharge_at_constant_rate_never_drops_while_the_walters_ode_does(tmp_path):
    m0, q = _m0(), 2.0e-3
    t = np.arange(0.0, 0.85 * m0 / q, 2.5e-3)
    run = _free_run(tmp_path, "const", t, m0 - q * t, m0)
    out = ode_discharge.along_discharge(run)
    assert out["drop_head_over_Ds"]["dem"] is None
    assert out["drop_head_over_Ds"]["ode_walters"] > out["lowest_head_over_Ds"]
    assert "ode_measured" not in out["drop_head_over_Ds"]          # no pressures logged
    assert all(r["Q_over_Q_ref"] == pytest.approx(1.0, abs=0.02) for r in out["rows"])


def test_drop_head_interpolates_from_the_top_and_says_none_when_nothing_drops():
    h = [1.0, 1.5, 2.0, 2.5]
    assert ode_discharge.drop_head(h, [0.80, 0.90, 1.0, 1.0], 0.05) == pytest.approx(1.75)
    assert ode_discharge.drop_head(h, [0.99, 0.98, 1.0, 1.0], 0.05) is None
    # a dip higher up counts first: the curve is read from the tallest head down
    assert ode_discharge.drop_head(h, [1.0, 1.0, 0.9, 1.0], 0.05) == pytest.approx(2.25)
    # with errors: a head counts only 2 standard errors below the level, and is returned as it is
    e = [0.01, 0.01, 0.03, 0.01]
    assert ode_discharge.drop_head(h, [0.80, 0.90, 0.94, 1.0], 0.05, stderr=e) == pytest.approx(1.5)
    assert ode_discharge.drop_head(h, [0.80, 0.94, 0.90, 1.0], 0.05, stderr=e) == pytest.approx(1.0)


def test_noisy_pressures_do_not_bias_the_measured_closure(tmp_path):
    """Q ~ sqrt(F): averaging Q of a noisy F per sample would be low; the band's mean F is not."""
    m0, q = _m0(), 2.0e-3
    t = np.arange(0.0, 0.85 * m0 / q, 2.5e-3)
    quiet = ode_discharge.along_discharge(_free_run(tmp_path, "quiet", t, m0 - q * t, m0, pressures=0.204,
                                                    pressure_noise=0.0))
    run = _free_run(tmp_path, "noisy", t, m0 - q * t, m0, pressures=0.204, pressure_noise=0.1, seed=3)
    noisy = ode_discharge.along_discharge(run)
    q0 = np.array([r["ode_measured_Q_kg_per_s"] for r in quiet["rows"]])
    ratio = np.array([r["ode_measured_Q_kg_per_s"] for r in noisy["rows"]]) / q0
    assert abs(ratio.mean() - 1.0) < 0.025                  # seeds 3 and 4: -1.3 % and +0.7 %
    s = ode_discharge._samples(run)                         # the per-sample mean: 5-7 % low on both seeds
    q_s = theory.flow_rate_from_bracket(s["F"], run.silo(), theory.ModelParams())
    per_sample = np.array([np.mean(q_s[np.abs(s["z"] - r["head_over_Ds"] * DS) <= 0.25 * DS]) for r in noisy["rows"]])
    assert (per_sample / q0).mean() < 0.96
    bracket = ode_discharge.measured_bracket(run, 0.125 * DS)
    top = ode_discharge._start_height(run)
    assert float(bracket(1.1 * top)) == pytest.approx(float(bracket(1.5 * top)))      # held above the samples used


def test_a_short_column_or_a_steady_run_is_refused_with_the_reason(tmp_path):
    m0, q = _m0(1.2), 2.0e-3
    t = np.arange(0.0, 0.85 * m0 / q, 2.5e-3)
    run = _free_run(tmp_path, "short", t, m0 - q * t, m0)
    assert not ode_discharge.is_real_discharge(run)
    tall = _free_run(tmp_path, "stopped-early", t[:40], (_m0() - q * t)[:40], _m0())
    with pytest.raises(ValueError, match="passed 0 head.*at least 3 are needed"):
        ode_discharge.along_discharge(tall)
    with pytest.raises(ValueError, match="started 1.20 Ds tall.*at least 3.9 Ds"):
        ode_discharge.along_discharge(run)
    cols = {"potential_in_cum_J": 0 * t, "grains_put_back": 0 * t, "surface_height_m": 0 * t + 1.2 * DS}
    steady_run = _free_run(tmp_path, "fed", t, m0 + 0 * t, m0, feed=True, columns=cols)
    with pytest.raises(ValueError, match="steady-flow run"):
        ode_discharge.along_discharge(steady_run)


def test_the_report_and_the_figure_carry_the_ode_along_a_real_discharge(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    from analysis.report import figures, report
    m0, q = _m0(), 2.0e-3
    t = np.arange(0.0, 0.85 * m0 / q, 2.5e-3)
    runs = [_free_run(tmp_path, "tall", t, m0 - q * t, m0, pressures=theory.PAPER.tan_delta),
            _free_run(tmp_path, "short", t[: t.size // 4], (m0 - q * t)[: t.size // 4] * 0.25, 0.25 * m0)]
    summary = report.build_summary(runs)
    assert "ode_along_discharge" in summary["runs"][runs[0].name]
    assert "ode_along_discharge" not in summary["runs"][runs[1].name]       # 1 Ds: not a real discharge
    assert "ode_along_discharge_error" not in summary["runs"][runs[1].name]
    text = report.markdown(summary, [])
    assert f"## The ODE along a real discharge: `{runs[0].name}`" in text
    assert "DEM not below" in text                       # a constant rate never drops
    assert re.search(r"ODE with Walters [12]\.\d\d Ds", text)   # the Walters ODE does, between 1 and 3 Ds
    fig = figures.fig_ode_along_discharge(runs[0], summary["runs"][runs[0].name]["ode_along_discharge"])
    assert len(fig.axes) == 3 and len(fig.axes[2].lines) == 4             # DEM, both ODEs, the last mass
