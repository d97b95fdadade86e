"""Fits of the model to runs: plateau Q, rho_o, Beverloo k (and C), tan(delta), mu(I) and alpha.

Every fit returns its value with a standard error and states the data range it used.  A bounded fit
(tan(delta), mu(I) and alpha) also carries its bounds, ``at_bound`` and ``is_fit`` (``bound_side``): a
parameter at or within BOUND_TOLERANCE of a bound is no fit, and no consumer prints or draws it as one.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import curve_fit, least_squares, minimize_scalar

from yade_scripts.measure.steady import BLOCK_TAUS, steady_flow_rate

from analysis.model import theory
from analysis.measures.energy import DEFAULT_WINDOW_S, powers, smoothed_derivative
from analysis.runs.io import PRESSURE_COLUMNS, Run

DEFAULT_WINDOW = (0.15, 0.75)   # discharged fraction of the initial mass used for plateaus

#: a bounded fit's parameter that lies at, beyond or within this fraction of its bounds' span (hi - lo) of
#: one of its bounds is no fit: the bound, not the data, set it.  1 % is a thousand times the distance at
#: which the optimisers stop short of a bound the optimum lies beyond (4e-6 of the span for
#: ``minimize_scalar``'s bounded Brent: tan(delta) = 0.030005 on 0.03-1.5; about 1e-14 for
#: ``least_squares``, which keeps its iterates inside: alpha = 1.3e-13 and 49.99999999998 on 0-50), and
#: short of the values the model is used at: the paper's tan(delta) 0.204 lies 12 % of the span 0.03-1.5
#: above its lower bound, alpha 2.5 5 % of 0-50, mu(I) 0.2 10 % of 1e-4-2 and 2 % below the cap
#: 0.999 tan(delta) of the rules that tie tan(phi) to mu(I).
BOUND_TOLERANCE = 0.01


def bound_side(value: float, bounds, tolerance: float = BOUND_TOLERANCE) -> str | None:
    """``"lower"`` or ``"upper"``: the bound of ``bounds`` = (lo, hi) that ``value`` lies at, beyond or within
    ``tolerance`` x (hi - lo) of (the nearer one where both are); None for a value the data set (a fit)."""
    lo, hi = (float(b) for b in bounds)
    v = float(value)
    if not math.isfinite(v):
        return None
    tol = tolerance * (hi - lo)
    near_lo, near_hi = v - lo <= tol, hi - v <= tol
    if near_lo and near_hi:
        return "lower" if v - lo <= hi - v else "upper"
    return "lower" if near_lo else "upper" if near_hi else None


def bound_text(fit: dict, fmt: str = "{:.3g}") -> str | None:
    """'no fit (at lower bound 0.03)' for a fit dict (``Estimate.as_dict`` or a fit's own dict) whose
    ``is_fit`` is False; None for a fit (or a dict without the fields).  Where the parameter is a fit only
    given another one at its bound (``held_at_bound``), that one is named."""
    if fit.get("is_fit", True):
        return None
    side = fit.get("at_bound")
    if side:
        b = (fit.get("bounds") or [None, None])[0 if side == "lower" else 1]
        return f"no fit (at {side} bound {fmt.format(b)})" if b is not None else f"no fit (at {side} bound)"
    held = fit.get("held_at_bound") or []
    return f"no fit ({', '.join(held)} at a bound)" if held else "no fit"


@dataclass
class Estimate:
    value: float
    stderr: float
    note: str = ""
    details: dict = field(default_factory=dict)     # how it was made, where it says (blocks; a fit's chi^2)
    bounds: tuple | None = None      # (lo, hi) of a bounded fit (``bound_side``)
    held: tuple = ()                 # the other parameters of a joint fit that sit at a bound

    @property
    def at_bound(self) -> str | None:
        """``bound_side`` of the value: "lower", "upper" or None (None too for a fit without bounds)."""
        return None if self.bounds is None else bound_side(self.value, self.bounds)

    @property
    def is_fit(self) -> bool:
        """False where the value sits at a bound, or was fitted with another parameter held at one."""
        return self.at_bound is None and not self.held

    def as_dict(self) -> dict:
        out = {"value": self.value, "stderr": self.stderr, "note": self.note, **self.details}
        if self.bounds is not None:
            out.update(bounds=[float(b) for b in self.bounds], at_bound=self.at_bound, is_fit=self.is_fit)
            if self.held:
                out["held_at_bound"] = list(self.held)
        return out


def flow_rate_fit(t, discharged, blocks: int = 5, min_rows: int = 3, where: str = "") -> Estimate:
    """Q as the slope of a straight line (``np.polyfit``, degree 1) of the discharged mass against time.

    The one flow-rate fit of the package (plateau Q, the benchmarks' Q, the Q of rho_o).
    Its standard error is that of the mean of the slopes of ``blocks`` consecutive
    sub-windows, s / sqrt(n) with s their sample standard deviation and n the blocks of 3
    or more rows: M(t) is cumulative, so the residuals of one fit are correlated and its
    formal error would be too small.  The error is NaN with fewer than two such blocks.
    ``where`` (e.g. " for t = 0-1 s") goes into the note.
    """
    t, discharged = np.asarray(t, float), np.asarray(discharged, float)
    if len(t) < max(min_rows, 2):
        raise ValueError(f"only {len(t)} samples for a straight-line fit of M(t) (need {max(min_rows, 2)})")
    q = float(np.polyfit(t, discharged, 1)[0])
    parts = np.array_split(np.arange(len(t)), blocks)
    slopes = [np.polyfit(t[i], discharged[i], 1)[0] for i in parts if len(i) >= 3]
    se = float(np.std(slopes, ddof=1) / math.sqrt(len(slopes))) if len(slopes) > 1 else float("nan")
    return Estimate(q, se, f"linear fit of M(t){where}, error from {len(slopes)} blocks")


def plateau_flow_rate(t, mass, mass0: float, window=DEFAULT_WINDOW, blocks: int = 5) -> Estimate:
    """Q from ``flow_rate_fit`` over the rows whose discharged fraction 1 - M/M0 is within ``window``."""
    t, mass = np.asarray(t, float), np.asarray(mass, float)
    frac = 1.0 - mass / mass0
    lo, hi = window
    sel = (frac >= lo) & (frac <= hi)
    if sel.sum() < 2 * blocks:
        raise ValueError(f"only {int(sel.sum())} samples with discharged fraction in {window}: "
                         "the run is too short for a plateau fit")
    return flow_rate_fit(t[sel], mass0 - mass[sel], blocks, where=f" for discharged fraction {lo:g}-{hi:g}")


def time_window_flow_rate(t, discharged, window_s, blocks: int = 5) -> Estimate:
    """Q from ``flow_rate_fit`` over the rows with ``window_s[0] <= t <= window_s[1]`` (simulated time)."""
    t, discharged = np.asarray(t, float), np.asarray(discharged, float)
    sel = (t >= window_s[0]) & (t <= window_s[1])
    return flow_rate_fit(t[sel], discharged[sel], blocks, where=f" for t = {window_s[0]:g}-{window_s[1]:g} s")


@dataclass(frozen=True)
class OrificeDensity:
    """rho_o = Q_w / (v_o Ao) at the orifice: Q_w fitted over ``params.profile_window``."""

    flow_rate: float        # Q_w [kg/s]
    mean_velocity: float    # v_o, area average of the downward velocity over the orifice [m/s]
    density: float          # rho_o [kg/m^3]
    ratio: float            # rho_o / rho_b
    grain_mean_velocity: float = float("nan")   # v_o as the mean over the grains in the slab (the paper's example)
    ratio_grain_mean: float = float("nan")      # rho_o / rho_b with that v_o
    # the area mean of the density profile rho(r) = phi(r) rho_grain over the orifice, over rho_b: the
    # paper's "mean value for the packing fraction at the orifice" (about rho_b/3, its Appendix C), not
    # the effective rho_o that makes Q = rho_o v_o Ao
    mean_density_ratio: float = float("nan")

    def as_dict(self) -> dict:
        return {"orifice_flow_rate_kg_per_s": self.flow_rate, "orifice_mean_velocity_m_per_s": self.mean_velocity,
                "orifice_density_kg_per_m3": self.density, "orifice_density_ratio": self.ratio,
                "orifice_grain_mean_velocity_m_per_s": self.grain_mean_velocity,
                "orifice_density_ratio_grain_mean": self.ratio_grain_mean,
                "orifice_mean_density_ratio": self.mean_density_ratio}


#: how v_o is averaged over the orifice (``orifice_velocity``)
ORIFICE_MEANS = ("area", "grains")


def orifice_velocity(sum_v, count, area_bin, mean: str = "area") -> float:
    """v_o from per-ring sums of the grains' downward velocity and their counts (rings inside the orifice).

    ``area``: the area mean of the profile v_o(r) (the paper's Appendix C, "the mean value of v_o(r)"):
    sum(v(r) A_bin) / sum(A_bin), v(r) = sum_v / count per ring.  ``grains``: the mean over the grains in
    the slab, sum(sum_v) / sum(count) (the paper's worked example: v_o "averaged over a cylindrical region
    that fits exactly in the orifice and has a height of d", 0.1353 m/s at Do = 6 mm).  The grains are
    sparser at the rim, where they are slower, so the grain mean is the larger."""
    sum_v, count, area_bin = (np.asarray(x, float) for x in (sum_v, count, area_bin))
    if mean == "area":
        v = np.divide(sum_v, count, out=np.zeros_like(sum_v), where=count > 0)
        return float(np.sum(v * area_bin) / np.sum(area_bin))
    if mean == "grains":
        n = float(count.sum())
        return float(sum_v.sum() / n) if n > 0 else 0.0
    raise ValueError(f"mean = {mean!r}: allowed {', '.join(ORIFICE_MEANS)}")


def orifice_density(run: Run) -> OrificeDensity:
    """rho_o and rho_o/rho_b from the orifice profile and M(t) (Appendix C of the paper).

    Q_w: ``flow_rate_fit`` of the discharged mass over the rows whose discharged fraction
    of the initial mass is within ``params.profile_window`` (the window the profile was
    averaged over; 3 rows or more).  v_o = sum(v(r) A_bin) / Ao over the rings inside the
    orifice (r_high <= Do/2), A_bin = pi (r_high^2 - r_low^2); circle only.
    rho_o = Q_w / (v_o Ao).  Beside it the mean density, sum(phi(r) A_bin) rho_grain / Ao (over rho_b:
    ``mean_density_ratio``).  Raises ValueError (with the reason) where it cannot be computed.
    """
    p = run.params
    prof = run.orifice_profile
    if prof is None or len(prof) == 0:
        raise ValueError(f"{run.path}: no orifice profile (log_orifice_profile was off)")
    if p.orifice_shape != "circle":
        raise ValueError(f"{run.path}: the orifice profile is radial; no mean velocity for a {p.orifice_shape} orifice")
    ts = run.timeseries
    t, dm = ts["time_s"].to_numpy(), ts["discharged_mass_kg"].to_numpy()
    frac = dm / run.initial_mass
    lo, hi = p.profile_window
    sel = (frac >= lo) & ((frac <= hi) | p.feed)      # steady flow: every sample past lo (as the run)
    if sel.sum() < 3:
        raise ValueError(f"{run.path}: only {int(sel.sum())} samples in the profile window {p.profile_window}")
    q_w = flow_rate_fit(t[sel], dm[sel]).value
    r_low, r_high = prof["r_low_m"].to_numpy(), prof["r_high_m"].to_numpy()
    area_bin = math.pi * (r_high ** 2 - r_low ** 2)
    inside = r_high <= 0.5 * p.orifice_diameter + 1e-12
    v_mean = float(np.sum(prof["velocity_z_down_m_per_s"].to_numpy()[inside] * area_bin[inside]) / p.orifice_area)
    if not (q_w > 0 and v_mean > 0):
        raise ValueError(f"{run.path}: no flow at the orifice (Q_w = {q_w:.3g} kg/s, v_o = {v_mean:.3g} m/s)")
    rho_o = q_w / (v_mean * p.orifice_area)
    count = prof["grain_samples"].to_numpy()[inside]
    v_grains = orifice_velocity(prof["velocity_z_down_m_per_s"].to_numpy()[inside] * count, count,
                                area_bin[inside], "grains")
    ratio_grains = q_w / (v_grains * p.orifice_area) / run.bulk_density if v_grains > 0 else float("nan")
    phi_mean = float(np.sum(prof["packing_fraction"].to_numpy()[inside] * area_bin[inside]) / p.orifice_area)
    return OrificeDensity(q_w, v_mean, rho_o, rho_o / run.bulk_density, v_grains, ratio_grains,
                          phi_mean * p.grain_density / run.bulk_density)


def plateau_window(run: Run, window=DEFAULT_WINDOW) -> tuple[float, float]:
    """The discharged-fraction window of the plateau fit, shrunk to fit a run stopped early.

    (0.15, 0.75) for a run that discharged beyond 0.75; otherwise (0.25 f, 0.95 f) capped by
    those values, where f is the fraction the run discharged.
    """
    f = float(run.timeseries["discharged_mass_kg"].iloc[-1] / run.initial_mass)
    lo, hi = window
    return (min(lo, 0.25 * f), min(hi, 0.95 * f))


def steady_flow(run: Run) -> Estimate:
    """Q of a steady-flow run (``feed``): the steady mean of the exits per sample (measure.steady).

    The start-up transient is cut by MSER-5; the error is that of block means with blocks of
    at least 5 autocorrelation times.  Raises ValueError when fewer than 10 blocks fit.
    """
    ts = run.timeseries
    t, out = ts["time_s"].to_numpy(), ts["discharged_mass_kg"].to_numpy()
    half = t >= 0.5 * t[-1]
    if half.sum() > 10 and out[half][-1] == out[half][0]:
        raise ValueError(f"{run.path}: no grain left after t = {t[half][0]:.3f} s: the orifice clogged "
                         "(no steady flow rate)")
    est = steady_flow_rate(t, out)
    t0 = float(ts["time_s"].iloc[est.start])
    if not est.enough:
        raise ValueError(f"{run.path}: only {est.blocks} blocks of {est.block} samples (5 tau, tau = "
                         f"{est.tau:.1f} samples) after the transient (t > {t0:.3f} s): run longer for an error")
    return Estimate(est.mean, est.stderr, f"steady flow from t = {t0:.3f} s, {est.blocks} blocks of "
                                          f"{est.block} samples (tau = {est.tau:.1f} samples)")


def run_plateau(run: Run, window=None) -> Estimate:
    """Q of a run: the plateau of a free discharge, the steady mean of a steady-flow run."""
    if run.params.feed:
        return steady_flow(run)
    ts = run.timeseries
    window = plateau_window(run) if window is None else window
    return plateau_flow_rate(ts["time_s"], ts["mass_inside_kg"], run.initial_mass, window)


def measured_flow_rate(run: Run, window_s: float = DEFAULT_WINDOW_S):
    """(M, Q) with Q = -dM/dt smoothed over ``window_s``."""
    ts = run.timeseries
    q = -smoothed_derivative(ts["time_s"], ts["mass_inside_kg"], window_s)
    return ts["mass_inside_kg"].to_numpy(), q


# ------------------------------------------------------------------------------ Beverloo
def fit_k(orifice, q, q_err, bulk_density, grain_diameter: float, C: float = theory.PAPER.C,
          gravity: float = 9.81) -> Estimate:
    """k in Q = C rho_b sqrt(g) (Do - k d)^{5/2} with C fixed (weighted least squares; ``q_err``: the rows'
    errors, or their covariance where rows share a packing, ``errors.covariance``)."""
    orifice, q = np.asarray(orifice, float), np.asarray(q, float)
    rho = np.broadcast_to(np.asarray(bulk_density, float), orifice.shape)
    sigma = _weights(q_err)
    if len(orifice) < 1:
        raise ValueError("need at least one run to fit k")

    def model(i, k):
        i = np.asarray(i, int)
        return theory.beverloo_array(orifice[i], grain_diameter, rho[i], C, k, gravity)
    idx = np.arange(len(orifice))
    popt, pcov = curve_fit(model, idx, q, p0=[1.5], sigma=sigma, absolute_sigma=sigma is not None)
    se = float(np.sqrt(pcov[0, 0])) if np.isfinite(pcov[0, 0]) else float("nan")
    return Estimate(float(popt[0]), se, f"C = {C:.5f} fixed, {len(orifice)} runs",
                    details=_goodness(q - model(idx, *popt), sigma, 1))


def _goodness(residual, sigma, params: int) -> dict:
    """chi^2, degrees of freedom and each point's residual in its errors, of a weighted fit (none unweighted).
    The errors quoted are the fit's with the points' errors as given (absolute), not scaled by chi^2/dof.
    ``sigma``: the points' errors, or their covariance (2-D: chi^2 = r' C^-1 r, residuals in sqrt(C_ii))."""
    if sigma is None:
        return {}
    r, sigma = np.asarray(residual, float), np.asarray(sigma, float)
    if sigma.ndim == 2:
        z = r / np.sqrt(np.diag(sigma))
        chi2 = float(r @ np.linalg.solve(sigma, r))
    else:
        z = r / sigma
        chi2 = float(z @ z)
    return {"chi2": chi2, "dof": int(len(z) - params), "residuals_in_errors": [float(x) for x in z]}


def _weights(q_err):
    """The errors (1-D) or covariance (2-D) of a Beverloo fit; None (unweighted) where an error is not positive."""
    if q_err is None:
        return None
    sigma = np.asarray(q_err, float)
    diag = np.diag(sigma) if sigma.ndim == 2 else sigma
    if np.any(~np.isfinite(sigma)) or np.any(diag <= 0):
        return None
    return sigma


def fit_C_k(orifice, q, q_err, bulk_density, grain_diameter: float, gravity: float = 9.81):
    """C and k both free; needs three or more orifices."""
    orifice, q = np.asarray(orifice, float), np.asarray(q, float)
    if len(np.unique(orifice)) < 3:
        raise ValueError(f"need runs at 3 or more orifice sizes to fit C and k, got {len(np.unique(orifice))}")
    rho = np.broadcast_to(np.asarray(bulk_density, float), orifice.shape)
    sigma = _weights(q_err)

    def model(i, C, k):
        i = np.asarray(i, int)
        return theory.beverloo_array(orifice[i], grain_diameter, rho[i], C, k, gravity)
    popt, pcov = curve_fit(model, np.arange(len(q)), q, p0=[0.58, 1.4], sigma=sigma,
                           absolute_sigma=sigma is not None)
    err = np.sqrt(np.diag(pcov))
    good = _goodness(q - model(np.arange(len(q)), *popt), sigma, 2)
    return (Estimate(float(popt[0]), float(err[0]), "C free", details=good),
            Estimate(float(popt[1]), float(err[1]), "k free", details=good))


# ------------------------------------------------------------------------------ pressures
#: which measured column stands for which of Walters' pressures in the tan(delta) fits
#: (like with like): the base value eq-szzo is the cross-section mean of the base force,
#: base force / As; the column average eq-walters2 is the wall's lateral force over its area.
TAN_DELTA_COLUMNS = {"wall": "wall_sigma_rr_mean_Pa", "base": "base_force_per_silo_area_Pa"}
PRESSURE_NAMES = {"wall": "<s_rr> (wall_sigma_rr_mean_Pa)", "base": "base sigma_zz (base_force_per_silo_area_Pa)"}


def pressure_samples(run: Run, window=(0.02, 0.98), min_height_d: float = 2.0):
    """(M, <s_rr>, base force / As) during the discharge, rows with column height > min_height_d d.

    The third array is ``base_force_per_silo_area_Pa``: the cross-section mean that Walters'
    base value (eq-szzo) stands for, so the tan(delta) fits compare like with like.
    """
    ts = run.timeseries
    if not run.has(PRESSURE_COLUMNS):
        raise ValueError(f"{run.path}: run has no pressure columns (log_pressure was off)")
    frac = 1.0 - ts["mass_inside_kg"] / run.initial_mass
    d = run.params.grain_diameter
    sel = (frac >= window[0]) & (frac <= window[1]) & (ts["column_height_m"] > min_height_d * d)
    return (ts.loc[sel, "mass_inside_kg"].to_numpy(), ts.loc[sel, TAN_DELTA_COLUMNS["wall"]].to_numpy(),
            ts.loc[sel, TAN_DELTA_COLUMNS["base"]].to_numpy())


def fit_tan_delta(runs, mu_wall: float | None = None, bounds=(0.03, 1.5), pressures=("wall", "base")) -> Estimate:
    """tan(delta) fitting Walters to the measured pressures, tan(phi) by Jenike's rule [ec-jenike].

    ``pressures``: ``("wall", "base")`` (the joint fit, as the paper's), ``("wall",)`` (<s_rr>(M)
    alone against eq-walters2) or ``("base",)`` (base force / As against eq-szzo alone).
    Residuals are relative to each pressure's mean, so both pressures weigh alike.  The estimate
    carries ``bounds``: where the optimum sits at one (``Estimate.at_bound``, ``BOUND_TOLERANCE``), it
    is no fit (``is_fit`` False: Walters cannot fit these pressures).
    """
    runs = list(runs)
    pressures = tuple(pressures)
    if not pressures or not set(pressures) <= set(TAN_DELTA_COLUMNS):
        raise ValueError(f"pressures = {pressures!r}: choose among {tuple(TAN_DELTA_COLUMNS)}")
    data = []
    for r in runs:
        m, srr, szz = pressure_samples(r)
        if len(m) < 2:
            raise ValueError(f"{r.path}: fewer than 2 pressure samples")
        mw = r.params.friction_wall if mu_wall is None else mu_wall
        data.append((r.silo(), mw, m, srr, szz))

    def resid(td):
        out = []
        for silo, mw, m, srr, szz in data:
            tphi = theory.jenike_tan_phi(mw, td)
            B = theory.walters_B(td, tphi)
            z = silo.column_height(m)
            if "wall" in pressures:
                out.append((theory.mean_sigma_rr(z, silo, B, tphi) - srr) / np.mean(np.abs(srr)))
            if "base" in pressures:
                out.append((theory.base_pressure(z, silo, B) - szz) / np.mean(np.abs(szz)))
        return np.concatenate(out)

    res = minimize_scalar(lambda td: float(np.sum(resid(td) ** 2)), bounds=bounds, method="bounded")
    td = float(res.x)
    # standard error from the curvature of the sum of squares (Gauss-Newton)
    h = 1e-4 * td
    jac = (resid(td + h) - resid(td - h)) / (2 * h)
    r = resid(td)
    dof = max(1, len(r) - 1)
    s2 = float(np.sum(r ** 2) / dof)
    se = math.sqrt(s2 / float(jac @ jac)) if jac @ jac > 0 else float("nan")
    side = bound_side(td, bounds)
    which = " and ".join(PRESSURE_NAMES[p] for p in pressures)
    return Estimate(td, se, f"{len(runs)} run(s), fitted to {which}, tan(phi) by Jenike's rule, relative residuals"
                    + (f"; at the {side} bound of {tuple(bounds)}: no fit, Walters cannot fit these pressures"
                       if side else ""), bounds=tuple(bounds))


# ------------------------------------------------------------------------------ steadiness of the flow
#: series refusal criteria (``flow_steadiness``, used by ``analysis.report.report``): the plateau window
#: is cut into the largest number of equal consecutive blocks of at least BLOCK_S seconds.
BLOCK_S = 0.05
MAX_BLOCK_CV = 0.4             # intermittent: coefficient of variation of the block flow rates above this
MIN_BLOCK_OVER_MEDIAN = 0.25   # intermittent: a block flowing at less than this times the median block
MIN_BLOCKS = 4                 # too short: fewer blocks of BLOCK_S in the plateau window
MAX_RELATIVE_SE = 0.10         # too short: the plateau Q's standard error above this fraction of Q


@dataclass
class Steadiness:
    """The block flow rates of a window and the reasons, if any, to keep the run out of a series fit."""

    block_s: float                # duration of one block [s] (>= BLOCK_S)
    flow_rates: np.ndarray        # Q of each block [kg/s] (slope of M(t) in the block)
    cv: float                     # sample std / mean of the block flow rates (NaN with < 2 blocks)
    min_over_median: float        # smallest block Q / median block Q
    intermittent: list            # reasons (text) the flow is intermittent
    too_short: list               # reasons (text) the window is too short

    def as_dict(self) -> dict:
        return {"block_s": self.block_s, "blocks": int(len(self.flow_rates)), "cv": self.cv,
                "min_over_median": self.min_over_median, "intermittent": self.intermittent,
                "too_short": self.too_short}


def block_flow_rates(t, discharged, block_s: float = BLOCK_S):
    """(block duration, Q per block): the window [t0, t_end] in n = floor(T / block_s) equal blocks.

    Each block's Q is the slope of a straight line through its samples (3 or more; the end
    points' difference quotient with 2).  No blocks when the window is shorter than block_s.
    """
    t, discharged = np.asarray(t, float), np.asarray(discharged, float)
    if len(t) < 2:
        return block_s, np.array([])
    span = float(t[-1] - t[0])
    n = int(math.floor(span / block_s + 1e-9))
    if n < 1:
        return block_s, np.array([])
    width = span / n
    edges = t[0] + width * np.arange(n + 1)
    edges[-1] = t[-1]
    q = []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (t >= a - 1e-12) & (t <= b + 1e-12)
        ti, mi = t[sel], discharged[sel]
        if len(ti) >= 3:
            q.append(float(np.polyfit(ti, mi, 1)[0]))
        elif len(ti) == 2:
            q.append(float((mi[1] - mi[0]) / (ti[1] - ti[0])))
        else:
            q.append(float("nan"))
    return width, np.array(q)


def flow_steadiness(t, discharged, q: Estimate | None = None, block_s: float = BLOCK_S,
                    max_cv: float = MAX_BLOCK_CV, min_over_median: float = MIN_BLOCK_OVER_MEDIAN,
                    min_blocks: int = MIN_BLOCKS, max_relative_se: float = MAX_RELATIVE_SE) -> Steadiness:
    """Is the flow over this window steady and long enough for a series fit?

    Intermittent when the coefficient of variation (sample std / mean) of the block flow
    rates exceeds ``max_cv`` or a block flows at less than ``min_over_median`` times the
    median block; too short when the window holds fewer than ``min_blocks`` blocks of
    ``block_s`` or when ``q`` (the plateau fit) has a relative standard error above
    ``max_relative_se`` (or none).
    """
    width, qb = block_flow_rates(t, discharged, block_s)
    ok = qb[np.isfinite(qb)]
    cv = float(np.std(ok, ddof=1) / np.mean(ok)) if len(ok) >= 2 and np.mean(ok) > 0 else float("nan")
    med = float(np.median(ok)) if len(ok) else float("nan")
    ratio = float(np.min(ok) / med) if len(ok) and med > 0 else float("nan")
    intermittent, short = [], []
    if len(ok) >= 2 and not (math.isfinite(cv) and cv <= max_cv):
        intermittent.append(f"flow intermittent: the block flow rates ({len(ok)} blocks of {width:.3g} s) vary "
                            f"with a coefficient of variation of {cv:.2f} (limit {max_cv:g})")
    if len(ok) >= 2 and not (math.isfinite(ratio) and ratio >= min_over_median):
        k = int(np.argmin(ok)) if math.isfinite(ratio) else 0
        intermittent.append(f"flow intermittent: block {k + 1} of {len(ok)} flowed at {ratio:.2f} x the median "
                            f"block flow rate (limit {min_over_median:g})")
    if len(ok) < min_blocks:
        span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
        short.append(f"steady window too short: {span:.3g} s holds {len(ok)} blocks of {block_s:g} s "
                     f"(need {min_blocks})")
    if q is not None:
        rel = abs(q.stderr / q.value) if q.value and math.isfinite(q.stderr) else float("nan")
        if not (math.isfinite(rel) and rel <= max_relative_se):
            short.append(f"steady window too short: the relative standard error of Q is "
                         + (f"{100 * rel:.1f} %" if math.isfinite(rel) else "undefined")
                         + f" (limit {100 * max_relative_se:g} %)")
    return Steadiness(width, qb, cv, ratio, intermittent, short)


def run_steadiness(run: Run, window=None, q: Estimate | None = None) -> Steadiness:
    """``flow_steadiness`` of a run over its plateau window (``plateau_window`` when not given)."""
    ts = run.timeseries
    if run.params.feed:            # steady flow: the exits after the start-up transient
        t, out = ts["time_s"].to_numpy(), ts["discharged_mass_kg"].to_numpy()
        start = steady_flow_rate(t, out).start
        return flow_steadiness(t[start:], out[start:], q)
    window = plateau_window(run) if window is None else window
    frac = 1.0 - ts["mass_inside_kg"].to_numpy() / run.initial_mass
    sel = (frac >= window[0]) & (frac <= window[1])
    return flow_steadiness(ts["time_s"].to_numpy()[sel], (run.initial_mass - ts["mass_inside_kg"]).to_numpy()[sel], q)


# ------------------------------------------------------------------------------ dissipation
def dissipation_samples(run: Run, window=DEFAULT_WINDOW, window_s: float = DEFAULT_WINDOW_S):
    """(M, W_d'/Q) from the run's energy budget within the discharged-fraction window."""
    pw = powers(run, window_s)
    frac = 1.0 - pw["mass_inside_kg"] / run.initial_mass
    sel = (frac >= window[0]) & (frac <= window[1]) & (pw["flow_rate_kg_per_s"] > 0)
    return (pw.loc[sel, "mass_inside_kg"].to_numpy(),
            (pw.loc[sel, "dissipated_power_W"] / pw.loc[sel, "flow_rate_kg_per_s"]).to_numpy())


#: the bounds of the dissipation fit's mu(I) and alpha (``fit_dissipation``)
DISSIPATION_BOUNDS = {"mu_I": (1e-4, 2.0), "alpha": (0.0, 50.0)}


def fit_dissipation(runs, params: theory.ModelParams = theory.ModelParams(), window=DEFAULT_WINDOW):
    """mu(I) and alpha of [wd] fitted to the measured W_d'/Q (Walters pressures, paper's tan delta).

    Both estimates carry their ``DISSIPATION_BOUNDS``; where one sits at a bound neither is a fit
    (the other was fitted with it held there: ``Estimate.held``)."""
    data = []
    for r in runs:
        m, wq = dissipation_samples(r, window)
        if len(m) < 3:          # least squares would return its starting point: the paper's values
            raise ValueError(f"{r.path}: {len(m)} dissipation samples in the window {window} of discharged "
                             "fractions (need 3)")
        data.append((r.silo(), m, wq, r.params.friction_wall))

    def resid(x):
        mu, al = x
        out = []
        for silo, m, wq, mw in data:
            p = params.replace(mu_I=mu, alpha=al, mu_wall=mw)
            out.append((theory.dissipated_power_per_flow(m, silo, p) - wq) / np.mean(np.abs(wq)))
        return np.concatenate(out)
    bm, ba = DISSIPATION_BOUNDS["mu_I"], DISSIPATION_BOUNDS["alpha"]
    x0 = [min(max(params.mu_I, bm[0]), bm[1]), min(max(params.alpha, ba[0]), ba[1])]     # the model's, inside the bounds
    sol = least_squares(resid, x0=x0, bounds=([bm[0], ba[0]], [bm[1], ba[1]]))
    J = sol.jac
    dof = max(1, len(sol.fun) - 2)
    try:
        cov = np.linalg.inv(J.T @ J) * float(sol.fun @ sol.fun) / dof
        err = np.sqrt(np.diag(cov))
    except np.linalg.LinAlgError:
        err = np.array([np.nan, np.nan])
    mu_side, al_side = bound_side(sol.x[0], bm), bound_side(sol.x[1], ba)
    return (Estimate(float(sol.x[0]), float(err[0]), "mu(I) from W_d/Q", bounds=bm,
                     held=("alpha",) if al_side else ()),
            Estimate(float(sol.x[1]), float(err[1]), "alpha from W_d/Q", bounds=ba,
                     held=("mu_I",) if mu_side else ()))


# ------------------------------------------------------------------------------ mu(I) from Q(M)
def fit_mu_I(run: Run, rule: str, params: theory.ModelParams = theory.ModelParams(), window=DEFAULT_WINDOW,
             bounds=(0.01, 0.6)):
    """mu(I) that makes the ODE's Q(M) match the run's Q(M), under one low-friction rule.

    Returns (Estimate, rms relative residual of Q(M)).  The error is from the curvature.  The estimate
    carries the bounds searched (``hi`` capped at 0.999 tan(delta) under a rule that sets tan(phi) = mu(I)):
    at one of them it is no fit (``Estimate.is_fit``).
    """
    if run.params.feed:
        raise ValueError(f"{run.path}: a steady-flow run has one Q, not a Q(M) to fit: use fit_mu_I_steady")
    m, q = measured_flow_rate(run)
    frac = 1.0 - m / run.initial_mass
    sel = (frac >= window[0]) & (frac <= window[1])
    m, q = m[sel], q[sel]
    silo = run.silo()
    base = params.replace(mu_wall=run.params.friction_wall)

    def resid(mu):
        p = theory.apply_low_friction_rule(base, mu, rule)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return (theory.flow_rate(m, silo, p, warn=False) - q) / np.mean(q)
    lo, hi = bounds
    if rule != "fixed":     # tan(phi) = mu(I) may not exceed tan(delta) [eq-B]
        hi = min(hi, 0.999 * params.tan_delta)
    res = minimize_scalar(lambda mu: float(np.sum(resid(mu) ** 2)), bounds=(lo, hi), method="bounded")
    mu = float(res.x)
    r = resid(mu)
    h = 1e-4 * mu
    jac = (resid(mu + h) - resid(mu - h)) / (2 * h)
    s2 = float(r @ r) / max(1, len(r) - 1)
    se = math.sqrt(s2 / float(jac @ jac)) if jac @ jac > 0 else float("nan")
    return Estimate(mu, se, f"rule {rule}", bounds=(lo, hi)), float(np.sqrt(np.mean(r ** 2)))


#: a row whose Q lies within this many standard errors beyond the Q a rule can reach gets that bound as its
#: mu(I), marked as no fit (``at_bound``, ``is_fit``); further out the rule is refused for the row
FIT_BOUND_SIGMAS = 2.0


def fit_mu_I_steady(run: Run, rule: str, steady_summary: dict, params: theory.ModelParams = theory.ModelParams(),
                    bounds=(0.005, 0.6), rho_ratio: float | None = None) -> dict:
    """mu(I) that makes the ODE's Q at a steady run's mass equal its steady Q, under one low-friction rule.

    A steady run (constant head) gives one Q, so every rule that reaches it fits it exactly.  The
    model's W_d/Q with Walters' pressures does not tell the rules apart either: substituted in [wd] they
    give W_d/Q = g z - Q^2 / (2 rho_o^2 Ao^2) whatever mu(I), alpha, tan(phi) and B (the ODE is the energy
    balance), see ``steady_energy_budget``.  What a rule does fix is tan(phi) (and B, alpha): its tan(phi)
    is held against the wall's measured friction (``steady_wall_friction``), its Walters <sigma_rr>
    against the measured one, and [wd] with the run's measured pressures at the fitted mu(I) and the
    rule's alpha against the measured W_d/Q.  ``steady_summary``: ``analysis.measures.steady.summary`` of the run.
    ``rho_ratio``: rho_o/rho_b in the ODE's prefactor (default the model's 0.5, which gives C = pi sqrt2/8).
    mu(I)'s error is Q's through dQ/dmu(I).  A Q up to FIT_BOUND_SIGMAS errors beyond what the rule
    reaches within ``bounds`` (under a rule that sets tan(phi) = mu(I), below 0.999 tan(delta)) gets the
    bound as its mu(I); further out, ValueError names the ODE's range.  ``at_bound`` ("lower", "upper" or
    None, ``bound_side``: a root within BOUND_TOLERANCE of a bound too) and ``is_fit`` say whether the
    mu(I) is a fit; ``bounds`` are the bounds searched.

    Returns {mu_I, mu_I_stderr, at_bound, is_fit, bounds, tan_phi, B, alpha, bracket_a and bracket_b (the ODE's bracket,
    ``theory.bracket_coefficients``), head_slope (d ln Q / d ln M at the row's mass), sigma_rr_ratio (measured over the rule's
    Walters), wd_measured_pressures_J_per_kg, wd_ratio_measured_pressures (measured W_d/Q over it) and
    its stderr}; the last ones None where the run logged no pressures or no energy.
    """
    from scipy.optimize import brentq
    silo = run.silo()
    mass = float(steady_summary["mass_inside_kg"]["value"])
    z = float(silo.column_height(mass))
    q, q_err = (float(steady_summary["Q_kg_per_s"][k]) for k in ("value", "stderr"))
    base = params.replace(mu_wall=run.params.friction_wall)
    if rho_ratio is not None:
        base = base.replace(rho_ratio=float(rho_ratio))
    lo, hi = bounds
    if rule != "fixed":     # tan(phi) = mu(I) may not exceed tan(delta) [eq-B]
        hi = min(hi, 0.999 * params.tan_delta)

    def rule_params(mu):
        return theory.apply_low_friction_rule(base, mu, rule)

    def model_q(mu):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return float(theory.flow_rate(np.array([mass]), silo, rule_params(mu), warn=False)[0])
    q_lo, q_hi = model_q(lo), model_q(hi)
    q_min, q_max = min(q_lo, q_hi), max(q_lo, q_hi)
    if q_min <= q <= q_max:
        mu = float(brentq(lambda x: model_q(x) - q, lo, hi, xtol=1e-9))
    elif q_err > 0 and min(abs(q - q_min), abs(q - q_max)) <= FIT_BOUND_SIGMAS * q_err:
        mu = (lo if q_lo == q_min else hi) if q < q_min else (lo if q_lo == q_max else hi)
    else:
        raise ValueError(f"{run.path}: rule {rule}: the ODE gives Q = {1e3 * q_min:.3f}-{1e3 * q_max:.3f} g/s for "
                         f"mu(I) = {lo:g}-{hi:.3g} at M = {1e3 * mass:.2f} g; the run's steady Q is "
                         f"{1e3 * q:.3f} +- {1e3 * q_err:.3f} g/s")
    h = 1e-4 * mu
    a_, b_ = max(lo, mu - h), min(hi, mu + h)
    dq = (model_q(b_) - model_q(a_)) / (b_ - a_)
    mu_err = abs(q_err / dq) if dq else float("nan")
    p = rule_params(mu)
    a, b = theory.bracket_coefficients(silo, p)
    at_bound = bound_side(mu, (lo, hi))
    out = {"mu_I": mu, "mu_I_stderr": mu_err, "at_bound": at_bound, "is_fit": at_bound is None,
           "bounds": [float(lo), float(hi)], "tan_phi": p.tan_phi_value, "B": p.B_value,
           "alpha": p.alpha, "bracket_a": a, "bracket_b": b, "head_slope": _head_slope(mass, silo, p),
           "sigma_rr_ratio": None, "wd_measured_pressures_J_per_kg": None,
           "wd_ratio_measured_pressures": None, "wd_ratio_measured_pressures_stderr": None}
    press = steady_summary.get("pressures") or {}
    srr, szz = press.get("wall_sigma_rr_mean_Pa"), press.get("bottom_sigma_zz_grains_Pa")
    if srr:
        out["sigma_rr_ratio"] = float(srr["value"]) / float(theory.mean_sigma_rr(z, silo, p.B_value, p.tan_phi_value))
    wd = steady_summary.get("dissipation_per_mass_J_per_kg")
    if srr and szz and wd:
        def wd_of(mu_):
            return float(theory.dissipated_power_per_flow(np.array([mass]), silo, rule_params(mu_),
                                                          sigma_rr_mean=np.array([srr["value"]]),
                                                          sigma_zz_base=np.array([szz["value"]]))[0])
        model = wd_of(mu)
        model_err = abs((wd_of(b_) - wd_of(a_)) / (b_ - a_) * mu_err)     # mu(I)'s error carried into [wd]
        ratio = float(wd["value"]) / model
        out.update(wd_measured_pressures_J_per_kg=model, wd_ratio_measured_pressures=ratio,
                   wd_ratio_measured_pressures_stderr=ratio * math.hypot(float(wd["stderr"]) / float(wd["value"]),
                                                                         model_err / model))
    return out


def _head_slope(mass: float, silo: theory.Silo, params: theory.ModelParams, eps: float = 1e-3) -> float:
    """d ln Q / d ln M of the ODE (Walters closure) at ``mass``: about 0 on a plateau (a = 0), 1/2 where Q grows
    as the root of the head (a > 0, tall columns), below 0 where it falls with the head (a < 0 past F's peak)."""
    q = theory.flow_rate(np.array([mass * (1 - eps), mass * (1 + eps)]), silo, params, warn=False)
    return float(np.log(q[1] / q[0]) / np.log((1 + eps) / (1 - eps))) if np.all(q > 0) else float("nan")


def steady_energy_budget(run: Run, steady_summary: dict, rho_ratio: float = 0.5, k: float = theory.K_PAPER) -> float:
    """The model's W_d/Q at a steady run's Q and head [J/kg]: g z - Q^2 / (2 rho_o^2 Ao^2), Ao of Do - k d.

    This is [wd] with Walters' pressures at whatever mu(I) makes the ODE give that Q (every rule, every
    alpha): the ODE is the energy balance W_d = W_g - W_out.  Measured W_d/Q over it checks that budget
    (with the model's rho_o/rho_b = 0.5 or the run's measured one), not a closure."""
    t = model_budget_terms(run, steady_summary, rho_ratio, k)
    return t["model_gravity"] - t["model_kinetic_out"]


def model_budget_terms(run: Run, steady_summary: dict, rho_ratio: float = 0.5, k: float = theory.K_PAPER) -> dict:
    """The model's budget terms at a steady row's mass and Q [J/kg]: ``model_gravity`` g H (H the column
    height of the mass inside), ``model_kinetic_out`` v^2/2 with v = Q / (rho_o rho_b Ao), Ao of Do - k d."""
    silo = run.silo()
    head = float(silo.column_height(float(steady_summary["mass_inside_kg"]["value"])))
    v = float(steady_summary["Q_kg_per_s"]["value"]) / (rho_ratio * silo.bulk_density * silo.orifice_area(k))
    return {"head_m": head, "model_gravity": silo.gravity * head, "model_kinetic_out": 0.5 * v * v}


def steady_wall_friction(run: Run, steady_summary: dict) -> Estimate:
    """The wall's mobilised friction over a steady window: tan(phi) = F_wall,z / (<sigma_rr> pi Ds z), the
    vertical force the wall takes over the radial force on the wetted wall (the column height z of each
    sample), the steady mean of its samples after their own transient, with their error (``analysis.measures.steady._estimate``).  Walters'
    tan(phi) is this ratio: his column's wall shear is tan(phi) sigma_rr.  ``.drift`` (``analysis.measures.steady.drift``)
    says whether it is still moving over the window (then it is no steady value)."""
    from analysis.measures.steady import _estimate
    ts = run.timeseries
    for col in ("wall_force_z_N", "wall_sigma_rr_mean_Pa", "column_height_m"):
        if col not in ts.columns:
            raise ValueError(f"{run.path}: no {col} (log_pressure was off)")
    after = ts["time_s"].to_numpy() >= float(steady_summary["steady_from_s"]) - 1e-12
    area = math.pi * run.params.silo_diameter * ts["column_height_m"].to_numpy()[after]
    srr = ts["wall_sigma_rr_mean_Pa"].to_numpy()[after]
    if np.any(srr * area <= 0):
        raise ValueError(f"{run.path}: a sample without radial wall stress in the steady window")
    ratio = ts["wall_force_z_N"].to_numpy()[after] / (srr * area)
    e = _estimate(ratio)
    d = e["drift"]
    note = (f"; drifting: {d['first_third']:.3g} in the first third of the window, {d['last_third']:.3g} in the "
            f"last ({d['z']:+.1f} errors)" if d["drifting"] else "")
    t0 = ts["time_s"].to_numpy()[after][e["start_sample"]]
    out = Estimate(float(e["value"]), float(e["stderr"]),
                   f"wall F_z / (<s_rr> pi Ds z) from t = {t0:.3f} s, {e['error_from']}{note}")
    out.drift = d
    return out


# ------------------------------------------------------------------------------ steady-flow errors
def _steady_blocks(run: Run):
    """(Q estimate, sample index of each block's rows) of a steady run: the blocks of its Q error."""
    ts = run.timeseries
    est = steady_flow_rate(ts["time_s"].to_numpy(), ts["discharged_mass_kg"].to_numpy())
    return est, [np.asarray(r) for r in est.block_indices(len(ts) - 1)]      # over the increments


#: blocks with orifice samples needed for the block error of a steady rho_o/rho_b
MIN_RING_BLOCKS = 6
#: where fewer of Q's blocks hold orifice samples (a profile window that opens late), the error comes from
#: MIN_RING_BLOCKS shorter blocks of the ring window, at least this long [s] and 5 tau of the ratio's residual
#: q_i - R rho_b Ao v_o,i (per sample).  Measured on the Ds = 30 mm rows (Do = 9, 10 mm, their ring windows cut
#: at 0.392 s as Do = 8 mm's opened): 13-sample (32.5 ms) blocks gave 1.8x and 0.85x the error of Q's 21-sample
#: ones over the same samples; the residual's tau was 1 sample on all three (v_o's own, 2-7, is slower but small).
MIN_SHORT_RING_BLOCK_S = 0.025


def _short_ring_blocks(t, first: float, est, tau_residual: float) -> list:
    """MIN_RING_BLOCKS blocks of increments, as long as fit, over the steady window's increments from the one
    that ends on the first ring sample (``first``); the oldest remainder is left out."""
    dt = float(np.median(np.diff(t)))
    idx = np.arange(est.start, len(t) - 1)
    idx = idx[t[idx + 1] >= first - 0.25 * dt]
    length = len(idx) // MIN_RING_BLOCKS
    need = max(int(math.ceil(MIN_SHORT_RING_BLOCK_S / dt * (1 - 1e-3))), int(math.ceil(BLOCK_TAUS * est.tau)),
               int(math.ceil(BLOCK_TAUS * tau_residual)))
    if length < need:
        raise ValueError(f"only {len(idx)} samples of the steady window hold orifice samples (from t = {first:.3f} s): "
                         f"{MIN_RING_BLOCKS} blocks of at least {need} samples ({MIN_SHORT_RING_BLOCK_S * 1e3:g} ms, "
                         f"{BLOCK_TAUS:g} tau of the exits and {BLOCK_TAUS:g} tau = {tau_residual:.1f} samples of "
                         f"rho_o's residual) need {MIN_RING_BLOCKS * need}: no block error for rho_o/rho_b")
    skip = len(idx) - MIN_RING_BLOCKS * length
    return [idx[skip + k * length: skip + (k + 1) * length] for k in range(MIN_RING_BLOCKS)]


def steady_orifice_density(run: Run, mean: str = "area") -> Estimate:
    """rho_o/rho_b over the steady window, with the standard error of its block values.

    Each block (the blocks of Q's error, ``measure.steady``) gives Q_b from its exits and
    v_o,b from the ring sums of the orifice profile sampled in it (``snapshots.npz``
    ``orifice_ring_*``), averaged as ``mean`` says (``orifice_velocity``: the area mean of v_o(r),
    or the mean over the grains in the slab); rho_o,b = Q_b / (v_o,b Ao).  The value is that of
    the blocks used, all their rings summed (from the t the note gives: the partial block before them
    is left out), the error sd(block values) / sqrt(blocks).  Where fewer than MIN_RING_BLOCKS of Q's
    blocks hold rings (a profile window that opened late), the blocks are MIN_RING_BLOCKS shorter ones
    over the part that does (``details["short"]``; see MIN_SHORT_RING_BLOCK_S; with 6 blocks the error is
    itself good to about +-30 %).  Circle only.
    """
    if mean not in ORIFICE_MEANS:
        raise ValueError(f"mean = {mean!r}: allowed {', '.join(ORIFICE_MEANS)}")
    p = run.params
    snaps = run.snapshots or {}
    if "orifice_ring_sum_v" not in snaps:
        raise ValueError(f"{run.path}: no per-sample orifice rings in snapshots.npz (load with snapshots=True; "
                         "runs before they were recorded have none)")
    if p.orifice_shape != "circle":
        raise ValueError(f"{run.path}: the orifice profile is radial; no mean velocity for a {p.orifice_shape} orifice")
    est, blocks = _steady_blocks(run)
    if not est.enough:
        raise ValueError(f"{run.path}: only {est.blocks} blocks after the transient: run longer for an error")
    ts = run.timeseries
    t, out = ts["time_s"].to_numpy(), ts["discharged_mass_kg"].to_numpy()
    ring_t = np.asarray(snaps["orifice_ring_times"], float)
    sum_v, count = np.asarray(snaps["orifice_ring_sum_v"], float), np.asarray(snaps["orifice_ring_count"], float)
    e = np.asarray(snaps["orifice_ring_edges"], float)
    area_bin = math.pi * (e[1:] ** 2 - e[:-1] ** 2)
    inside = e[1:] <= 0.5 * p.orifice_diameter + 1e-12
    tol = 0.25 * p.sample_interval

    def ratio(rows) -> float:
        t0, t1 = t[rows[0]], t[rows[-1] + 1]          # increment i runs from sample i to i + 1
        sel = (ring_t > t0 + tol) & (ring_t <= t1 + tol)
        if not sel.any():
            return float("nan")
        sv, c = sum_v[sel].sum(axis=0), count[sel].sum(axis=0)
        v_o = orifice_velocity(sv[inside], c[inside], area_bin[inside], mean)
        q = (out[rows[-1] + 1] - out[rows[0]]) / (t1 - t0)
        return q / (v_o * p.orifice_area) / run.bulk_density if v_o > 0 else float("nan")
    # the rings are sampled inside the run's profile_window only: blocks before its first ring sample
    # (a window that opens after a discharged fraction) are left out, blocks inside must all have some
    first = ring_t.min() if len(ring_t) else float("inf")
    blocks = [rows for rows in blocks if t[rows[0]] >= first - tol - p.sample_interval]
    short = len(blocks) < MIN_RING_BLOCKS
    if short:
        if not len(ring_t):
            raise ValueError(f"{run.path}: no orifice ring samples in the steady window: no block error for rho_o/rho_b")
        try:
            blocks = _short_ring_blocks(t, first, est, _ratio_residual_tau(t, out, ring_t, sum_v, count, area_bin,
                                                                         inside, mean, p, run.bulk_density))
        except ValueError as exc:
            raise ValueError(f"{run.path}: only {len(blocks)} of Q's blocks hold orifice samples (need "
                             f"{MIN_RING_BLOCKS}), and {exc}") from None
    vals = np.array([ratio(rows) for rows in blocks])
    if not np.all(np.isfinite(vals)):
        raise ValueError(f"{run.path}: a block without orifice samples or flow: no block error for rho_o/rho_b")
    whole = ratio(np.concatenate(blocks))
    n = len(blocks[0])
    block_s = float(t[blocks[0][-1] + 1] - t[blocks[0][0]])
    kind = (f"short blocks of {1e3 * block_s:.1f} ms (Q's: {est.block} samples)" if short
            else f"blocks of {est.block} samples")
    return Estimate(whole, float(vals.std(ddof=1) / math.sqrt(len(vals))),
                    f"rho_o/rho_b over {len(vals)} {kind} from t = {t[blocks[0][0]]:.3f} s",
                    details={"short": short, "count": len(vals), "samples": n, "block_s": block_s,
                     "q_block_samples": est.block, "from_s": float(t[blocks[0][0]])})


def _ratio_residual_tau(t, out, ring_t, sum_v, count, area_bin, inside, mean, p, bulk_density) -> float:
    """Integrated autocorrelation time [samples] of rho_o's linearised residual per ring sample,
    q_i - R rho_b Ao v_o,i (q_i: the exits of the increment that ends on the sample, R: the pooled ratio)."""
    from yade_scripts.measure.steady import autocorrelation_time
    j = np.clip(np.searchsorted(t, ring_t - 0.25 * p.sample_interval), 1, len(t) - 1)
    q = (out[j] - out[j - 1]) / (t[j] - t[j - 1])
    v = np.array([orifice_velocity(sum_v[i][inside], count[i][inside], area_bin[inside], mean)
                  for i in range(len(ring_t))])
    if v.sum() <= 0:
        return 1.0
    r = q.sum() / (v.sum() * p.orifice_area * bulk_density)
    return autocorrelation_time(q - r * bulk_density * p.orifice_area * v)


def steady_dissipation_ratio(run: Run, column: str = "dissipated_all_cum_J") -> Estimate:
    """W_d/Q over the steady window [J/kg]: dissipated energy per mass that left.

    ``column``: ``dissipated_all_cum_J`` (every grain of the simulation, what YADE's counters
    see) or ``dissipated_cum_J`` (the grains above the orifice plane: the paper's system, the
    one [wd] models).  The ratio R = sum dW_d / sum dM over the window; its error is that of the
    steady mean of the residual increments dW_d - R dM (``measure.steady``, blocks of at least 5
    correlation times) over the mean dM.
    """
    from yade_scripts.measure.steady import steady_mean
    ts = run.timeseries
    if column not in ts.columns:
        raise ValueError(f"{run.path}: no {column} (log_energy was off)")
    est, _ = _steady_blocks(run)
    dw = np.diff(ts[column].to_numpy())[est.start:]
    dm = np.diff(ts["discharged_mass_kg"].to_numpy())[est.start:]
    r = float(dw.sum() / dm.sum())
    res = steady_mean(dw - r * dm, start=0)
    if not res.enough:
        raise ValueError(f"{run.path}: only {res.blocks} blocks for the W_d/Q error: run longer")
    return Estimate(r, float(res.stderr / dm.mean()), f"W_d/Q from t index {est.start}, {res.blocks} blocks")


def steady_energy_terms(run: Run, steady_summary: dict, rho_ratio: float = 0.5, k: float = theory.K_PAPER) -> dict:
    """The measured terms of a steady row's energy budget per kg discharged, beside the model's [J/kg].

    Over the window of W_d/Q (``steady_dissipation_ratio``): ``gravity_work`` W_g/Q and ``kinetic_out``
    W_out/Q of the paper's system, and ``entry_height_m``, the mass-weighted mean height z_in at which
    the feed put grains back (W_in / (g x mass put back)).  The model's budget
    (``steady_energy_budget``) is g H - v^2/2 with H the mass's column height and v = Q / (rho_o rho_b Ao),
    Ao of Do - k d: ``model_gravity`` g H and ``model_kinetic_out`` v^2/2 are its two terms, so W_d/Q over
    the budget splits into where the grains enter (z_in against H) and what they carry out (W_out/Q, the
    translational and rotational energy of each crossing, against v^2/2).  A measured rho_o/rho_b is defined
    on the full orifice area: pass k = 0 with it, and v is the measured v_o."""
    ts = run.timeseries
    for col in ("gravity_work_cum_J", "kinetic_out_cum_J", "potential_in_cum_J", "grains_put_back"):
        if col not in ts.columns:
            raise ValueError(f"{run.path}: no {col} (a steady run with log_energy on has it)")
    est, _ = _steady_blocks(run)
    window = slice(est.start, None)

    def per_kg(col):
        return float(np.diff(ts[col].to_numpy())[window].sum() / dm)
    dm = float(np.diff(ts["discharged_mass_kg"].to_numpy())[window].sum())
    put_back = float(np.diff(ts["grains_put_back"].to_numpy())[window].sum()) * run.params.grain_mass
    if dm <= 0 or put_back <= 0:
        raise ValueError(f"{run.path}: no grains left or were put back in the steady window")
    win = float(np.diff(ts["potential_in_cum_J"].to_numpy())[window].sum())
    return dict(model_budget_terms(run, steady_summary, rho_ratio, k),
                gravity_work=per_kg("gravity_work_cum_J"), kinetic_out=per_kg("kinetic_out_cum_J"),
                entry_height_m=win / (run.silo().gravity * put_back))
