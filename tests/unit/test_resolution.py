"""The run's resolution indicators (measure.resolution, contract.accuracy) and what the analysis does with flags."""
import math
import os

import numpy as np
import pytest

from synthetic import write_run
from analysis.measures import fits, steady
from analysis.report import report
from analysis.runs.io import find_runs, load_run
from analysis.studies import orifice
from yade_scripts.contract import accuracy
from yade_scripts.measure import resolution

M = 2500 * math.pi / 6 * 1e-9          # grain mass, d = 1 mm
R = 0.5e-3
Y, NU = 70e6, 0.25
E_STAR = Y / (2 * (1 - NU ** 2))


def kno(wall=False):
    return 4.0 / 3.0 * E_STAR * math.sqrt(R if wall else 0.5 * R)    # F = kno delta^1.5 (YADE's Mindlin)


def hertz_collision(v0, m_star, k, h=1e-9):
    """An undamped Hertz collision integrated with a fine step: (duration, states (delta, v) on the way)."""
    delta, v, t, states = 0.0, v0, 0.0, []
    while True:
        a = -k * max(delta, 0.0) ** 1.5 / m_star
        v += a * h
        delta += v * h
        t += h
        if delta <= 0:
            return t, states
        if len(states) < 50 and int(t / h) % 2000 == 0:
            states.append((delta, v))


@pytest.mark.parametrize("v0,wall", [(0.05, False), (0.5, False), (0.3, True)])
def test_contact_steps_is_the_duration_of_the_collision_at_any_moment_of_it(v0, wall):
    m_star = M if wall else 0.5 * M
    duration, states = hertz_collision(v0, m_star, kno(wall))
    dt = duration / 12.0
    delta, v = np.array(states).T
    steps, speed = resolution.contact_steps(delta, np.full(delta.size, kno(wall)), v, np.full(delta.size, m_star), dt)
    assert steps == pytest.approx(12.0, rel=2e-3)        # on the way in, at the peak and on the way out
    assert speed == pytest.approx(v0, rel=2e-3)
    closed = accuracy.hertz_steps(v0, grain_mass=M, grain_radius=R, young_modulus=Y, poisson_ratio=NU, dt=dt, wall=wall)
    assert closed == pytest.approx(12.0, rel=3e-3)


def test_hertz_steps_scales_as_the_fifth_root_of_speed_and_refuses_nonsense():
    a = accuracy.hertz_steps(0.1, grain_mass=M, grain_radius=R, young_modulus=Y, poisson_ratio=NU, dt=1e-6)
    b = accuracy.hertz_steps(3.2, grain_mass=M, grain_radius=R, young_modulus=Y, poisson_ratio=NU, dt=1e-6)
    assert a / b == pytest.approx(32 ** 0.2)
    with pytest.raises(ValueError, match="speed"):
        accuracy.hertz_steps(0.0, grain_mass=M, grain_radius=R, young_modulus=Y, poisson_ratio=NU, dt=1e-6)


def test_ledger_keeps_the_extremes_by_kind_and_counts_the_contacts_under_the_limit():
    dt = 5e-6
    led = resolution.ResolutionLedger(dt, 1e-3)
    k = np.array([kno(), kno(), kno(True)])
    m_star = np.array([0.5 * M, 0.5 * M, M])
    wall = np.array([False, False, True])
    led.add_contacts(np.array([1e-7, 1e-6, 2e-7]), k, np.array([0.0, 0.4, 0.1]), m_star, wall)
    led.add_contacts(np.array([3e-5]), k[:1], np.array([0.0]), m_star[:1], wall[:1])
    steps, speed = resolution.contact_steps(np.array([1e-7, 1e-6, 2e-7, 3e-5]), np.r_[k, k[0]],
                                            np.array([0.0, 0.4, 0.1, 0.0]), np.r_[m_star, m_star[0]], dt)
    s = led.summary()
    assert s["min_steps_grain_grain"] == pytest.approx(min(steps[[0, 1, 3]]))
    assert s["min_steps_grain_wall"] == pytest.approx(steps[2])
    assert s["max_impact_speed_grain_grain_m_per_s"] == pytest.approx(max(speed[[0, 1, 3]]))
    assert s["max_overlap_fraction"] == pytest.approx(0.03)
    assert s["contacts_sampled"] == 4 and s["samples"] == 2
    assert s["fraction_under_steps"] == pytest.approx(np.mean(steps < accuracy.COUNT_BELOW_STEPS))
    led.add_energy(-2e-4, 1.0)
    led.add_energy(5e-3, -1.0)
    assert led.summary()["max_energy_growth"] == pytest.approx(2e-4)


def _summary(**changes):
    s = {"min_steps_per_contact": 20.0, "max_impact_speed_grain_grain_m_per_s": 0.2,
         "max_impact_speed_grain_wall_m_per_s": 0.1, "max_overlap_fraction": 0.003, "max_energy_growth": 0.0,
         "fraction_under_steps": 0.0, "count_below_steps": accuracy.COUNT_BELOW_STEPS}
    s.update(changes)
    return s


@pytest.mark.parametrize("key,factor", [("min_steps_per_contact", 0.9), ("max_overlap_fraction", 1.1),
                                        ("max_energy_growth", 1.1), ("fraction_under_steps", 1.1)])
def test_each_indicator_past_its_threshold_flags_the_run_naming_value_and_limit(key, factor):
    assert resolution.flags(_summary()) == []
    limit = accuracy.THRESHOLDS[key]
    out = resolution.flags(_summary(**{key: limit * factor}))
    assert len(out) == 1 and out[0].startswith(key) and f"{limit:g}" in out[0]
    assert resolution.flags(_summary(**{key: limit / factor if key == "min_steps_per_contact" else limit * 0.99})) == []


def test_flagged_runs_are_skipped_unless_allowed_and_the_report_lists_them(tmp_path):
    ok = write_run(str(tmp_path / "ok"), seed=1)
    bad = write_run(str(tmp_path / "bad"), seed=2, meta={"resolution": {"flags": ["min_steps_per_contact = 3 < 8"]},
                                                         "flagged": True})
    with pytest.warns(UserWarning, match="flagged"):
        runs, skipped = find_runs(str(tmp_path))
    assert [r.path for r in runs] == [ok] and skipped[0][0] == bad and "--allow-flagged" in skipped[0][1]
    runs, skipped = find_runs(str(tmp_path), allow_flagged=True)
    assert sorted(r.path for r in runs) == sorted([ok, bad]) and not skipped
    text = report.markdown(report.build_summary(runs), [])
    assert "## Flagged runs" in text and "`bad`: min_steps_per_contact = 3 < 8" in text
    assert load_run(ok).flags == []


def _steady_run(tmp_path, q=3e-3, ratio=0.6, wd=0.12, n=800, seed=0):
    """A steady run: exits at rate q with noise, orifice rings that give rho_o/rho_b = ratio, W_d = wd M."""
    rng = np.random.default_rng(seed)
    dt = 2.5e-3
    t = np.arange(n) * dt
    inc = np.maximum(q * dt * (1 + 0.3 * rng.standard_normal(n - 1)), 0)
    out = np.r_[0.0, np.cumsum(inc)]
    m0 = 5e-3
    feedcols = {"potential_in_cum_J": np.zeros(n), "grains_put_back": np.zeros(n), "surface_height_m": np.full(n, 0.01)}
    folder = write_run(str(tmp_path / f"steady{seed}"), t=t, mass=m0 - out, m0=m0, feed=True,
                       profile_window=[0.02, 1.0], columns=feedcols)
    run = load_run(folder)
    p = run.params
    edges = np.linspace(0, 0.5 * p.orifice_diameter, 7)
    v_o = q / (ratio * run.bulk_density * p.orifice_area)          # the mean velocity for the asked ratio
    count = np.full((n, 6), 4.0)
    sum_v = count * v_o * (1 + 0.05 * rng.standard_normal((n, 6)))
    np.savez(os.path.join(folder, "snapshots.npz"), orifice_ring_times=t, orifice_ring_sum_v=sum_v,
             orifice_ring_count=count, orifice_ring_edges=edges)
    ts = os.path.join(folder, "timeseries.csv")
    df = run.timeseries.copy()
    df["dissipated_all_cum_J"] = wd * out + 1e-6 * rng.standard_normal(n).cumsum() * 0.01
    df.to_csv(ts, index=False)
    return load_run(folder, snapshots=True)


def test_steady_orifice_density_and_dissipation_ratio_recover_what_was_put_in(tmp_path):
    run = _steady_run(tmp_path)
    rho = steady.steady_orifice_density(run)
    wd = steady.steady_dissipation_ratio(run)
    q = fits.steady_flow(run)
    assert rho.value == pytest.approx(0.6 * q.value / 3e-3, rel=0.01)    # Q over the window, as the run measured it
    assert 0 < rho.stderr < 0.05 * rho.value
    assert abs(wd.value - 0.12) < 4 * wd.stderr and wd.stderr < 0.01 * 0.12
    # the block errors are honest: over seeds, the value scatters as its error says (within a factor 2)
    vals = [steady.steady_orifice_density(_steady_run(tmp_path, seed=s)) for s in range(1, 9)]
    spread = np.std([v.value for v in vals], ddof=1)
    assert 0.5 < spread / np.mean([v.stderr for v in vals]) < 2.0


def test_steady_orifice_density_refuses_a_run_without_ring_samples(tmp_path):
    run = _steady_run(tmp_path)
    run.snapshots = {}
    with pytest.raises(ValueError, match="per-sample orifice rings"):
        steady.steady_orifice_density(run)


def test_steady_orifice_density_uses_the_blocks_its_profile_window_sampled(tmp_path):
    run = _steady_run(tmp_path)
    whole = steady.steady_orifice_density(run)
    late = dict(run.snapshots)
    keep = np.asarray(late["orifice_ring_times"]) >= 0.5          # rings only from t = 0.5 s (a window opening late)
    for k in ("orifice_ring_times", "orifice_ring_sum_v", "orifice_ring_count"):
        late[k] = np.asarray(late[k])[keep]
    run.snapshots = late
    part = steady.steady_orifice_density(run)
    nblocks = [int(e.note.split(" over ")[1].split(" blocks")[0]) for e in (whole, part)]
    assert part.note.endswith(("from t = 0.5", "s")) and " from t = 0.5" in part.note and nblocks[1] < nblocks[0]
    assert part.value == pytest.approx(whole.value, abs=4 * part.stderr)
    keep = np.asarray(late["orifice_ring_times"]) >= 1.9     # too few samples even for short blocks: refused
    run.snapshots = {k: (np.asarray(v)[keep] if k != "orifice_ring_edges" else v) for k, v in late.items()}
    with pytest.raises(ValueError, match=r"of Q's blocks hold orifice samples .*need 60: no block error"):
        steady.steady_orifice_density(run)


def _rings_from(run, t0):
    s = run.snapshots
    keep = np.asarray(s["orifice_ring_times"]) >= t0
    run.snapshots = {k: (np.asarray(v)[keep] if k != "orifice_ring_edges" else v) for k, v in s.items()}
    return run


def test_a_late_profile_window_gets_its_rho_o_error_from_short_blocks_that_scatter_as_they_say(tmp_path):
    """Rings from t = 1.6 s of 2 s: fewer than 6 of Q's blocks (39 samples) hold them, so the error comes from
    6 blocks of 26 samples (65 ms >= 25 ms) over the ring window; over 12 seeds the values scatter as those
    errors say (within a factor 2) and sit on the whole-window value within 4 errors."""
    run = _rings_from(_steady_run(tmp_path), 1.6)
    whole = steady.steady_orifice_density(_steady_run(tmp_path))
    part = steady.steady_orifice_density(run)
    assert "6 short blocks of 65.0 ms (Q's: 39 samples)" in part.note
    assert part.details["short"] and part.details["samples"] == 26 and not whole.details["short"]
    assert part.value == pytest.approx(whole.value, abs=4 * part.stderr)
    vals = [steady.steady_orifice_density(_rings_from(_steady_run(tmp_path, seed=s), 1.6)) for s in range(1, 13)]
    spread = np.std([v.value for v in vals], ddof=1)
    assert 0.5 < spread / np.mean([v.stderr for v in vals]) < 2.0


def test_short_blocks_start_on_the_increment_that_ends_on_the_first_ring_and_cover_the_rest(tmp_path):
    """Rings from sample 638 on (of 800): increments 637..798 (162 = 6 x 27) make the blocks, nothing skipped."""
    run = _steady_run(tmp_path)
    t = run.timeseries["time_s"].to_numpy()
    est, _ = steady.steady_blocks(run)
    blocks = steady._short_ring_blocks(t, t[638], est, 1.0)
    assert [len(b) for b in blocks] == [27] * 6 and blocks[0][0] == 637 and blocks[-1][-1] == len(t) - 2
    assert np.all(np.diff(np.concatenate(blocks)) == 1)
    with pytest.raises(ValueError, match=r"5 tau = 6\.0 samples of rho_o's residual\) need 180"):
        steady._short_ring_blocks(t, t[638], est, 6.0)           # 30-sample blocks do not fit 6 times in 162


def test_short_blocks_refuse_a_ring_window_whose_residual_is_slower_than_they_are(tmp_path):
    """v_o that wanders slowly (AR(1), phi = 0.95: tau about 39 samples) while the exits stay white: Q's own
    tau would allow 26-sample blocks, rho_o's residual does not."""
    run = _rings_from(_steady_run(tmp_path), 1.6)
    s = dict(run.snapshots)
    rng = np.random.default_rng(3)
    x = np.zeros(len(s["orifice_ring_times"]))
    for i in range(1, len(x)):
        x[i] = 0.95 * x[i - 1] + 0.1 * rng.standard_normal()
    s["orifice_ring_sum_v"] = np.asarray(s["orifice_ring_sum_v"]) * (1 + x)[:, None]
    run.snapshots = s
    with pytest.raises(ValueError, match="of rho_o's residual.*no block error"):
        steady.steady_orifice_density(run)


def test_a_short_block_error_reaches_the_orifice_series_report(tmp_path):
    from analysis.report import report
    run = _rings_from(_steady_run(tmp_path), 1.6)
    o = orifice._fit_orifice_rows([run], {run.name: report.run_summary(run)})
    assert o["orifice_rows"][0]["rho_ratio_short_blocks"]["samples"] == 26
    text = "\n".join(orifice._render_orifice_rows(o))
    assert "error from 6 blocks shorter than Q's" in text and "- `steady0`: 6 blocks of 65.0 ms (Q's: 39 samples)" in text


def test_steady_orifice_density_by_the_grains_mean_weights_the_crowded_rings(tmp_path):
    """Steady rings where the outer three hold half as many grains at half the speed of the inner three:
    the block estimate follows ``fits.orifice_velocity`` for both means (rho_o/rho_b in the ratio of the v_o)."""
    run = _steady_run(tmp_path)
    s = dict(run.snapshots)
    count = np.array(s["orifice_ring_count"], float)
    sum_v = np.array(s["orifice_ring_sum_v"], float)
    f = np.random.default_rng(7).uniform(0.2, 0.8, len(count))[:, None]
    count[:, 3:] *= f
    sum_v[:, 3:] *= 0.5 * f                    # fewer grains (a share that varies by sample), each at half the speed
    s["orifice_ring_count"], s["orifice_ring_sum_v"] = count, sum_v
    run.snapshots = s
    area = steady.steady_orifice_density(run, mean="area")
    grains = steady.steady_orifice_density(run, mean="grains")
    e = np.asarray(s["orifice_ring_edges"])
    ab = math.pi * (e[1:] ** 2 - e[:-1] ** 2)
    va = fits.orifice_velocity(sum_v.sum(0), count.sum(0), ab, "area")
    vg = fits.orifice_velocity(sum_v.sum(0), count.sum(0), ab, "grains")
    n_out = 12 * float(f.mean())                              # the outer rings' grains per sample, pooled
    assert vg / va == pytest.approx((12 + 0.5 * n_out) / (12 + n_out) / ((9 * 1 + 27 * 0.5) / 36), rel=0.01)
    # the window's blocks leave out the start-up samples, so the ratio holds to their noise (5 % per sample)
    assert grains.value == pytest.approx(area.value * va / vg, rel=2e-3)
    assert 0 < grains.stderr < 0.05 * grains.value
    with pytest.raises(ValueError, match="allowed area, grains"):
        steady.steady_orifice_density(run, mean="median")
