"""Readers refuse broken runs; fits recover known parameters from noisy synthetic data."""
import json
import math
import os

import numpy as np
import pandas as pd
import pytest

from analysis import fits, theory
from analysis.io import RunError, find_runs, load_run

D = 1e-3



def write_run(folder, status="complete", q=2e-3, m0=5e-3, noise=0.0, seed=0, orifice=6e-3, mu=0.5,
              pressures=None, energy=False):
    """A run folder in the schema of yade_scripts/silo_run.py, with M(t) = M0 - Q t."""
    os.makedirs(folder, exist_ok=True)
    rng = np.random.default_rng(seed)
    t = np.arange(0, 0.9 * m0 / q, 2.5e-3)
    # the noise of a discharge is in the flow rate, so M(t) wanders like a random walk
    m = m0 - q * t - noise * np.cumsum(rng.standard_normal(t.size))
    ts = pd.DataFrame({"time_s": t, "mass_inside_kg": m, "grains_inside": np.round(m / 1.309e-6),
                       "discharged_mass_kg": m0 - m, "mass_flow_rate_kg_per_s": np.full(t.size, q)})
    params = {"silo_diameter": 20e-3, "orifice_diameter": orifice, "grain_diameter": D, "gravity": 9.81,
              "friction_grain": mu, "friction_wall": mu, "restitution": 0.95, "fill_seed": seed,
              "orifice_shape": "circle", "fill_height": 20e-3}
    if pressures is not None:
        silo = theory.Silo(20e-3, orifice, D, 1400.0)
        td = pressures
        tphi = theory.jenike_tan_phi(mu, td)
        B = theory.walters_B(td, tphi)
        z = silo.column_height(m)
        ts["column_height_m"] = z
        ts["wall_sigma_rr_mean_Pa"] = theory.mean_sigma_rr(z, silo, B, tphi) * (1 + 0.03 * rng.standard_normal(t.size))
        ts["base_sigma_zz_Pa"] = theory.base_pressure(z, silo, B) * (1 + 0.03 * rng.standard_normal(t.size))
        ts["bottom_sigma_zz_grains_Pa"] = ts["base_sigma_zz_Pa"]
    ts.to_csv(os.path.join(folder, "timeseries.csv"), index=False)
    meta = {"schema_version": 1, "status": status, "run_name": os.path.basename(folder), "parameters": params,
            "summary": {"bulk_density_kg_per_m3": 1400.0, "initial_mass_kg": m0, "grains": int(m0 / 1.309e-6)}}
    with open(os.path.join(folder, "meta.json"), "w") as fh:
        json.dump(meta, fh)
    return folder


def test_a_good_run_loads_and_columns_are_read_by_name(tmp_path):
    run = load_run(write_run(str(tmp_path / "a")))
    assert run.bulk_density == 1400.0 and run.silo().orifice_diameter == 6e-3


@pytest.mark.parametrize("status", ["running", "interrupted", "failed", "unstable"])
def test_incomplete_runs_are_refused(tmp_path, status):
    path = write_run(str(tmp_path / "a"), status=status)
    with pytest.raises(RunError, match=f"run status is '{status}', not 'complete'"):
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


def test_find_runs_skips_bad_ones_with_a_warning(tmp_path):
    write_run(str(tmp_path / "good"))
    write_run(str(tmp_path / "half"), status="running")
    with pytest.warns(UserWarning, match="skipping run .*half"):
        runs, skipped = find_runs(str(tmp_path))
    assert [r.name for r in runs] == ["good"] and len(skipped) == 1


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
    silo = theory.Silo(20e-3, 6e-3, D, 1400.0)
    p = theory.apply_low_friction_rule(theory.ModelParams(mu_wall=0.3), 0.12, "tanphi_equals_muI")
    m0 = float(silo.mass(0.1))
    sol = theory.solve_discharge(m0, silo, p)
    folder = tmp_path / "ode"
    write_run(str(folder), m0=m0, mu=0.3)
    t = np.arange(0, sol.t[-1] * 0.9, 2.5e-3)
    m = np.interp(t, sol.t, sol.mass)
    pd.DataFrame({"time_s": t, "mass_inside_kg": m, "grains_inside": m / 1.3e-6, "discharged_mass_kg": m0 - m,
                  "mass_flow_rate_kg_per_s": 0 * t}).to_csv(folder / "timeseries.csv", index=False)
    est, rms = fits.fit_mu_I(load_run(str(folder)), "tanphi_equals_muI")
    assert est.value == pytest.approx(0.12, rel=0.02) and rms < 0.01
