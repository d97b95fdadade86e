"""No fit at a bound: a bounded fit whose parameter sits at (or within ``fits.BOUND_TOLERANCE`` of) a bound
says so in machine-readable fields (``at_bound``, ``is_fit``), and neither the report nor the figures
print or draw it as a fit; a figure draws each run's own fit, never one run's over the others."""
import warnings

import matplotlib.colors as mcolors
import numpy as np
import pytest

from analysis import cli
from analysis.report import figures, report
from analysis.measures import fits
from analysis.model import theory
from analysis.runs.io import load_run
from analysis.studies import friction, orifice
from synthetic import write_run


def _pressure_run(tmp_path, name, tan_delta, **kw):
    return load_run(write_run(str(tmp_path / name), pressures=tan_delta, seed=3, **kw))


def _fit_lines(ax):
    """The solid lines of an axes whose label says they are a fit."""
    return [ln for ln in ax.get_lines() if "fit" in (ln.get_label() or "") and not ln.get_label().startswith("_")
            and ln.get_linestyle() in ("-", ":")]


# ------------------------------------------------------------------------------ the rule
def test_the_rule_names_the_bound_a_value_sits_at_within_its_tolerance():
    lo, hi = 0.03, 1.5
    tol = fits.BOUND_TOLERANCE * (hi - lo)
    assert fits.BOUND_TOLERANCE == pytest.approx(0.01)
    assert fits.bound_side(0.03, (lo, hi)) == "lower"
    assert fits.bound_side(0.030005, (lo, hi)) == "lower"           # where bounded Brent stops
    assert fits.bound_side(lo + 0.9 * tol, (lo, hi)) == "lower"
    assert fits.bound_side(lo + 1.1 * tol, (lo, hi)) is None
    assert fits.bound_side(0.204, (lo, hi)) is None
    assert fits.bound_side(hi - 0.5 * tol, (lo, hi)) == "upper"
    assert fits.bound_side(2.0, (lo, hi)) == "upper" and fits.bound_side(0.0, (lo, hi)) == "lower"   # beyond
    e = fits.Estimate(0.030005, 0.001, bounds=(lo, hi))
    d = e.as_dict()
    assert (d["at_bound"], d["is_fit"], d["bounds"]) == ("lower", False, [0.03, 1.5])
    assert fits.bound_text(d) == "no fit (at lower bound 0.03)"
    assert fits.bound_text(fits.Estimate(0.2, 0.001, bounds=(lo, hi)).as_dict()) is None
    assert "is_fit" not in fits.Estimate(1.7, 0.01).as_dict()          # an unbounded fit carries no bound fields


# ------------------------------------------------------------------------------ tan(delta)
def test_a_tan_delta_below_the_bounds_is_no_fit_and_neither_printed_nor_drawn(tmp_path):
    """Pressures made with tan(delta) = 0.015, below the fit's lower bound 0.03: the optimum sits at 0.03."""
    run = _pressure_run(tmp_path, "low", 0.015)
    est = fits.fit_tan_delta([run])
    assert est.value == pytest.approx(0.03, abs=1e-4)
    assert est.at_bound == "lower" and est.is_fit is False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = report.run_summary(run)
    joint = s["tan_delta_fits"]["joint"]
    assert joint["at_bound"] == "lower" and joint["is_fit"] is False and joint["bounds"] == [0.03, 1.5]
    assert s["tan_delta_fit"] is None and s["tan_delta_at_bound"] == "lower" and s["tan_delta_is_fit"] is False
    text = report.markdown({"runs": {"low": s}, "across_runs": {}}, [])
    row = next(ln for ln in text.splitlines() if ln.startswith("| low |"))
    assert "no fit (at lower bound 0.03)" in row and "0.030" not in row
    series = orifice._fit_tan_delta([run], {"low": s})
    assert series["tan_delta_all_runs"]["is_fit"] is False
    lines = "\n".join(orifice._render_tan_delta(series))
    assert "no fit (at lower bound 0.03)" in lines and "0.030" not in lines
    fig = figures.fig_pressures([run], {run.name: joint}, series["tan_delta_all_runs"])
    for ax in fig.axes:
        assert _fit_lines(ax) == []
        assert not any("0.030" in ln.get_label() for ln in ax.get_lines())
    legend = " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    assert "no fit (at lower bound 0.03)" in legend
    assert "0.030" not in fig.axes[0].get_title() and "no fit" in fig.axes[0].get_title()


def test_a_tan_delta_inside_the_bounds_is_a_fit_printed_and_drawn(tmp_path):
    run = _pressure_run(tmp_path, "mid", 0.3)
    est = fits.fit_tan_delta([run])
    assert est.value == pytest.approx(0.3, abs=0.01) and est.at_bound is None and est.is_fit
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = report.run_summary(run)
    assert s["tan_delta_fit"] == pytest.approx(est.value) and s["tan_delta_is_fit"] is True
    row = next(ln for ln in report.markdown({"runs": {"mid": s}, "across_runs": {}}, []).splitlines()
               if ln.startswith("| mid |"))
    assert f"{est.value:.3f}" in row and "no fit" not in row
    fig = figures.fig_pressures([run], {run.name: s["tan_delta_fits"]["joint"]})
    assert [ln.get_label() for ln in _fit_lines(fig.axes[0])] == [f"tanδ = {est.value:.3f} (fit to this run)"]


def test_a_pressure_figure_of_two_runs_draws_each_runs_own_fit_in_its_colour(tmp_path):
    runs = [_pressure_run(tmp_path, "a", 0.25), _pressure_run(tmp_path, "b", 0.35, orifice=5e-3)]
    own = {r.name: fits.fit_tan_delta([r]).as_dict() for r in runs}
    fig = figures.fig_pressures(runs, own)
    for ax in fig.axes:
        lines = _fit_lines(ax)
        assert sorted(ln.get_label() for ln in lines) == sorted(
            f"tanδ = {own[r.name]['value']:.3f} (fit to this run)" for r in runs)
        dots = [ln for ln in ax.get_lines() if ln.get_marker() == "."]
        for run, dot in zip(runs, dots):        # each fit line in the colour of its run's points
            line = next(ln for ln in lines if f"{own[run.name]['value']:.3f}" in ln.get_label())
            assert mcolors.to_hex(line.get_color()) == mcolors.to_hex(dot.get_color())
    # one value for every run is refused: a run's fit is not drawn over the others
    with pytest.raises(TypeError, match="each run's own fit"):
        figures.fig_pressures(runs, 0.25)


def test_the_cli_draws_fig4_with_each_runs_own_fit_and_none_for_a_run_at_the_bound(tmp_path, monkeypatch):
    """An orifice series of two free discharges, one made with tan(delta) = 0.015 (its fit at the bound), one
    with 0.3: Fig. 4 shows one fit line, the 0.3 run's, and the lower bound nowhere as a fit."""
    write_run(str(tmp_path / "runs" / "low"), pressures=0.015, seed=3, orifice=5e-3)
    write_run(str(tmp_path / "runs" / "mid"), pressures=0.3, seed=4, orifice=6e-3)
    drawn = {}
    real = figures.fig_pressures
    monkeypatch.setattr(figures, "fig_pressures",
                        lambda runs, *a: drawn.setdefault("fig", real(runs, *a)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = cli.analyse(str(tmp_path / "runs"), str(tmp_path / "out"))
    assert doc["runs"]["low"]["tan_delta_fits"]["joint"]["is_fit"] is False
    assert doc["runs"]["low"]["tan_delta_fit"] is None
    mid = doc["runs"]["mid"]["tan_delta_fits"]["joint"]
    assert mid["is_fit"] is True and mid["at_bound"] is None
    labels = [ln.get_label() for ln in _fit_lines(drawn["fig"].axes[0])]
    assert labels == [f"tanδ = {mid['value']:.3f} (fit to this run)"]
    text = (tmp_path / "out" / "report.md").read_text()
    assert "no fit (at lower bound 0.03)" in text


# ------------------------------------------------------------------------------ mu(I) and alpha of [wd]
def test_a_dissipation_fit_with_alpha_beyond_its_bounds_is_no_fit_for_either_parameter(tmp_path, monkeypatch):
    run = load_run(write_run(str(tmp_path / "en"), pressures=0.204, seed=3, log_energy=True, noise=1e-7))
    mu, al = fits.fit_dissipation([run])
    assert mu.is_fit and al.is_fit and 0.5 < al.value < 10        # inside the default bounds: a fit
    fig = figures.fig_dissipation([run], {run.name: dict(mu_I=mu.value, alpha=al.value, is_fit=True)})
    assert len(_fit_lines(fig.axes[0])) == 1
    monkeypatch.setitem(fits.DISSIPATION_BOUNDS, "alpha", (0.0, 0.5 * al.value))
    mu2, al2 = fits.fit_dissipation([run])
    assert al2.at_bound == "upper" and not al2.is_fit
    assert not mu2.is_fit and mu2.as_dict()["held_at_bound"] == ["alpha"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = report.run_summary(run)
    d = s["dissipation_fit"]
    assert d["is_fit"] is False and d["alpha_at_bound"] == "upper" and d["mu_I_at_bound"] is None
    fig = figures.fig_dissipation([run], {run.name: d})
    assert _fit_lines(fig.axes[0]) == []
    assert "no fit" in " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    series = {"dissipation_fit_all_runs": {"mu_I": mu2.as_dict(), "alpha": al2.as_dict(), "is_fit": False}}
    line = orifice._render_dissipation(series)[0]
    assert f"no fit (at upper bound {0.5 * al.value:.3g})" in line and "no fit (alpha at a bound)" in line
    assert f"{al2.value:.2f}" not in line


# ------------------------------------------------------------------------------ mu(I) from Q(M) and steady Q
def _ode_run(tmp_path, mu_I=0.12):
    silo = theory.Silo(20e-3, 6e-3, 1e-3, 1400.0)
    p = theory.apply_low_friction_rule(theory.ModelParams(mu_wall=0.3), mu_I, "tanphi_equals_muI")
    m0 = float(silo.mass(0.1))
    sol = theory.solve_discharge(m0, silo, p)
    t = np.arange(0, sol.t[-1] * 0.9, 2.5e-3)
    return load_run(write_run(str(tmp_path / "ode"), m0=m0, mu=0.3, t=t, mass=np.interp(t, sol.t, sol.mass)))


def test_a_mu_I_beyond_its_bounds_is_no_fit_in_the_table_and_the_friction_figure(tmp_path):
    run = _ode_run(tmp_path)
    inside, _ = fits.fit_mu_I(run, "tanphi_equals_muI")
    assert inside.value == pytest.approx(0.12, rel=0.02) and inside.is_fit
    outside, _ = fits.fit_mu_I(run, "tanphi_equals_muI", bounds=(0.01, 0.08))     # the truth 0.12 is beyond
    assert outside.at_bound == "upper" and not outside.is_fit
    per = {"ode": {"mu": 0.3, "mu_I": outside.value, "mu_I_stderr": outside.stderr, "rms_relative_residual": 0.1,
                   "at_bound": outside.at_bound, "is_fit": outside.is_fit, "bounds": list(outside.bounds)}}
    result = {"rules": {"tanphi_equals_muI": {"per_run": per, "mean_rms_relative_residual": 0.1}},
              "best_rule": "tanphi_equals_muI"}
    table = "\n".join(friction._render_mu_I(result))
    assert "no fit (at upper bound 0.08)" in table and f"{outside.value:.3f}" not in table
    fig = friction._fig_friction([run], result, {})
    assert [ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "-"] == []     # no ODE at the bound
    assert len(fig.axes[1].get_lines()[0].get_xdata()) == 0
    per["ode"].update(mu_I=inside.value, at_bound=None, is_fit=True)
    fig = friction._fig_friction([run], result, {})
    assert len([ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "-"]) == 1


def test_a_steady_mu_I_at_its_bound_is_marked_apart_and_kept_out_of_its_rules_line():
    cap = 0.999 * theory.PAPER.tan_delta
    rows = {f"m{m:g}": {"mu": m, "Q_over_Q_beverloo": 1.0, "Q_rel_stderr": 0.01} for m in (0.2, 0.5)}
    per = {"m0.2": {"mu": 0.2, "mu_I": cap, "mu_I_stderr": 0.001, "tan_phi": cap, "at_bound": "upper",
                    "is_fit": False, "bounds": [0.005, cap]},
           "m0.5": {"mu": 0.5, "mu_I": 0.17, "mu_I_stderr": 0.001, "tan_phi": 0.17, "at_bound": None,
                    "is_fit": True, "bounds": [0.005, cap]}}
    result = {"rows": rows, "rules": {"tanphi_equals_muI": {"per_run": per}}, "best_rule": "tanphi_equals_muI"}
    fig = friction.fig_friction_steady(result)
    ax = fig.axes[1]
    fitted = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
    assert [list(ln.get_xdata()) for ln in fitted] == [[0.5]]
    pinned = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
    assert len(pinned) == 1 and list(pinned[0].get_xdata()) == [0.2]
    assert "no fit" in " ".join(t.get_text() for t in ax.get_legend().get_texts())
    assert [list(ln.get_xdata()) for ln in fig.axes[2].get_lines()] == [[0.5]]     # tanφ of fits only
    cell = friction._mu_I_cell({"mu_I_measured_rho": cap, "mu_I_measured_rho_at_bound": "upper",
                              "mu_I_measured_rho_is_fit": False, "mu_I_measured_rho_bounds": [0.005, cap]},
                             "mu_I_measured_rho")
    assert cell == "no fit (at upper bound 0.204)"
