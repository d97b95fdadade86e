"""Steady flow at constant head (``feed``): a run's means at its head, with errors, against the model.

A steady run holds its column at one height, so each quantity is one number with a standard
error, not a curve over M:

* the head H: the mean column height z = M / (rho_b As) over the steady window;
* Q, Q / Q_Beverloo and the ODE's Q at that mass (Walters closure, the paper's mu(I), alpha);
* rho_o / rho_b (``steady_orifice_density``);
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

The block errors of rho_o/rho_b and W_d/Q (``steady_orifice_density``, ``steady_dissipation_ratio``).
A steady row against the model (mu(I) per rule, the wall's friction, the energy budget) is
``measures.steady_model``.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pandas as pd

from yade_scripts.measure.steady import BLOCK_TAUS, autocorrelation_time, mser_start, steady_flow_rate, steady_mean

from analysis.measures import fits, pressure
from analysis.model import theory
from analysis.runs.io import ENERGY_COLUMNS, PRESSURE_COLUMNS, Run

#: blocks needed to quote an error of a pressure mean from block means (the wall bands are sampled
#: more sparsely); below that the error comes from tau itself if the window is FALLBACK_TAUS tau long
MIN_BLOCKS = 6
FALLBACK_TAUS = 10


def signal_estimate(values) -> dict:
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
        e = signal_estimate(g.sort_values("time_s")["wall_sigma_rr_Pa"])
        rows.append({"band_z_mid_m": mid, "wall_sigma_rr_Pa": e["value"], "wall_sigma_rr_stderr_Pa": e["stderr"],
                     "walters_sigma_rr_Pa": float(theory.walters_sigma_rr(head - mid, silo, B, tan_phi))})
    return pd.DataFrame(rows)


def summary(run: Run, tan_delta: float = theory.PAPER.tan_delta) -> dict:
    """A steady run at its head: Q, rho_o/rho_b, W_d/Q and the pressures, with errors, against the model
    (summary.json's ``steady`` entry: ``_flow_entry``, ``_orifice_density_entry``, ``_pressure_entry``,
    ``_dissipation_entry``, in that order)."""
    p = run.params
    fits.steady_flow(run)               # raises for a clogged run and for one too short for an error
    q_est, t0 = steady_start(run)
    ts = run.timeseries
    after = ts["time_s"].to_numpy() >= t0 - 1e-12
    silo = run.silo()
    mass = signal_estimate(ts["mass_inside_kg"].to_numpy()[after])
    head = float(silo.column_height(mass["value"]))
    model = theory.ModelParams(mu_wall=p.friction_wall, tan_delta=tan_delta)
    out = _flow_entry(run, q_est, t0, after, mass, head, model)
    out.update(_orifice_density_entry(run))
    B, tphi = pressure.walters_closure(run, tan_delta)
    if run.has(PRESSURE_COLUMNS):
        out.update(_pressure_entry(run, t0, after, head, B, tphi, tan_delta))
    if run.has(ENERGY_COLUMNS):
        out.update(_dissipation_entry(run, mass, model, out.get("pressures")))
    return out


def _flow_entry(run: Run, q_est, t0: float, after, mass: dict, head: float, model: theory.ModelParams) -> dict:
    """The steady window, the mass inside and its head, Q (with its drift) and the ODE's Q at that mass."""
    p = run.params
    ts = run.timeseries
    silo = run.silo()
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
    return out


def _orifice_density_entry(run: Run) -> dict:
    """rho_o/rho_b with the area mean of v_o(r) and with the grains' mean, or why there is none."""
    out = {}
    try:
        rho = steady_orifice_density(run)
        out["orifice_density_ratio"] = {"value": rho.value, "stderr": rho.stderr, "error_from": rho.note,
                                        "blocks": rho.details}
        rho = steady_orifice_density(run, mean="grains")      # v_o as the paper's worked example averages it
        out["orifice_density_ratio_grain_mean"] = {"value": rho.value, "stderr": rho.stderr, "error_from": rho.note,
                                                   "blocks": rho.details}
    except ValueError as exc:
        out["orifice_density_error"] = str(exc)
    return out


def _pressure_entry(run: Run, t0: float, after, head: float, B: float, tphi: float, tan_delta: float) -> dict:
    """The base comparisons' means against Walters at the head, and the wall's profile band by band."""
    ts = run.timeseries
    silo = run.silo()
    press = {}
    for col, kind, label in pressure.BASE_COMPARISONS:
        e = signal_estimate(ts[col].to_numpy()[after])
        walters = float(pressure.theory_pressure(kind, np.array([head]), silo, B, tphi)[0])
        press[col] = dict(e, walters_Pa=walters, ratio=e["value"] / walters, ratio_stderr=e["stderr"] / walters,
                          label=label)
    out = {"pressures": press, "tan_delta": tan_delta}
    try:
        prof = wall_profile(run, t0, head, B, tphi)
        out["wall_profile"] = prof.to_dict(orient="list")
    except ValueError as exc:
        out["wall_profile_error"] = str(exc)
    return out


def _dissipation_entry(run: Run, mass: dict, model: theory.ModelParams, pressures: dict | None) -> dict:
    """W_d/Q of the paper's system against [wd] with Walters' pressures and (``pressures``) the measured ones."""
    p = run.params
    silo = run.silo()
    try:
        wd = steady_dissipation_ratio(run, column="dissipated_cum_J")
        walters_wd = float(theory.dissipated_power_per_flow(np.array([mass["value"]]), silo, model)[0])
        d = {"value": wd.value, "stderr": wd.stderr, "model_walters_J_per_kg": walters_wd,
             "ratio_walters": wd.value / walters_wd, "ratio_walters_stderr": wd.stderr / walters_wd,
             "landing_share_at_most": p.gravity * p.feed_gap / wd.value,
             "system": "the grains above the orifice plane (the paper's), W_in included"}
        if pressures is not None:
            srr = pressures["wall_sigma_rr_mean_Pa"]["value"]
            szz = pressures["bottom_sigma_zz_grains_Pa"]["value"]
            measured = float(theory.dissipated_power_per_flow(np.array([mass["value"]]), silo, model,
                                                              sigma_rr_mean=np.array([srr]),
                                                              sigma_zz_base=np.array([szz]))[0])
            d.update(model_measured_pressures_J_per_kg=measured, ratio_measured_pressures=wd.value / measured)
        return {"dissipation_per_mass_J_per_kg": d}
    except ValueError as exc:
        return {"dissipation_error": str(exc)}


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


# ------------------------------------------------------------------------------ steady-flow errors
def steady_blocks(run: Run):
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


def steady_orifice_density(run: Run, mean: str = "area") -> fits.Estimate:
    """rho_o/rho_b over the steady window, with the standard error of its block values.

    Each block (the blocks of Q's error, ``measure.steady``) gives Q_b from its exits and
    v_o,b from the ring sums of the orifice profile sampled in it (``snapshots.npz``
    ``orifice_ring_*``), averaged as ``mean`` says (``fits.orifice_velocity``: the area mean of v_o(r),
    or the mean over the grains in the slab); rho_o,b = Q_b / (v_o,b Ao).  The value is that of
    the blocks used, all their rings summed (from the t the note gives: the partial block before them
    is left out), the error sd(block values) / sqrt(blocks).  Where fewer than MIN_RING_BLOCKS of Q's
    blocks hold rings (a profile window that opened late), the blocks are MIN_RING_BLOCKS shorter ones
    over the part that does (``details["short"]``; see MIN_SHORT_RING_BLOCK_S; with 6 blocks the error is
    itself good to about +-30 %).  Circle only.
    """
    _check_orifice_density(run, mean)
    est, blocks = steady_blocks(run)
    if not est.enough:
        raise ValueError(f"{run.path}: only {est.blocks} blocks after the transient: run longer for an error")
    ts = run.timeseries
    t, out = ts["time_s"].to_numpy(), ts["discharged_mass_kg"].to_numpy()
    rings = _orifice_rings(run)
    ratio = functools.partial(_block_density_ratio, run, t, out, rings, mean)
    blocks, short = _ring_blocks(run, t, out, est, blocks, rings, mean)
    vals = np.array([ratio(rows) for rows in blocks])
    if not np.all(np.isfinite(vals)):
        raise ValueError(f"{run.path}: a block without orifice samples or flow: no block error for rho_o/rho_b")
    whole = ratio(np.concatenate(blocks))
    n = len(blocks[0])
    block_s = float(t[blocks[0][-1] + 1] - t[blocks[0][0]])
    kind = (f"short blocks of {1e3 * block_s:.1f} ms (Q's: {est.block} samples)" if short
            else f"blocks of {est.block} samples")
    return fits.Estimate(whole, float(vals.std(ddof=1) / math.sqrt(len(vals))),
                    f"rho_o/rho_b over {len(vals)} {kind} from t = {t[blocks[0][0]]:.3f} s",
                    details={"short": short, "count": len(vals), "samples": n, "block_s": block_s,
                     "q_block_samples": est.block, "from_s": float(t[blocks[0][0]])})


def _check_orifice_density(run: Run, mean: str) -> None:
    """ValueError where ``steady_orifice_density`` cannot measure: an unknown mean, no per-sample rings, no circle."""
    if mean not in fits.ORIFICE_MEANS:
        raise ValueError(f"mean = {mean!r}: allowed {', '.join(fits.ORIFICE_MEANS)}")
    p = run.params
    snaps = run.snapshots or {}
    if "orifice_ring_sum_v" not in snaps:
        raise ValueError(f"{run.path}: no per-sample orifice rings in snapshots.npz (load with snapshots=True; "
                         "runs before they were recorded have none)")
    if p.orifice_shape != "circle":
        raise ValueError(f"{run.path}: the orifice profile is radial; no mean velocity for a {p.orifice_shape} orifice")


def _orifice_rings(run: Run) -> tuple:
    """The per-sample orifice rings of ``snapshots.npz``: (times, sum of v per ring, count per ring, each ring's
    area, which rings lie on the orifice)."""
    snaps = run.snapshots
    ring_t = np.asarray(snaps["orifice_ring_times"], float)
    sum_v, count = np.asarray(snaps["orifice_ring_sum_v"], float), np.asarray(snaps["orifice_ring_count"], float)
    e = np.asarray(snaps["orifice_ring_edges"], float)
    area_bin = math.pi * (e[1:] ** 2 - e[:-1] ** 2)
    inside = e[1:] <= 0.5 * run.params.orifice_diameter + 1e-12
    return ring_t, sum_v, count, area_bin, inside


def _block_density_ratio(run: Run, t, out, rings: tuple, mean: str, rows) -> float:
    """rho_o/rho_b of one block of increments (``rows``): its exits' Q over v_o Ao rho_b, v_o from the rings
    sampled in it; nan where it holds none or no flow."""
    ring_t, sum_v, count, area_bin, inside = rings
    p = run.params
    tol = 0.25 * p.sample_interval
    t0, t1 = t[rows[0]], t[rows[-1] + 1]          # increment i runs from sample i to i + 1
    sel = (ring_t > t0 + tol) & (ring_t <= t1 + tol)
    if not sel.any():
        return float("nan")
    sv, c = sum_v[sel].sum(axis=0), count[sel].sum(axis=0)
    v_o = fits.orifice_velocity(sv[inside], c[inside], area_bin[inside], mean)
    q = (out[rows[-1] + 1] - out[rows[0]]) / (t1 - t0)
    return q / (v_o * p.orifice_area) / run.bulk_density if v_o > 0 else float("nan")


def _ring_blocks(run: Run, t, out, est, blocks: list, rings: tuple, mean: str) -> tuple:
    """(blocks, short): Q's blocks that lie in the rings' window, or MIN_RING_BLOCKS shorter ones over that
    window where fewer of Q's do (``_short_ring_blocks``)."""
    ring_t, sum_v, count, area_bin, inside = rings
    p = run.params
    tol = 0.25 * p.sample_interval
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
    return blocks, short


def _ratio_residual_tau(t, out, ring_t, sum_v, count, area_bin, inside, mean, p, bulk_density) -> float:
    """Integrated autocorrelation time [samples] of rho_o's linearised residual per ring sample,
    q_i - R rho_b Ao v_o,i (q_i: the exits of the increment that ends on the sample, R: the pooled ratio)."""
    j = np.clip(np.searchsorted(t, ring_t - 0.25 * p.sample_interval), 1, len(t) - 1)
    q = (out[j] - out[j - 1]) / (t[j] - t[j - 1])
    v = np.array([fits.orifice_velocity(sum_v[i][inside], count[i][inside], area_bin[inside], mean)
                  for i in range(len(ring_t))])
    if v.sum() <= 0:
        return 1.0
    r = q.sum() / (v.sum() * p.orifice_area * bulk_density)
    return autocorrelation_time(q - r * bulk_density * p.orifice_area * v)


def steady_dissipation_ratio(run: Run, column: str = "dissipated_all_cum_J", min_blocks: int | None = None) -> fits.Estimate:
    """W_d/Q over the steady window [J/kg]: dissipated energy per mass that left.

    ``column``: ``dissipated_all_cum_J`` (every grain of the simulation, what YADE's counters
    see) or ``dissipated_cum_J`` (the grains above the orifice plane: the paper's system, the
    one [wd] models).  The ratio R = sum dW_d / sum dM over the window; its error is that of the
    steady mean of the residual increments dW_d - R dM (``measure.steady``, blocks of at least 5
    correlation times) over the mean dM.  ``min_blocks``: the fewest blocks its error is quoted from
    (default: ``measure.steady.MIN_BLOCKS``; fewer give a noisier error, and the note says how many).
    """
    ts = run.timeseries
    if column not in ts.columns:
        raise ValueError(f"{run.path}: no {column} (log_energy was off)")
    est, _ = steady_blocks(run)
    dw = np.diff(ts[column].to_numpy())[est.start:]
    dm = np.diff(ts["discharged_mass_kg"].to_numpy())[est.start:]
    r = float(dw.sum() / dm.sum())
    res = steady_mean(dw - r * dm, start=0) if min_blocks is None else steady_mean(dw - r * dm, start=0,
                                                                                   min_blocks=min_blocks)
    if not res.enough:
        raise ValueError(f"{run.path}: only {res.blocks} blocks for the W_d/Q error: run longer")
    return fits.Estimate(r, float(res.stderr / dm.mean()), f"W_d/Q from t index {est.start}, {res.blocks} blocks")
