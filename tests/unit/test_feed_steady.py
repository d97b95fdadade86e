"""Steady flow: where grains are put back (never overlapping) and the steady mean's error."""
import math

import numpy as np
import pytest

from yade_scripts.measure import feed, steady
from yade_scripts.measure.steady import autocorrelation_time, mser_start, steady_flow_rate, steady_mean
from analysis.studies import friction, orifice
from analysis.studies import head as head_study

R = 0.5e-3


def packed_bed(rng, n=250, radius=5e-3, height=6e-3):
    """Random non-overlapping grains in a cylinder (rejection sampling), a rough 'surface'."""
    pos = []
    while len(pos) < n:
        rr, th = radius * math.sqrt(rng.random()), 2 * math.pi * rng.random()
        p = np.array([rr * math.cos(th), rr * math.sin(th), R + (height - 2 * R) * rng.random()])
        if not pos or np.min(np.linalg.norm(np.array(pos) - p, axis=1)) >= 2 * R:
            pos.append(p)
    return np.array(pos)


def test_grains_put_back_touch_nothing_and_sit_just_above_the_grains_under_them():
    rng = np.random.default_rng(3)
    bed = packed_bed(rng)
    new = feed.place(np.random.default_rng(5), bed, 25, radius=R, inner_radius=5e-3, gap=0.25e-3, ceiling=0.05)
    assert feed.overlaps(new, bed, R) == 0.0                          # zero overlap, also among themselves
    for x, y, z in new:
        assert z == pytest.approx(feed.free_height(x, y, np.vstack([bed, new[new[:, 2] < z]]), R) + 0.25e-3, abs=1e-12) \
            or z > feed.free_height(x, y, bed, R)                     # on the bed or on an earlier new grain
        assert math.hypot(x, y) <= 5e-3 + 1e-12
    # lowered by a tenth of the gap more than allowed, each would overlap something under it
    for k, (x, y, z) in enumerate(new):
        others = np.vstack([bed, np.delete(new, k, axis=0)])
        under = np.hypot(others[:, 0] - x, others[:, 1] - y) < 2 * R
        if under.any() and np.max(others[under, 2]) < z:
            assert feed.overlaps([[x, y, z - 0.25e-3 - 0.025e-3]], others, R) > 0


def test_free_height_is_exact_for_a_grain_straight_under():
    bed = np.array([[0.0, 0.0, 2e-3]])
    assert feed.free_height(0.0, 0.0, bed, R) == pytest.approx(3e-3)          # one diameter above
    assert feed.free_height(0.6e-3, 0.0, bed, R) == pytest.approx(2e-3 + 0.8e-3)   # 3-4-5 triangle
    assert feed.free_height(2e-3, 0.0, bed, R) == R                          # nothing under it: the floor


def test_no_room_under_the_ceiling_is_an_error_that_names_the_heights():
    bed = packed_bed(np.random.default_rng(1), n=200, height=6e-3)
    with pytest.raises(feed.FeedError, match=r"no room to put a grain back under the top of the side wall at 0.001 m"):
        feed.place(np.random.default_rng(2), bed, 1, radius=R, inner_radius=5e-3, gap=0.25e-3, ceiling=1e-3)


def ar1(rng, n, phi, mean=1.0, sd=0.1):
    e = rng.normal(0, sd, n)
    y = np.empty(n)
    y[0] = e[0]
    for k in range(1, n):
        y[k] = phi * y[k - 1] + e[k]
    return mean + y


def test_autocorrelation_time_of_an_ar1_series():
    # tau_int = (1 + phi) / (1 - phi): 1 for white noise, 9 for phi = 0.8
    rng = np.random.default_rng(0)
    assert autocorrelation_time(rng.normal(size=20000)) == pytest.approx(1.0, abs=0.1)
    assert autocorrelation_time(ar1(rng, 50000, 0.8)) == pytest.approx(9.0, rel=0.12)


def test_steady_error_covers_the_true_mean_as_often_as_it_says():
    # 400 AR(1) series (tau = 4): |mean - 1| < 1 SE should hold ~68 % (t with >= 10 blocks: >= 0.66)
    rng = np.random.default_rng(1)
    hits, blocks = 0, []
    for _ in range(400):
        est = steady_mean(ar1(rng, 3000, 0.6), start=0)
        hits += abs(est.mean - 1.0) < est.stderr
        blocks.append(est.blocks)
        assert est.block >= 5 * est.tau
    assert 0.60 < hits / 400 < 0.76, hits / 400
    assert min(blocks) >= 10


def test_mser_cuts_a_start_up_transient():
    rng = np.random.default_rng(2)
    y = np.concatenate([np.linspace(0.2, 1.0, 100), np.ones(900)]) + rng.normal(0, 0.05, 1000)
    start = mser_start(y)
    assert 80 <= start <= 160
    est = steady_mean(y)
    assert est.mean == pytest.approx(1.0, abs=3 * est.stderr) and est.enough


def test_steady_flow_rate_from_a_cumulative_mass():
    rng = np.random.default_rng(4)
    t = np.arange(0, 2.0, 2.5e-3)
    exits = rng.poisson(3.0, len(t) - 1)            # about 3 grains per sample
    m = np.concatenate([[0.0], np.cumsum(exits)]) * 1.3e-6
    est = steady_flow_rate(t, m)
    q_true = 3.0 * 1.3e-6 / 2.5e-3
    assert est.mean == pytest.approx(q_true, abs=4 * est.stderr)
    assert est.relative_error == pytest.approx(1 / math.sqrt(3.0 * len(exits)), rel=0.35)   # Poisson counting
    with pytest.raises(ValueError, match="sample times must increase"):
        steady_flow_rate([0, 1, 1], [0, 1, 2])


def test_the_flow_rate_of_a_steady_run_is_its_steady_mean_not_the_slope_of_a_constant_mass(tmp_path):
    from synthetic import write_run
    from analysis.measures import fits
    from analysis.runs.io import load_run
    rng = np.random.default_rng(7)
    t = np.arange(0, 1.5, 2.5e-3)
    m = 1.3e-6
    exits = np.concatenate([[0], rng.poisson(np.where(t[1:] < 0.05, 0.5, 2.0))])   # a start-up, then 2 per sample
    cum = np.cumsum(exits) * m
    inside = 5e-3 - m * rng.integers(0, 4, len(t))                                   # constant up to grains in flight
    path = write_run(str(tmp_path / "steady"), t=t, mass=inside, feed=True,
                     columns={"discharged_mass_kg": cum, "potential_in_cum_J": cum * 9.81 * 0.01,
                              "grains_put_back": np.cumsum(exits), "surface_height_m": np.full(len(t), 0.012)})
    q = fits.run_plateau(load_run(path))
    assert q.value == pytest.approx(2.0 * m / 2.5e-3, abs=4 * q.stderr) and "steady flow from t = " in q.note
    clogged = load_run(path)
    frozen = clogged.timeseries["discharged_mass_kg"].to_numpy().copy()
    frozen[100:] = frozen[100]                                # nothing leaves after 0.25 s
    clogged.timeseries["discharged_mass_kg"] = frozen
    with pytest.raises(ValueError, match=r"no grain left after t = 0.750 s: the orifice clogged"):
        fits.run_plateau(clogged)
    short = load_run(path)
    short.timeseries = short.timeseries.iloc[:30]            # 0.07 s: too short for 10 blocks
    with pytest.raises(ValueError, match="blocks of .* after the transient .*: run longer for an error"):
        fits.run_plateau(short)


def _steady_run(tmp_path, name, h, rate, rng, wd=None, ds=10e-3, do=4e-3, rho_b=None, columns_extra=None, **kw):
    """A synthetic steady run at head h: Poisson exits at ``rate`` grains per 2.5-ms sample, the column held
    at M = rho_b As h (up to grains in flight), W_d = wd x the mass that left when given."""
    from synthetic import RHO_B, write_run
    rho_b = RHO_B if rho_b is None else rho_b         # the density of the synthetic pressures
    t = np.arange(0, 1.5, 2.5e-3)
    m = 1.3e-6
    exits = np.concatenate([[0], rng.poisson(rate, len(t) - 1)])
    cum = np.cumsum(exits) * m
    m0 = rho_b * math.pi * 0.25 * ds ** 2 * h
    columns = {"discharged_mass_kg": cum, "potential_in_cum_J": cum, "grains_put_back": np.cumsum(exits),
               "surface_height_m": np.full(len(t), h)}
    if wd is not None:
        columns["dissipated_cum_J"] = wd * cum
    columns.update(columns_extra or {})
    return write_run(str(tmp_path / name), t=t, mass=m0 - m * rng.integers(0, 3, len(t)), feed=True, fill_height=h,
                     silo_diameter=ds, orifice=do, columns=columns,
                     measured={"free_surface_height_m": h, "bulk_density_kg_per_m3": rho_b, "initial_mass_kg": m0}, **kw)


def test_the_head_study_compares_steady_q_with_the_tallest_head_and_the_ode(tmp_path):
    from analysis.report import report
    from analysis import studies
    from analysis.runs.io import load_run
    rng = np.random.default_rng(11)
    runs = [load_run(_steady_run(tmp_path, f"h{h * 1e3:g}", h, rate, rng))         # exits per sample grow with the head
            for h, rate in ((10e-3, 1.6), (20e-3, 1.9), (30e-3, 2.0))]
    summary = report.build_summary(runs)
    head = summary["across_runs"][report.series_key(studies.get("head"))]
    rows = head["q_of_head"]
    # the head is the steady window's mean column height (grains in flight: up to 2 of ~1700-5100)
    assert [r["head_over_Ds"] for r in rows] == pytest.approx([1.0, 2.0, 3.0], abs=2e-3)
    assert rows[-1]["Q_over_Q_tallest"] == 1.0
    assert rows[0]["Q_over_Q_tallest"] == pytest.approx(1.6 / 2.0, abs=4 * rows[0]["Q_over_Q_tallest_stderr"])
    assert [r["ode_Q_over_Q_inf"] for r in rows] == pytest.approx([0.795, 0.930, 0.975], abs=0.003)   # the issue's
    assert "| H / Ds |" in "\n".join(head_study._render_q_of_head(head))
    assert head["validation"] == []                   # no free discharge of this silo


def test_a_head_series_where_the_ode_has_stopped_the_flow_is_tabled_without_its_ratio(tmp_path):
    """A smooth wall (mu = 0.1) at the friction series' silo: with the paper's mu(I) = 0.2, a = 1 - mu(I)/tan phi
    = -1 and the ODE's Q falls to 0 at the taller head (24 g here), so the ODE's Q/Q(tallest) has nothing to be
    normalised by: none, told as such in the table, where it stopped the analysis with a division by zero."""
    from analysis.report import report
    from analysis import studies
    from analysis.runs.io import load_run
    rng = np.random.default_rng(5)
    runs = [load_run(_steady_run(tmp_path, f"h{h:g}", h * 24e-3, 12.0, rng, ds=24e-3, do=10e-3, mu=0.1))
            for h in (0.97, 1.47)]
    head = report.build_summary(runs)["across_runs"][report.series_key(studies.get("head"))]
    rows = head["q_of_head"]
    assert len(rows) == 2 and rows[-1]["ode_Q"] == 0.0 and rows[0]["ode_Q"] > 0
    assert [r["ode_Q_over_Q_ode_tallest"] for r in rows] == [None, None]
    assert rows[-1]["Q_over_Q_tallest"] == 1.0
    assert "the ODE's flow stops at the tallest head" in "\n".join(head_study._render_q_of_head(head))


def test_a_steady_run_at_its_head_against_walters_and_the_dissipation_model(tmp_path):
    from analysis.measures import steady
    from analysis.model import theory
    from analysis.runs.io import load_run
    wd = 0.35                                          # J/kg, imposed
    run = load_run(_steady_run(tmp_path, "s", 20e-3, 2.0, np.random.default_rng(3), wd=wd, pressures=0.204, log_energy=True))
    s = steady.summary(run)
    assert s["head_over_Ds"] == pytest.approx(2.0, abs=2e-3)
    d = s["dissipation_per_mass_J_per_kg"]
    assert d["value"] == pytest.approx(wd, rel=1e-9)
    model = theory.dissipated_power_per_flow(np.array([s["mass_inside_kg"]["value"]]), run.silo(),
                                             theory.ModelParams(mu_wall=0.5))[0]
    assert d["ratio_walters"] == pytest.approx(wd / model, rel=1e-9)
    assert d["landing_share_at_most"] == pytest.approx(9.81 * run.params.feed_gap / wd)
    # the synthetic pressures are Walters' at the column height with 3 % noise: ratios 1 within their errors
    for col, pr in s["pressures"].items():
        assert pr["ratio"] == pytest.approx(1.0, abs=max(4 * pr["ratio_stderr"], 0.01)), col
        assert 0 < pr["ratio_stderr"] < 0.05, col
    prof = s["wall_profile"]
    assert len(prof["band_z_mid_m"]) >= 5 and max(prof["band_z_mid_m"]) < s["head_m"]
    r = np.array(prof["wall_sigma_rr_Pa"]) / np.array(prof["walters_sigma_rr_Pa"])
    assert np.all(np.abs(r - 1) < 0.1)


def test_the_head_study_is_validated_against_a_free_discharge_passing_each_head(tmp_path):
    from synthetic import write_run
    from analysis.report import report
    from analysis import studies
    from analysis.runs.io import load_run
    rng = np.random.default_rng(5)
    ds, rho_b, q = 10e-3, 1475.0, 2.0e-3
    area = math.pi * 0.25 * ds ** 2
    m0 = rho_b * area * 4.2 * ds
    t = np.arange(0, 0.85 * m0 / q, 2.5e-3)
    free = write_run(str(tmp_path / "free"), t=t, mass=m0 - q * t, silo_diameter=ds, orifice=4e-3, fill_height=4.2 * ds,
                     measured={"free_surface_height_m": 4.2 * ds, "bulk_density_kg_per_m3": rho_b, "initial_mass_kg": m0})
    rate = q * 2.5e-3 / 1.3e-6                       # the free discharge's Q, in grains per sample
    runs = [load_run(free)] + [load_run(_steady_run(tmp_path, f"h{h}", h * ds, rate * f, rng))
                               for h, f in ((1.5, 1.0), (3.0, 1.15))]
    head = report.build_summary(runs)["across_runs"][report.series_key(studies.get("head"))]
    val = {round(v["head_over_Ds"], 1): v for v in head["validation"]}
    assert sorted(val) == [1.5, 3.0] and all(v["free_run"] == runs[0].name for v in val.values())
    assert val[1.5]["free_Q_kg_per_s"] == pytest.approx(q, rel=1e-6)
    assert abs(val[1.5]["difference_over_error"]) < 4                    # same Q: agrees
    assert val[3.0]["relative_difference"] == pytest.approx(0.15, abs=0.05)
    assert val[3.0]["difference_over_error"] > 4                         # 15 % more: found
    assert "Validation against a free discharge" in "\n".join(head_study._render_q_of_head(head))
    # a free discharge that stops and goes validates nothing: it is left out
    stop_go = m0 - q * (t - 0.5 * np.sin(2 * np.pi * t / 0.2) * 0.2 / np.pi) * 1.0
    stop_go = np.minimum.accumulate(np.where((t // 0.1) % 2 == 0, stop_go, np.nan))
    stop_go = np.fmin.accumulate(np.nan_to_num(stop_go, nan=np.inf))
    inter = write_run(str(tmp_path / "intermittent"), t=t, mass=stop_go, silo_diameter=ds, orifice=4e-3,
                      fill_height=4.2 * ds, measured={"free_surface_height_m": 4.2 * ds, "bulk_density_kg_per_m3": rho_b,
                                                      "initial_mass_kg": m0})
    summary = report.build_summary([load_run(inter)] + runs[1:])
    assert summary["runs"][load_run(inter).name]["series_refusal"]
    assert summary["across_runs"][report.series_key(studies.get("head"))]["validation"] == []


def test_blocks_span_a_twentieth_of_the_window_so_slow_fluctuations_count():
    """White noise plus a weak slow component (AR(1), phi = 0.95): the per-sample autocorrelation time
    stays near 1, so blocks of 5 tau alone miss the slow part; blocks of at least 1/20 of the window
    bring the mean reported error closer to the true spread of the mean (as the bench's blocking showed)."""
    import math
    rng = np.random.default_rng(1)
    means, new, old = [], [], []
    for _ in range(400):
        slow = np.zeros(600)
        kick = 0.05 * rng.standard_normal(600)
        for i in range(1, 600):
            slow[i] = 0.95 * slow[i - 1] + kick[i]
        y = 10 + rng.standard_normal(600) + slow
        m = steady.steady_mean(y, start=0)
        means.append(m.mean)
        new.append(m.stderr)
        b = max(1, math.ceil(steady.BLOCK_TAUS * m.tau))
        nb = len(y) // b
        old.append(y[len(y) - nb * b:].reshape(nb, b).mean(axis=1).std(ddof=1) / math.sqrt(nb))
        assert m.blocks <= steady.MAX_BLOCKS + 1
    true = np.std(means)
    assert 0.78 < np.mean(new) / true < 1.2
    assert np.mean(new) / true > np.mean(old) / true + 0.05


def test_the_head_figure_draws_runs_with_energy_but_no_pressures(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    from analysis import studies
    from analysis.report import report
    from analysis.runs.io import load_run
    rng = np.random.default_rng(2)
    runs = [load_run(_steady_run(tmp_path, f"h{h}", h * 10e-3, 2.0, rng, wd=0.3, log_energy=True)) for h in (1, 2, 3)]
    summary = report.build_summary(runs)
    head = summary["across_runs"][report.series_key(studies.get("head"))]
    assert [r["ode_Q_over_Q_ode_tallest"] for r in head["q_of_head"]][-1] == 1.0
    assert all("wall_sigma_rr_mean_Pa_over_walters" not in r for r in head["q_of_head"])
    fig = head_study._fig_q_of_head(runs, head, summary)
    assert len(fig.axes) == 4 and len(fig.axes[2].lines) >= 2      # DEM and (wd) Walters; no measured-pressure line


def test_the_head_figure_sets_another_silos_heads_beside_the_main_series(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    from analysis import studies
    from analysis.report import report
    from analysis.runs.io import load_run
    rng = np.random.default_rng(3)
    runs = [load_run(_steady_run(tmp_path, f"h{h}", h * 10e-3, 2.0, rng)) for h in (1, 2, 3)]
    runs += [load_run(_steady_run(tmp_path, f"wide{h}", h * 12e-3, 2.0, rng, ds=12e-3)) for h in (1, 1.5)]
    summary = report.build_summary(runs)
    head = summary["across_runs"][report.series_key(studies.get("head"))]
    assert head["silo_diameter_m"] == 10e-3, "the series with the most runs is the main one"
    labels = [t.get_text() for t in head_study._fig_q_of_head(runs[:3], head, summary).axes[0].get_legend().get_texts()]
    assert "DEM, Ds = 12 mm, μ = 0.5" in labels and "ODE (Walters), Ds = 12 mm, μ = 0.5" in labels, labels
    alone = head_study._fig_q_of_head(runs[:3], head, dict(summary, across_runs={})).axes[0].get_legend().get_texts()
    assert not any("12 mm" in t.get_text() for t in alone)


def test_a_flow_rates_blocks_are_at_least_50_ms_so_a_short_window_quotes_no_error():
    from yade_scripts.measure import steady
    rng = np.random.default_rng(4)
    dt = 2.5e-3
    for dur, enough in ((0.3, False), (0.6, True)):
        t = np.arange(0, dur, dt)
        m = np.cumsum(np.r_[0, rng.poisson(5, len(t) - 1)]) * 1.3e-6
        est = steady_flow_rate(t, m, start=0)
        assert est.block * dt >= steady.MIN_BLOCK_S - 1e-12 and est.enough is enough, (dur, est)
    est = steady_flow_rate(t, m, start=0, min_block_s=0.0)          # the old rule: 5 tau or a twentieth: 30 ms
    assert est.block == (len(t) - 1) // steady.MAX_BLOCKS and est.block * dt < steady.MIN_BLOCK_S


def test_a_steady_friction_series_fits_mu_I_per_rule_and_the_wall_picks_the_rule(tmp_path):
    """Rows whose Q is the ODE's under tan(phi) = mu(I) (mu(I) = 0.1 + 0.1 mu), whose wall <sigma_rr> is 0.7 x
    that rule's Walters value and whose wall carries tan(phi) <sigma_rr> on its wetted area: each rule fits
    each row's Q, the true rule recovers mu(I) and its tan(phi) matches the wall's, and [wd] with Walters'
    pressures at the fitted mu(I) is the energy budget g z - Q^2/(2 rho_o^2 Ao^2) under every rule."""
    from synthetic import RHO_B, write_run
    from analysis import cli
    from analysis.measures import steady, steady_model
    from analysis.model import theory
    from analysis.runs.io import load_run
    ds, do, h, true = 24e-3, 10e-3, 36e-3, "tanphi_equals_muI"
    silo = theory.Silo(ds, do, 1e-3, RHO_B)
    mass = RHO_B * silo.silo_area * h
    rng = np.random.default_rng(5)
    truth = {}
    t = np.arange(0, 1.5, 2.5e-3)
    for mu in (0.1, 0.2, 0.5):
        truth[mu] = 0.1 + 0.1 * mu
        p = theory.apply_low_friction_rule(theory.ModelParams(mu_wall=mu), truth[mu], true)
        q = float(theory.flow_rate(np.array([mass]), silo, p)[0])
        wall = 0.7 * float(theory.mean_sigma_rr(h, silo, p.B_value, p.tan_phi_value))
        fz = p.tan_phi_value * wall * math.pi * ds * h * (1 + 0.02 * rng.standard_normal(len(t)))
        _steady_run(tmp_path / "runs", f"mu{mu:g}", h, q * 2.5e-3 / 1.3e-6, rng, wd=0.3, ds=ds, do=do, mu=mu,
                    pressures=0.204, log_energy=True,
                    columns_extra={"wall_sigma_rr_mean_Pa": np.full(len(t), wall), "wall_force_z_N": fz,
                                   "column_height_m": np.full(len(t), h)})
    # a free discharge of the same silo and friction is of another flow mode: not in the steady series
    write_run(str(tmp_path / "runs" / "free"), q=15e-3, m0=8e-3, silo_diameter=ds, orifice=do, mu=0.5, fill_height=h)
    doc = cli.analyse(str(tmp_path / "runs"), str(tmp_path / "out"))
    fr = doc["across_runs"]["friction_series"]
    assert fr["steady"] and fr["steady_flow"] and fr["best_rule"] == true and "free" not in fr["runs"]
    assert "friction_series_other" not in doc["across_runs"] and "free" not in fr["rows"]
    rules = fr["rules"]
    for name, x in rules[true]["per_run"].items():
        assert x["mu_I"] == pytest.approx(truth[x["mu"]], abs=4 * x["mu_I_stderr"]), name
        assert 0 < x["mu_I_stderr"] < 0.02 and not x["at_bound"]
        row = fr["rows"][name]
        rel = x["mu_I_stderr"] / x["mu_I"] + row["tan_phi_measured_stderr"] / row["tan_phi_measured"]
        assert x["tan_phi_over_measured"] == pytest.approx(1.0, abs=4 * rel), name
        assert row["tan_phi_measured"] == pytest.approx(truth[x["mu"]], abs=4 * row["tan_phi_measured_stderr"] + 1e-3)
    assert abs(rules["fixed"]["per_run"]["mu0.2"]["tan_phi_over_measured"] - 1) > 0.2   # Jenike's 0.2 against 0.12
    assert rules[true]["tan_phi_log_rms"] < 0.05 < 0.2 < rules["fixed"]["tan_phi_log_rms"]
    # the energy-balance identity behind "Q and W_d/Q cannot tell the rules apart"
    run = load_run(str(tmp_path / "runs" / "mu0.2"))
    st = steady.summary(run)
    budget = steady_model.steady_energy_budget(run, st)
    for rule, v in rules.items():
        x = v["per_run"].get("mu0.2")
        if x and not x["at_bound"]:
            p = theory.apply_low_friction_rule(theory.ModelParams(mu_wall=0.2), x["mu_I"], rule)
            wd = theory.dissipated_power_per_flow(np.array([st["mass_inside_kg"]["value"]]), run.silo(), p)[0]
            assert wd == pytest.approx(budget, rel=1e-6), rule
    assert "fig8_friction.png" in doc["figures"]
    text = (tmp_path / "out" / "report.md").read_text()
    assert "## Friction series" in text and f"**{true}**" in text and "cannot tell the rules apart" in text
    assert "## Friction series, Ds = 24 mm (steady flow)" in text and "`free`" not in text.split("## Friction series")[1]
    for name, row in fr["rows"].items():                   # each row's Q/Q_Bev and W_d/Q carry their errors
        st = steady.summary(load_run(str(tmp_path / "runs" / name)))
        assert row["Q_over_Q_beverloo_stderr"] == pytest.approx(
            st["Q_over_Q_beverloo"] * st["Q_kg_per_s"]["stderr"] / st["Q_kg_per_s"]["value"], rel=1e-9)
        assert 0 < row["wd_measured_stderr_J_per_kg"] < 0.1 * row["wd_measured_J_per_kg"]
        line = next(x for x in text.splitlines() if x.startswith(f"| `{name}` | {row['mu']:g} |"))
        assert f"{row['Q_over_Q_beverloo']:.3f} ± {row['Q_over_Q_beverloo_stderr']:.3f}" in line
        assert f"{1e3 * row['Q_kg_per_s']:.2f} ± {1e3 * row['Q_stderr_kg_per_s']:.2f}" in line


def test_mu_I_with_the_measured_rho_o_on_one_area_recovers_the_value_a_one_area_ode_made(tmp_path, monkeypatch):
    """Rows whose Q is the ODE's with rho_o/rho_b = 0.45 on the full Do (k = 0), rule fixed: mu = 0.15 (Jenike's
    tan(phi) 0.15) at mu(I) = 0.13, mu = 0.5 (tan(phi) 0.1999) at mu(I) = 0.23.  The braced fit (measured rho_o on
    Do, k = 0) recovers them; the bracketed one (the same rho_o on the smaller Do - k d) needs less dissipation
    for the same Q and lands lower; the row whose mu(I) passes tan(phi) (a < 0), where the ODE's Q falls with
    the head at the row's head, is marked, the other not; the ODE's Q at the paper's mu(I) = 0.2 with that rho_o
    and the row's own wall friction, over the row's Q, is reported with the side of 1 it is on; at mu = 0.1
    (tan(phi) 0.1, mu(I) = 0.09) that ODE gives no flow, said so and kept out of the ratios."""
    from analysis import cli
    from analysis.measures import steady as asteady
    from analysis.model import theory
    from synthetic import RHO_B
    ds, do, h, rho = 24e-3, 10e-3, 36e-3, 0.45
    truth = {"a": (0.15, 0.13), "b": (0.5, 0.23), "c": (0.1, 0.09)}     # a friction series: three values of mu
    silo = theory.Silo(ds, do, 1e-3, RHO_B)
    mass = np.array([RHO_B * silo.silo_area * h])
    rng = np.random.default_rng(21)
    for name, (mu, mu_i) in truth.items():
        q = float(theory.flow_rate(mass, silo, theory.ModelParams(mu_I=mu_i, mu_wall=mu, rho_ratio=rho, k=0.0),
                                   warn=False)[0])
        _steady_run(tmp_path / "runs", name, h, q * 2.5e-3 / 1.3e-6, rng, ds=ds, do=do, mu=mu)
    real = asteady.summary
    monkeypatch.setattr(asteady, "summary", lambda run, *a, **kw: dict(
        real(run, *a, **kw), orifice_density_ratio={"value": rho, "stderr": 0.003}))
    doc = cli.analyse(str(tmp_path / "runs"), str(tmp_path / "out"))
    fr = doc["across_runs"]["friction_series"]
    per = fr["rules"]["fixed"]["per_run"]
    assert sorted(per) == ["a", "b", "c"], (sorted(per), fr["rules"]["fixed"]["failed"])
    # at the paper's mu(I) = 0.2 the mu = 0.1 row's tan(phi) (0.1) leaves the ODE no flow: reported, not a ratio
    assert fr["rows"]["c"]["one_area_Q_ode_over_Q"] == 0.0
    ratios = []
    for name, x in ((n, per[n]) for n in ("a", "b")):
        mu, mu_i = truth[name]
        assert x["mu_I_one_area"] == pytest.approx(mu_i, abs=4 * x["mu_I_one_area_stderr"]), name
        assert 0 < x["mu_I_one_area_stderr"] < 0.01
        assert x["mu_I_measured_rho"] < mu_i - 10 * x["mu_I_measured_rho_stderr"], name
        row = fr["rows"][name]
        q_paper = theory.flow_rate(np.array([RHO_B * silo.silo_area * h]), silo,
                                   theory.ModelParams(mu_wall=mu, rho_ratio=rho, k=0.0), warn=False)[0]
        # the mass inside is the synthetic column's up to grains in flight (a few of ~20k)
        assert row["one_area_Q_ode_over_Q"] == pytest.approx(q_paper / row["Q_kg_per_s"], rel=2e-4), name
        ratios.append(row["one_area_Q_ode_over_Q"])
    assert min(ratios) < 1 < max(ratios)                  # 0.49 (mu = 0.15) and 1.4 (mu = 0.5)
    a, b = per["a"], per["b"]
    assert a["mu_I_one_area_bracket_a"] > 0.1 and a["mu_I_one_area_head_slope"] > 0
    assert b["mu_I_one_area_bracket_a"] < -0.1 and b["mu_I_one_area_head_slope"] < 0
    text = (tmp_path / "out" / "report.md").read_text()
    assert f"[{a['mu_I_measured_rho']:.3f}] {{{a['mu_I_one_area']:.3f}}} |" in text
    assert f"[{b['mu_I_measured_rho']:.3f}] {{{b['mu_I_one_area']:.3f}†}} |" in text
    assert f"fixed μ = 0.5 {{}}: {b['mu_I_one_area_head_slope']:+.2f}" in text and "fixed μ = 0.15 {}" not in text
    assert "the rows' Q (on both sides of 1)" in text and "needs more dissipation" not in text
    assert "gives no flow at μ = 0.1 (" in text


def test_a_steady_q_just_beyond_what_a_rule_reaches_is_fitted_at_the_bound_and_further_out_refused(tmp_path):
    from analysis.measures import steady, steady_model
    from analysis.model import theory
    from analysis.runs.io import load_run
    run = load_run(_steady_run(tmp_path, "s", 36e-3, 30.0, np.random.default_rng(9), ds=24e-3, do=10e-3, mu=0.5))
    st = steady.summary(run)
    q, err = st["Q_kg_per_s"]["value"], st["Q_kg_per_s"]["stderr"]
    p = theory.apply_low_friction_rule(theory.ModelParams(mu_wall=0.5), 0.999 * 0.204, "tanphi_equals_muI")
    q_floor = float(theory.flow_rate(np.array([st["mass_inside_kg"]["value"]]), run.silo(), p, warn=False)[0])
    for shift, ok in ((-1.0, True), (-3.0, False)):
        s2 = dict(st, Q_kg_per_s=dict(st["Q_kg_per_s"], value=q_floor + shift * err))
        if ok:
            f = steady_model.fit_mu_I_steady(run, "tanphi_equals_muI", s2)
            assert f["at_bound"] and f["mu_I"] == pytest.approx(0.999 * 0.204)
        else:
            with pytest.raises(ValueError, match="the run's steady Q is"):
                steady_model.fit_mu_I_steady(run, "tanphi_equals_muI", s2)
    assert not steady_model.fit_mu_I_steady(run, "fixed", st)["at_bound"] and q > 0


def test_the_eta_of_a_run_stopping_on_a_q_error_waits_for_the_blocks_then_follows_the_error():
    from yade_scripts.measure.steady import MIN_BLOCK_S, MIN_BLOCKS, steady_flow_rate, time_to_target
    rng = np.random.default_rng(2)
    dt = 2.5e-3
    t = np.arange(0, 0.8, dt)
    cum = np.cumsum(np.concatenate([[0], rng.poisson(2.0, len(t) - 1)])) * 1.3e-6
    assert time_to_target(None, 0.05, dt, 0.02) == pytest.approx(MIN_BLOCKS * MIN_BLOCK_S)
    assert time_to_target(None, 0.05, dt, 0.0) == math.inf
    short = steady_flow_rate(t[:120], cum[:120])                     # 0.3 s: no error quoted yet
    assert not short.enough and time_to_target(short, t[119], dt, 0.02) == pytest.approx(
        short.start * dt + MIN_BLOCKS * MIN_BLOCK_S)
    est = steady_flow_rate(t, cum)
    assert est.enough
    start = est.start * dt
    strict = time_to_target(est, t[-1], dt, est.relative_error / 2)  # half the error: four times the steady time
    assert strict == pytest.approx(start + 4 * (t[-1] - start))
    assert time_to_target(est, t[-1], dt, 10 * est.relative_error) == pytest.approx(start + MIN_BLOCKS * MIN_BLOCK_S)
    # correlated flow: blocks longer than 50 ms, too few of them after 1 s; the ETA is not in the past
    x = np.zeros(400)
    for i in range(1, 400):
        x[i] = 0.97 * x[i - 1] + rng.standard_normal()
    tc = np.arange(401) * dt
    slow = steady_flow_rate(tc, np.concatenate([[0], np.cumsum(2.0 + 0.3 * x)]) * 1.3e-6)
    assert not slow.enough and slow.block * dt > MIN_BLOCK_S
    assert time_to_target(slow, tc[-1], dt, 0.02) > tc[-1]
    # no flow: the error never falls, the run goes to its stop_time
    none = steady_flow_rate(t, np.zeros(len(t)))
    assert time_to_target(none, t[-1], dt, 0.02) == math.inf


def test_a_drifting_signal_is_flagged_and_a_stationary_one_rarely():
    """``steady.drift``: the thirds of a window, z of their difference from the fluctuations about a line."""
    from analysis.measures import steady
    rng = np.random.default_rng(3)
    n = 225
    flagged = []
    for _ in range(200):                      # AR(1) noise, tau = 3 samples, no trend
        e, y = rng.standard_normal(n), np.zeros(n)
        for i in range(n):
            y[i] = (0.5 * y[i - 1] if i else 0.0) + e[i]
        flagged.append(steady.drift(10.0 + y)["drifting"])
    assert np.mean(flagged) <= 0.02           # measured 0 % at |z| > 4 (400 series; docstring)
    trend = [steady.drift(np.linspace(1.0, 0.8, n) * (1 + 0.1 * rng.standard_normal(n))) for _ in range(50)]
    assert all(d["drifting"] and d["judged"] and d["z"] < 0 for d in trend)
    d = trend[0]
    assert d["first_third"] == pytest.approx(0.967, abs=0.02) and d["last_third"] == pytest.approx(0.833, abs=0.02)
    assert steady.drift(np.ones(9))["judged"] is False             # three samples a third: nothing judged
    t = np.linspace(0.0, 0.56, n)                 # a smooth relaxation (a straight line would leave it in tau)
    for _ in range(20):
        d = steady.drift(0.008 + 0.022 * np.exp(-t / 0.3) + 0.002 * rng.standard_normal(n))
        assert d["drifting"] and d["judged"]
    gap = np.r_[np.ones(100), np.nan, np.ones(124)]
    assert steady.drift(gap)["judged"] is False and not steady.drift(gap)["drifting"]


def test_drift_is_not_judged_where_a_third_holds_few_correlation_times(monkeypatch):
    from analysis.measures import steady
    y = np.linspace(1.0, 0.5, 225)
    assert steady.drift(y + 0.01 * np.random.default_rng(1).standard_normal(225))["drifting"]
    monkeypatch.setattr(steady, "autocorrelation_time", lambda r: 20.0)       # 75 samples a third < 5 x 20
    d = steady.drift(y)
    assert not d["judged"] and not d["drifting"] and d["tau_samples"] == 20.0
    monkeypatch.setattr(steady, "autocorrelation_time", lambda r: 1.0)
    assert steady.drift(y)["z"] < -1e6 and steady.drift(np.ones(30))["z"] == 0.0    # no noise: rounding's or none


def test_a_wall_friction_still_relaxing_over_the_window_is_marked_and_judges_no_rule(tmp_path):
    """The mu = 0.1 friction row's wall load fell 0.030 -> 0.008 N at constant Q: a row whose wall F_z decays
    from 1.6x to 0.4x its steady value is marked drifting and left out of the rule ranking's rms."""
    from analysis import cli
    from analysis.model import theory
    from synthetic import RHO_B
    ds, do, h, true = 24e-3, 10e-3, 36e-3, "tanphi_equals_muI"
    silo = theory.Silo(ds, do, 1e-3, RHO_B)
    mass = RHO_B * silo.silo_area * h
    rng = np.random.default_rng(8)
    t = np.arange(0, 1.5, 2.5e-3)
    for mu in (0.1, 0.2, 0.5):
        p = theory.apply_low_friction_rule(theory.ModelParams(mu_wall=mu), 0.1 + 0.1 * mu, true)
        q = float(theory.flow_rate(np.array([mass]), silo, p)[0])
        wall = 0.7 * float(theory.mean_sigma_rr(h, silo, p.B_value, p.tan_phi_value))
        shape = np.linspace(1.6, 0.4, len(t)) if mu == 0.1 else np.ones(len(t))
        fz = p.tan_phi_value * wall * math.pi * ds * h * shape * (1 + 0.02 * rng.standard_normal(len(t)))
        extra = {"wall_sigma_rr_mean_Pa": np.full(len(t), wall), "wall_force_z_N": fz, "column_height_m": np.full(len(t), h)}
        if mu == 0.1:                                   # and its base loads up: 300 -> 400 Pa
            extra["base_force_per_silo_area_Pa"] = np.linspace(300.0, 400.0, len(t)) + 5 * rng.standard_normal(len(t))
        _steady_run(tmp_path / "runs", f"mu{mu:g}", h, q * 2.5e-3 / 1.3e-6, rng, wd=0.3, ds=ds, do=do, mu=mu,
                    pressures=0.204, log_energy=True, columns_extra=extra)
    doc = cli.analyse(str(tmp_path / "runs"), str(tmp_path / "out"))
    fr = doc["across_runs"]["friction_series"]
    assert fr["rows"]["mu0.1"]["drifting"][0].startswith("base F/As 3") and not fr["rows"]["mu0.2"]["drifting"]
    assert "% of the column's mass" in fr["rows"]["mu0.1"]["drifting"][-1]
    moving = {n: r["tan_phi_measured_drift"]["drifting"] for n, r in fr["rows"].items()}
    assert moving == {"mu0.1": True, "mu0.2": False, "mu0.5": False}
    assert fr["rows"]["mu0.1"]["tan_phi_measured_drift"]["z"] < -4
    for rule, v in fr["rules"].items():
        steady_rows = [x for n, x in v["per_run"].items() if n != "mu0.1" and x.get("tan_phi_over_measured")]
        assert v["per_run"]["mu0.1"]["wall_drifting"] if "mu0.1" in v["per_run"] else True
        assert v["tan_phi_log_rms"] == pytest.approx(
            math.sqrt(np.mean([math.log(x["tan_phi_over_measured"]) ** 2 for x in steady_rows])), rel=1e-9), rule
    assert fr["best_rule"] == true
    text = (tmp_path / "out" / "report.md").read_text()
    assert "| `mu0.1` | 0.1 |" in text and "drifting (" in text.split("| `mu0.1` | 0.1 |")[1].splitlines()[0]
    assert "(wall drifting)" in text and "- `mu0.1`: base F/As 3" in text


def test_when_every_rows_wall_friction_drifts_no_rule_is_named_and_the_report_says_why(tmp_path):
    from analysis import cli
    from analysis.model import theory
    from synthetic import RHO_B
    ds, do, h = 24e-3, 10e-3, 36e-3
    silo = theory.Silo(ds, do, 1e-3, RHO_B)
    mass = RHO_B * silo.silo_area * h
    rng = np.random.default_rng(9)
    t = np.arange(0, 1.5, 2.5e-3)
    for mu in (0.1, 0.5):
        p = theory.apply_low_friction_rule(theory.ModelParams(mu_wall=mu), 0.1 + 0.1 * mu, "fixed")
        q = float(theory.flow_rate(np.array([mass]), silo, p)[0])
        wall = 0.7 * float(theory.mean_sigma_rr(h, silo, p.B_value, p.tan_phi_value))
        fz = (p.tan_phi_value * wall * math.pi * ds * h * np.linspace(1.6, 0.4, len(t))
              * (1 + 0.02 * rng.standard_normal(len(t))))
        _steady_run(tmp_path / "runs", f"mu{mu:g}", h, q * 2.5e-3 / 1.3e-6, rng, wd=0.3, ds=ds, do=do, mu=mu,
                    pressures=0.204, log_energy=True,
                    columns_extra={"wall_sigma_rr_mean_Pa": np.full(len(t), wall), "wall_force_z_N": fz,
                                   "column_height_m": np.full(len(t), h)})
    doc = cli.analyse(str(tmp_path / "runs"), str(tmp_path / "out"))
    fr = doc["across_runs"]["friction_series"]
    assert fr["best_rule"] is None and all(v["tan_phi_log_rms"] is None for v in fr["rules"].values())
    assert "none: every row's measured wall friction drifts over its window" in (tmp_path / "out" / "report.md").read_text()


def test_the_budgets_terms_are_measured_where_the_grains_enter_and_what_they_carry_out(tmp_path):
    """A steady row whose grains enter at 1.1 H and carry out 0.8 of the model's v^2/2 over the steady window,
    after a start-up whose terms are 3x those (left out, as W_d/Q's window leaves it out): the terms say so, and
    the report's table sets them beside the model's (the friction rows' W_d/Q against g H - v^2/2)."""
    from analysis.measures import steady, steady_model
    from analysis.runs.io import load_run
    g, h, ds, do = 9.81, 36e-3, 24e-3, 10e-3
    path = _steady_run(tmp_path, "row", h, 30.0, np.random.default_rng(3), ds=ds, do=do, log_energy=True)
    run = load_run(path)
    st = steady.summary(run)
    silo = run.silo()
    head = float(silo.column_height(st["mass_inside_kg"]["value"]))
    v = st["Q_kg_per_s"]["value"] / (0.5 * silo.bulk_density * silo.orifice_area(1.72))
    exits = np.diff(run.timeseries["grains_put_back"].to_numpy())
    exits[:80] = np.round(0.3 * exits[:80])                 # a slow start-up the steady window leaves out
    grains = np.concatenate([[0], np.cumsum(exits)])
    cum = grains * 1.3e-6                                   # _steady_run's grain mass
    mass_put_back = grains * run.params.grain_mass

    def per_kg(x, c, start):      # c J/kg from the window's start on, 3c before it
        return np.where(np.arange(len(x)) <= start, 3 * c * x, 3 * c * x[start] + c * (x - x[start]))
    extra = {"discharged_mass_kg": cum, "grains_put_back": grains}
    path = _steady_run(tmp_path, "row1", h, 30.0, np.random.default_rng(3), ds=ds, do=do, log_energy=True,
                       columns_extra=extra)
    run1 = load_run(path)
    start = steady.steady_blocks(run1)[0].start
    assert start >= 40                                      # MSER cuts the start-up
    st1 = steady.summary(run1)
    head = float(silo.column_height(st1["mass_inside_kg"]["value"]))
    v = st1["Q_kg_per_s"]["value"] / (0.5 * silo.bulk_density * silo.orifice_area(1.72))
    path = _steady_run(tmp_path, "row2", h, 30.0, np.random.default_rng(3), ds=ds, do=do, log_energy=True,
                       columns_extra=dict(extra, potential_in_cum_J=per_kg(mass_put_back, g * 1.1 * head, start),
                                          gravity_work_cum_J=per_kg(cum, g * 1.1 * head, start),
                                          kinetic_out_cum_J=per_kg(cum, 0.4 * v * v, start),
                                          dissipated_cum_J=per_kg(cum, g * 1.1 * head - 0.4 * v * v, start)))
    run = load_run(path)
    st = steady.summary(run)
    assert steady.steady_blocks(run)[0].start == start
    terms = steady_model.steady_energy_terms(run, st)
    assert terms["head_m"] == pytest.approx(head, rel=1e-9)
    assert terms["entry_height_m"] / terms["head_m"] == pytest.approx(1.1, rel=1e-9)
    assert terms["gravity_work"] / terms["model_gravity"] == pytest.approx(1.1, rel=1e-9)
    assert terms["kinetic_out"] / terms["model_kinetic_out"] == pytest.approx(0.8, rel=1e-6)
    # with a measured rho_o/rho_b of 0.7 on the full orifice area (k = 0), v is Q / (0.7 rho_b pi Do^2 / 4)
    full = steady_model.steady_energy_terms(run, st, 0.7, k=0.0)
    v_o = st["Q_kg_per_s"]["value"] / (0.7 * silo.bulk_density * math.pi * do ** 2 / 4)
    assert full["model_kinetic_out"] == pytest.approx(0.5 * v_o ** 2, rel=1e-9)
    wd = st["dissipation_per_mass_J_per_kg"]["value"]
    rows = {"row2": {"energy_terms": terms, "energy_terms_measured_rho": full, "wd_measured_J_per_kg": wd}}
    line = friction._energy_terms_lines(rows)[-1]
    assert line == (f"| `row2` | {1e3 * head:.2f} | {1.1e3 * head:.2f} | 1.100 | {0.4 * v * v:.4f} | 0.800 | "
                    f"{0.4 * v * v / (0.5 * v_o ** 2):.3f} | {wd / (g * head - 0.5 * v_o ** 2):.3f} |")
    rows["row2"].pop("energy_terms_measured_rho")
    assert friction._energy_terms_lines(rows)[-1].endswith("| 0.800 | – | – |")
    for col in ("potential_in_cum_J", "gravity_work_cum_J", "kinetic_out_cum_J", "grains_put_back"):
        bare = load_run(path)
        bare.timeseries = bare.timeseries.drop(columns=[col])
        with pytest.raises(ValueError, match=f"no {col}"):
            steady_model.steady_energy_terms(bare, st)


def test_an_orifice_series_of_steady_rows_fits_k_and_leaves_the_fits_against_m_to_free_discharges(tmp_path):
    """Steady rows hold one M each: tan(delta) (Walters against M) and [wd] (against M over a discharged-
    fraction window) are fitted to free discharges only; the series' k comes from the rows' Q (the Ds = 30 mm
    rows crashed ``analyse`` once: no pressure sample in a window of discharged fractions)."""
    from analysis.report import report
    from analysis.model import theory
    from analysis.runs.io import find_runs
    from synthetic import RHO_B
    ds, h = 30e-3, 30e-3
    rng = np.random.default_rng(8)
    for do in (8e-3, 10e-3):
        q = theory.beverloo(theory.Silo(ds, do, 1e-3, RHO_B))
        _steady_run(tmp_path / "runs", f"Do{do * 1e3:g}", h, q * 2.5e-3 / 1.3e-6, rng, wd=0.3, ds=ds, do=do, mu=0.5,
                    pressures=0.204, log_energy=True)
    runs, _ = find_runs(str(tmp_path / "runs"))
    o = report.build_summary(runs)["across_runs"]["orifice_series"]
    k = o["k_with_C_fixed"]
    assert 0 < k["stderr"] < 0.1 and k["value"] == pytest.approx(theory.PAPER.k, abs=4 * k["stderr"])
    assert "tan_delta_all_runs" not in o and "dissipation_fit_all_runs" not in o
    # these synthetic rows log no orifice rings: no block error of rho_o/rho_b, and the report says why
    text = "\n".join(orifice._render_orifice_rows(o))
    assert all("no per-sample orifice rings" in x["rho_ratio_error"] for x in o["orifice_rows"])
    assert "ρo/ρb without a block error" in text and "`Do8`: no per-sample orifice rings" in text
    assert "shorter than Q's" not in text


def test_the_figures_against_m_show_the_largest_series_of_free_discharges_not_the_steady_rows(tmp_path, monkeypatch):
    """Figs. 4, 5 and 7 are drawn against M: with a paper-size series of steady rows (one M each) and a smaller
    silo's series of free discharges, they show the free discharges (and tan(delta) from their fit)."""
    from analysis import cli
    from analysis.report import figures
    from analysis.model import theory
    from synthetic import RHO_B, write_run
    rng = np.random.default_rng(12)
    for do in (8e-3, 10e-3):
        q = theory.beverloo(theory.Silo(30e-3, do, 1e-3, RHO_B))
        _steady_run(tmp_path / "runs", f"steady{do * 1e3:g}", 30e-3, q * 2.5e-3 / 1.3e-6, rng, wd=0.3, ds=30e-3,
                    do=do, mu=0.5, pressures=0.204, log_energy=True)
    for do in (4e-3, 5e-3):
        write_run(str(tmp_path / "runs" / f"free{do * 1e3:g}"), q=theory.beverloo(theory.Silo(12.5e-3, do, 1e-3, RHO_B)),
                  m0=4e-3, orifice=do, silo_diameter=12.5e-3, pressures=0.204, log_energy=True, seed=int(do * 1e4))
    seen = {}
    for name in ("fig_pressures", "fig_dissipation", "fig_flow_rate"):
        real = getattr(figures, name)
        monkeypatch.setattr(figures, name, lambda runs, *a, _real=real, _n=name: (
            seen.__setitem__(_n, (sorted(r.name for r in runs), a)), _real(runs, *a))[1])
    doc = cli.analyse(str(tmp_path / "runs"), str(tmp_path / "out"))
    for name in ("fig_pressures", "fig_dissipation", "fig_flow_rate"):
        assert [n for n in seen[name][0] if n.startswith("steady")] == [], name
        assert {"free4", "free5"} <= set(seen[name][0]), name
    free = doc["across_runs"]["orifice_series_other"][0]
    own = seen["fig_pressures"][1][0]          # each free run's own joint fit; the series' fit for the title
    assert {n: f["value"] for n, f in own.items()} == {n: doc["runs"][n]["tan_delta_fits"]["joint"]["value"] for n in own}
    assert seen["fig_pressures"][1][1]["value"] == free["tan_delta_all_runs"]["value"]
