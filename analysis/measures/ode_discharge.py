"""The ODE along a real discharge: a free discharge from a tall column against [diff], head by head.

The paper (Sec. "flow rate during discharge") finds that [diff] closed by Walters predicts the
flow rate's drop at the end of the discharge "well before this is observed in the simulations",
and blames the Walters pressures of a short column.  A free discharge from at least
``MIN_COLUMN_DS`` silo diameters tests that on our data:

* Q(H): the DEM's flow rate while its column height z = M/(rho_b As) passes each head H
  (``steady.free_flow_at_heads``: a linear fit over the samples within +- half a band, error
  from block sub-windows), beside the ODE's Q at the same samples, closed by Walters and by the
  run's own measured pressures (wall <sigma_rr>, the grains' sigma_zz over the bottom Rs).
  The measured closure's Q is taken from the band's mean bracket F (Q ~ sqrt(F) of a noisy F
  would be biased low).  Each curve is also divided by its own value over the reference window
  (the top ``REFERENCE_DS`` of the column after the start-up: below the plateau window's first
  discharged fraction), which takes the model's absolute scale (rho_o/rho_b, k) out and leaves
  the shape; the Walters ODE also against its own tall-column limit Q_inf (eq-q-asint).
* The drop: from the top down, the first head where a curve falls below 1 - ``DROP`` of its
  reference value; the DEM's only where it is below by more than ``DROP_SIGMAS`` standard errors
  (its resolution is the band, +- ``HALF_WIDTH_DS``); the ODE curves' interpolated between heads.
  "Below the lowest head" when a curve never drops.
* M(t): the ODE integrated from the run's initial mass with each closure (the measured one with
  the bracket F(z) binned by column height from the samples after the start-up, held constant
  above them and scaled like Walters' below them), and the time each takes to reach the run's
  last mass, beside the DEM's.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from analysis.measures import fits, steady
from analysis.model import theory
from analysis.runs.io import PRESSURE_COLUMNS, Run

#: a free discharge is "real" (long enough to show the drop and the plateau) from this column height [Ds]
MIN_COLUMN_DS = 3.9
#: heads of the comparison [Ds] (a grid; those the run passed with a full band are kept)
HEAD_STEP_DS = 0.125
HEADS_DS = tuple(HEAD_STEP_DS * i for i in range(2, 81))
#: half-height of the band of samples around each head [Ds] (0.25 Ds: about 1400 exits at Ds = 15 mm, Do = 6 mm)
HALF_WIDTH_DS = 0.25
#: a curve has dropped where it is below (1 - DROP) x its value at the reference head
DROP = 0.05
#: the DEM's drop counts only where it is below the level by more than this many standard errors
DROP_SIGMAS = 2.0
#: the reference window: the top of the column after the start-up, this tall [Ds]
REFERENCE_DS = 1.0
#: bins of column height for the measured bracket F(z) of the M(t) integration [Ds]
BRACKET_BIN_DS = 0.125


def is_real_discharge(run: Run) -> bool:
    """A free discharge whose column started at least ``MIN_COLUMN_DS`` Ds tall."""
    p = run.params
    return (not p.feed) and run.initial_column_height >= MIN_COLUMN_DS * p.silo_diameter


def _samples(run: Run) -> dict:
    """Per sample: column height, the Walters ODE's Q and Q_inf, the measured bracket F (None without pressures)."""
    silo, p = run.silo(), theory.ModelParams(mu_wall=run.params.friction_wall)
    ts = run.timeseries
    mass = ts["mass_inside_kg"].to_numpy()
    z = silo.column_height(mass)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = {"z": z, "q_walters": theory.flow_rate(mass, silo, p, warn=False),
               "q_inf": theory.asymptotic_flow_rate(mass, silo, p), "F": None}
        if run.has(PRESSURE_COLUMNS):
            out["F"] = theory.bracket_measured(z, ts["wall_sigma_rr_mean_Pa"].to_numpy(),
                                               ts["bottom_sigma_zz_grains_Pa"].to_numpy(), silo, p)
    return out


def _ode_over(run: Run, s: dict, sel) -> tuple:
    """(Walters ODE's mean Q, its mean Q / Q_inf, the measured closure's Q from the mean F or None) over ``sel``."""
    qw = float(np.mean(s["q_walters"][sel]))
    qm = None
    if s["F"] is not None:
        qm = float(theory.flow_rate_from_bracket(float(np.mean(s["F"][sel])), run.silo(),
                                                 theory.ModelParams(mu_wall=run.params.friction_wall)))
    return qw, float(np.mean(s["q_walters"][sel] / s["q_inf"][sel])), qm


def drop_head(heads, ratio, drop: float = DROP, stderr=None, sigmas: float = DROP_SIGMAS):
    """From the tallest head down, the first head where ``ratio`` is below 1 - drop, or None.

    Without ``stderr`` the crossing is interpolated between heads; with it a head counts only where
    ratio + sigmas x stderr is below the level, and that head is returned (no interpolation).
    """
    h, r = np.asarray(heads, float), np.asarray(ratio, float)
    e = np.zeros_like(r) if stderr is None else np.asarray(stderr, float)
    order = np.argsort(h)[::-1]
    h, r, e = h[order], r[order], e[order]
    level = 1.0 - drop
    for i in range(h.size):
        if stderr is not None:
            if r[i] + sigmas * e[i] < level:
                return float(h[i])
            continue
        if r[i] < level:
            if i and r[i - 1] >= level:
                return float(h[i] + (level - r[i]) * (h[i - 1] - h[i]) / (r[i - 1] - r[i]))
            return float(h[i])
    return None


def _start_height(run: Run) -> float:
    """The column height below which the start-up is over (the plateau window's first discharged fraction)."""
    return float(run.silo().column_height(run.initial_mass * (1.0 - fits.DEFAULT_WINDOW[0])))


def measured_bracket(run: Run, bin_height: float):
    """F(z) [m] from the run's pressures after the start-up, binned by column height (None without pressures).

    Within the bins: interpolated; above them: the top bin's F (held); below them: Walters' shape scaled
    to the lowest bin.
    """
    if not run.has(PRESSURE_COLUMNS):
        return None
    silo, p = run.silo(), theory.ModelParams(mu_wall=run.params.friction_wall)
    s = _samples(run)
    keep = s["z"] <= _start_height(run)
    z, F = s["z"][keep], s["F"][keep]
    if z.size == 0:
        return None
    edges = np.arange(0.0, z.max() + bin_height, bin_height)
    idx = np.digitize(z, edges) - 1
    zc, Fc = [], []
    for i in range(edges.size - 1):
        sel = idx == i
        if sel.sum() >= 3:
            zc.append(float(np.mean(z[sel])))
            Fc.append(float(np.mean(F[sel])))
    if len(zc) < 2:
        return None
    zc, Fc = np.array(zc), np.array(Fc)
    lo_scale = Fc[0] / float(theory.bracket_walters(zc[0], silo, p))

    def bracket(height):
        zz = np.asarray(height, float)
        return np.where(zz < zc[0], lo_scale * theory.bracket_walters(zz, silo, p), np.interp(zz, zc, Fc))
    return bracket


def _time_to_mass(sol: theory.Discharge, mass: float):
    """The ODE's time to reach ``mass`` (None if it stopped above it)."""
    if sol.mass[-1] > mass:
        return None
    return float(np.interp(-mass, -sol.mass, sol.t))


def ode_solutions(run: Run) -> dict:
    """M(t) of the ODE from the run's initial mass: {"ode_walters": Discharge, "ode_measured": Discharge (with pressures)}."""
    silo, p = run.silo(), theory.ModelParams(mu_wall=run.params.friction_wall)
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out["ode_walters"] = theory.solve_discharge(run.initial_mass, silo, p)
        bracket = measured_bracket(run, BRACKET_BIN_DS * run.params.silo_diameter)
        if bracket is not None:
            out["ode_measured"] = theory.solve_discharge(run.initial_mass, silo, p, bracket=bracket)
    return out


def along_discharge(run: Run, heads_ds=HEADS_DS, half_width_ds: float = HALF_WIDTH_DS, drop: float = DROP) -> dict:
    """Q(H) of a free discharge against the ODE (Walters, measured pressures), the drop heads and M(t)."""
    if run.params.feed:
        raise ValueError(f"{run.path}: a steady-flow run has one head; the ODE along a discharge needs a free one")
    ds = run.params.silo_diameter
    if not is_real_discharge(run):
        raise ValueError(f"{run.path}: its column started {run.initial_column_height / ds:.2f} Ds tall; the ODE along a "
                         f"discharge needs at least {MIN_COLUMN_DS:g} Ds (the plateau above and the drop below)")
    hw = half_width_ds * ds
    z_start = _start_height(run)
    free = [f for f in steady.free_flow_at_heads(run, [h * ds for h in heads_ds], hw) if f["head_m"] + hw <= z_start]
    if len(free) < 3:
        raise ValueError(f"the run passed {len(free)} head(s) after its start-up (column heights "
                         f"{1e3 * z_start:.1f} mm and below, bands of ± {half_width_ds:g} Ds); at least 3 are needed: "
                         f"it ended at {run.silo().column_height(run.timeseries['mass_inside_kg'].iloc[-1]) / ds:.2f} Ds")
    ts = run.timeseries
    s = _samples(run)
    # the reference window: the top REFERENCE_DS of the column after the start-up
    ref_sel = (s["z"] <= z_start) & (s["z"] >= z_start - REFERENCE_DS * ds)
    ref = fits.flow_rate_fit(ts["time_s"].to_numpy()[ref_sel], ts["discharged_mass_kg"].to_numpy()[ref_sel],
                             where=" over the reference window")
    w_ref, _, m_ref = _ode_over(run, s, ref_sel)
    if m_ref is not None and not m_ref > 0:
        m_ref = None          # the measured bracket is <= 0 over the reference window: no shape to compare
    rows = []
    for f in free:
        qw, qw_inf, qm = _ode_over(run, s, np.abs(s["z"] - f["head_m"]) <= hw)
        q = f["Q_kg_per_s"]
        row = {"head_over_Ds": f["head_m"] / ds, "Q_kg_per_s": q, "Q_stderr_kg_per_s": f["Q_stderr_kg_per_s"],
               "Q_over_Q_ref": q / ref.value,
               "Q_over_Q_ref_stderr": q / ref.value * math.hypot(f["Q_stderr_kg_per_s"] / q, ref.stderr / ref.value),
               "ode_walters_Q_kg_per_s": qw, "ode_walters_over_ref": qw / w_ref, "ode_walters_over_Q_inf": qw_inf,
               "ode_walters_over_dem": qw / q}
        if m_ref is not None:
            row.update(ode_measured_Q_kg_per_s=qm, ode_measured_over_ref=qm / m_ref, ode_measured_over_dem=qm / q)
        rows.append(row)
    rows.sort(key=lambda x: x["head_over_Ds"])
    h = [x["head_over_Ds"] for x in rows]
    drops = {"dem": drop_head(h, [x["Q_over_Q_ref"] for x in rows], drop, stderr=[x["Q_over_Q_ref_stderr"] for x in rows]),
             "ode_walters": drop_head(h, [x["ode_walters_over_ref"] for x in rows], drop),
             "ode_walters_against_Q_inf": drop_head(h, [x["ode_walters_over_Q_inf"] for x in rows], drop)}
    if m_ref is not None:
        drops["ode_measured"] = drop_head(h, [x["ode_measured_over_ref"] for x in rows], drop)
    # M(t): the time each takes from M0 to the run's last mass
    m_end = float(ts["mass_inside_kg"].iloc[-1])
    times = {"dem": float(ts["time_s"].iloc[-1] - ts["time_s"].iloc[0])}
    stopped = {}
    for key, sol in ode_solutions(run).items():
        times[key] = _time_to_mass(sol, m_end)
        if times[key] is None:
            stopped[key] = sol.z_stop / ds
    return {"run": run.name, "silo_diameter_m": ds, "initial_column_over_Ds": run.initial_column_height / ds,
            "final_column_over_Ds": float(run.silo().column_height(m_end)) / ds,
            "reference_window_over_Ds": [(z_start - REFERENCE_DS * ds) / ds, z_start / ds],
            "reference_Q_kg_per_s": ref.value, "reference_Q_stderr_kg_per_s": ref.stderr,
            "drop": drop, "drop_sigmas": DROP_SIGMAS, "drop_head_over_Ds": drops, "head_step_Ds": HEAD_STEP_DS,
            "band_half_width_Ds": half_width_ds, "lowest_head_over_Ds": h[0], "rows": rows,
            "time_to_final_mass_s": times, "ode_stopped_at_column_over_Ds": stopped, "final_mass_kg": m_end}
