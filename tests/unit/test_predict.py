"""``silo-analysis predict``: the theory's front door (no DEM)."""
import json
import math
import os

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from analysis.model import theory
from analysis.cli import main
from analysis.model.predict import PredictError, PredictInputs, inputs_from_words, predict
from analysis.model.units import UnitError, parse_quantity

PAPER_SILO = dict(silo_diameter=0.030, orifice_diameter=0.006, fill_height=0.300)


def test_the_paper_silo_gives_the_theory_module_numbers():
    p = predict(PredictInputs(**PAPER_SILO))
    silo = theory.Silo(0.030, 0.006)
    m = theory.ModelParams()
    # Beverloo at Do = 6 mm, rho_b = 1475: the theory notes' number, independently of the code
    assert p.beverloo == pytest.approx(3.0748e-3, rel=1e-4)
    assert p.flow_rate_initial == pytest.approx(float(theory.flow_rate(silo.mass(0.3), silo, m, warn=False)), rel=1e-12)
    # the discharge time of the integration equals the quadrature of dM/Q over the whole fill
    m0 = float(silo.mass(0.3))
    t_quad = theory.discharge_time_by_quadrature([1e-6 * m0], m0, silo, m)[0]
    assert p.discharge_time == pytest.approx(t_quad, rel=2e-3)
    # and every point of Q(t) is the ODE's Q at that mass
    q = theory.flow_rate(p.discharge.mass, silo, m, warn=False)
    np.testing.assert_allclose(p.discharge.flow_rate, q, rtol=1e-12)
    assert not p.summary()["stops_early"]


def test_pressures_at_rest_and_in_discharge():
    inp = PredictInputs(**PAPER_SILO)
    p = predict(inp)
    pr = p.pressures
    B, tphi = inp.model.B_value, inp.model.tan_phi_value
    rho_g_ds = 1475 * 9.81 * 0.030
    # Walters at the base (depth z0): the theory's base pressure
    assert pr["walters_vertical_Pa"][0] == pytest.approx(float(theory.base_pressure(0.3, inp.silo, B)), rel=1e-12)
    # Janssen: K sigma_v at the wall, and both wall pressures tend to rho_b g Ds / (4 tan phi) deep down
    K = 1 - math.sin(math.atan(0.204))
    assert np.allclose(pr["janssen_wall_Pa"], K * pr["janssen_vertical_Pa"])
    deep = PredictInputs(**dict(PAPER_SILO, fill_height=3.0))
    dp = predict(deep).pressures
    assert dp["janssen_wall_Pa"][0] == pytest.approx(rho_g_ds / (4 * tphi), rel=1e-3)
    assert dp["walters_wall_Pa"][0] == pytest.approx(rho_g_ds / (4 * tphi), rel=1e-3)
    # zero at the free surface
    assert pr["janssen_vertical_Pa"][-1] == 0 and pr["walters_wall_Pa"][-1] == 0


def test_a_flow_that_stops_early_reports_the_height_where_F_vanishes():
    # mu(I) < tan(phi) (a > 0) and a + b < 0: F < 0 near the base, > 0 higher up: the flow stops at z* > 0
    inp = PredictInputs(silo_diameter=0.030, orifice_diameter=0.006, fill_height=0.3, mu_I=0.15, alpha=5.0)
    p = predict(inp)
    silo, m = inp.silo, inp.model
    a, b = theory.bracket_coefficients(silo, m)
    assert a > 0 and a + b < 0
    B = m.B_value
    z_star = brentq(lambda z: a * 4 * B * z / 0.03 + b * (-math.expm1(-4 * B * z / 0.03)), 1e-4, 0.3)
    s = p.summary()
    assert s["stops_early"]
    assert s["height_left_m"] == pytest.approx(z_star, rel=1e-6)
    assert s["mass_left_kg"] == pytest.approx(1475 * math.pi * 0.015 ** 2 * z_star, rel=1e-6)
    assert p.discharge.mass[-1] == pytest.approx(s["mass_left_kg"], rel=1e-6)
    assert any("stops" in w for w in p.warnings)
    assert any("outside the Beverloo limit" in w for w in p.warnings)


@pytest.mark.parametrize("text,dim,si", [("30cm", "length", 0.30), ("4 mm", "length", 4e-3), ("3", "length", 3.0),
                                         ("800kg/m3", "density", 800.0), ("1.5g/cm3", "density", 1500.0),
                                         ("2t", "mass", 2000.0), ("9.81m/s2", "acceleration", 9.81)])
def test_unit_suffixes_are_read_as_SI(text, dim, si):
    assert parse_quantity("x", text, dim) == pytest.approx(si, rel=1e-12)


@pytest.mark.parametrize("text,dim,says", [("30kg", "length", "unit of mass"), ("30furlong", "length", "allowed: m"),
                                          ("abc", "length", "not a number"), ("0.5mm", "dimensionless", "pure number")])
def test_a_wrong_unit_is_refused_with_what_is_allowed(text, dim, says):
    with pytest.raises(UnitError, match=says):
        parse_quantity("Ds", text, dim)


@pytest.mark.parametrize("kw,says", [
    (dict(orifice_diameter=0.04), "smaller than the silo diameter"),
    (dict(bulk_density=-800.0), "bulk_density = -800"),
    (dict(tan_delta=2.5), "tan_delta = 2.5 is not allowed: allowed range"),
    (dict(friction=0.2), "friction = 0.2 .* give mu_I directly"),
    (dict(fill_mass=0.1), "exactly one"),
    (dict(orifice_diameter=0.0015), "must exceed k d"),
])
def test_bad_input_is_refused_naming_the_value_and_the_range(kw, says):
    with pytest.raises(PredictError, match=says):
        PredictInputs(**dict(PAPER_SILO, **kw))


def test_a_low_friction_with_mu_I_given_is_predicted_with_its_warning():
    p = predict(PredictInputs(**dict(PAPER_SILO, friction=0.2, mu_I=0.12)))
    assert any("friction 0.2" in w for w in p.warnings)
    # Q^2 is affine in mu(I): a lower mu(I) flows faster than the paper's 0.2 at the same head
    assert p.flow_rate_initial > predict(PredictInputs(**PAPER_SILO)).flow_rate_initial


def test_the_command_echoes_the_inputs_and_writes_csv_json_png(tmp_path, capsys):
    out = tmp_path / "pred"
    assert main(["predict", "Ds=3m", "Do=30cm", "d=4mm", "z0=10m", "rho_b=1475kg/m3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Do = 0.3 m" in text and "(from 30cm)" in text and "d = 0.004 m" in text
    assert "Ds/d = 750 is outside" in text
    df = pd.read_csv(out / "prediction.csv")
    assert list(df.columns) == ["time_s", "mass_kg", "height_m", "flow_rate_kg_per_s"]
    assert np.all(np.diff(df["mass_kg"]) <= 0) and df["mass_kg"].iloc[0] == pytest.approx(1475 * math.pi * 1.5 ** 2 * 10)
    summary = json.loads((out / "prediction.json").read_text())
    assert summary["beverloo_kg_per_s"] == pytest.approx(
        theory.beverloo(theory.Silo(3.0, 0.3, 0.004, 1475.0)), rel=1e-12)
    assert os.path.getsize(out / "prediction.png") > 10_000
    assert set(pd.read_csv(out / "pressures.csv").columns) >= {"height_m", "janssen_wall_Pa", "walters_wall_Pa"}


def test_the_command_refuses_a_typo_with_exit_status_2(tmp_path, capsys):
    assert main(["predict", "Ds=3kg", "Do=30cm", "z0=1m", "--out", str(tmp_path)]) == 2
    assert "unit 'kg' is not a length unit" in capsys.readouterr().err
    with pytest.raises(PredictError, match="unknown input 'Dz'"):
        inputs_from_words(["Dz=3m"])


# ------------------------------------------------------------------------------ for engineers
@pytest.mark.parametrize("word,says", [
    ("Ds=3", r"Ds=3 is refused: give a unit, e.g. Ds=3m or Ds=3000mm; si=1 takes bare numbers as SI"),
    ("M0=5", r"M0=5 is refused: give a unit, e.g. M0=5kg or M0=0.005t"),
    ("delta=30", r"delta=30 is refused: give a unit, e.g. delta=30deg or tan_delta=0.5774"),
])
def test_a_bare_number_for_a_dimensional_quantity_is_refused(word, says):
    with pytest.raises(PredictError, match=says):
        inputs_from_words(["Ds=3m", "Do=30cm", word] if not word.startswith("Ds") else [word, "Do=30cm", "z0=10m"])


def test_the_3km_silo_slip_is_refused_and_si_1_takes_bare_numbers_as_SI(tmp_path, capsys):
    assert main(["predict", "Ds=3000", "Do=300", "z0=10000", "d=4", "--out", str(tmp_path)]) == 2
    assert "Ds=3000 is refused: give a unit" in capsys.readouterr().err
    inp, echo = inputs_from_words(["si=1", "Ds=3", "Do=0.3", "z0=10", "d=0.004"])
    assert inp == PredictInputs(silo_diameter=3.0, orifice_diameter=0.3, fill_height=10.0, grain_diameter=0.004)
    assert any("bare numbers taken as SI" in line for line in echo)
    # the same SI inputs, written with units, give the same numbers
    with_units, _ = inputs_from_words(["Ds=3m", "Do=300mm", "z0=10m", "d=4mm"])
    assert with_units == inp
    assert predict(with_units).flow_rate_initial == predict(inp).flow_rate_initial


def test_every_default_is_echoed_with_where_it_comes_from():
    _, echo = inputs_from_words(["Ds=30mm", "Do=6mm", "z0=60mm"])
    text = "\n".join(echo)
    for says in ("rho_b = 1475 kg/m^3", "the paper's settled bulk density", "tan_delta = 0.204 (delta = 11.5 deg)",
                 "Jenike's rule", "k = 1.72 +- 0.02", "K = 0.8", "Jaky", "C = 0.55536", "mu_I = 0.2", "alpha = 2.5"):
        assert says in text, says
    _, echo = inputs_from_words(["Ds=30mm", "Do=6mm", "z0=60mm", "rho_b=1.5t/m3", "K=0.5"])
    assert not any("bulk density" in line or "Jaky" in line for line in echo)


def test_angles_in_degrees_beside_tangents():
    a, _ = inputs_from_words(["Ds=3m", "Do=30cm", "z0=10m", "delta=30deg", "phi=20deg"])
    b, _ = inputs_from_words(["Ds=3m", "Do=30cm", "z0=10m", f"tan_delta={math.tan(math.radians(30))!r}",
                              f"tan_phi={math.tan(math.radians(20))!r}"])
    assert a.tan_delta == pytest.approx(b.tan_delta, rel=1e-15) and a.tan_phi == pytest.approx(b.tan_phi, rel=1e-15)
    with pytest.raises(PredictError, match="given twice"):
        inputs_from_words(["Ds=3m", "Do=30cm", "z0=10m", "delta=30deg", "tan_delta=0.5"])
    with pytest.raises(PredictError, match="between 0 and 90 degrees"):
        inputs_from_words(["Ds=3m", "Do=30cm", "z0=10m", "delta=95deg"])


def test_the_beverloo_band_is_k_plus_and_minus_its_error():
    p = predict(PredictInputs(**PAPER_SILO))
    silo = theory.Silo(0.030, 0.006)
    assert p.beverloo_band == (theory.beverloo(silo, k=1.74), theory.beverloo(silo, k=1.70))
    assert p.beverloo_band[0] < p.beverloo < p.beverloo_band[1]
    assert p.summary()["beverloo_band_kg_per_s"]["k_stderr"] == 0.02


@pytest.mark.parametrize("kw,says", [(dict(silo_diameter=300.0, orifice_diameter=0.3, fill_height=10.0), "a silo over 100 m"),
                                     (dict(silo_diameter=3.0, orifice_diameter=0.3, fill_height=150.0), "z0 = 150 m"),
                                     (dict(silo_diameter=0.03, orifice_diameter=0.005, fill_height=0.06), "under 6 d")])
def test_implausible_inputs_are_warned_about(kw, says):
    assert any(says in w for w in predict(PredictInputs(**kw)).warnings)
    assert not any("implausible" in w for w in predict(PredictInputs(**PAPER_SILO)).warnings)


@pytest.mark.parametrize("argv,says", [(["--Ds", "3m", "Do=30cm"], "--Ds 3m is a flag: write Ds=3m"),
                                       (["--Ds=3m", "Do=30cm"], "--Ds=3m is a flag: write Ds=3m")])
def test_a_word_written_as_a_flag_is_told_how_to_write_it(argv, says, tmp_path, capsys):
    assert main(["predict", *argv, "--out", str(tmp_path)]) == 2
    assert says in capsys.readouterr().err
