"""The ODE along a real discharge: a free discharge from a tall column against [diff], head by head.

The paper (Sec. "flow rate during discharge") finds that [diff] closed by Walters predicts the
flow rate's drop at the end of the discharge "well before this is observed in the simulations",
and blames the Walters pressures of a short column.  A free discharge from at least
``MIN_COLUMN_DS`` silo diameters tests that on our data:

* Q(H): the DEM's flow rate while its column height z = M/(rho_b As) passes each head H
  (``steady.free_flow_at_heads``: a linear fit over the samples within +- half a band, error
  from block sub-windows), beside the ODE's Q at the same samples, closed by Walters and by the
  run's own measured pressures (wall <sigma_rr>, the grains' sigma_zz over the bottom Rs).
  Each curve is also divided by its own value at the reference head (the tallest head whose band
  starts after the plateau window's first discharged fraction, so the start-up is out), which
  takes the model's absolute scale (rho_o/rho_b, k) out and leaves the shape.
* The drop: from the reference head down, the first head where a curve falls below
  1 - ``DROP`` of its reference value (linear interpolation between heads; the DEM's with the
  heads next to it as its resolution).  "Below the lowest head" when a curve never drops.
* M(t): the ODE integrated from the run's initial mass with each closure (the measured one with
  the bracket F(z) interpolated from the run's pressures, binned by column height), and the time
  each takes to reach the run's last mass, beside the DEM's.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from . import fits, steady, theory
from .io import PRESSURE_COLUMNS, Run

#: a free discharge is "real" (long enough to show the drop and the plateau) from this column height [Ds]
MIN_COLUMN_DS = 3.9
#: heads of the comparison [Ds] (a grid; those the run passed with a full band are kept)
HEAD_STEP_DS = 0.125
HEADS_DS = tuple(HEAD_STEP_DS * i for i in range(2, 81))
#: half-height of the band of samples around each head [Ds] (0.25 Ds: about 1400 exits at Ds = 15 mm, Do = 6 mm)
HALF_WIDTH_DS = 0.25
#: a curve has dropped where it is below (1 - DROP) x its value at the reference head
DROP = 0.05
#: bins of column height for the measured bracket F(z) of the M(t) integration [Ds]
BRACKET_BIN_DS = 0.125


def is_real_discharge(run: Run) -> bool:
    """A free discharge whose column started at least ``MIN_COLUMN_DS`` Ds tall."""
    p = run.params
    return (not p.feed) and run.initial_column_height >= MIN_COLUMN_DS * p.silo_diameter


def _band_means(run: Run, heads, half_width):
    """Per head: the samples' mean of the ODE's Q with Walters and with the measured pressures."""
    silo, p = run.silo(), theory.ModelParams(mu_wall=run.params.friction_wall)
    ts = run.timeseries
    mass = ts["mass_inside_kg"].to_numpy()
    z = silo.column_height(mass)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        q_w = theory.flow_rate(mass, silo, p, warn=False)
        q_m = None
        if run.has(PRESSURE_COLUMNS):
            F = theory.bracket_measured(z, ts["wall_sigma_rr_mean_Pa"].to_numpy(),
                                        ts["bottom_sigma_zz_grains_Pa"].to_numpy(), silo, p)
            q_m = theory.flow_rate_from_bracket(F, silo, p)
    out = []
    for h in heads:
        sel = np.abs(z - h) <= half_width
        out.append((float(np.mean(q_w[sel])), None if q_m is None else float(np.mean(q_m[sel]))))
    return out


def drop_head(heads, ratio, drop: float = DROP):
    """From the tallest head down, the head where ``ratio`` first falls below 1 - drop (interpolated), or None."""
    h, r = np.asarray(heads, float), np.asarray(ratio, float)
    order = np.argsort(h)[::-1]
    h, r = h[order], r[order]
    level = 1.0 - drop
    for i in range(1, h.size):
        if r[i] < level <= r[i - 1]:
            return float(h[i] + (level - r[i]) * (h[i - 1] - h[i]) / (r[i - 1] - r[i]))
        if r[i] < level:
            return float(h[i])
    return None


def measured_bracket(run: Run, bin_height: float):
    """F(z) [m] from the run's pressures, binned by column height and interpolated (None without pressures).

    Below the lowest bin F follows Walters' shape scaled to the lowest bin; above the highest, the
    highest bin's F grows like z (the tall-column limit of [diff] has F ~ a z + const with a ~ 0).
    """
    if not run.has(PRESSURE_COLUMNS):
        return None
    silo, p = run.silo(), theory.ModelParams(mu_wall=run.params.friction_wall)
    ts = run.timeseries
    z = silo.column_height(ts["mass_inside_kg"].to_numpy())
    F = theory.bracket_measured(z, ts["wall_sigma_rr_mean_Pa"].to_numpy(), ts["bottom_sigma_zz_grains_Pa"].to_numpy(),
                                silo, p)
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
        inside = np.interp(zz, zc, Fc)
        below = lo_scale * theory.bracket_walters(zz, silo, p)
        return np.where(zz < zc[0], below, np.where(zz > zc[-1], Fc[-1] * zz / zc[-1], inside))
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
    heads = [h * ds for h in heads_ds]
    free = steady.free_flow_at_heads(run, heads, half_width_ds * ds)
    ts = run.timeseries
    m0 = run.initial_mass
    silo = run.silo()
    z_start = float(silo.column_height(m0 * (1.0 - fits.DEFAULT_WINDOW[0])))   # the start-up is above this
    rows = [f for f in free if f["head_m"] + half_width_ds * ds <= z_start]
    if len(rows) < 3:
        raise ValueError(f"{run.path}: Q(H) at {len(rows)} head(s) below the start-up (column heights up to "
                         f"{1e3 * z_start:.1f} mm, bands of +- {half_width_ds:g} Ds); at least 3 are needed")
    ode = _band_means(run, [r["head_m"] for r in rows], half_width_ds * ds)
    ref = max(range(len(rows)), key=lambda i: rows[i]["head_m"])
    q_ref, (w_ref, m_ref) = rows[ref]["Q_kg_per_s"], ode[ref]
    out_rows = []
    for r, (qw, qm) in zip(rows, ode):
        row = {"head_over_Ds": r["head_m"] / ds, "Q_kg_per_s": r["Q_kg_per_s"], "Q_stderr_kg_per_s": r["Q_stderr_kg_per_s"],
               "Q_over_Q_ref": r["Q_kg_per_s"] / q_ref, "ode_walters_Q_kg_per_s": qw, "ode_walters_over_ref": qw / w_ref,
               "ode_walters_over_dem": qw / r["Q_kg_per_s"]}
        rel = r["Q_stderr_kg_per_s"] / r["Q_kg_per_s"]
        row["Q_over_Q_ref_stderr"] = row["Q_over_Q_ref"] * (math.hypot(rel, rows[ref]["Q_stderr_kg_per_s"] / q_ref)
                                                           if r is not rows[ref] else 0.0)
        if qm is not None:
            row.update(ode_measured_Q_kg_per_s=qm, ode_measured_over_ref=qm / m_ref, ode_measured_over_dem=qm / r["Q_kg_per_s"])
        out_rows.append(row)
    out_rows.sort(key=lambda x: x["head_over_Ds"])
    h = [x["head_over_Ds"] for x in out_rows]
    drops = {"dem": drop_head(h, [x["Q_over_Q_ref"] for x in out_rows], drop),
             "ode_walters": drop_head(h, [x["ode_walters_over_ref"] for x in out_rows], drop)}
    if m_ref is not None:
        drops["ode_measured"] = drop_head(h, [x["ode_measured_over_ref"] for x in out_rows], drop)
    # M(t): the time each takes from M0 to the run's last mass
    m_end = float(ts["mass_inside_kg"].iloc[-1])
    times = {"dem": float(ts["time_s"].iloc[-1] - ts["time_s"].iloc[0])}
    times.update({k: _time_to_mass(sol, m_end) for k, sol in ode_solutions(run).items()})
    return {"run": run.name, "silo_diameter_m": ds, "initial_column_over_Ds": run.initial_column_height / ds,
            "final_column_over_Ds": float(silo.column_height(m_end)) / ds, "reference_head_over_Ds": rows[ref]["head_m"] / ds,
            "drop": drop, "drop_head_over_Ds": drops, "head_resolution_Ds": HEAD_STEP_DS,
            "lowest_head_over_Ds": h[0], "rows": out_rows, "time_to_final_mass_s": times,
            "final_mass_kg": m_end}
