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

from yade_scripts.measure.steady import steady_flow_rate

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

    Parameters
    ----------
    run : Run
        A complete run with an orifice profile (``log_orifice_profile``), circular orifice.

    Returns
    -------
    OrificeDensity
        ``flow_rate`` Q_w [kg/s], ``mean_velocity`` v_o [m/s], ``density`` rho_o [kg/m^3],
        ``ratio`` rho_o/rho_b and ``mean_density_ratio``.

    Examples
    --------
    >>> from analysis.runs.io import load_run
    >>> run = load_run("results/runs/Ds15mm_Do6mm_z15mm_mu0.5-0.5_e0.95_seed1_idc9565dec")
    >>> ratio = orifice_density(run).ratio          # about 0.5-0.6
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

    Parameters
    ----------
    run : Run
        A complete steady-flow run (``feed=true``).

    Returns
    -------
    Estimate
        ``value`` Q [kg/s], ``stderr`` its standard error, ``note`` how it was made.

    Examples
    --------
    >>> from analysis.runs.io import load_run
    >>> q = steady_flow(load_run("results/runs/Ds30mm_Do6mm_z30mm_mu0.5-0.5_e0.95_seed1_feed2"))
    >>> round(q.value * 1e3, 2)                      # g/s, the paper's silo at Do = 6 mm
    3.17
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
    """Q of a run: the plateau of a free discharge, the steady mean of a steady-flow run.

    Parameters
    ----------
    run : Run
        A complete run (``analysis.runs.io.load_run``).
    window : tuple of float, optional
        A free discharge's window of discharged fractions of M0 (default ``DEFAULT_WINDOW``); the
        steady mean of a steady-flow run (``steady_flow``) takes none.

    Returns
    -------
    Estimate
        ``value`` Q [kg/s], ``stderr`` its standard error (block means), ``note`` the window.
        Raises ValueError when the flow rate cannot be fitted (too few rows, a clogged run).

    Examples
    --------
    >>> from analysis.model import theory
    >>> from analysis.runs.io import load_run
    >>> run = load_run("results/runs/Ds15mm_Do6mm_z15mm_mu0.5-0.5_e0.95_seed1_idc9565dec")
    >>> q = run_plateau(run)
    >>> ratio = q.value / theory.beverloo(run.silo())            # Q/Q_Beverloo
    """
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
    errors, or their covariance where rows share a packing, ``errors.covariance``).

    Parameters
    ----------
    orifice, q, q_err : array_like
        Do [m], Q [kg/s] and Q's errors (or their covariance matrix) of each row.
    bulk_density, grain_diameter, gravity : float
        rho_b [kg/m^3], d [m], g [m/s^2].
    C : float
        Beverloo's C, held fixed (default pi sqrt2/8).

    Returns
    -------
    Estimate
        ``value`` k, ``stderr`` its error, ``details`` the fit's chi^2 and degrees of freedom.

    Examples
    --------
    >>> k = fit_k([6e-3, 7e-3, 8e-3], [3.2e-3, 4.7e-3, 6.6e-3], [3e-5, 4e-5, 6e-5], 1475.0, 1e-3)
    """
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
    """C and k both free; needs three or more orifices.

    Parameters
    ----------
    orifice, q, q_err, bulk_density, grain_diameter, gravity
        As for ``fit_k``.

    Returns
    -------
    tuple of Estimate
        (C, k), each with its error.

    Examples
    --------
    >>> C, k = fit_C_k([6e-3, 7e-3, 8e-3, 9e-3], [3.2e-3, 4.7e-3, 6.6e-3, 8.8e-3], [3e-5] * 4, 1475.0, 1e-3)
    """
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
