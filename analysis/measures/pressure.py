"""Measured stresses against Walters: the base stress, the bottom layer and the local pressure ratio K(z).

Which measured column is compared with which of Walters' expressions (schema 3):

* ``base_force_per_silo_area_Pa`` (base force / As) against the base value eq-szzo,
  sigma_zz(zeta = z): eq-szzo is a cross-section mean at the base, so the base force is
  spread over the whole silo section As (not the annulus As - Ao it touches).  The tan(delta)
  fits (``fits.fit_tan_delta``) use this pair: like with like.
* ``bottom_sigma_zz_grains_Pa`` (mean sigma_zz in the grains from the base to Rs) against
  ``theory.layer_mean_sigma_zz`` (Walters averaged over the same layer).  This is the paper's
  definition of sigma_zz^o in the dissipation term, so the ODE "with measured pressures"
  uses it.
* ``wall_bands.csv``: the local ratio K(z) = sigma_rr(z) / sigma_zz(z) of each band of wall
  facets (the band's wall stress over the mean sigma_zz of the grains in the band's height
  range) against Walters' B / tan(phi), which is the same at every depth.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from analysis.model import theory
from analysis.runs.io import PRESSURE_COLUMNS, Run

#: comparisons over the plateau window: (measured column, theory, label)
BASE_COMPARISONS = (
    ("base_force_per_silo_area_Pa", "base", "base force / As against eq-szzo (Walters at zeta = z)"),
    ("bottom_sigma_zz_grains_Pa", "layer", "grains' sigma_zz over the bottom Rs against Walters averaged over it"),
    ("wall_sigma_rr_mean_Pa", "wall", "<s_rr> (wall) against eq-walters2"),
)


def walters_closure(run: Run, tan_delta: float = theory.PAPER.tan_delta):
    """(B, tan phi) for ``tan_delta`` with tan(phi) by Jenike's rule from the run's wall friction."""
    tphi = theory.jenike_tan_phi(run.params.friction_wall, tan_delta)
    return theory.walters_B(tan_delta, tphi), tphi


def theory_pressure(kind: str, height, silo: theory.Silo, B: float, tan_phi: float):
    """Walters' counterpart of a measured pressure: ``base`` eq-szzo, ``layer`` the bottom-Rs mean,
    ``wall`` the column mean <s_rr> eq-walters2."""
    if kind == "base":
        return theory.base_pressure(height, silo, B)
    if kind == "layer":
        return theory.layer_mean_sigma_zz(height, silo, B)
    if kind == "wall":
        return theory.mean_sigma_rr(height, silo, B, tan_phi)
    raise ValueError(f"kind = {kind!r}: use 'base', 'layer' or 'wall'")


def _window_rows(run: Run, window, min_height_d: float = 2.0):
    ts = run.timeseries
    frac = 1.0 - ts["mass_inside_kg"] / run.initial_mass
    return (frac >= window[0]) & (frac <= window[1]) & (ts["column_height_m"] > min_height_d * run.params.grain_diameter)


def base_stress_comparison(run: Run, window, tan_delta: float = theory.PAPER.tan_delta) -> dict:
    """Mean ratio measured / Walters over the window, for each pair of ``BASE_COMPARISONS``.

    The mean is over the samples of the per-sample ratios, for the rows whose discharged
    fraction of M0 is within ``window`` and whose column is taller than 2 d; Walters with
    ``tan_delta`` (the paper's 0.204) and tan(phi) by Jenike's rule; z = M / (rho_b As).
    Returns {column: {"mean_ratio", "samples", "comparison"}, "tan_delta", "tan_phi", "B"}.
    """
    if not run.has(PRESSURE_COLUMNS):
        raise ValueError(f"{run.path}: run has no pressure columns (log_pressure was off)")
    B, tphi = walters_closure(run, tan_delta)
    sel = _window_rows(run, window)
    if sel.sum() < 2:
        raise ValueError(f"{run.path}: fewer than 2 pressure samples in the window {tuple(window)}")
    ts = run.timeseries
    silo = run.silo()
    z = silo.column_height(ts.loc[sel, "mass_inside_kg"].to_numpy())
    out = {"tan_delta": tan_delta, "tan_phi": tphi, "B": B, "window_discharged_fraction": list(window)}
    for col, kind, label in BASE_COMPARISONS:
        th = theory_pressure(kind, z, silo, B, tphi)
        ok = th > 0
        ratio = ts.loc[sel, col].to_numpy()[ok] / th[ok]
        out[col] = {"mean_ratio": float(np.mean(ratio)) if ratio.size else float("nan"), "samples": int(ratio.size),
                    "comparison": label}
    return out


def local_pressure_ratio(run: Run, window, min_samples: int = 3) -> pd.DataFrame:
    """K(z) = sigma_rr / sigma_zz per band of wall facets, over the window.

    Rows of ``wall_bands.csv`` whose sample time falls in the window (discharged fraction of
    M0, from the time series) and whose band lies wholly below the free surface
    (band_z_high <= z = M / (rho_b As)) with a positive grains' sigma_zz.  Per band:
    K = mean(sigma_rr) / mean(sigma_zz) over those samples (a ratio of means: a sample with a
    small sigma_zz does not dominate), with the standard error of the per-sample ratios'
    mean; bands with fewer than ``min_samples`` samples are left out.  Columns:
    band_z_low_m, band_z_high_m, z_mid_m, K, K_stderr, samples.
    """
    wb = run.wall_bands
    if wb is None or len(wb) == 0:
        raise ValueError(f"{run.path}: no wall_bands.csv (log_pressure was off)")
    ts = run.timeseries
    t = ts["time_s"].to_numpy()
    frac = np.interp(wb["time_s"].to_numpy(), t, 1.0 - ts["mass_inside_kg"].to_numpy() / run.initial_mass)
    z = np.interp(wb["time_s"].to_numpy(), t, run.silo().column_height(ts["mass_inside_kg"].to_numpy()))
    szz = wb["grains_sigma_zz_Pa"].to_numpy()
    sel = ((frac >= window[0]) & (frac <= window[1]) & (wb["band_z_high_m"].to_numpy() <= z)
           & np.isfinite(szz) & (szz > 0) & np.isfinite(wb["wall_sigma_rr_Pa"].to_numpy()))
    rows = []
    for (lo, hi), g in wb[sel].groupby(["band_z_low_m", "band_z_high_m"], sort=True):
        if len(g) < min_samples:
            continue
        per = g["wall_sigma_rr_Pa"].to_numpy() / g["grains_sigma_zz_Pa"].to_numpy()
        rows.append({"band_z_low_m": lo, "band_z_high_m": hi, "z_mid_m": 0.5 * (lo + hi),
                     "K": float(g["wall_sigma_rr_Pa"].mean() / g["grains_sigma_zz_Pa"].mean()),
                     "K_stderr": float(np.std(per, ddof=1) / math.sqrt(len(per))), "samples": int(len(g))})
    return pd.DataFrame(rows, columns=["band_z_low_m", "band_z_high_m", "z_mid_m", "K", "K_stderr", "samples"])


def walters_K(run: Run, tan_delta: float = theory.PAPER.tan_delta) -> float:
    """Walters' local ratio sigma_rr / sigma_zz = B / tan(phi) (the same at every depth) [eq-walters]."""
    B, tphi = walters_closure(run, tan_delta)
    return B / tphi


def pressure_ratio_summary(run: Run, window, tan_delta: float = theory.PAPER.tan_delta) -> dict:
    """K(z) per band, its sample-weighted mean over the bands, and Walters' B/tan(phi) for ``tan_delta``."""
    k = local_pressure_ratio(run, window)
    if k.empty:
        raise ValueError(f"{run.path}: no band wholly below the free surface in the window {tuple(window)}")
    kw = walters_K(run, tan_delta)
    mean = float(np.average(k["K"], weights=k["samples"]))
    return {"bands": k.to_dict(orient="list"), "K_mean": mean, "K_walters": kw, "K_mean_over_walters": mean / kw,
            "tan_delta": tan_delta, "note": "K = mean(sigma_rr)/mean(sigma_zz) per band over the window, bands "
                                            "wholly below the free surface; K_mean weighted by samples"}
