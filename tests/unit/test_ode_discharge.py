"""The ODE along a real discharge (analysis.ode_discharge): Q(H) against [diff], the drop heads, M(t)."""
import math
import re

import numpy as np
import pytest

from synthetic import RHO_B            # the density of the synthetic pressures
from analysis import ode_discharge, theory

DS, DO = 10e-3, 4e-3


def _free_run(tmp_path, name, t, mass, m0, **kw):
    from synthetic import write_run
    from analysis.io import load_run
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
    assert rows[0]["head_over_Ds"] <= 1.0 and out["reference_head_over_Ds"] >= 3.0
    for r in rows:      # the DEM is the ODE: same Q at every head, and the same shape
        assert r["ode_walters_over_dem"] == pytest.approx(1.0, abs=0.01)
        assert r["Q_over_Q_ref"] == pytest.approx(r["ode_walters_over_ref"], abs=0.01)
    d = out["drop_head_over_Ds"]
    assert d["ode_walters"] is not None and 1.0 < d["ode_walters"] < 3.0
    assert d["dem"] == pytest.approx(d["ode_walters"], abs=out["head_resolution_Ds"])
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
    q_m = np.array([np.mean(theory.flow_rate_from_bracket(bracket(z[np.abs(z - x * DS) <= 0.25 * DS]), silo, p))
                    for x in h])        # each head's band mean, as the DEM's Q is over its band
    assert [r["ode_measured_over_ref"] for r in rows] == pytest.approx(q_m / q_m[-1], abs=0.005)
    assert d["ode_measured"] == pytest.approx(ode_discharge.drop_head(h, q_m / q_m[-1]), abs=0.02)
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


def test_a_short_column_or_a_steady_run_is_refused_with_the_reason(tmp_path):
    m0, q = _m0(1.2), 2.0e-3
    t = np.arange(0.0, 0.85 * m0 / q, 2.5e-3)
    run = _free_run(tmp_path, "short", t, m0 - q * t, m0)
    assert not ode_discharge.is_real_discharge(run)
    with pytest.raises(ValueError, match="started 1.20 Ds tall.*at least 3.9 Ds"):
        ode_discharge.along_discharge(run)
    cols = {"potential_in_cum_J": 0 * t, "grains_put_back": 0 * t, "surface_height_m": 0 * t + 1.2 * DS}
    steady_run = _free_run(tmp_path, "fed", t, m0 + 0 * t, m0, feed=True, columns=cols)
    with pytest.raises(ValueError, match="steady-flow run"):
        ode_discharge.along_discharge(steady_run)


def test_the_report_and_the_figure_carry_the_ode_along_a_real_discharge(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    from analysis import figures, report
    m0, q = _m0(), 2.0e-3
    t = np.arange(0.0, 0.85 * m0 / q, 2.5e-3)
    runs = [_free_run(tmp_path, "tall", t, m0 - q * t, m0, pressures=theory.PAPER.tan_delta),
            _free_run(tmp_path, "short", t[: t.size // 4], (m0 - q * t)[: t.size // 4] * 0.25, 0.25 * m0)]
    summary = report.build_summary(runs)
    assert "ode_along_discharge" in summary["runs"][runs[0].name]
    assert "ode_along_discharge" not in summary["runs"][runs[1].name]       # 1 Ds: not a real discharge
    text = report.markdown(summary, [])
    assert f"## The ODE along a real discharge: `{runs[0].name}`" in text
    assert "DEM below" in text                           # a constant rate never drops
    assert re.search(r"ODE with Walters [12]\.\d\d Ds", text)   # the Walters ODE does, between 1 and 3 Ds
    fig = figures.fig_ode_along_discharge(runs[0], summary["runs"][runs[0].name]["ode_along_discharge"])
    assert len(fig.axes) == 3 and len(fig.axes[2].lines) == 3             # DEM and both ODEs
