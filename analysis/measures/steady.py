"""Steady flow at constant head (``feed``): a run's means at its head, with errors, against the model.

A steady run holds its column at one height, so each quantity is one number with a standard
error, not a curve over M:

* the head H: the mean column height z = M / (rho_b As) over the steady window;
* Q, Q / Q_Beverloo and the ODE's Q at that mass (Walters closure, the paper's mu(I), alpha);
* rho_o / rho_b (``fits.steady_orifice_density``);
* W_d / Q of the paper's system (the grains above the orifice plane) against [wd] at H, with
  Walters' pressures and with the measured ones; the share of it that the fed grains' landing
  can account for (at most m g ``feed_gap`` each);
* the pressures (base force / As, the grains' sigma_zz over the bottom Rs, the wall's <s_rr>)
  against Walters at H, and the wall's sigma_rr(z) band by band against Walters' profile.

Every mean starts where Q's start-up transient ends (MSER-5 on the exits per sample,
``measure.steady``), then where its own signal's transient ends (MSER-5 on its own samples, at most
half the window: the stresses relax for longer than Q, the wall's load by 0.25 s at mu = 0.5),
takes its error from its own block means (blocks of at least five of its own correlation times),
so a slowly fluctuating pressure gets the larger error it should, and says whether it is still
moving after that (``drift``).

The free discharge side of the head study: ``free_flow_at_heads`` gives Q of a free discharge
while its column passes given heights, for the validation of steady Q(H).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from yade_scripts.measure.steady import autocorrelation_time, mser_start, steady_flow_rate, steady_mean

from analysis.measures import fits, pressure
from analysis.model import theory
from analysis.runs.io import ENERGY_COLUMNS, PRESSURE_COLUMNS, Run

#: blocks needed to quote an error of a pressure mean from block means (the wall bands are sampled
#: more sparsely); below that the error comes from tau itself if the window is FALLBACK_TAUS tau long
MIN_BLOCKS = 6
FALLBACK_TAUS = 10


def _estimate(values) -> dict:
    """Steady mean of a sampled signal (its samples after Q's transient) with its standard error,
    over the samples after its own transient (``measure.steady.mser_start``, at most half of them;
    ``start_sample`` of ``samples``).

    From block means (``measure.steady.steady_mean``: blocks of at least 5 of the signal's own
    integrated autocorrelation times tau) when at least ``MIN_BLOCKS`` fit; otherwise from tau
    itself, sd sqrt(tau / n) (Sokal's tau counts the sample itself: 1 for independent samples),
    which needs no blocks but trusts the autocorrelation estimate, so only over at least
    FALLBACK_TAUS tau; else no error (NaN).  ``error_from`` says which; ``drift`` whether the signal
    is still moving over the window (``drift``).
    """
    whole = np.asarray(values, float)
    start = mser_start(whole) if np.all(np.isfinite(whole)) else 0
    y = whole[start:]
    est = steady_mean(y, start=0, min_blocks=MIN_BLOCKS)
    if est.blocks >= MIN_BLOCKS:
        se, how = est.stderr, f"{est.blocks} block means"
    elif len(y) >= FALLBACK_TAUS * est.tau:
        se, how = float(y.std(ddof=1) * np.sqrt(est.tau / len(y))), f"sd sqrt(tau/n), tau = {est.tau:.1f} samples"
    else:
        se, how = float("nan"), f"none: {len(y)} samples for tau = {est.tau:.1f} (fewer than {FALLBACK_TAUS} tau)"
    return {"value": est.mean, "stderr": se, "error_from": how, "tau_samples": est.tau, "drift": drift(y),
            "start_sample": int(start), "samples": int(len(whole))}


#: a steady window's signal drifts when its last third's mean differs from its first third's by more than
#: this many standard errors of that difference
DRIFT_Z = 4.0
#: ... judged only when a third holds at least this many correlation times of the fluctuations
DRIFT_TAUS = 5.0


def drift(values) -> dict:
    """Whether a signal sampled over a steady window is still moving: the means of its first and last
    thirds, their difference over its standard error, and ``drifting`` when that exceeds ``DRIFT_Z``.

    The error of a third's mean is sd sqrt(tau / n) of the signal's fluctuations about a parabola
    fitted through the window (a trend or a smooth relaxation left in would inflate tau and hide
    itself: about a straight line, an exponential relaxation under 3 % noise was never flagged); the
    two thirds are a third apart, so taken as independent.  Judged (``judged``) only for a finite
    signal whose thirds hold ``DRIFT_TAUS`` of the estimated tau.  z is approximate: Sokal's tau of
    a short detrended series runs low, so z runs wide at long tau.  Measured (225 samples, as a
    0.56-s row holds; AR(1) noise without a trend, 300-400 series each, two seeds): |z| > 4 in 0 %
    of series at tau = 1 sample, 0-0.3 % at 3, 1.5 % at 9, 3-5 % at 19 and 11-12 % at 39; flagged:
    100 % of exponential relaxations (time constant 0.2 or 0.4 s, falling by 3/4 of the signal)
    under 3-10 % noise, 71-85 % under 30 %, and 80-88 % (21-23 %) of linear trends of 10 % of the
    mean under 5 % (10 %) noise.  The wall
    friction of the mu = 0.1 friction row: z = -8.1.  A mean over a drifting window is an average
    along a relaxation, not a steady value (the wall's friction force at mu = 0.1: 0.030 -> 0.008 N
    over 0.6 s of constant Q)."""
    y = np.asarray(values, float)
    n = len(y) // 3
    out = {"first_third": float("nan"), "last_third": float("nan"), "z": float("nan"), "drifting": False,
           "judged": False, "tau_samples": float("nan")}
    if n < 4 or not np.all(np.isfinite(y)):
        return out
    x = np.arange(len(y), dtype=float)
    resid = y - np.polyval(np.polyfit(x, y, 2), x)
    tau = autocorrelation_time(resid)
    a, b = float(y[:n].mean()), float(y[-n:].mean())
    out.update(first_third=a, last_third=b, tau_samples=float(tau))
    if n < DRIFT_TAUS * tau:             # a third of a few tau: its error, and so z, is not to be trusted
        return out
    se = float(resid.std(ddof=3) * np.sqrt(tau / n))
    if se > 0:
        z = (b - a) / (np.sqrt(2.0) * se)
    else:                                # a parabola through every sample: moving exactly when the thirds differ
        z = 0.0 if a == b else float(np.copysign(np.inf, b - a))
    out.update(z=float(z), drifting=bool(abs(z) > DRIFT_Z), judged=True)
    return out


def steady_start(run: Run) -> tuple:
    """(Q's SteadyMean, start time [s]) of a steady run: the first sample after the transient."""
    if not run.params.feed:
        raise ValueError(f"{run.path}: not a steady-flow run (feed = false)")
    ts = run.timeseries
    est = steady_flow_rate(ts["time_s"].to_numpy(), ts["discharged_mass_kg"].to_numpy())
    return est, float(ts["time_s"].iloc[est.start])


def wall_profile(run: Run, t0: float, head: float, B: float, tan_phi: float) -> pd.DataFrame:
    """The wall's sigma_rr per band over t >= t0 (mean, block error) beside Walters' sigma_rr(zeta)."""
    wb = run.wall_bands
    if wb is None or wb.empty:
        raise ValueError(f"{run.path}: no wall_bands.csv (log_pressure was off)")
    wb = wb[wb["time_s"] >= t0 - 1e-12]
    rows = []
    silo = run.silo()
    for (lo, hi), g in wb.groupby(["band_z_low_m", "band_z_high_m"], sort=True):
        mid = 0.5 * (lo + hi)
        if mid >= head:
            continue
        e = _estimate(g.sort_values("time_s")["wall_sigma_rr_Pa"])
        rows.append({"band_z_mid_m": mid, "wall_sigma_rr_Pa": e["value"], "wall_sigma_rr_stderr_Pa": e["stderr"],
                     "walters_sigma_rr_Pa": float(theory.walters_sigma_rr(head - mid, silo, B, tan_phi))})
    return pd.DataFrame(rows)


def summary(run: Run, tan_delta: float = theory.PAPER.tan_delta) -> dict:
    """A steady run at its head: Q, rho_o/rho_b, W_d/Q and the pressures, with errors, against the model."""
    p = run.params
    fits.steady_flow(run)               # raises for a clogged run and for one too short for an error
    q_est, t0 = steady_start(run)
    ts = run.timeseries
    after = ts["time_s"].to_numpy() >= t0 - 1e-12
    silo = run.silo()
    mass = _estimate(ts["mass_inside_kg"].to_numpy()[after])
    head = float(silo.column_height(mass["value"]))
    model = theory.ModelParams(mu_wall=p.friction_wall, tan_delta=tan_delta)
    q = q_est.mean
    out = {"steady_from_s": t0, "steady_duration_s": float(ts["time_s"].iloc[-1] - t0),
           "mass_inside_kg": mass, "head_m": head, "head_over_Ds": head / p.silo_diameter,
           "Q_kg_per_s": {"value": q, "stderr": q_est.stderr, "blocks": q_est.blocks, "tau_samples": q_est.tau,
                          "drift": drift(np.diff(ts["discharged_mass_kg"].to_numpy()[after])
                                         / np.diff(ts["time_s"].to_numpy()[after]))},
           "Q_over_Q_beverloo": q / theory.beverloo(silo),
           "ode_Q_kg_per_s": float(theory.flow_rate(np.array([mass["value"]]), silo, model, warn=False)[0]),
           "ode_Q_inf_kg_per_s": float(theory.asymptotic_flow_rate(np.array([mass["value"]]), silo, model)[0])}
    out["ode_over_dem"] = out["ode_Q_kg_per_s"] / q
    try:
        rho = fits.steady_orifice_density(run)
        out["orifice_density_ratio"] = {"value": rho.value, "stderr": rho.stderr, "error_from": rho.note,
                                        "blocks": rho.details}
        rho = fits.steady_orifice_density(run, mean="grains")      # v_o as the paper's worked example averages it
        out["orifice_density_ratio_grain_mean"] = {"value": rho.value, "stderr": rho.stderr, "error_from": rho.note,
                                                   "blocks": rho.details}
    except ValueError as exc:
        out["orifice_density_error"] = str(exc)
    B, tphi = pressure.walters_closure(run, tan_delta)
    if run.has(PRESSURE_COLUMNS):
        press = {}
        for col, kind, label in pressure.BASE_COMPARISONS:
            e = _estimate(ts[col].to_numpy()[after])
            walters = float(pressure.theory_pressure(kind, np.array([head]), silo, B, tphi)[0])
            press[col] = dict(e, walters_Pa=walters, ratio=e["value"] / walters, ratio_stderr=e["stderr"] / walters,
                              label=label)
        out["pressures"] = press
        out["tan_delta"] = tan_delta
        try:
            prof = wall_profile(run, t0, head, B, tphi)
            out["wall_profile"] = prof.to_dict(orient="list")
        except ValueError as exc:
            out["wall_profile_error"] = str(exc)
    if run.has(ENERGY_COLUMNS):
        try:
            wd = fits.steady_dissipation_ratio(run, column="dissipated_cum_J")
            walters_wd = float(theory.dissipated_power_per_flow(np.array([mass["value"]]), silo, model)[0])
            d = {"value": wd.value, "stderr": wd.stderr, "model_walters_J_per_kg": walters_wd,
                 "ratio_walters": wd.value / walters_wd, "ratio_walters_stderr": wd.stderr / walters_wd,
                 "landing_share_at_most": p.gravity * p.feed_gap / wd.value,
                 "system": "the grains above the orifice plane (the paper's), W_in included"}
            if "pressures" in out:
                srr = out["pressures"]["wall_sigma_rr_mean_Pa"]["value"]
                szz = out["pressures"]["bottom_sigma_zz_grains_Pa"]["value"]
                measured = float(theory.dissipated_power_per_flow(np.array([mass["value"]]), silo, model,
                                                                  sigma_rr_mean=np.array([srr]),
                                                                  sigma_zz_base=np.array([szz]))[0])
                d.update(model_measured_pressures_J_per_kg=measured, ratio_measured_pressures=wd.value / measured)
            out["dissipation_per_mass_J_per_kg"] = d
        except ValueError as exc:
            out["dissipation_error"] = str(exc)
    return out


def free_flow_at_heads(run: Run, heads, half_width: float, blocks: int = 5) -> list:
    """Q of a free discharge while its column height z = M/(rho_b As) is within ``half_width`` of each head.

    One row per head that the run passed with at least ``4 blocks`` samples around it:
    {head_m, Q_kg_per_s, Q_stderr_kg_per_s, samples, time_s (mid-window)}; ``fits.flow_rate_fit``
    over those samples (its error from ``blocks`` sub-windows).
    """
    if run.params.feed:
        raise ValueError(f"{run.path}: a steady run has one head; use summary()")
    ts = run.timeseries
    z = run.silo().column_height(ts["mass_inside_kg"].to_numpy())
    t = ts["time_s"].to_numpy()
    out = []
    for h in heads:
        sel = np.abs(z - h) <= half_width
        if sel.sum() < 4 * blocks or z.max() < h + half_width or z.min() > h - half_width:
            continue
        est = fits.flow_rate_fit(t[sel], ts["discharged_mass_kg"].to_numpy()[sel], blocks,
                                 where=f" for z = {1e3 * (h - half_width):.1f}-{1e3 * (h + half_width):.1f} mm")
        out.append({"head_m": float(h), "Q_kg_per_s": est.value, "Q_stderr_kg_per_s": est.stderr,
                    "samples": int(sel.sum()), "time_s": float(np.mean(t[sel]))})
    return out

