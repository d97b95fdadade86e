"""The surcharge study's fits on synthetic forced discharges whose Q along the discharge is known."""
import math

import numpy as np
import pytest

from analysis import studies
from analysis.model import theory
from analysis.runs.io import load_run
from analysis.studies import surcharge
from synthetic import RHO_B, write_run

M0 = 6e-3
A, B = 1.0e-6, 4.0e-10          # Q_end^2 = A + B P [(kg/s)^2, (kg/s)^2/Pa]


def _q_of_frac(P):
    """Q against the discharged fraction, linear: q_start in the middle of the start window, sqrt(A + B P) in the
    middle of the end window."""
    q_end = math.sqrt(A + B * P)
    q_start = 0.9e-3 + 0.2 * (q_end - 1e-3)
    mid_start, mid_end = np.mean(surcharge.START), np.mean(surcharge.END)
    slope = (q_end - q_start) / (mid_end - mid_start)
    return lambda f: q_start + slope * (f - mid_start), q_start, q_end


def _forced_run(folder, P, seed=1, logged=False, meta=None, dissipation=None, young_modulus=None):
    """A synthetic forced discharge; ``logged``: with energy and pressure columns; ``dissipation(run)``: the
    dissipated energy column to write instead of the generated one (from the run first written)."""
    q, q_start, q_end = _q_of_frac(P)
    frac = np.linspace(0.0, 0.92, 4000)
    t_of_frac = np.concatenate([[0.0], np.cumsum(np.diff(frac) * M0 / q(0.5 * (frac[1:] + frac[:-1])))])
    t = np.arange(0.0, t_of_frac[-1], 2.5e-3)
    mass = M0 * (1.0 - np.interp(t, t_of_frac, frac))
    changes = {"surcharge_pressure": P, "timestep_fraction": 0.2} if P > 0 else {}
    if young_modulus is not None:
        changes["young_modulus"] = young_modulus
    if logged:
        changes.update(log_energy=True, pressures=theory.PAPER.tan_delta, pressure_noise=0.0)

    def window_mean(w):     # what the slope of M(t) over a window of discharged fraction is: the harmonic mean
        f = np.linspace(*w, 2001)
        y = 1.0 / q(f)
        return (w[1] - w[0]) / float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(f)))
    path = write_run(folder, t=t, mass=mass, m0=M0, seed=seed, measured={"initial_mass_kg": M0}, meta=meta, **changes)
    if dissipation is not None:
        path = write_run(folder, t=t, mass=mass, m0=M0, seed=seed, measured={"initial_mass_kg": M0}, meta=meta,
                         columns={"dissipated_cum_J": dissipation(load_run(path))}, **changes)
    return path, window_mean(surcharge.START), window_mean(surcharge.END)


def test_the_fit_reads_q_at_the_start_and_the_end_and_recovers_the_line_of_q_end_squared(tmp_path):
    runs, truth = [], {}
    for P in (0.0, 1e3, 3e3, 1e4):
        path, qs, qe = _forced_run(str(tmp_path / f"P{P:g}"), P)
        runs.append(load_run(path))
        truth[P] = (qs, qe)
    st = studies.get("surcharge")
    group = st.main_series(runs)
    assert len(group) == 4, "the four pressures make one series"
    out = surcharge.fit(group, {})
    for row in out["surcharge_rows"]:
        qs, qe = truth[row["P_Pa"]]
        assert row["Q_start"] == pytest.approx(qs, rel=2e-3)
        assert row["Q_end"] == pytest.approx(qe, rel=2e-3)
        assert row["Q_end_over_beverloo"] == pytest.approx(row["Q_end"] / row["Q_beverloo"], rel=1e-12)
        if row["P_Pa"] > 0:
            scale = math.sqrt(RHO_B * row["P_Pa"]) * 6e-3 ** 3 / 20e-3
            assert row["c_end"] == pytest.approx(qe / scale, rel=2e-3)
        else:
            assert "c_end" not in row
        assert row["Q_end_ode"] and row["Q_start_ode"]
    line = out["q_end_squared_line"]
    assert line["A"] == pytest.approx(A, rel=0.03) and line["B"] == pytest.approx(B, rel=0.03)
    assert line["c"] == pytest.approx(math.sqrt(B / (RHO_B * 6e-3 ** 6 / 20e-3 ** 2)), rel=0.03)
    assert line["P_double"] == pytest.approx(3 * line["A"] / line["B"], rel=1e-12)
    assert line["P_double"] == pytest.approx(3 * A / B, rel=0.05)
    ra, rb = line["A_stderr"] / line["A"], line["B_stderr"] / line["B"]
    expected = line["P_double"] * math.sqrt(ra ** 2 + rb ** 2 - 2 * line["AB_cov"] / (line["A"] * line["B"]))
    assert line["P_double_stderr"] == pytest.approx(expected, rel=1e-9) and line["AB_cov"] != 0
    text = "\n".join(surcharge.render(out))
    assert "Q_end² against P" in text and "Under P the start rises by" in text and "A straight line fits." in text
    assert f"Q_end doubles (Q_end² = 4A) at P = 3A/B = {3 * A / B / 1e3:.1f}" in text and "within these rows." in text


def test_the_ode_rises_with_the_surcharge_and_is_the_free_discharges_at_zero(tmp_path):
    path0, _, _ = _forced_run(str(tmp_path / "P0"), 0.0)
    path1, _, _ = _forced_run(str(tmp_path / "P1"), 5e3)
    free, forced = load_run(path0), load_run(path1)
    r0, r1 = surcharge.row_of(free), surcharge.row_of(forced)
    assert r1["Q_start_ode"] > 1.3 * r0["Q_start_ode"] and r1["Q_end_ode"] > r1["Q_start_ode"]
    assert free.silo().surcharge_pressure == 0.0 and forced.silo().surcharge_pressure == 5e3
    # the window's mean Q of the ODE is the harmonic mean of its Q(M) over the window's masses
    silo, p = free.silo(), theory.ModelParams(mu_wall=free.params.friction_wall)
    m = M0 * (1.0 - np.linspace(*surcharge.START, 2001))
    inv = 1.0 / theory.flow_rate(m, silo, p, warn=False)
    harmonic = (m[0] - m[-1]) / float(np.sum(0.5 * (inv[1:] + inv[:-1]) * -np.diff(m)))
    assert r0["Q_start_ode"] == pytest.approx(harmonic, rel=1e-3)


def _dissipation_scaled(k):
    """W_d with W_d' = k P_bar Q / rho_b (a master curve, w = k)."""
    def make(run):
        ts = run.timeseries
        t = ts["time_s"].to_numpy()
        rate = k * surcharge.mean_pressure(run) * np.gradient(ts["discharged_mass_kg"].to_numpy(), t) / run.bulk_density
        return np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
    return make


def _dissipation_per_mass(u):
    """W_d with W_d' = u Q (no master curve under P: P_bar grows with P)."""
    return lambda run: u * run.timeseries["discharged_mass_kg"].to_numpy()


@pytest.mark.parametrize("dissipation, collapse", [(_dissipation_scaled(0.4), True), (_dissipation_per_mass(0.05), False)],
                         ids=["w-constant", "u-constant"])
def test_a_master_curve_is_claimed_only_when_the_pressure_scaling_brings_the_rows_together(tmp_path, dissipation, collapse):
    runs = [load_run(_forced_run(str(tmp_path / f"P{P:g}"), P, logged=True, dissipation=dissipation)[0])
            for P in (0.0, 1e3, 1e4)]
    out = surcharge.fit(runs, {})
    m = out["master"]
    if collapse:
        assert m["w"]["median_relative_spread"] < 0.02 and m["u"]["median_relative_spread"] > 0.2, m
        assert all(r["w_mean"] == pytest.approx(0.4, rel=0.02) for r in out["surcharge_rows"])
    else:
        assert m["u"]["median_relative_spread"] < 0.02 and m["w"]["median_relative_spread"] > 0.2, m
    text = "\n".join(surcharge.render(out))
    assert ("come together (a master curve" in text) is collapse
    assert ("does not bring the rows' curves together" in text) is not collapse


def test_two_fills_at_the_largest_pressure_are_compared_and_a_flagged_row_is_kept_out(tmp_path):
    runs = []
    for P, seed, flagged in ((0.0, 1, False), (1e3, 1, False), (3e3, 1, True), (1e4, 1, False), (1e4, 2, False)):
        path, _, _ = _forced_run(str(tmp_path / f"P{P:g}_{seed}"), P, seed=seed, meta={"flagged": flagged})
        runs.append(load_run(path))
    out = surcharge.fit(runs, {})
    f = out["fills_at_top"]
    assert f["P_Pa"] == 1e4 and sorted(f["fill_seeds"]) == [1, 2]
    assert abs(f["difference"]) < 1e-5
    assert out["q_end_squared_line"]["dof"] == 4 - 2, "the flagged row is kept out of the line"
    assert 3e3 not in out["q_start_over_beverloo"]["P_Pa"] and 1e4 in out["q_start_over_beverloo"]["P_Pa"]
    text = "\n".join(surcharge.render(out))
    assert "flagged: kept out of the fits" in text


def test_a_forced_run_that_stopped_clogged_is_reported_as_jammed_with_the_walls_share(tmp_path):
    path, _, _ = _forced_run(str(tmp_path / "jam"), 1e4, logged=True, meta={"stop_reason": "clogged"})
    run = load_run(path)
    row = surcharge.row_of(run)
    ts = run.timeseries
    share = ts["wall_force_z_N"].iloc[-1] / (ts["wall_force_z_N"].iloc[-1] + ts["base_force_N"].iloc[-1])
    assert row["wall_share_at_stop"] == pytest.approx(share, rel=1e-12)
    assert row["discharged_at_stop"] == pytest.approx(1 - ts["mass_inside_kg"].iloc[-1] / M0, rel=1e-12)
    text = "\n".join(surcharge.render({"surcharge_rows": [row]}))
    assert "Jammed under P = 10 kPa" in text and f"{100 * row['discharged_at_stop']:.1f} % discharged" in text
    # a rough wall's friction may hold the column; on a smooth one the orifice is bridged
    smooth, rough = (dict(row, friction_wall=mu) for mu in (0.1, 0.5))
    says = {mu: "\n".join(surcharge.render({"surcharge_rows": [r]})) for mu, r in ((0.1, smooth), (0.5, rough))}
    assert "a rough wall resists" in says[0.5] and "bridged" not in says[0.5]
    assert f"the orifice (Do = {row['orifice_over_d']:g} d) is bridged" in says[0.1] and "rough wall" not in says[0.1]
    free = surcharge.row_of(load_run(_forced_run(str(tmp_path / "free"), 0.0, meta={"stop_reason": "clogged"})[0]))
    assert "Jammed" not in "\n".join(surcharge.render({"surcharge_rows": [free]})), "a clog without a lid is no jam"


def _overlap_flagged(folder, P, *, past_at, other_flag=False):
    """A forced run flagged for its overlap, whose sampled overlap passes the limit from discharged fraction
    ``past_at`` on (a second, non-overlap flag with ``other_flag``)."""
    path, _, _ = _forced_run(folder, P)
    run = load_run(path)
    frac = 1.0 - run.timeseries["mass_inside_kg"].to_numpy() / M0
    d = run.params.grain_diameter
    overlap = np.where(frac >= past_at, 1.6 * surcharge.OVERLAP_LIMIT * d, 0.8 * surcharge.OVERLAP_LIMIT * d)
    flags = ["max_overlap_fraction = 0.02 > 0.0125 (grains too soft for this load: raise young_modulus)"]
    if other_flag:
        flags.append("min_steps_per_contact = 8.1 < 10 (step too long)")
    meta = {"flagged": True, "resolution": {"flags": flags}}
    path = write_run(folder, t=run.timeseries["time_s"].to_numpy(), mass=run.timeseries["mass_inside_kg"].to_numpy(),
                     m0=M0, seed=1, measured={"initial_mass_kg": M0}, meta=meta, columns={"max_overlap_m": overlap},
                     surcharge_pressure=P, timestep_fraction=0.2, log_energy=True)
    return load_run(path)


def test_an_overlap_flag_earned_past_the_end_window_keeps_the_row_and_one_inside_it_does_not(tmp_path):
    late = surcharge.row_of(_overlap_flagged(str(tmp_path / "late"), 2e3, past_at=0.88))
    assert late["flagged"] is False and late["flags_after_windows"], late
    assert late["max_overlap_in_windows_over_d"] == pytest.approx(0.8 * surcharge.OVERLAP_LIMIT)
    inside = surcharge.row_of(_overlap_flagged(str(tmp_path / "inside"), 2e3, past_at=0.80))
    assert inside["flagged"] is True and not inside["flags_after_windows"]
    assert inside["max_overlap_in_windows_over_d"] == pytest.approx(1.6 * surcharge.OVERLAP_LIMIT)
    other = surcharge.row_of(_overlap_flagged(str(tmp_path / "other"), 2e3, past_at=0.88, other_flag=True))
    assert other["flagged"] is True, "a flag the timeseries cannot place keeps the row out"
    # the first sample at or past the end window's last fraction counts; the one before it does not matter
    run = _overlap_flagged(str(tmp_path / "edge"), 2e3, past_at=surcharge.END[1])
    frac = 1.0 - run.timeseries["mass_inside_kg"].to_numpy() / M0
    assert frac[surcharge._end_index(run)] >= surcharge.END[1] > frac[surcharge._end_index(run) - 1]
    assert surcharge.row_of(run)["flagged"] is True, "the sample that reaches the end window's end is read"
    no_column = load_run(_forced_run(str(tmp_path / "nocol"), 2e3, meta={"flagged": True, "resolution": {
        "flags": ["max_overlap_fraction = 0.02 > 0.0125 (grains too soft)"]}})[0])
    assert "max_overlap_m" not in no_column.timeseries.columns and surcharge.row_of(no_column)["flagged"] is True
    text = "\n".join(surcharge.render({"surcharge_rows": [late, inside]}))
    assert "flagged past the end window only: overlap 1.00 % d up to it" in text
    assert text.count("flagged: kept out of the fits") == 1


def test_analyse_reads_a_run_flagged_past_the_end_window_in_the_surcharge_series_only(tmp_path):
    from analysis.report import report
    from analysis.runs.io import find_runs
    root = tmp_path / "runs"
    for P in (0.0, 1e3):
        _forced_run(str(root / f"P{P:g}"), P)
    _overlap_flagged(str(root / "late"), 2e3, past_at=0.88)
    _overlap_flagged(str(root / "inside"), 3e3, past_at=0.80)
    flagged = []
    with pytest.warns(UserWarning, match="flagged as inaccurate"):
        runs, skipped = find_runs(str(root), flagged=flagged)
    assert len(runs) == 2 and len(flagged) == 2 and len(skipped) == 2
    summary = report.build_summary(runs, flagged)
    series = summary["across_runs"]["surcharge_series"]
    late = next(r.name for r in flagged if r.path.endswith("late"))
    inside = next(r.name for r in flagged if r.path.endswith("inside"))
    assert sorted(series["flagged_read"]) == sorted([late, inside]) and late in series["runs"]
    rows = {r["P_Pa"]: r for r in series["surcharge_rows"]}
    assert not rows[2e3]["flagged"] and rows[3e3]["flagged"], "listed both, the one flagged inside the windows marked"
    assert series["q_end_squared_line"]["dof"] == 3 - 2, "the flag inside the windows keeps 3 kPa out of the line"
    assert late not in summary["runs"] and late in summary["flagged_runs_read"]
    text = report.markdown(summary, skipped)
    assert text.count("listed all the same by the study “A discharge forced by a surcharge”") == 2
    assert report.build_summary(runs)["across_runs"]["surcharge_series"].get("flagged_read") is None
    for key, res in summary["across_runs"].items():          # no other study's series takes it
        for r in ([res] if isinstance(res, dict) else res):
            assert key == "surcharge_series" or late not in r.get("runs", []), key


def test_rows_in_stiffer_grains_at_the_same_pressure_are_set_beside_the_main_series(tmp_path):
    from analysis.report import report
    runs = []
    for y in (7e7, 2.1e8):          # the same Q(M) in grains three times stiffer
        for P in (0.0, 2e3):
            path, _, _ = _forced_run(str(tmp_path / f"Y{y:g}_P{P:g}"), P, young_modulus=y)
            runs.append(load_run(path))
    summary = report.build_summary(runs)
    main = summary["across_runs"]["surcharge_series"]
    assert main["young_modulus_Pa"] == 7e7, "the paper's grains are the main series"
    pairs = main["stiffness_pairs"]
    assert sorted(p["P_Pa"] for p in pairs) == [0.0, 2e3]
    for pr in pairs:
        assert pr["young_modulus_Pa"] == [7e7, 2.1e8]
        assert pr["Q_start_ratio"] == pytest.approx(1.0, abs=1e-9) and pr["Q_end_ratio"] == pytest.approx(1.0, abs=1e-9)
        assert pr["Q_end_ratio_stderr"] > 0
    text = "\n".join(surcharge.render(main))
    assert text.count("Grain stiffness at P = ") == 2 and "within twice its error of 1" in text


def test_the_report_states_every_jam_of_the_study_whatever_its_series(tmp_path):
    """A clogged run is refused by its series, and a series needs two pressures: the jams reach the report all the
    same (``Study.every_run``), with the bracket between the largest P that ran to its stop and the smallest that
    jammed.  Without the hook neither jam is in the report."""
    from analysis.report import report
    runs = [load_run(_forced_run(str(tmp_path / f"P{P:g}"), P)[0]) for P in (0.0, 1e3, 2e3)]
    runs.append(load_run(_forced_run(str(tmp_path / "jam10"), 1e4, logged=True, meta={"stop_reason": "clogged"})[0]))
    runs.append(load_run(_forced_run(str(tmp_path / "stiff20"), 2e4, logged=True, young_modulus=2e9,
                                     meta={"stop_reason": "clogged"})[0]))
    summary = report.build_summary(runs)
    main = summary["across_runs"]["surcharge_series"]
    assert sorted(r["P_Pa"] for r in main["surcharge_rows"]) == [0.0, 1e3, 2e3], "the jams are in no fit"
    assert sorted(j["P_Pa"] for j in main["jams"]) == [1e4, 2e4]
    (b,) = main["jam_brackets"]
    assert (b["ran_to_stop_max_Pa"], b["jammed_min_Pa"], b["jammed"], b["forced"]) == (2e3, 1e4, 2, 4)
    text = report.markdown(summary, [])
    assert "Jammed under P = 10 kPa (μ_wall = 0.5, jam10)" in text
    assert "Jammed under P = 20 kPa (μ_wall = 0.5, Y = 2000 MPa, stiff20)" in text
    assert "2 of the 4 forced runs jammed" in text and "every run up to 2 kPa ran to its stop" in text
    # a jam at a pressure below a run that ran to its stop: no clean threshold
    runs.append(load_run(_forced_run(str(tmp_path / "P3e4"), 3e4)[0]))
    (b,) = report.build_summary(runs)["across_runs"]["surcharge_series"]["jam_brackets"]
    assert b["ran_to_stop_max_Pa"] == 3e4
    assert "up to and past the smallest jam" in "\n".join(surcharge.render(
        dict(report.build_summary(runs)["across_runs"]["surcharge_series"])))


def test_the_flow_figure_sets_each_other_series_beside_the_main_one(tmp_path):
    from analysis.report import report
    runs = [load_run(_forced_run(str(tmp_path / f"Y{y:g}_P{P:g}"), P, young_modulus=y)[0])
            for y in (7e7, 2.1e8) for P in (0.0, 1e3, 3e3)]
    summary = report.build_summary(runs)
    main = summary["across_runs"]["surcharge_series"]
    (other,) = summary["across_runs"]["surcharge_series_other"]
    assert other["young_modulus_Pa"] == 2.1e8 and "q_end_squared_line" in other
    group = [r for r in runs if r.name in main["runs"]]
    fig = surcharge.figure_flow(group, main, summary, runs)
    labels = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
    assert "DEM, Y = 210 MPa, μ_wall = 0.5" in labels and "A + B P (fit, Y = 210 MPa)" in labels, labels
    assert not any("210" in t.get_text() for t in fig.axes[0].get_legend().get_texts())
    assert not any("210" in t.get_text() for t in surcharge.figure_flow(group, main, {}, runs).axes[1].get_legend().get_texts())


def _series(y=7e7, **kw):
    """A series' results as ``fit`` writes them, with only what ``scalings`` reads."""
    o = {"young_modulus_Pa": y, "surcharge_rows": []}
    o.update(kw)
    return o


def _row(P, qs, qe, err=0.02e-3, flagged=False, over_ode=0.4, fill=1):
    return {"P_Pa": P, "fill_seed": fill, "flagged": flagged, "Q_start": qs, "Q_start_stderr": err, "Q_end": qe,
            "Q_end_stderr": err, "Q_start_over_ode": over_ode}


def _start(v, e=0.03, share=0.01):
    return {"P_Pa": [0.0, 3e3], "value": [1.0, v], "stderr": [e, e], "column_over_Ds": [1.7, 1.7],
            "surcharge_share_at_base": [0.0, share]}


def _line(b, chi2=1.0, p_max=3e3, c_ode=0.4, a=3.4e-6):
    return {"A": a, "A_stderr": 0.5e-6, "B": b, "B_stderr": 0.27e-9, "chi2": chi2, "dof": 1, "c": 0.08,
            "c_stderr": 0.012, "c_ode": c_ode, "P_max": p_max}


def _master(sw, su):
    return {"w": {"median_relative_spread": sw}, "u": {"median_relative_spread": su}}


def _pair(P, r, e=0.04, flagged=False):
    return {"P_Pa": P, "Q_end_ratio": r, "Q_end_ratio_stderr": e, "young_modulus_Pa": [7e7, 2.1e8],
            "flagged": [flagged, False]}


def _verdict(series, k):
    return surcharge.scalings(series)[k]["verdict"]


def test_each_claim_of_the_papers_is_read_in_the_first_series_that_can_test_it():
    # the main series: every row flagged but the free one, so only its stiffness pairs test anything
    main = _series(stiffness_pairs=[_pair(0.0, 0.96, 0.09), _pair(2e3, 0.95)],
                   surcharge_rows=[_row(0.0, 1.76e-3, 1.98e-3), _row(2e3, 2.06e-3, 2.38e-3, flagged=True)],
                   q_start_over_beverloo={"P_Pa": [0.0], "value": [1.1], "stderr": [0.04]})
    other = _series(2.1e8, q_start_over_beverloo=_start(1.31, share=0.86), q_end_squared_line=_line(0.97e-9),
                    master=_master(0.16, 0.83),
                    surcharge_rows=[_row(0.0, 1.80e-3, 1.90e-3), _row(3e3, 2.36e-3, 2.61e-3, err=0.05e-3)])
    claims = surcharge.scalings([main, other])
    assert [c["series"] for c in claims] == ["Y = 210 MPa"] * 3 + ["Y = 70 MPa"] + ["Y = 210 MPa"] * 2
    assert [c["verdict"].split(" (")[0] for c in claims] == ["not tested", "in part", "in part", "not seen",
                                                             "in part", "reproduced"]
    assert "+31 ± 5 %" in claims[0]["reading"] and "B P = 0.9 A" in claims[1]["reading"]
    assert "not a tall column" in claims[0]["verdict"] and "beyond these rows" in claims[1]["verdict"]
    assert {c["verdict"] for c in surcharge.scalings([_series(surcharge_rows=[_row(0.0, 1e-3, 1e-3)])])} == {"not tested"}
    assert surcharge.scalings([_series()]) == []


@pytest.mark.parametrize("k, series, verdict", [
    # the start: no change within 10 % (and an error that could see 10 %), in a column that screens P
    (0, dict(q_start_over_beverloo=_start(1.31)), "not reproduced"),
    (0, dict(q_start_over_beverloo=_start(1.04)), "reproduced"),
    (0, dict(q_start_over_beverloo=_start(1.04, e=0.08)), "inconclusive"),
    (0, dict(q_start_over_beverloo=_start(1.04, share=0.3)), "not tested"),
    # the end: a line (its P-dependence at most: one silo), a bad line, no slope, no free discharge's A
    (1, dict(q_end_squared_line=_line(0.97e-9, p_max=2e4)), "in part (its P-dependence; one Do and one Ds: Do³/Ds not tested)"),
    (1, dict(q_end_squared_line=_line(0.97e-9, chi2=9.0)), "not reproduced"),
    (1, dict(q_end_squared_line=_line(0.3e-9)), "not seen"),
    (1, dict(q_end_squared_line=_line(0.97e-9, a=0.0)), "in part"),
    # the rise along the discharge: beyond the free discharge's, not at all, a fall, an error that is NaN
    (2, dict(surcharge_rows=[_row(0.0, 1.8e-3, 1.8e-3), _row(3e3, 2.0e-3, 2.6e-3)]), "reproduced"),
    (2, dict(surcharge_rows=[_row(0.0, 1.8e-3, 1.9e-3), _row(3e3, 2.4e-3, 2.41e-3)]), "not seen"),
    (2, dict(surcharge_rows=[_row(0.0, 1.8e-3, 1.9e-3), _row(3e3, 2.6e-3, 2.0e-3)]), "not reproduced"),
    (2, dict(surcharge_rows=[_row(0.0, 1.8e-3, 1.9e-3), _row(3e3, 2.0e-3, 2.6e-3, err=float("nan"))]), "not tested"),
    (2, dict(surcharge_rows=[_row(0.0, 1.8e-3, 1.8e-3), _row(3e3, 2.0e-3, 2.6e-3),
                             _row(4e3, 2.0e-3, 2.0e-3, flagged=True)]), "reproduced"),
    # the grains: Q moves under P only, under P and at 0, only in a pair with a flagged row, not at all
    (3, dict(stiffness_pairs=[_pair(0.0, 0.99), _pair(2e3, 0.80)]), "reproduced"),
    (3, dict(stiffness_pairs=[_pair(0.0, 0.80), _pair(2e3, 0.80)]), "not reproduced"),
    (3, dict(stiffness_pairs=[_pair(0.0, 0.99), _pair(2e3, 0.80, flagged=True)]), "inconclusive"),
    (3, dict(stiffness_pairs=[_pair(0.0, 0.99), _pair(2e3, 0.97)]), "not seen"),
    # the master curve: within 10 % and 3 x closer, only twice as close, not closer
    (4, dict(master=_master(0.05, 0.83)), "reproduced"),
    (4, dict(master=_master(0.3, 0.83)), "in part"),
    (4, dict(master=_master(0.6, 0.83)), "not reproduced"),
    # the ODE: right prefactor and start (the papers' "in part" not seen), a wrong prefactor
    (5, dict(q_end_squared_line=_line(0.97e-9, c_ode=0.09), surcharge_rows=[_row(3e3, 2e-3, 2e-3, over_ode=1.02)]),
     "not reproduced"),
    (5, dict(q_end_squared_line=_line(0.97e-9, c_ode=0.4), surcharge_rows=[_row(3e3, 2e-3, 2e-3, over_ode=1.02)]),
     "reproduced (the ODE misses its prefactor of √P)"),
])
def test_each_verdict_on_the_papers_claims_follows_its_numbers(k, series, verdict):
    o = _series(**dict({"surcharge_rows": [_row(0.0, 1e-3, 1e-3)]}, **series))
    got = _verdict([o], k)
    assert got == verdict or got.split(" (")[0] == verdict, got


def test_the_share_of_the_base_stress_that_the_surcharge_gives_follows_walters(tmp_path):
    run = load_run(_forced_run(str(tmp_path / "P3"), 3e3)[0])
    free = load_run(_forced_run(str(tmp_path / "P0"), 0.0)[0])
    z = run.initial_column_height * (1.0 - np.mean(surcharge.START))
    assert surcharge.start_column(run) == pytest.approx(z / run.params.silo_diameter)
    b = theory.model_for_wall(run.params.friction_wall).B_value
    x = 4 * b * z / run.params.silo_diameter
    weight = 9.81 * run.bulk_density * run.params.silo_diameter / (4 * b) * (1 - math.exp(-x))
    p = 3e3 * math.exp(-x)
    assert surcharge.surcharge_share_at_base(run) == pytest.approx(p / (p + weight), rel=1e-9)
    assert surcharge.surcharge_share_at_base(free) == 0.0


def test_the_report_sets_the_papers_claims_beside_the_runs_even_with_one_series(tmp_path):
    from analysis.report import report
    runs = [load_run(_forced_run(str(tmp_path / f"P{P:g}"), P)[0]) for P in (0.0, 1e3, 3e3)]
    summary = report.build_summary(runs)
    main = summary["across_runs"]["surcharge_series"]
    assert "surcharge_series_other" not in summary["across_runs"]
    claims = {c["claim"]: c for c in main["scalings"]}
    end = claims["Q at the end scales as √(ρb P) Do³/Ds"]
    assert end["verdict"].startswith("in part (its P-dependence") and "χ²/dof" in end["reading"]
    start = claims["Q at the start of a tall forced column scales as Beverloo's (P does not change it)"]
    assert "where P gives" in start["reading"] and start["verdict"] != "not tested"
    assert "| claim | paper | series | these runs | verdict |" in report.markdown(summary, [])
