"""A discharge forced by a surcharge: the flow rate, its scalings and the dissipation under a pressure P.

Each run is a free discharge with a lid that holds P on its free surface (``surcharge_pressure``; P = 0 is
an ordinary free discharge of the same silo).  Per run:

* Q at the start and at the end of the discharge: ``fits.plateau_flow_rate`` over the discharged fractions
  ``START`` and ``END`` (the slope of M(t), its error from block slopes), each against Beverloo's law
  (C = pi sqrt2/8, k = 1.72, the run's rho_b) and, under P, against the forced-flow scaling
  sqrt(rho_b P) Do^3 / Ds of the forced-discharge papers (arXiv:2509.04368): the prefactor
  c = Q / (sqrt(rho_b P) Do^3/Ds);
* the energy-balance ODE with the surcharge term (``theory``, the paper's closures, ``theory.ModelParams``'
  defaults: Walters' pressures with sigma_zz(0) = P, the paper's mu(I) and alpha) over the same windows;
* the dissipated power scaled by the mean pressure and the flow rate, w = W_d' rho_b / (P_bar Q), with
  P_bar the mean normal stress on the wetted wall and the base, (<sigma_rr> pi Ds h + F_base)/(pi Ds h + As),
  measured at each sample (the base force over the base's area As - Ao: the plug is out from the first
  sample on): the quantity whose curves the papers say collapse onto one master curve.  Whether they
  collapse is read at matched discharged fractions (``MASTER_BINS``): the spread of w between the rows
  against the spread of the unscaled W_d'/Q between the same rows.

Across the series: Q_end^2 against P (a straight line in the energy balance, Q_end^2 = A + B P; the papers'
sqrt(rho_b P) scaling is its slope; Q_end doubles at P = 3A/B), Q_start against Beverloo, the spread of w between the rows, and the
two fills at the largest P.  With one Do and one Ds the geometry of the scaling (Do^3/Ds against Beverloo's
Do^{5/2}) is not tested here: only its P-dependence and its prefactor at this silo.
Registered as the ``surcharge`` study (``analysis.studies``); figures ``fig_surcharge_flow`` and
``fig_surcharge_master``.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from analysis.measures import fits
from analysis.measures.energy import smoothed_derivative, surcharge_work
from analysis.model import theory
from analysis.studies import common
from yade_scripts.contract.accuracy import THRESHOLDS
from yade_scripts.contract.params import SiloParams

#: discharged fractions where Q is read at the start and at the end of a discharge
START, END = (0.05, 0.25), (0.65, 0.85)
#: discharged fractions over which w is averaged (past the start's transient, before the end's)
MASTER_WINDOW = (0.15, 0.75)
#: the Savitzky-Golay window of the powers and Q(t) [s]
WINDOW_S = 0.05
#: bins of discharged fraction where the rows' w are set side by side
MASTER_BINS = np.linspace(MASTER_WINDOW[0], MASTER_WINDOW[1], 7)
#: the accuracy check's largest overlap / d (a complete run past it is flagged)
OVERLAP_LIMIT = THRESHOLDS["max_overlap_fraction"]


def _flow(run, window) -> dict:
    ts = run.timeseries
    est = fits.plateau_flow_rate(ts["time_s"], ts["mass_inside_kg"], run.initial_mass, window)
    return {"value": est.value, "stderr": est.stderr}


def ode(run) -> theory.Discharge:
    """The energy-balance ODE of the run's silo under its P, from its initial mass (the paper's closures; on a
    smooth wall, mu(I) = tan(phi) = its Jenike value: ``theory.model_for_wall``)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return theory.solve_discharge(run.initial_mass, run.silo(), theory.model_for_wall(run.params.friction_wall))


def _ode_flow(sol: theory.Discharge, mass0: float, window):
    """The ODE's mean Q over a window of discharged fraction (mass over time, as the DEM's), None where it stopped."""
    m_hi, m_lo = mass0 * (1.0 - window[0]), mass0 * (1.0 - window[1])
    if sol.mass[-1] > m_lo:
        return None
    t_hi, t_lo = np.interp([-m_hi, -m_lo], -sol.mass, sol.t)
    return float((m_hi - m_lo) / (t_lo - t_hi))


def mean_pressure(run) -> np.ndarray:
    """P_bar(t): the mean normal stress on the wetted side wall and the base (As - Ao: the plug is out) [Pa]."""
    ts, p = run.timeseries, run.params
    h = ts["column_height_m"].to_numpy()
    wall_area = math.pi * p.silo_diameter * h
    base_area = p.silo_area - p.orifice_area
    return (ts["wall_sigma_rr_mean_Pa"].to_numpy() * wall_area + ts["base_force_N"].to_numpy()) / (wall_area + base_area)


def master_ratio(run, scaled: bool = True):
    """(discharged fraction, w = W_d' rho_b / (P_bar Q)) along the run; with ``scaled`` False W_d'/Q [J/kg]
    instead; None without energy or pressure columns."""
    ts = run.timeseries
    need = ("dissipated_cum_J", "wall_sigma_rr_mean_Pa", "base_force_N", "column_height_m")
    if not all(c in ts.columns for c in need):
        return None
    t = ts["time_s"].to_numpy()
    q = smoothed_derivative(t, ts["discharged_mass_kg"].to_numpy(), WINDOW_S)
    wd = smoothed_derivative(t, ts["dissipated_cum_J"].to_numpy(), WINDOW_S)
    pbar = mean_pressure(run)
    frac = 1.0 - ts["mass_inside_kg"].to_numpy() / run.initial_mass
    with np.errstate(divide="ignore", invalid="ignore"):
        w = wd * run.bulk_density / (pbar * q) if scaled else wd / q
    ok = np.isfinite(w) & (q > 0) & (pbar > 0)
    return frac[ok], w[ok]


def _end_index(run) -> int:
    """The first sample at or past the end window's last discharged fraction (the last sample if none is)."""
    frac = 1.0 - run.timeseries["mass_inside_kg"].to_numpy() / run.initial_mass
    reached = np.flatnonzero(frac >= END[1])
    return int(reached[0]) if len(reached) else len(frac) - 1


def accuracy_in_windows(run) -> dict:
    """Whether the run's accuracy flags concern the samples the study reads (discharged fractions up to
    ``END[1]``): {flagged, flags_after_windows, max_overlap_in_windows_over_d}.

    A flag of the overlap (``contract.accuracy``: the largest sampled overlap past 1.25 % d) is read again
    from the timeseries' ``max_overlap_m`` (the samples the run's own check took) over the samples up to
    the end window's last discharged fraction: what happens to the grains after it (a forced column's largest
    overlaps come as the lid nears the base) cannot change Q before it.  Any other flag (steps per contact, energy growth: kept
    for the whole run only) keeps the row out."""
    flags = run.flags                 # against the thresholds in force (as find_runs decides)
    flagged = bool(flags) if isinstance(run.meta.get("resolution"), dict) else bool(run.meta.get("flagged"))
    out = {"flagged": flagged, "flags_after_windows": [], "max_overlap_in_windows_over_d": None}
    ts = run.timeseries
    if "max_overlap_m" not in ts.columns:
        return out
    upto = _end_index(run) + 1
    largest = float(np.max(ts["max_overlap_m"].to_numpy()[:upto])) / run.params.grain_diameter
    out["max_overlap_in_windows_over_d"] = largest
    overlap = [f for f in flags if f.startswith("max_overlap_fraction")]
    if flagged and overlap and len(overlap) == len(flags) and largest <= OVERLAP_LIMIT:
        out.update(flagged=False, flags_after_windows=overlap)
    return out


def reads_flagged(run) -> bool:
    """A forced run flagged for its overlap only (``Study.reads_flagged``): the study lists it, sets it beside
    stiffer grains at the same P (``compare_series``) and fits it where its samples up to the end window stay
    within the limit (``accuracy_in_windows``)."""
    flags = run.flags
    return bool(run.params.surcharge_pressure > 0 and flags) and all(f.startswith("max_overlap_fraction") for f in flags)


def _stop_state(run) -> dict:
    """What the run is (its P, fill, wall, grains, Do/d) and how it stopped: its stop reason, the discharged fraction
    at its last sample and the share of the column's support (wall and base) the side wall gave there.  The
    fields a row of the table (``row_of``) and a jam (``jams``) share."""
    p, ts = run.params, run.timeseries
    out = {"run": run.name, "P_Pa": p.surcharge_pressure, "fill_seed": p.fill_seed, "friction_wall": p.friction_wall,
           "young_modulus_Pa": p.young_modulus, "orifice_over_d": p.orifice_diameter / p.grain_diameter,
           "stop_reason": run.meta.get("stop_reason"),
           "discharged_at_stop": float(1.0 - ts["mass_inside_kg"].iloc[-1] / run.initial_mass)}
    if "wall_force_z_N" in ts.columns and "base_force_N" in ts.columns:
        held = float(ts["wall_force_z_N"].iloc[-1] + ts["base_force_N"].iloc[-1])
        if held > 0:
            out["wall_share_at_stop"] = float(ts["wall_force_z_N"].iloc[-1]) / held
    return out


def _is_jam(row) -> bool:
    return row["P_Pa"] > 0 and row.get("stop_reason") == "clogged"


def jams(runs) -> dict:
    """Of every forced run of the study (``Study.every_run``: its series refuse a clogged run, and a series needs
    two pressures), the columns that jammed under the lid, and at each orifice (Do/d) the bracket between the
    largest P that ran to its stop and the smallest that jammed: {"jams": [...], "jam_brackets": [...]}."""
    rows = [_stop_state(run) for run in runs if run.params.surcharge_pressure > 0]
    brackets = []
    for ratio in sorted({r["orifice_over_d"] for r in rows}):
        at = [r for r in rows if r["orifice_over_d"] == ratio]
        jammed = [r for r in at if _is_jam(r)]
        ran = [r for r in at if not _is_jam(r)]
        if jammed:
            brackets.append({"orifice_over_d": ratio,
                             "ran_to_stop_max_Pa": max((r["P_Pa"] for r in ran), default=None),
                             "jammed_min_Pa": min(r["P_Pa"] for r in jammed),
                             "jammed": len(jammed), "forced": len(at),
                             "jammed_max_discharged": max(r["discharged_at_stop"] for r in jammed)})
    out = {"jams": sorted((r for r in rows if _is_jam(r)), key=lambda r: (r["P_Pa"], r["run"]))}
    if brackets:
        out["jam_brackets"] = brackets
    return out


def row_of(run) -> dict:
    """The numbers of one run (the per-row table)."""
    p = run.params
    silo = run.silo()
    rho_b = run.bulk_density
    scale = math.sqrt(rho_b * p.surcharge_pressure) * p.orifice_diameter ** 3 / p.silo_diameter
    q_bev = theory.beverloo(silo)
    sol = ode(run)
    row = _stop_state(run)
    row.update(rho_b=rho_b, timestep_fraction=p.timestep_fraction, Q_beverloo=q_bev, scaling_kg_per_s=scale or None)
    row.update(accuracy_in_windows(run))
    ts = run.timeseries
    for key, window in (("start", START), ("end", END)):
        try:
            q = _flow(run, window)
        except ValueError as exc:         # the run stopped before the window
            row[f"{key}_error"] = str(exc)
            continue
        row[f"Q_{key}"], row[f"Q_{key}_stderr"] = q["value"], q["stderr"]
        row[f"Q_{key}_over_beverloo"] = q["value"] / q_bev
        row[f"Q_{key}_over_beverloo_stderr"] = q["stderr"] / q_bev
        if scale:
            row[f"c_{key}"], row[f"c_{key}_stderr"] = q["value"] / scale, q["stderr"] / scale
        q_ode = _ode_flow(sol, run.initial_mass, window)
        row[f"Q_{key}_ode"] = q_ode
        if q_ode:
            row[f"Q_{key}_over_ode"] = q["value"] / q_ode
    for key, scaled in (("w", True), ("u", False)):     # w = W_d' rho_b/(P_bar Q), u = W_d'/Q at MASTER_BINS
        m = master_ratio(run, scaled)
        if m is None:
            continue
        frac, w = m
        sel = (frac >= MASTER_WINDOW[0]) & (frac <= MASTER_WINDOW[1])
        if sel.sum() >= 10:
            row[f"{key}_mean"], row[f"{key}_sd"] = float(np.mean(w[sel])), float(np.std(w[sel], ddof=1))
            idx = np.digitize(frac, MASTER_BINS)
            row[f"{key}_bins"] = [float(np.mean(w[idx == k])) if np.any(idx == k) else None
                                  for k in range(1, len(MASTER_BINS))]
    w_p = surcharge_work(run)
    if w_p is not None and "gravity_work_cum_J" in ts.columns:
        k = _end_index(run)             # up to the end window's last discharged fraction, as everything read here
        row["W_P_over_W_g"] = float(w_p.iloc[k] / ts["gravity_work_cum_J"].iloc[k])
    return row


def _line_fit(x, y, sy) -> dict:
    """Weighted least squares y = A + B x with the covariance scaled by chi^2/dof where that is above 1."""
    x, y, sy = (np.asarray(v, float) for v in (x, y, sy))
    w = 1.0 / np.where(sy > 0, sy, np.nan) ** 2
    X = np.column_stack([np.ones_like(x), x])
    cov = np.linalg.inv(X.T @ (X * w[:, None]))
    a, b = cov @ (X.T @ (w * y))
    res = y - (a + b * x)
    dof = len(x) - 2
    chi2 = float(np.sum(w * res ** 2))
    scale = max(1.0, chi2 / dof) if dof > 0 else 1.0
    return {"A": float(a), "A_stderr": float(math.sqrt(cov[0, 0] * scale)), "B": float(b),
            "B_stderr": float(math.sqrt(cov[1, 1] * scale)), "AB_cov": float(cov[0, 1] * scale), "chi2": chi2, "dof": dof}


def doubling_pressure(line: dict) -> tuple:
    """(P, its standard error) [Pa] where the line Q_end^2 = A + B P gives twice the free discharge's Q_end:
    P = 3 A / B (first-order errors with the covariance of A and B); (None, None) without a positive A and B."""
    a, b = line["A"], line["B"]
    if not (a > 0 and b > 0):
        return None, None
    p = 3.0 * a / b
    rel2 = (line["A_stderr"] / a) ** 2 + (line["B_stderr"] / b) ** 2 - 2.0 * line.get("AB_cov", 0.0) / (a * b)
    return p, p * math.sqrt(max(rel2, 0.0))


def start_column(run) -> float:
    """The column's height over Ds in the middle of the start window: z0 (1 - the window's mean fraction)."""
    return run.initial_column_height * (1.0 - float(np.mean(START))) / run.params.silo_diameter


def surcharge_share_at_base(run) -> float:
    """The share of the base's sigma_zz that the surcharge gives by Walters' slice balance in the middle of the
    start window, P e^{-4 B z/Ds} over that plus the column's own g rho_b Ds/(4B) (1 - e^{-4 B z/Ds}) (the B of
    the run's wall, ``theory.model_for_wall``): near 0 where the column screens P from the orifice (the papers'
    tall column), near 1 where P sets the stress at the orifice."""
    silo = run.silo()
    if silo.surcharge_pressure <= 0:
        return 0.0
    z = start_column(run) * run.params.silo_diameter
    b = theory.model_for_wall(run.params.friction_wall).B_value
    total = float(theory.walters_sigma_zz(z, silo, b))
    return silo.surcharge_pressure * math.exp(-4.0 * b * z / silo.silo_diameter) / total


def _ratio(a, ea, b, eb) -> tuple:
    """a/b and its first-order error from independent errors of a and b."""
    r = a / b
    return r, abs(r) * math.hypot(ea / a, eb / b)


def _line_fits(line) -> bool:
    """A straight line fits within the errors: chi^2/dof < 3."""
    return line["dof"] > 0 and line["chi2"] / line["dof"] < 3


def start_change(st) -> tuple:
    """Of ``q_start_over_beverloo`` (its first entry P = 0): the largest relative change of Q_start under P, its
    error and the index of its P; None without a free discharge and a forced one."""
    if not st or st["P_Pa"][0] != 0 or len(st["P_Pa"]) < 2:
        return None
    v0, e0 = st["value"][0], st["stderr"][0]
    change = [_ratio(v, e, v0, e0) for v, e in zip(st["value"][1:], st["stderr"][1:])]
    k = max(range(len(change)), key=lambda i: abs(change[i][0] - 1.0))
    return change[k][0] - 1.0, change[k][1], k + 1


def fit(group, per_run) -> dict:
    """The rows, and across them: Q_end^2 = A + B P, the prefactor of sqrt(rho_b P) Do^3/Ds from B, the P where
    Q_end doubles (3A/B), Q_start against Beverloo, the spread of w, the fills at the largest P."""
    rows = [row_of(r) for r in sorted(group, key=lambda r: (r.params.surcharge_pressure, r.params.fill_seed))]
    out = {"surcharge_rows": rows, "windows": {"start": list(START), "end": list(END), "master": list(MASTER_WINDOW)}}
    ends = [r for r in rows if _good(r, "Q_end")]
    if len({r["P_Pa"] for r in ends}) >= 3:
        p = np.array([r["P_Pa"] for r in ends])
        q = np.array([r["Q_end"] for r in ends])
        sq = np.array([r["Q_end_stderr"] for r in ends])
        line = _line_fit(p, q ** 2, 2 * q * sq)
        rho_b = float(np.mean([r["rho_b"] for r in ends]))
        g = group[0].params
        geo = g.orifice_diameter ** 6 / g.silo_diameter ** 2
        if line["B"] > 0:
            c = math.sqrt(line["B"] / (rho_b * geo))
            line.update(c=c, c_stderr=0.5 * c * line["B_stderr"] / line["B"])
        line["P_double"], line["P_double_stderr"] = doubling_pressure(line)
        line["P_max"] = float(p.max())
        # the ODE's Q_end^2 against P over the same rows: its slope, for the same prefactor
        ode_rows = [(r["P_Pa"], r["Q_end_ode"]) for r in ends if r.get("Q_end_ode")]
        if len(ode_rows) >= 2:
            op, oq = np.array(ode_rows).T
            b_ode = float(np.polyfit(op, oq ** 2, 1)[0])
            line["B_ode"] = b_ode
            if b_ode > 0:
                line["c_ode"] = math.sqrt(b_ode / (rho_b * geo))
        out["q_end_squared_line"] = line
    starts = [r for r in rows if "Q_start_over_beverloo" in r and not r["flagged"] and r["fill_seed"] == rows[0]["fill_seed"]]
    if starts:
        by_name = {r.name: r for r in group}
        out["q_start_over_beverloo"] = {"P_Pa": [r["P_Pa"] for r in starts],
                                        "value": [r["Q_start_over_beverloo"] for r in starts],
                                        "stderr": [r["Q_start_over_beverloo_stderr"] for r in starts],
                                        "column_over_Ds": [start_column(by_name[r["run"]]) for r in starts],
                                        "surcharge_share_at_base": [surcharge_share_at_base(by_name[r["run"]])
                                                                    for r in starts]}
    ws = [r for r in rows if r.get("w_bins") and r.get("u_bins") and not r["flagged"]]
    if len({r["P_Pa"] for r in ws}) >= 2:
        out["master"] = {"P_Pa": [r["P_Pa"] for r in ws], "w_means": [r["w_mean"] for r in ws],
                         "w": _bin_spread([r["w_bins"] for r in ws]), "u": _bin_spread([r["u_bins"] for r in ws])}
    ok = [r for r in rows if not r["flagged"] and "Q_end" in r]
    top = max((r["P_Pa"] for r in ok), default=0.0)
    fills = list({r["fill_seed"]: r for r in ok if r["P_Pa"] == top}.values())
    if top > 0 and len(fills) >= 2:
        a, b = fills[0], fills[1]
        err = math.hypot(a["Q_end_stderr"], b["Q_end_stderr"])
        out["fills_at_top"] = {"P_Pa": top, "fill_seeds": [a["fill_seed"], b["fill_seed"]],
                               "Q_end": [a["Q_end"], b["Q_end"]], "difference": a["Q_end"] - b["Q_end"],
                               "difference_stderr": err, "z": (a["Q_end"] - b["Q_end"]) / err if err > 0 else None}
    return out


def compare_series(main: dict, others: list) -> dict:
    """The main series' rows beside the rows of another series in other grains (``Study.compare``): pairs of rows
    at one P, fill and wall friction whose Young's modulus differs, with the ratios of Q at the start and at the
    end (stiff over soft, first-order errors) and each row's largest overlap up to the end window."""
    pairs = []
    key = ("P_Pa", "fill_seed", "friction_wall")
    for other in others:
        for a in main.get("surcharge_rows") or []:
            for b in other.get("surcharge_rows") or []:
                if any(a[k] != b[k] for k in key) or a["young_modulus_Pa"] == b["young_modulus_Pa"]:
                    continue
                soft, stiff = sorted((a, b), key=lambda r: r["young_modulus_Pa"])
                pair = {"P_Pa": a["P_Pa"], "fill_seed": a["fill_seed"], "friction_wall": a["friction_wall"],
                        "young_modulus_Pa": [soft["young_modulus_Pa"], stiff["young_modulus_Pa"]],
                        "runs": [soft["run"], stiff["run"]], "flagged": [soft["flagged"], stiff["flagged"]],
                        "max_overlap_in_windows_over_d": [soft.get("max_overlap_in_windows_over_d"),
                                                          stiff.get("max_overlap_in_windows_over_d")]}
                for w in ("start", "end"):
                    if f"Q_{w}" in soft and f"Q_{w}" in stiff:
                        pair[f"Q_{w}_ratio"], pair[f"Q_{w}_ratio_stderr"] = _ratio(
                            stiff[f"Q_{w}"], stiff[f"Q_{w}_stderr"], soft[f"Q_{w}"], soft[f"Q_{w}_stderr"])
                pairs.append(pair)
    out = {"stiffness_pairs": pairs} if pairs else {}
    claims = scalings([dict(main, **out)] + list(others))
    if claims:
        out["scalings"] = claims
    return out


#: the papers whose claims ``scalings`` reads: the abstract of the first forced-discharge paper and the forced
#: discharge's simulation and theory
CLAIMS_FROM = {"flow": "arXiv:1703.03519", "theory": "arXiv:2509.04368"}
#: a claim of no change holds within this relative change (and needs its twice-error below it)
NO_CHANGE = 0.1
#: a column is tall for the start's claim where the surcharge gives less than this share of the base's stress
#: (Walters) at the largest P
TALL_SHARE = 0.1
#: the verdicts: an effect the claim expects stays within twice its error ("not seen"); the runs contradict the
#: claim ("not reproduced"); a claim of no change whose twice-error exceeds NO_CHANGE ("inconclusive")
VERDICTS = ("reproduced", "in part", "not seen", "not reproduced", "inconclusive", "not tested")


def _grains(o) -> str:
    y = o.get("young_modulus_Pa")
    return "" if not y else f"Y = {y / 1e6:g} MPa"


def _claim(claim, source, o, reading, verdict, why="") -> dict:
    assert verdict in VERDICTS, verdict
    return {"claim": claim, "source": CLAIMS_FROM[source], "series": _grains(o) if o else "", "reading": reading,
            "verdict": verdict + (f" ({why})" if why else "")}


def _good(row, *keys) -> bool:
    """The row is unflagged and has each Q with a finite, positive error."""
    return not row["flagged"] and all(k in row and math.isfinite(row.get(f"{k}_stderr", float("nan")))
                                      and row[f"{k}_stderr"] > 0 for k in keys)


def _claim_start(series) -> dict:
    claim = "Q at the start of a tall forced column scales as Beverloo's (P does not change it)"
    o = next((x for x in series if start_change(x.get("q_start_over_beverloo"))), None)
    if o is None:
        return _claim(claim, "theory", None, "needs a free discharge and a forced one of one fill", "not tested")
    st = o["q_start_over_beverloo"]
    c, ce, k = start_change(st)
    share = max(st.get("surcharge_share_at_base") or [0.0])
    reading = (f"Q_start/Beverloo {st['value'][0]:.3f} ± {st['stderr'][0]:.3f} at P = 0, {st['value'][k]:.3f} ± "
               f"{st['stderr'][k]:.3f} at {st['P_Pa'][k] / 1e3:g} kPa: {100 * c:+.0f} ± {100 * ce:.0f} %")
    if st.get("column_over_Ds"):
        reading += (f"; a column {max(st['column_over_Ds']):.1f} Ds tall at the start, where P gives {share:.2f} of "
                    "the base's σzz (Walters)")
    if share >= TALL_SHARE:
        return _claim(claim, "theory", o, reading, "not tested",
                      f"not a tall column: P gives {100 * TALL_SHARE:g} % or more of the base's stress")
    if abs(c) > max(NO_CHANGE, 2 * ce):
        return _claim(claim, "theory", o, reading, "not reproduced")
    return _claim(claim, "theory", o, reading, "reproduced" if 2 * ce < NO_CHANGE else "inconclusive")


def _claim_end(series) -> dict:
    claim = "Q at the end scales as √(ρb P) Do³/Ds"
    o = next((x for x in series if x.get("q_end_squared_line")), None)
    if o is None:
        return _claim(claim, "theory", None, "needs rows at three pressures with an end window", "not tested")
    line = o["q_end_squared_line"]
    reading = (f"Q_end² = A + B P: B = {line['B'] * 1e9:.3f} ± {line['B_stderr'] * 1e9:.3f} (g/s)²/kPa, "
               f"χ²/dof = {line['chi2']:.1f}/{line['dof']}")
    if not _line_fits(line):
        return _claim(claim, "theory", o, reading, "not reproduced", "Q_end² is not linear in P")
    if not line["B"] > 2 * line["B_stderr"]:
        return _claim(claim, "theory", o, reading, "not seen")
    reading += f", c = {line['c']:.3f} ± {line['c_stderr']:.3f}"
    if line["A"] > 0:
        reading += f"; at the largest P ({line['P_max'] / 1e3:g} kPa) B P = {line['B'] * line['P_max'] / line['A']:.1f} A"
    return _claim(claim, "theory", o, reading, "in part",
                  "its P-dependence; one Do and one Ds: Do³/Ds not tested"
                  + ("" if line["A"] > 0 and line["B"] * line["P_max"] >= 3 * line["A"]
                     else "; the pure √P regime (B P ≫ A) lies beyond these rows"))


def _rise(row) -> tuple:
    r, e = _ratio(row["Q_end"], row["Q_end_stderr"], row["Q_start"], row["Q_start_stderr"])
    return r - 1.0, e


def _claim_rise(series) -> dict:
    claim = "under P the flow rate increases during the discharge"
    for o in series:
        rows = [r for r in o.get("surcharge_rows") or [] if _good(r, "Q_start", "Q_end")]
        if not rows:
            continue
        first = min(r["fill_seed"] for r in rows)
        free = [r for r in rows if r["P_Pa"] == 0 and r["fill_seed"] == first]
        forced = [r for r in rows if r["P_Pa"] > 0 and r["fill_seed"] == first]
        if not (free and forced):
            continue
        top = max(forced, key=lambda r: r["P_Pa"])
        (c, ce), (c0, ce0) = _rise(top), _rise(free[0])
        reading = (f"Q_end/Q_start − 1 = {100 * c:+.0f} ± {100 * ce:.0f} % at {top['P_Pa'] / 1e3:g} kPa, "
                   f"{100 * c0:+.0f} ± {100 * ce0:.0f} % at P = 0")
        if c < -2 * ce:
            return _claim(claim, "flow", o, reading, "not reproduced", "Q falls")
        if c <= 2 * ce:
            return _claim(claim, "flow", o, reading, "not seen")
        if c - c0 > 2 * math.hypot(ce, ce0):
            return _claim(claim, "flow", o, reading, "reproduced")
        return _claim(claim, "flow", o, reading, "in part", "a rise, not told apart from the free discharge's")
    return _claim(claim, "flow", None, "needs a free discharge and a forced one with both windows", "not tested")


def _claim_material(series) -> dict:
    claim = "under P the flow rate becomes sensitive to the material properties"
    o = next((x for x in series if x.get("stiffness_pairs")), None)
    pairs = [p for p in (o or {}).get("stiffness_pairs") or [] if "Q_end_ratio" in p
             and math.isfinite(p["Q_end_ratio_stderr"]) and p["Q_end_ratio_stderr"] > 0]
    forced = [p for p in pairs if p["P_Pa"] > 0]
    if not forced:
        return _claim(claim, "flow", o, "needs rows in other grains at one P (a stiffness pair)", "not tested")
    moved = lambda p: abs(p["Q_end_ratio"] - 1.0) > 2 * p["Q_end_ratio_stderr"]
    text = lambda p, where: (f"Y {p['young_modulus_Pa'][0] / 1e6:g} → {p['young_modulus_Pa'][1] / 1e6:g} MPa: Q_end × "
                             f"{p['Q_end_ratio']:.3f} ± {p['Q_end_ratio_stderr']:.3f} {where}"
                             + (" (a row past the overlap limit)" if any(p["flagged"]) else ""))
    reading = "; ".join([text(p, f"at {p['P_Pa'] / 1e3:g} kPa") for p in forced]
                        + [text(p, "at P = 0") for p in pairs if p["P_Pa"] == 0]) + "; grain stiffness only"
    if not any(moved(p) for p in forced):
        return _claim(claim, "flow", o, reading, "not seen")
    if any(moved(p) for p in pairs if p["P_Pa"] == 0):
        return _claim(claim, "flow", o, reading, "not reproduced", "the grains matter at P = 0 as well")
    if all(any(p["flagged"]) for p in forced if moved(p)):
        return _claim(claim, "flow", o, reading, "inconclusive", "each pair that moves has a row past the overlap limit")
    return _claim(claim, "flow", o, reading, "reproduced")


def _claim_master(series) -> dict:
    claim = "W_d′ ρb/(P̄ Q) follows one master curve"
    o = next((x for x in series if (x.get("master") or {}).get("w", {}).get("median_relative_spread") is not None
              and x["master"]["u"]["median_relative_spread"] is not None), None)
    if o is None:
        return _claim(claim, "flow", None, "needs rows at two pressures with the energy and pressure logs", "not tested")
    sw, su = o["master"]["w"]["median_relative_spread"], o["master"]["u"]["median_relative_spread"]
    reading = f"spread {100 * sw:.0f} % between the rows (median over the bins), the unscaled W_d′/Q {100 * su:.0f} %"
    if sw < 0.1 and sw < su / 3:
        return _claim(claim, "flow", o, reading, "reproduced")
    if sw < su / 2:
        return _claim(claim, "flow", o, reading, "in part", "closer together, not within 10 %")
    return _claim(claim, "flow", o, reading, "not reproduced")


def _claim_ode(series) -> dict:
    claim = "the work–energy ODE (the lid's work, μ(I), Walters) predicts these scalings only in part"
    o = next((x for x in series if "c_ode" in (x.get("q_end_squared_line") or {})
              and "c" in x["q_end_squared_line"]), None)
    if o is None:
        return _claim(claim, "theory", None, "needs the line of Q_end² with the ODE beside each row", "not tested")
    line = o["q_end_squared_line"]
    r, re_ = _ratio(line["c_ode"], 0.0, line["c"], line["c_stderr"])
    starts = [x["Q_start_over_ode"] for x in o["surcharge_rows"] if x["P_Pa"] > 0 and not x["flagged"]
              and x.get("Q_start_over_ode")]
    reading = (f"the ODE's slope gives c = {line['c_ode']:.3f}, {r:.1f} ± {re_:.1f} × the runs'"
               + (f"; the runs' Q_start under P is {min(starts):.2f}–{max(starts):.2f} × the ODE's" if starts else ""))
    misses = []
    if abs(line["c_ode"] - line["c"]) > 2 * line["c_stderr"]:
        misses.append("its prefactor of √P")
    if starts and max(abs(x - 1.0) for x in starts) > NO_CHANGE:
        misses.append("Q at the start")
    if not misses:
        return _claim(claim, "theory", o, reading, "not reproduced", "the ODE agrees with the runs")
    return _claim(claim, "theory", o, reading, "reproduced", "the ODE misses " + " and ".join(misses))


def scalings(series) -> list:
    """The forced-discharge papers' claims, each against the first series (the main one first) that can test it:
    [{"claim", "source", "series", "reading", "verdict"}], the verdict one of ``VERDICTS`` with its reason."""
    if not any(o.get("surcharge_rows") for o in series):
        return []
    return [f(series) for f in (_claim_start, _claim_end, _claim_rise, _claim_material, _claim_master, _claim_ode)]


def _bin_spread(curves) -> dict:
    """The rows' curves at matched bins: the relative sd between the rows in each bin, and its median."""
    rel = []
    for k in range(len(MASTER_BINS) - 1):
        v = np.array([c[k] for c in curves if c[k] is not None and math.isfinite(c[k])])
        rel.append(float(np.std(v, ddof=1) / abs(np.mean(v))) if len(v) >= 2 and np.mean(v) != 0 else None)
    good = [x for x in rel if x is not None]
    return {"relative_spread_by_bin": rel, "median_relative_spread": float(np.median(good)) if good else None}


def render(o) -> list:
    rows = o.get("surcharge_rows")
    if not rows:
        return []
    lines = ["", f"Each row a free discharge with the pressure P held on its free surface by the lid (P = 0: no lid). Q "
             f"is the slope of M(t) over the discharged fractions {START[0]:g}–{START[1]:g} (start) and "
             f"{END[0]:g}–{END[1]:g} (end), ± from block slopes; Beverloo with C = π√2/8, k = 1.72 and the row's ρb; "
             "c = Q / (√(ρb P) Do³/Ds), the forced-flow scaling's prefactor; the ODE: the energy balance with the "
             f"surcharge's power P Q/ρb, Walters' pressures under P, μ(I) = {theory.ModelParams().mu_I:g}, "
             f"α = {theory.ModelParams().alpha:g} (on a wall smoother than μ(I): μ(I) = tanφ by Jenike's rule, "
             "`theory.model_for_wall`); w = W_d′ ρb / (P̄ Q), P̄ the "
             f"mean normal stress on the wetted wall and the base, averaged over discharged fractions "
             f"{MASTER_WINDOW[0]:g}–{MASTER_WINDOW[1]:g} (± its sd along the row); W_P/W_g, the lid's work over "
             f"gravity's, up to {END[1]:g} discharged.", "",
             "| run | P [kPa] | fill | dt/t_R | ρb | Q start [g/s] | ÷ Beverloo | ÷ ODE | Q end [g/s] | ÷ Beverloo "
             "| ÷ ODE | c end | w | W_P/W_g | stop |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['run']} | {r['P_Pa'] / 1e3:g} | {r['fill_seed']} | {r['timestep_fraction']:g} | {r['rho_b']:.0f} | "
            f"{common.pm({k: v * 1e3 for k, v in r.items() if k.startswith('Q_start') and isinstance(v, float)}, 'Q_start')} | "
            f"{common.pm(r, 'Q_start_over_beverloo')} | {common.cell(r, 'Q_start_over_ode', '{:.3f}')} | "
            f"{common.pm({k: v * 1e3 for k, v in r.items() if k.startswith('Q_end') and isinstance(v, float)}, 'Q_end')} | "
            f"{common.pm(r, 'Q_end_over_beverloo')} | {common.cell(r, 'Q_end_over_ode', '{:.3f}')} | "
            f"{common.pm(r, 'c_end')} | {common.pm({'w': r.get('w_mean'), 'w_stderr': r.get('w_sd')}, 'w')} | "
            f"{common.cell(r, 'W_P_over_W_g', '{:.2f}')} | {r.get('stop_reason') or '–'}"
            f"{' (flagged: kept out of the fits)' if r['flagged'] else ''}"
            f"{' (flagged past the end window only: overlap %.2f %% d up to it)' % (100 * r['max_overlap_in_windows_over_d']) if r.get('flags_after_windows') else ''} |")
    line = o.get("q_end_squared_line")
    lines.append("")
    if line:
        fits_line = _line_fits(line)
        text = (f"Q_end² against P: A + B P with A = {line['A'] * 1e6:.3f} ± {line['A_stderr'] * 1e6:.3f} (g/s)², "
                f"B = {line['B'] * 1e9:.4f} ± {line['B_stderr'] * 1e9:.4f} (g/s)²/kPa, χ²/dof = {line['chi2']:.1f}/{line['dof']}")
        if line["B"] > 2 * line["B_stderr"]:
            p_max = max(r["P_Pa"] for r in rows if "Q_end" in r)
            text += (f"; its slope is the scaling Q_end = c √(ρb P) Do³/Ds with c = {line['c']:.3f} ± {line['c_stderr']:.3f}"
                     + (f" (the ODE's slope gives c = {line['c_ode']:.3f})" if "c_ode" in line else "")
                     + f"; at the largest P the P term is {line['B'] * p_max / line['A']:.1f} × the free discharge's A. "
                     + ("A straight line fits." if fits_line else
                        "A straight line does not fit within the errors (χ²/dof ≥ 3): Q_end² is not linear in P here."))
            if line.get("P_double") and fits_line:
                pd, pe = line["P_double"], line["P_double_stderr"]
                text += (f" Q_end doubles (Q_end² = 4A) at P = 3A/B = {pd / 1e3:.1f} ± {pe / 1e3:.1f} kPa, "
                         + ("within these rows." if pd <= line["P_max"] else
                            f"beyond the largest P of these rows ({line['P_max'] / 1e3:g} kPa)."))
        else:
            text += ": no slope above twice its error, so Q_end does not grow with P over these rows."
        lines.append(text + " One Do and one Ds: the scaling's Do³/Ds (against Beverloo's Do^5/2) is not tested.")
    else:
        lines.append("Q_end² against P: needs rows at three pressures or more with an end window (not yet).")
    st = o.get("q_start_over_beverloo")
    if st:
        pairs = ", ".join(f"{p / 1e3:g} kPa: {v:.3f} ± {e:.3f}" for p, v, e in zip(st["P_Pa"], st["value"], st["stderr"]))
        lines.append("")
        text = f"Q at the start over Beverloo: {pairs}."
        if start_change(st):
            v0 = st["value"][0]
            c, e, k = start_change(st)
            where = f"{st['P_Pa'][k] / 1e3:g} kPa"
            if abs(c) < max(0.1, 2 * e):
                text += (f" Under P the start stays within 10 % of the free discharge's (at most {100 * c:+.0f} ± "
                         f"{100 * e:.0f} %, at {where}): the column screens the surcharge from the orifice (Janssen).")
            else:
                text += (f" Under P the start {'rises' if c > 0 else 'falls'} by {100 * c:+.0f} ± {100 * e:.0f} % (at {where}): "
                         "this column does not screen the surcharge from the orifice.")
            text += (" The free discharge's start is " + ("within 10 % of" if abs(v0 - 1.0) < 0.1 else f"{v0:.2f} ×")
                     + " Beverloo's.")
        lines.append(text)
    m = o.get("master")
    if m and m["w"]["median_relative_spread"] is not None and m["u"]["median_relative_spread"] is not None:
        sw, su = m["w"]["median_relative_spread"], m["u"]["median_relative_spread"]
        lines.append("")
        lines.append(f"At matched discharged fractions the rows' w = W_d′ ρb/(P̄ Q) spread by {100 * sw:.0f} % between "
                     f"them (median over the bins), the unscaled W_d′/Q by {100 * su:.0f} %: "
                     + ("scaled by the mean pressure the rows' curves come together (a master curve within "
                        f"{100 * sw:.0f} %)." if sw < 0.1 and sw < su / 3 else
                        "scaling by the mean pressure does not bring the rows' curves together within 10 %."))
    names = {r["run"] for r in rows}
    jammed = [r for r in rows if _is_jam(r)] + [r for r in o.get("jams") or [] if r["run"] not in names]
    paper_y = SiloParams().young_modulus
    for r in jammed:
        grains = "" if r["young_modulus_Pa"] == paper_y else f", Y = {r['young_modulus_Pa'] / 1e6:g} MPa"
        lines.append("")
        lines.append(f"Jammed under P = {r['P_Pa'] / 1e3:g} kPa (μ_wall = {r['friction_wall']:g}{grains}, {r['run']}): "
                     f"{100 * r['discharged_at_stop']:.1f} % discharged, then nothing crossed the orifice for the clog "
                     "time" + (f"; the side wall then held {100 * r['wall_share_at_stop']:.0f} % of the column and its "
                               "load" if "wall_share_at_stop" in r else "") + ". "
                     + ("One reading, not tested here: a rigid lid makes the free surface come down as one piece, so "
                        "the grains at the wall must slide on it under the surcharge's stress, which a rough wall resists."
                        if r["friction_wall"] >= 0.5 else
                        f"The wall is smooth here (μ_wall = {r['friction_wall']:g}), so its friction is not what stops "
                        f"the column: the orifice (Do = {r['orifice_over_d']:g} d) is bridged under the load."))
    for b in o.get("jam_brackets") or []:
        ran = b["ran_to_stop_max_Pa"]
        lines.append("")
        lines.append(f"At Do = {b['orifice_over_d']:g} d, {b['jammed']} of the {b['forced']} forced runs jammed, each within "
                     f"{100 * b['jammed_max_discharged']:.1f} % discharged, from P = {b['jammed_min_Pa'] / 1e3:g} kPa on; "
                     + (f"every run up to {ran / 1e3:g} kPa ran to its stop" if ran is not None and ran < b["jammed_min_Pa"]
                        else "runs at pressures up to and past the smallest jam ran to their stop" if ran is not None
                        else "none ran to its stop")
                     + " (every grain stiffness and wall friction of the study together).")
    f = o.get("fills_at_top")
    if f:
        lines.append("")
        lines.append(f"Two fills at P = {f['P_Pa'] / 1e3:g} kPa: Q_end {f['Q_end'][0] * 1e3:.3f} and {f['Q_end'][1] * 1e3:.3f} g/s, "
                     f"difference {f['difference'] * 1e3:+.3f} ± {f['difference_stderr'] * 1e3:.3f} g/s"
                     + (f" ({f['z']:+.1f} combined errors)." if f.get("z") is not None else "."))
    for pr in o.get("stiffness_pairs") or []:
        ys = [y / 1e6 for y in pr["young_modulus_Pa"]]
        ov = ["–" if v is None else f"{100 * v:.2f} % d" for v in pr["max_overlap_in_windows_over_d"]]
        ratios = "; ".join(
            f"Q at the {w} {pr[f'Q_{w}_ratio']:.3f} ± {pr[f'Q_{w}_ratio_stderr']:.3f}"
            + (" (within twice its error of 1)" if abs(pr[f"Q_{w}_ratio"] - 1) <= 2 * pr[f"Q_{w}_ratio_stderr"] else
               " (more than twice its error from 1)")
            for w in ("start", "end") if f"Q_{w}_ratio" in pr)
        lines.append("")
        lines.append(f"Grain stiffness at P = {pr['P_Pa'] / 1e3:g} kPa (fill {pr['fill_seed']}, μ_wall = "
                     f"{pr['friction_wall']:g}): Y = {ys[1]:g} MPa over Y = {ys[0]:g} MPa, {ratios}; the largest "
                     f"overlaps up to the end window {ov[0]} and {ov[1]}"
                     + (" (the softer row is flagged within the windows: this pair says whether its Q holds)."
                        if pr["flagged"][0] and not pr["flagged"][1] else "."))
    if o.get("scalings"):
        lines += ["", "The papers' claims against these runs (each read in the first series that can test it; "
                  "“not seen”: an effect within twice its error; “not reproduced”: the runs contradict it):", "",
                  "| claim | paper | series | these runs | verdict |", "|---|---|---|---|---|"]
        lines += [f"| {c['claim']} | {c['source']} | {c['series'] or '–'} | {c['reading']} | {c['verdict']} |"
                  for c in o["scalings"]]
    lines.append("")
    lines.append("Figures: `fig_surcharge_flow` (Q along each discharge with the ODE; Q_end² against P), "
                 "`fig_surcharge_master` (w along each discharge).")
    return lines


def figure_flow(group, result, summary, runs=()):
    """fig_surcharge_flow: (a) Q against the discharged fraction for each P, the ODE dashed; (b) Q_end^2 against P
    with the straight line and the ODE's, and the rows and line of each other series of the study (other grains or
    wall, from ``summary``)."""
    rows = result.get("surcharge_rows") or []
    if not rows:
        return None
    plt = common.pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.5, 4.4))
    by_name = {r.name: r for r in group}
    for i, row in enumerate(rows):
        run = by_name.get(row["run"])
        if run is None:
            continue
        ts = run.timeseries
        t = ts["time_s"].to_numpy()
        q = smoothed_derivative(t, ts["discharged_mass_kg"].to_numpy(), WINDOW_S)
        frac = 1.0 - ts["mass_inside_kg"].to_numpy() / run.initial_mass
        label = (f"P = {row['P_Pa'] / 1e3:g} kPa" + (f" (fill {row['fill_seed']})" if row["fill_seed"] != 1 else "")
                 + (" flagged, not fitted" if row["flagged"] else ""))
        ax.plot(frac, q * 1e3, ":" if row["flagged"] else "-", color=f"C{i}", lw=1.2, label=label)
        sol = ode(run)
        ax.plot(1.0 - sol.mass / run.initial_mass, sol.flow_rate * 1e3, "--", color=f"C{i}", lw=0.9)
    for lo, hi in (START, END):
        ax.axvspan(lo, hi, color="0.9", zorder=0)
    ax.set_xlabel("discharged fraction")
    ax.set_ylabel("Q [g/s]")
    ax.set_title("(a) Q along each discharge (dashed: the energy-balance ODE under P; grey: the windows)", fontsize=9)
    ax.legend(fontsize=7)
    ends = [r for r in rows if "Q_end" in r]
    if ends:
        p = np.array([r["P_Pa"] for r in ends]) / 1e3
        q2 = np.array([r["Q_end"] for r in ends]) ** 2 * 1e6
        e2 = 2 * np.array([r["Q_end"] * r["Q_end_stderr"] for r in ends]) * 1e6
        bad = np.array([r["flagged"] for r in ends])
        bx.errorbar(p[~bad], q2[~bad], yerr=e2[~bad], fmt="o", color="C0", label="DEM, end of the discharge")
        if bad.any():
            bx.errorbar(p[bad], q2[bad], yerr=e2[bad], fmt="o", mfc="none", color="C0", label="flagged (not fitted)")
        line = result.get("q_end_squared_line")
        pp = np.linspace(0.0, max(p.max(), 1e-9), 50)
        if line:
            bx.plot(pp, (line["A"] + line["B"] * pp * 1e3) * 1e6, "-", color="C0", lw=1, label="A + B P (fit)")
        for j, other in enumerate(((summary or {}).get("across_runs") or {}).get("surcharge_series_other") or []):
            pts = [r for r in other.get("surcharge_rows") or [] if "Q_end" in r and not r["flagged"]]
            if not pts:
                continue
            colour, op = f"C{j + 4}", np.array([r["P_Pa"] for r in pts]) / 1e3
            oq = np.array([r["Q_end"] for r in pts])
            grains = f"Y = {other['young_modulus_Pa'] / 1e6:g} MPa, μ_wall = {pts[0]['friction_wall']:g}"
            bx.errorbar(op, oq ** 2 * 1e6, yerr=2 * oq * np.array([r["Q_end_stderr"] for r in pts]) * 1e6, fmt="D",
                        ms=4, color=colour, label=f"DEM, {grains}")
            o_line = other.get("q_end_squared_line")
            if o_line:
                po = np.linspace(0.0, op.max(), 50)
                bx.plot(po, (o_line["A"] + o_line["B"] * po * 1e3) * 1e6, "-", color=colour, lw=1,
                        label=f"A + B P (fit, Y = {other['young_modulus_Pa'] / 1e6:g} MPa)")
        ode_pts = [(r["P_Pa"] / 1e3, r["Q_end_ode"] ** 2 * 1e6) for r in ends if r.get("Q_end_ode")]
        if ode_pts:
            op, oq = np.array(ode_pts).T
            bx.plot(op, oq, "s--", color="C3", ms=4, lw=0.9, label="ODE, same window")
        bx.set_yscale("log")          # the ODE's Q_end^2 runs to ten times the DEM's: both on one axis
        bx.set_xlabel("P [kPa]")
        bx.set_ylabel("Q_end² [(g/s)²], log scale")
        bx.set_title("(b) Q² at the end against the surcharge", fontsize=9)
        bx.legend(fontsize=7)
    fig.tight_layout()
    return fig


def figure_master(group, result, summary, runs=()):
    """fig_surcharge_master: w = W_d' rho_b / (P_bar Q) along each discharge."""
    rows = result.get("surcharge_rows") or []
    by_name = {r.name: r for r in group}
    plt = common.pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    drawn = 0
    for i, row in enumerate(rows):
        run = by_name.get(row["run"])
        m = master_ratio(run) if run is not None else None
        if m is None:
            continue
        frac, w = m
        ax.plot(frac, w, ":" if row["flagged"] else "-", color=f"C{i}", lw=1,
                label=f"P = {row['P_Pa'] / 1e3:g} kPa, fill {row['fill_seed']}" + (" (flagged)" if row["flagged"] else ""))
        drawn += 1
    if not drawn:
        plt.close(fig)
        return None
    ax.axvspan(*MASTER_WINDOW, color="0.93", zorder=0)
    ax.set_xlabel("discharged fraction")
    ax.set_ylabel("w = W_d′ ρb / (P̄ Q)")
    ax.set_title("Dissipated power over mean pressure × volume flow (grey: the averaging window)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
