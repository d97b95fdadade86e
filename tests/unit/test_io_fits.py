"""Readers refuse broken runs; fits recover known parameters from noisy synthetic data."""
import json
import math
import os

import numpy as np
import pytest
from scipy import stats

from analysis.measures import fits
from analysis.model import theory
from analysis.runs.io import SUPPORTED_SCHEMA, RunError, find_runs, load_run
from analysis.studies import orifice
from synthetic import D, RHO_B, write_run
from yade_scripts.contract import schema


def test_a_good_run_loads_and_columns_are_read_by_name(tmp_path):
    run = load_run(write_run(str(tmp_path / "a")))
    assert run.bulk_density == RHO_B and run.silo().orifice_diameter == 6e-3
    assert run.params.friction_wall == 0.5 and run.params.orifice_shape == "circle"
    assert run.measured["initial_mass_kg"] == 5e-3
    assert list(run.timeseries.columns) == schema.TIMESERIES.columns(run.params)
    assert SUPPORTED_SCHEMA == (schema.SCHEMA_VERSION,)


@pytest.mark.parametrize("status", ["running", "interrupted", "failed", "unstable"])
def test_incomplete_runs_are_refused(tmp_path, status):
    path = write_run(str(tmp_path / "a"), status=status)
    with pytest.raises(RunError, match=f"run status is '{status}', not 'complete'"):
        load_run(path)


def test_other_schema_versions_are_refused_by_name(tmp_path):
    path = write_run(str(tmp_path / "a"), meta={"schema_version": 1})
    with pytest.raises(RunError, match=r"meta.json: schema_version 1 not in \(3,\)"):
        load_run(path)
    path = write_run(str(tmp_path / "b"), meta={"schema_version": 2})      # schema 2 had exits.csv, base_sigma_zz_Pa
    with pytest.raises(RunError, match=r"meta.json: schema_version 2 not in \(3,\)"):
        load_run(path)


def test_invalid_parameters_are_refused_naming_meta_json(tmp_path):
    path = write_run(str(tmp_path / "a"))
    with open(os.path.join(path, "meta.json")) as fh:
        meta = json.load(fh)
    meta["parameters"]["restitution"] = 1.5
    with open(os.path.join(path, "meta.json"), "w") as fh:
        json.dump(meta, fh)
    with pytest.raises(RunError, match=r"meta.json: parameters are not valid SiloParams \(restitution = 1.5"):
        load_run(path)
    meta["parameters"] = {"orifice_diamter": 4e-3}
    with open(os.path.join(path, "meta.json"), "w") as fh:
        json.dump(meta, fh)
    with pytest.raises(RunError, match=r"meta.json: .*unknown parameter"):
        load_run(path)


@pytest.mark.parametrize("key", schema.REQUIRED_MEASURED)
@pytest.mark.parametrize("value", [None, 0.0, -1.0, float("nan")])
def test_required_measurements_must_be_positive(tmp_path, key, value):
    path = write_run(str(tmp_path / "a"), measured={key: value})
    with pytest.raises(RunError, match=f"meta.json: measured.{key} = "):
        load_run(path)


def test_corrupt_files_are_refused_naming_the_file(tmp_path):
    path = write_run(str(tmp_path / "a"))
    with open(os.path.join(path, "meta.json"), "w") as fh:
        fh.write('{"status": "compl')
    with pytest.raises(RunError, match=r"meta.json: corrupt JSON"):
        load_run(path)
    path = write_run(str(tmp_path / "b"))
    with open(os.path.join(path, "timeseries.csv"), "w") as fh:
        fh.write("time_s,mass_inside_kg\n0,abc\n")
    with pytest.raises(RunError, match=r"timeseries.csv: missing column"):
        load_run(path)
    path = write_run(str(tmp_path / "c"))
    os.remove(os.path.join(path, "timeseries.csv"))
    with pytest.raises(RunError, match=r"timeseries.csv: file is missing"):
        load_run(path)
    path = write_run(str(tmp_path / "d"), t=[0.0], mass=[5e-3])
    with pytest.raises(RunError, match=r"timeseries.csv: fewer than 2 rows"):
        load_run(path)


def test_a_switched_on_group_must_be_complete(tmp_path):
    path = write_run(str(tmp_path / "a"), pressures=0.25)
    ts = os.path.join(path, "timeseries.csv")
    with open(ts) as fh:
        lines = fh.read().splitlines()
    cols = lines[0].split(",")
    drop = cols.index("base_force_per_silo_area_Pa")
    with open(ts, "w") as fh:
        fh.write("\n".join(",".join(c for i, c in enumerate(line.split(",")) if i != drop) for line in lines) + "\n")
    with pytest.raises(RunError, match=r"timeseries.csv: missing column\(s\) \['base_force_per_silo_area_Pa'\]"):
        load_run(path)


@pytest.mark.parametrize("bad", ["repeat", "decrease", "nan"])
def test_time_must_increase(tmp_path, bad):
    t = np.arange(0, 2.0, 2.5e-3)
    if bad == "repeat":
        t[100] = t[99]
    elif bad == "decrease":
        t[100], t[101] = t[101], t[100]
    else:
        t[50] = np.nan
    path = write_run(str(tmp_path / bad), t=t, mass=5e-3 - 2e-3 * np.nan_to_num(t))
    with pytest.raises(RunError, match=r"timeseries.csv: time_s is not finite and increasing"):
        load_run(path)


def test_find_runs_skips_bad_ones_with_a_warning(tmp_path):
    write_run(str(tmp_path / "good"))
    write_run(str(tmp_path / "half"), status="running")
    with pytest.warns(UserWarning, match="skipping run .*half"):
        runs, skipped = find_runs(str(tmp_path))
    assert [r.name for r in runs] == ["good"] and len(skipped) == 1


# ------------------------------------------------------------------------------ the one flow-rate fit
def test_plateau_fit_recovers_Q_with_an_honest_error(tmp_path):
    estimates = []
    for seed in range(20):
        run = load_run(write_run(str(tmp_path / f"r{seed}"), q=2e-3, noise=2e-6, seed=seed))
        estimates.append(fits.run_plateau(run))
    vals = np.array([e.value for e in estimates])
    errs = np.array([e.stderr for e in estimates])
    assert abs(vals.mean() - 2e-3) < 3 * vals.std() / math.sqrt(len(vals)) + 1e-9
    # the quoted error is of the size of the real scatter (within a factor 2.5)
    assert 0.4 < np.median(errs) / vals.std() < 2.5


def test_the_plateau_error_has_the_coverage_the_estimator_predicts():
    """Share of |Q_hat - Q| <= SE over 2000 random-walk M(t) is P(|T| <= 1) of Student's t, blocks - 1 dof.

    The blocks' slopes of a random walk depend on disjoint sets of its steps, so they are
    independent and alike; the SE (their s/sqrt(n)) then makes (Q_hat - Q)/SE close to
    t-distributed with n - 1 = 4 degrees of freedom.  Measured beforehand with 40000
    series (seed 12345): coverage 0.6266 against 0.6261 predicted (binomial sd 0.0024),
    and 0.8876 against 0.8839 at 2 SE.  Here, 2000 series: the binomial sd is
    sqrt(p (1 - p) / 2000) = 0.0108 (0.0072 at 2 SE); the tolerance is 4 sd.  Dropping the
    1/sqrt(n) would push the share at 1 SE to P(|T| <= sqrt 5) = 0.91.
    """
    n_series, blocks, q, m0, noise = 2000, 5, 2e-3, 5e-3, 2e-6
    rng = np.random.default_rng(20261214)
    t = np.arange(0, 0.9 * m0 / q, 2.5e-3)
    z = np.empty(n_series)
    for i in range(n_series):
        m = m0 - q * t - noise * np.cumsum(rng.standard_normal(t.size))
        est = fits.plateau_flow_rate(t, m, m0, (0.15, 0.75), blocks)
        z[i] = (est.value - q) / est.stderr
    for k in (1.0, 2.0):
        p = 2 * stats.t.cdf(k, blocks - 1) - 1
        sd = math.sqrt(p * (1 - p) / n_series)
        share = float(np.mean(np.abs(z) <= k))
        assert abs(share - p) < 4 * sd, f"share within {k:g} SE is {share:.4f}, the estimator predicts {p:.4f} ± {sd:.4f}"


def test_every_flow_rate_goes_through_the_one_core_fit(tmp_path, monkeypatch):
    run = load_run(write_run(str(tmp_path / "r"), log_orifice_profile=True, tables={
        "orifice_profile.csv": [{"r_low_m": 0.0, "r_high_m": 3e-3, "velocity_z_down_m_per_s": 0.1,
                                 "packing_fraction": 0.3, "grain_samples": 100}]}))
    calls = []
    core = fits.flow_rate_fit

    def spy(*a, **kw):
        calls.append(len(a[0]))
        return core(*a, **kw)
    monkeypatch.setattr(fits, "flow_rate_fit", spy)
    ts = run.timeseries
    for est in (fits.run_plateau(run), fits.time_window_flow_rate(ts["time_s"], ts["discharged_mass_kg"], (0.1, 1.0))):
        assert est.value == pytest.approx(2e-3, rel=1e-6)
    assert fits.orifice_density(run).flow_rate == pytest.approx(2e-3, rel=1e-6)
    assert len(calls) == 3


def test_the_core_fit_needs_three_rows_and_reports_nan_error_without_blocks():
    with pytest.raises(ValueError, match="only 2 samples"):
        fits.flow_rate_fit([0.0, 1.0], [0.0, 1.0])
    est = fits.flow_rate_fit([0.0, 1.0, 2.0], [0.0, 2.0, 4.0])
    assert est.value == pytest.approx(2.0) and math.isnan(est.stderr)


# ------------------------------------------------------------------------------ rho_o
def _profile(v_inside, v_outside=50.0, do=6e-3, width=0.5e-3, r_max=5e-3):
    edges = np.arange(0.0, r_max + 1e-12, width)
    return [{"r_low_m": a, "r_high_m": b, "velocity_z_down_m_per_s": v_inside if b <= do / 2 + 1e-12 else v_outside,
             "packing_fraction": 0.3, "grain_samples": 10} for a, b in zip(edges[:-1], edges[1:])]


def test_orifice_density_from_the_profile_and_the_plateau(tmp_path):
    q, do = 2e-3, 6e-3
    ao = math.pi * do ** 2 / 4
    v0 = q / (0.55 * RHO_B * ao)        # uniform velocity that makes rho_o/rho_b = 0.55
    run = load_run(write_run(str(tmp_path / "r"), q=q, orifice=do, log_orifice_profile=True,
                             tables={"orifice_profile.csv": _profile(v0)}))
    od = fits.orifice_density(run)
    assert od.flow_rate == pytest.approx(q, rel=1e-6)
    assert od.mean_velocity == pytest.approx(v0, rel=1e-6)      # the rings outside the orifice are left out
    assert od.density == pytest.approx(0.55 * RHO_B, rel=1e-6)
    assert od.ratio == pytest.approx(0.55, rel=1e-6)
    # the mean density over the orifice: phi = 0.3 everywhere, whatever the velocity
    assert od.mean_density_ratio == pytest.approx(0.3 * run.params.grain_density / RHO_B, rel=1e-9)


def test_orifice_density_is_refused_with_the_reason(tmp_path):
    run = load_run(write_run(str(tmp_path / "none")))
    with pytest.raises(ValueError, match="no orifice profile"):
        fits.orifice_density(run)
    run = load_run(write_run(str(tmp_path / "sq"), orifice=6e-3, orifice_shape="square", log_orifice_profile=True,
                             tables={"orifice_profile.csv": _profile(0.1)}))
    with pytest.raises(ValueError, match="square orifice"):
        fits.orifice_density(run)
    run = load_run(write_run(str(tmp_path / "still"), log_orifice_profile=True,
                             tables={"orifice_profile.csv": _profile(0.0)}))
    with pytest.raises(ValueError, match="no flow at the orifice"):
        fits.orifice_density(run)


# ------------------------------------------------------------------------------ Beverloo and the model
def test_fit_k_recovers_k_with_C_fixed_and_both_free():
    rng = np.random.default_rng(1)
    do = np.array([5, 6, 7, 8, 9, 10]) * 1e-3
    q_true = theory.beverloo_array(do, D, 1450.0, theory.C_CIRCLE, 1.72)
    q = q_true * (1 + 0.01 * rng.standard_normal(do.size))
    k = fits.fit_k(do, q, 0.01 * q_true, 1450.0, D)
    assert abs(k.value - 1.72) < 3 * k.stderr and k.stderr < 0.1
    C, k2 = fits.fit_C_k(do, q, 0.01 * q_true, 1450.0, D)
    assert abs(C.value - theory.C_CIRCLE) < 3 * C.stderr and abs(k2.value - 1.72) < 3 * k2.stderr


def test_fit_C_k_needs_three_orifices():
    with pytest.raises(ValueError, match="need runs at 3 or more orifice sizes"):
        fits.fit_C_k([5e-3, 6e-3], [1e-3, 2e-3], None, 1450.0, D)


def test_fit_tan_delta_recovers_the_value(tmp_path):
    run = load_run(write_run(str(tmp_path / "p"), pressures=0.3, seed=3))
    est = fits.fit_tan_delta([run])
    assert est.value == pytest.approx(0.3, abs=max(3 * est.stderr, 0.01))


def test_fit_mu_I_recovers_the_value_used_to_make_the_data(tmp_path):
    silo = theory.Silo(20e-3, 6e-3, D, RHO_B)
    p = theory.apply_low_friction_rule(theory.ModelParams(mu_wall=0.3), 0.12, "tanphi_equals_muI")
    m0 = float(silo.mass(0.1))
    sol = theory.solve_discharge(m0, silo, p)
    t = np.arange(0, sol.t[-1] * 0.9, 2.5e-3)
    m = np.interp(t, sol.t, sol.mass)
    run = load_run(write_run(str(tmp_path / "ode"), m0=m0, mu=0.3, t=t, mass=m))
    est, rms = fits.fit_mu_I(run, "tanphi_equals_muI")
    assert est.value == pytest.approx(0.12, rel=0.02) and rms < 0.01


def test_a_run_whose_orifice_clogged_at_once_is_readable_with_empty_event_tables(tmp_path):
    """No grain ever crossed: crossings.csv and removals.csv hold a header only (the stress test's 2 d orifice)."""
    from yade_scripts.contract import schema
    folder = write_run(str(tmp_path / "clogged"), seed=3)
    for table in (schema.CROSSINGS, schema.REMOVALS):
        with open(os.path.join(folder, table.file), "w") as fh:
            fh.write(",".join(table.columns()) + "\n")
    run = load_run(folder)
    assert len(run.crossings) == 0 and len(run.removals) == 0
    assert list(run.crossings.columns) == schema.CROSSINGS.columns()


def test_v_o_as_the_area_mean_of_the_profile_and_as_the_grains_mean():
    """Two rings, the outer of three times the inner's area: v = 1 m/s on 10 grains inside, 0.5 m/s on 5
    outside.  Area mean (1 x 1 + 0.5 x 3) / 4 = 0.625; grain mean (10 + 2.5) / 15 = 0.833: sparse slow grains at
    the rim pull the area mean down, so rho_o/rho_b from it is the larger."""
    area = np.array([1.0, 3.0])
    count = np.array([10.0, 5.0])
    sum_v = np.array([10.0, 2.5])
    assert fits.orifice_velocity(sum_v, count, area, "area") == pytest.approx(0.625, rel=1e-12)
    assert fits.orifice_velocity(sum_v, count, area, "grains") == pytest.approx(12.5 / 15, rel=1e-12)
    assert fits.orifice_velocity(sum_v, np.array([10.0, 0.0]), area, "area") == pytest.approx(0.25)   # an empty ring: v 0
    with pytest.raises(ValueError, match="allowed area, grains"):
        fits.orifice_velocity(sum_v, count, area, "volume")


def test_orifice_density_with_the_grains_mean_velocity(tmp_path):
    """A profile whose outer rings inside the orifice hold half the grains at half the speed: the grain mean v_o
    is the count-weighted mean, larger than the area mean, and rho_o/rho_b from it smaller by their ratio."""
    q, do = 2e-3, 6e-3
    rows = _profile(0.1)
    for x in rows:
        if 2e-3 < x["r_high_m"] <= do / 2 + 1e-12:
            x["velocity_z_down_m_per_s"], x["grain_samples"] = 0.05, 5
    run = load_run(write_run(str(tmp_path / "r"), q=q, orifice=do, log_orifice_profile=True,
                             tables={"orifice_profile.csv": rows}))
    od = fits.orifice_density(run)
    inside = [x for x in rows if x["r_high_m"] <= do / 2 + 1e-12]
    a = np.array([math.pi * (x["r_high_m"] ** 2 - x["r_low_m"] ** 2) for x in inside])
    v = np.array([x["velocity_z_down_m_per_s"] for x in inside])
    c = np.array([x["grain_samples"] for x in inside], float)
    assert od.mean_velocity == pytest.approx((v * a).sum() / a.sum(), rel=1e-9)
    assert od.grain_mean_velocity == pytest.approx((v * c).sum() / c.sum(), rel=1e-9)
    assert od.grain_mean_velocity > od.mean_velocity
    assert od.ratio_grain_mean == pytest.approx(od.ratio * od.mean_velocity / od.grain_mean_velocity, rel=1e-9)
    for x in rows:                                    # a sparser rim (and denser outside): the area mean inside
        x["packing_fraction"] = 0.15 if 2e-3 < x["r_high_m"] <= do / 2 + 1e-12 else (0.4 if x["r_high_m"] <= 2e-3 else 0.6)
    run = load_run(write_run(str(tmp_path / "r2"), q=q, orifice=do, log_orifice_profile=True,
                             tables={"orifice_profile.csv": rows}))
    phi = np.array([x["packing_fraction"] for x in inside])
    assert fits.orifice_density(run).mean_density_ratio == pytest.approx(
        (phi * a).sum() / a.sum() * run.params.grain_density / run.bulk_density, rel=1e-9)


def test_the_grain_mean_rho_o_is_the_mean_density_when_q_is_the_slabs_flux(tmp_path):
    """Q/(v_o Ao) with v_o the grain mean equals the orifice's mean density times Q / (the slab's flux): the
    profile (built here by the YADE side's own ``OrificeProfile``) counts centres in a slab of height d, so
    both come from the same grains."""
    from yade_scripts.contract.params import SiloParams
    from yade_scripts.measure.profile import OrificeProfile
    p = SiloParams(orifice_diameter=6e-3)
    d, ro, m = p.grain_diameter, 0.5 * p.orifice_diameter, p.grain_mass
    prof = OrificeProfile(p.orifice_diameter, "circle", d)
    rng = np.random.default_rng(3)
    flux = 0.0
    samples = 40
    for _ in range(samples):
        n = 300
        r = ro * 1.3 * np.sqrt(rng.uniform(size=n))        # some grains beyond the rim and outside the slab
        th = rng.uniform(0, 2 * np.pi, n)
        pos = np.column_stack([r * np.cos(th), r * np.sin(th), rng.uniform(-d, d, n)])
        vel = np.zeros((n, 3))
        vel[:, 2] = -0.3 * (1.0 - (r / (1.3 * ro)) ** 2) * rng.uniform(0.5, 1.5, n)
        prof.add(pos, vel)
        sel = (np.abs(pos[:, 2]) < 0.5 * d) & (r < ro)
        flux += float(np.sum(-vel[sel, 2])) * m / d
    flux /= samples
    run = load_run(write_run(str(tmp_path / "r"), q=2e-3, orifice=p.orifice_diameter, log_orifice_profile=True,
                             tables={"orifice_profile.csv": prof.rows()}))
    assert run.params.grain_mass == m and run.params.grain_diameter == d
    od = fits.orifice_density(run)
    assert od.mean_density_ratio == pytest.approx(od.ratio_grain_mean * flux / od.flow_rate, rel=1e-9)
    assert abs(od.mean_density_ratio - od.ratio) > 0.01           # the area mean's rho_o is another number


def test_a_beverloo_fit_says_how_well_it_fits_and_the_report_refits_without_the_smallest_orifice():
    """Five exact Beverloo rows (1 % errors) but the smallest 9 % high, as the Ds = 30 mm row at Do = 6 mm: the
    fit's chi^2 and the residual in errors name it, the report flags chi^2 and, without that row, gets k back."""
    from types import SimpleNamespace
    do = np.array([6, 7, 8, 9, 10]) * 1e-3
    q = theory.beverloo_array(do, D, 1450.0, theory.C_CIRCLE, 1.72)
    clean = fits.fit_k(do, q, 0.01 * q, 1450.0, D)
    assert clean.details["chi2"] == pytest.approx(0.0, abs=1e-8) and clean.details["dof"] == 4
    q[0] *= 1.09
    k = fits.fit_k(do, q, 0.01 * q, 1450.0, D)
    z = k.details["residuals_in_errors"]
    assert z[0] > 4 and max(abs(x) for x in z[1:]) < z[0]
    runs = [SimpleNamespace(name=f"Do{x * 1e3:g}", params=SimpleNamespace(grain_diameter=D)) for x in do]
    per_run = {r.name: {"orifice_diameter_m": x, "Q_kg_per_s": y, "Q_stderr_kg_per_s": 0.01 * y,
                        "bulk_density_kg_per_m3": 1450.0} for r, x, y in zip(runs, do, q)}
    o = dict(orifice._fit_k(runs, per_run), **orifice._fit_C_k(runs, per_run), runs=[r.name for r in runs])
    assert o["k_with_C_fixed_without_smallest"]["value"] == pytest.approx(1.72, abs=1e-6)
    assert o["k_free_without_smallest"]["value"] == pytest.approx(1.72, abs=1e-4)
    text = "\n".join(orifice._render_k(o) + orifice._render_C_k(o))
    assert f"6 mm {z[0]:+.1f}, 7 mm {z[1]:+.1f}" in text and "without Do = 6 mm (the smallest): k = 1.720" in text
    assert "C and k free without Do = 6 mm: C = 0.555" in text
    # with the packing term: one packing shared by every row widens k more than the term per row
    pt = o["k_with_C_fixed_packing_term"]
    assert pt["packings"] == 5 and pt["shared"]["stderr"] == pytest.approx(pt["independent"]["stderr"])
    for name in per_run:
        per_run[name]["packing_key"] = "one"
    shared = orifice._fit_k(runs, per_run)["k_with_C_fixed_packing_term"]
    assert shared["packings"] == 1 and shared["shared"]["stderr"] > shared["independent"]["stderr"] > k.stderr
    assert "the rows of one packing share it" in "\n".join(orifice._render_k(dict(orifice._fit_k(runs, per_run),
                                                                                  runs=list(per_run))))
    assert "the C-fixed k fit's χ² has p = " in text and "the C-and-k fit's χ² has p = " in text
    assert o["C_free"]["dof"] == 3 and o["C_free_without_smallest"]["dof"] == 2
    # the flag is at p = 0.0027 (3 sigma): chi^2 = 13.3 on 4 dof (p = 0.0099) passes, 16.5 (p = 0.0024) does not
    for chi2, flagged in ((13.3, False), (16.5, True)):
        o["k_with_C_fixed"] = dict(clean.as_dict(), chi2=chi2, Do_m=list(do))
        assert ("the C-fixed k fit's χ² has p" in "\n".join(orifice._render_k(o))) is flagged
