"""Predict a silo discharge without DEM: the paper's ODE, Beverloo, Janssen and Walters.

    silo-analysis predict Ds=3m Do=30cm d=4mm z0=10m rho_b=1475kg/m3 --out results/predict/big

From Python: ``predict(PredictInputs(silo_diameter=3.0, orifice_diameter=0.3, ...))``.

What it computes, all from ``analysis.model.theory`` (one implementation of the model):
Q(M) and M(t) from [diff] with Walters' closure, the discharge time, Beverloo's Q with
C = pi sqrt2/8 (sqrt2/2 for a square orifice) and k, the tall-column asymptote
[eq-q-asint], the height and mass where the bracket F <= 0 stops the flow, and the wall
and base pressures: Janssen's at rest after filling (K = 1 - sin(delta) by Jaky unless
given, wall friction tan(phi)) and Walters' during discharge, as profiles over the height.

The paper validated the model on spheres with mu >= 0.4 (mu(I) = 0.2), where
mu(I) = tan(phi) = 1/(2 alpha) makes the ODE's asymptote Beverloo's law; its DEM covered
Ds = 24-30 d, Do = 6-10 d, z0 about 10 Ds.  Inputs outside that range are predicted,
with a warning that gives the numbers.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import warnings
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import pandas as pd

from analysis.model import theory
from analysis.model.units import format_si, parse_quantity

#: friction above which the paper's mu(I) = 0.2 holds (section on low friction)
MU_HIGH_FRICTION = 0.4
#: the paper's DEM range, in grain diameters (section "Simulations")
PAPER_RANGE = {"Ds/d": (24.0, 30.0), "Do/d": (6.0, 10.0)}
TAN_DELTA_RANGE = (0.0, math.tan(math.radians(60.0)))   # internal yield locus, 0 < delta <= 60 deg


class PredictError(ValueError):
    """An input outside its allowed range (the message names the value and the range)."""


@dataclass(frozen=True)
class PredictInputs:
    """A silo and its material, SI units.  Give ``fill_height`` or ``fill_mass`` (not both).

    ``friction`` (grain-grain mu) sets mu(I) = 0.2 when >= 0.4; below that give ``mu_I``
    directly (the paper fits it per friction; its Fig. 8b).  ``tan_phi`` defaults to
    Jenike's rule from ``mu_wall`` (default: ``friction``, else 0.5) and ``tan_delta``.
    """

    silo_diameter: float
    orifice_diameter: float
    fill_height: Optional[float] = None
    fill_mass: Optional[float] = None
    orifice_shape: str = "circle"
    bulk_density: float = theory.PAPER.bulk_density
    grain_diameter: float = 1.0e-3
    friction: Optional[float] = None
    mu_I: Optional[float] = None
    tan_delta: float = theory.PAPER.tan_delta
    tan_phi: Optional[float] = None
    mu_wall: Optional[float] = None
    alpha: float = theory.PAPER.alpha
    rho_ratio: float = 0.5
    k: float = theory.K_PAPER
    janssen_K: Optional[float] = None
    gravity: float = 9.81

    def __post_init__(self):
        def bad(name, value, allowed):
            raise PredictError(f"{name} = {value!r} is not allowed: {allowed}")
        for name in ("silo_diameter", "orifice_diameter", "bulk_density", "grain_diameter", "gravity", "alpha",
                     "rho_ratio"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad(name, v, "must be a positive finite number (SI units)")
        if self.orifice_shape not in ("circle", "square"):
            bad("orifice_shape", self.orifice_shape, "use circle or square")
        span = self.orifice_diameter * (math.sqrt(2.0) if self.orifice_shape == "square" else 1.0)
        if span >= self.silo_diameter:
            bad("orifice_diameter", self.orifice_diameter,
                f"the orifice ({span:g} m across) must be smaller than the silo diameter {self.silo_diameter:g} m")
        if self.orifice_diameter - self.k * self.grain_diameter <= 0:
            bad("orifice_diameter", self.orifice_diameter,
                f"must exceed k d = {self.k:g} x {self.grain_diameter:g} m = {self.k * self.grain_diameter:g} m "
                "(the Beverloo boundary correction leaves no opening)")
        if (self.fill_height is None) == (self.fill_mass is None):
            bad("fill_height/fill_mass", (self.fill_height, self.fill_mass), "give exactly one of the two")
        for name in ("fill_height", "fill_mass"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                bad(name, v, "must be a positive finite number (SI units)")
        if not TAN_DELTA_RANGE[0] < self.tan_delta <= TAN_DELTA_RANGE[1]:
            bad("tan_delta", self.tan_delta, f"allowed range is ({TAN_DELTA_RANGE[0]:g}, {TAN_DELTA_RANGE[1]:.4g}] "
                "(internal yield locus, 0 < delta <= 60 degrees)")
        if self.friction is not None:
            if not (math.isfinite(self.friction) and self.friction >= 0):
                bad("friction", self.friction, "must be >= 0")
            if self.friction < MU_HIGH_FRICTION and self.mu_I is None:
                bad("friction", self.friction,
                    f"the paper's mu(I) = {theory.PAPER.mu_I:g} holds for friction >= {MU_HIGH_FRICTION:g}; "
                    "below that mu(I) drops with friction by an amount the paper fits per case (its Fig. 8b): "
                    "give mu_I directly")
        if self.mu_I is not None and not (math.isfinite(self.mu_I) and 0 < self.mu_I <= 1.0):
            bad("mu_I", self.mu_I, "allowed range is (0, 1]")
        if self.mu_wall is not None and not (math.isfinite(self.mu_wall) and self.mu_wall > 0):
            bad("mu_wall", self.mu_wall, "must be > 0")
        if self.tan_phi is not None and not 0 < self.tan_phi <= self.tan_delta:
            bad("tan_phi", self.tan_phi, f"allowed range is (0, tan_delta = {self.tan_delta:g}] "
                "(the wall cannot be rougher than the material's internal yield locus)")
        if self.janssen_K is not None and not 0 < self.janssen_K <= 1.0:
            bad("janssen_K", self.janssen_K, "allowed range is (0, 1]")

    # ----------------------------------------------------------------- derived
    @property
    def silo(self) -> theory.Silo:
        return theory.Silo(self.silo_diameter, self.orifice_diameter, self.grain_diameter, self.bulk_density,
                           self.gravity, self.orifice_shape)

    @property
    def model(self) -> theory.ModelParams:
        mu_I = self.mu_I if self.mu_I is not None else theory.PAPER.mu_I
        mu_wall = self.mu_wall if self.mu_wall is not None else (self.friction if self.friction is not None else 0.5)
        return theory.ModelParams(mu_I=mu_I, alpha=self.alpha, tan_delta=self.tan_delta, tan_phi=self.tan_phi,
                                  mu_wall=mu_wall, rho_ratio=self.rho_ratio, k=self.k)

    @property
    def mass0(self) -> float:
        return float(self.fill_mass if self.fill_mass is not None else self.silo.mass(self.fill_height))

    @property
    def height0(self) -> float:
        return float(self.silo.column_height(self.mass0))

    @property
    def janssen_K_value(self) -> float:
        return self.janssen_K if self.janssen_K is not None else 1.0 - math.sin(math.atan(self.tan_delta))


#: command-line names -> (field, dimension); the short names are the paper's symbols
CLI_NAMES = {
    "Ds": ("silo_diameter", "length"), "Do": ("orifice_diameter", "length"), "L": ("orifice_diameter", "length"),
    "z0": ("fill_height", "length"), "M0": ("fill_mass", "mass"), "d": ("grain_diameter", "length"),
    "rho_b": ("bulk_density", "density"), "g": ("gravity", "acceleration"), "mu": ("friction", "dimensionless"),
    "mu_I": ("mu_I", "dimensionless"), "tan_delta": ("tan_delta", "dimensionless"),
    "tan_phi": ("tan_phi", "dimensionless"), "mu_wall": ("mu_wall", "dimensionless"),
    "alpha": ("alpha", "dimensionless"), "rho_ratio": ("rho_ratio", "dimensionless"),
    "k": ("k", "dimensionless"), "K": ("janssen_K", "dimensionless"), "shape": ("orifice_shape", None),
}
_FIELD_DIMENSION = {f: dim for f, dim in CLI_NAMES.values()}


def inputs_from_words(words) -> tuple[PredictInputs, list[str]]:
    """``name=value[unit]`` words -> inputs and the echo lines (what each word was read as)."""
    values, echo = {}, []
    for word in words:
        if "=" not in word:
            raise PredictError(f"argument {word!r} is not of the form name=value (e.g. Ds=30cm)")
        name, raw = word.split("=", 1)
        if name not in CLI_NAMES:
            raise PredictError(f"unknown input {name!r}; known: {', '.join(CLI_NAMES)}")
        fld, dim = CLI_NAMES[name]
        if fld in values:
            raise PredictError(f"{name} given twice (or with its alias)")
        if dim is None:
            values[fld] = raw
            echo.append(f"{name:>9} = {raw}")
        else:
            values[fld] = parse_quantity(name, raw, dim)
            echo.append(f"{name:>9} = {format_si(values[fld], dim):<16} (from {raw})")
    if "silo_diameter" not in values or "orifice_diameter" not in values:
        raise PredictError("give at least Ds and Do (and z0 or M0), e.g. Ds=3m Do=30cm z0=10m")
    return PredictInputs(**values), echo


# ------------------------------------------------------------------------------- prediction
@dataclass
class Prediction:
    inputs: PredictInputs
    discharge: theory.Discharge
    beverloo: float
    asymptote: float
    flow_rate_initial: float
    discharge_time: float
    bracket_a: float
    bracket_b: float
    pressures: dict
    warnings: list = field(default_factory=list)

    def summary(self) -> dict:
        inp = self.inputs
        d = self.discharge
        return {
            "inputs": dataclasses.asdict(inp),
            "model": {"mu_I": inp.model.mu_I, "tan_phi": inp.model.tan_phi_value, "B": inp.model.B_value,
                      "alpha": inp.alpha, "tan_delta": inp.tan_delta, "rho_ratio": inp.rho_ratio, "k": inp.k,
                      "janssen_K": inp.janssen_K_value, "bracket_a": self.bracket_a, "bracket_b": self.bracket_b},
            "fill_mass_kg": inp.mass0, "fill_height_m": inp.height0,
            "flow_rate_initial_kg_per_s": self.flow_rate_initial,
            "beverloo_kg_per_s": self.beverloo, "asymptote_kg_per_s": self.asymptote,
            "discharge_time_s": self.discharge_time, "no_flow": d.no_flow, "stops_early": bool(d.stopped and d.z_stop > 0),
            "height_left_m": d.z_stop, "mass_left_kg": d.mass_stop,
            "max_wall_pressure_Pa": {"janssen_at_rest": float(np.max(self.pressures["janssen_wall_Pa"])),
                                     "walters_discharge": float(np.max(self.pressures["walters_wall_Pa"]))},
            "base_pressure_Pa": {"janssen_at_rest": float(self.pressures["janssen_vertical_Pa"][0]),
                                 "walters_discharge": float(self.pressures["walters_vertical_Pa"][0])},
            "warnings": list(self.warnings),
        }


def janssen_at_rest(depth, inputs: PredictInputs):
    """Janssen's stresses at rest after filling: (vertical, wall normal) at depth zeta [Pa].

    sigma_v = rho_b g Ds/(4 K tan(phi)) (1 - e^{-4 K tan(phi) zeta/Ds}),  sigma_h = K sigma_v.
    """
    K, tphi = inputs.janssen_K_value, inputs.model.tan_phi_value
    x = 4.0 * K * tphi * np.asarray(depth, float) / inputs.silo_diameter
    sv = -inputs.bulk_density * inputs.gravity * inputs.silo_diameter / (4.0 * K * tphi) * np.expm1(-x)
    return sv, K * sv


def pressure_profiles(inputs: PredictInputs, n: int = 201) -> dict:
    """Profiles over the height above the base, 0..z0: Janssen at rest and Walters in discharge."""
    h = np.linspace(0.0, inputs.height0, n)
    depth = inputs.height0 - h
    sv, sh = janssen_at_rest(depth, inputs)
    m = inputs.model
    return {"height_m": h, "depth_m": depth, "janssen_vertical_Pa": sv, "janssen_wall_Pa": sh,
            "walters_vertical_Pa": theory.walters_sigma_zz(depth, inputs.silo, m.B_value),
            "walters_wall_Pa": theory.walters_sigma_rr(depth, inputs.silo, m.B_value, m.tan_phi_value)}


def _validity_warnings(inputs: PredictInputs, a: float, b: float, asym: float, qb: float) -> list[str]:
    out = ["spheres assumed: the paper's model and DEM are for monodisperse spheres"]
    m = inputs.model
    beverloo_limit = abs(m.mu_I / m.tan_phi_value - 1.0) < 0.01 and abs(2.0 * m.mu_I * m.alpha - 1.0) < 0.01
    if not beverloo_limit:
        grows = "grows with the head without bound" if a > 0 else ("falls as the head grows" if a < 0 else "has a plateau")
        out.append(f"outside the Beverloo limit mu(I) = tan(phi) = 1/(2 alpha): mu(I) = {m.mu_I:.4g}, "
                   f"tan(phi) = {m.tan_phi_value:.4g}, 1/(2 alpha) = {1 / (2 * m.alpha):.4g}; a = 1 - mu(I)/tan(phi) = "
                   f"{a:.3g}, so Q {grows}; the asymptote at z0 ({asym:.4g} kg/s) is {asym / qb:.3f} x Beverloo's "
                   f"({qb:.4g} kg/s)")
    d = inputs.grain_diameter
    for key, val in (("Ds/d", inputs.silo_diameter / d), ("Do/d", inputs.orifice_diameter / d)):
        lo, hi = PAPER_RANGE[key]
        if not lo <= val <= hi:
            out.append(f"{key} = {val:.4g} is outside the paper's DEM range {lo:g}-{hi:g}: the closure constants "
                       "(mu(I), alpha, tan(delta), k) were fitted there")
    if inputs.silo_diameter < 2.5 * inputs.orifice_diameter:
        out.append(f"Ds/Do = {inputs.silo_diameter / inputs.orifice_diameter:.3g} < 2.5: the flow feels the silo wall "
                   "(Nedderman); Beverloo does not hold there")
    if inputs.friction is not None and inputs.friction < MU_HIGH_FRICTION:
        out.append(f"friction {inputs.friction:g} < {MU_HIGH_FRICTION:g}: mu(I) = {m.mu_I:g} given by hand")
    return out


def predict(inputs: PredictInputs, n_out: int = 400) -> Prediction:
    silo, m = inputs.silo, inputs.model
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # the plateau warning is reported below, with numbers
        dis = theory.solve_discharge(inputs.mass0, silo, m, n_out=n_out)
        q0 = float(theory.flow_rate(inputs.mass0, silo, m, warn=False))
    a, b = theory.bracket_coefficients(silo, m)
    C = theory.C_SQUARE if inputs.orifice_shape == "square" else theory.C_CIRCLE
    qb = theory.beverloo(silo, C, inputs.k)
    asym = float(theory.asymptotic_flow_rate(inputs.mass0, silo, m))
    warn = _validity_warnings(inputs, a, b, asym, qb)
    if dis.no_flow:
        warn.append(f"no flow: the bracket F(z0) <= 0 at z0 = {inputs.height0:.4g} m")
    elif dis.stopped and dis.z_stop > 0:
        warn.append(f"the flow stops with F <= 0 at z = {dis.z_stop:.4g} m, {dis.mass_stop:.4g} kg left")
    t_end = float(dis.t[-1]) if not dis.no_flow else float("inf")
    return Prediction(inputs, dis, qb, asym, q0, t_end, a, b, pressure_profiles(inputs), warn)


# ------------------------------------------------------------------------------- output
def title(inputs: PredictInputs) -> str:
    sh = "square L" if inputs.orifice_shape == "square" else "Do"
    return (f"Ds = {inputs.silo_diameter:g} m, {sh} = {inputs.orifice_diameter:g} m, z0 = {inputs.height0:.3g} m, "
            f"rho_b = {inputs.bulk_density:g} kg/m^3, d = {inputs.grain_diameter:g} m, mu(I) = {inputs.model.mu_I:g}")


def report_lines(p: Prediction) -> list[str]:
    s = p.summary()
    lines = [f"fill: {s['fill_height_m']:.4g} m, {s['fill_mass_kg']:.4g} kg",
             f"Q at the start (ODE, Walters closure): {p.flow_rate_initial:.4g} kg/s",
             f"Beverloo Q (C = {theory.C_SQUARE if p.inputs.orifice_shape == 'square' else theory.C_CIRCLE:.5f}, "
             f"k = {p.inputs.k:g}): {p.beverloo:.4g} kg/s; tall-column asymptote at z0: {p.asymptote:.4g} kg/s",
             f"discharge time: {p.discharge_time:.4g} s" + (
                 f" (stops at z = {p.discharge.z_stop:.4g} m, {p.discharge.mass_stop:.4g} kg left)"
                 if s["stops_early"] else " (to empty)"),
             f"wall pressure, max: Janssen at rest {s['max_wall_pressure_Pa']['janssen_at_rest']:.4g} Pa "
             f"(K = {p.inputs.janssen_K_value:.3g}), Walters in discharge "
             f"{s['max_wall_pressure_Pa']['walters_discharge']:.4g} Pa",
             f"base pressure: Janssen at rest {s['base_pressure_Pa']['janssen_at_rest']:.4g} Pa, Walters in discharge "
             f"{s['base_pressure_Pa']['walters_discharge']:.4g} Pa"]
    return lines + [f"WARNING: {w}" for w in p.warnings]


def write(p: Prediction, out_dir: str) -> list[str]:
    """prediction.csv (t, M, z, Q), pressures.csv and prediction.json in ``out_dir`` (the figure,
    prediction.png, is the CLI's: ``analysis.report.figures.fig_prediction``)."""
    os.makedirs(out_dir, exist_ok=True)
    d = p.discharge
    csv = os.path.join(out_dir, "prediction.csv")
    pd.DataFrame({"time_s": d.t, "mass_kg": d.mass, "height_m": p.inputs.silo.column_height(d.mass),
                  "flow_rate_kg_per_s": d.flow_rate}).to_csv(csv, index=False, float_format="%.8g")
    pcsv = os.path.join(out_dir, "pressures.csv")
    pd.DataFrame(p.pressures).to_csv(pcsv, index=False, float_format="%.8g")
    js = os.path.join(out_dir, "prediction.json")
    with open(js, "w") as fh:
        json.dump(p.summary(), fh, indent=1, default=float)
    return [csv, pcsv, js]
