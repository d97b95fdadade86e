"""Numbers from runs: per-run and across-run summaries, and the markdown report.

Across runs, every study of ``analysis.studies.STUDIES`` contributes its largest series
and the fits the registry names (``STUDY_FITS``: each computes numbers for the
summary and renders its lines of the report).  A series fit uses only the runs that pass
``series_refusal`` (clogged, intermittent, or with too short a steady window: the criteria
are ``fits.flow_steadiness``'s); the refused runs are listed by name with their reasons.

Which measured pressure is which (``analysis.measures.pressure``): the tan(delta) fits compare the
base force / As with eq-szzo (like with like: the base value); the ODE "with measured
pressures" uses the grains' mean sigma_zz over the bottom Rs (the paper's definition of
sigma_zz^o in the dissipation term) and the wall's <s_rr>.
"""
from __future__ import annotations

import functools
import math
import warnings

import numpy as np
import pandas as pd

from analysis.measures import errors, fits, ode_discharge, pressure, steady
from analysis import studies
from analysis.model import theory
from analysis.measures.energy import approach_comparison, work_fractions
from analysis.runs.io import ENERGY_COLUMNS, PRESSURE_COLUMNS, Run

PAPER = theory.PAPER


def _f(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)


def is_clogged(run: Run) -> bool:
    """The flow stopped: the run ended on its clog stop (``clog_time`` without an exit), or over
    the second half of the run (more than 10 samples) no grain left, short of its stop fraction."""
    if run.meta.get("stop_reason") == "clogged":
        return True
    ts = run.timeseries
    final = float(ts["discharged_mass_kg"].iloc[-1] / run.initial_mass)
    tail = ts[ts["time_s"] >= 0.5 * ts["time_s"].iloc[-1]]
    return bool(len(tail) > 10 and tail["discharged_mass_kg"].iloc[-1] == tail["discharged_mass_kg"].iloc[0]
                and final < run.params.stop_discharged_fraction)


#: the three tan(delta) fits of each run and series: name -> pressures of ``fits.fit_tan_delta``
TAN_DELTA_FITS = {"joint": ("wall", "base"), "wall": ("wall",), "base": ("base",)}
TAN_DELTA_LABELS = {"joint": "⟨σrr⟩ and base σzz together", "wall": "⟨σrr⟩ alone",
                    "base": "base σzz (base force/As) alone"}


def series_refusal(summary: dict) -> list:
    """Why a run is kept out of every series fit ([] when it is not), from its ``run_summary``.

    (a) it clogged (``is_clogged``), or has no plateau flow rate; (b) its flow is
    intermittent and (c) its steady window is too short, both by ``fits.flow_steadiness``
    over the plateau window: blocks of at least ``fits.BLOCK_S`` = 0.05 s, intermittent when
    the blocks' coefficient of variation exceeds ``fits.MAX_BLOCK_CV`` = 0.4 or a block flows
    below ``fits.MIN_BLOCK_OVER_MEDIAN`` = 0.25 x the median block; too short with fewer
    than ``fits.MIN_BLOCKS`` = 4 blocks or SE(Q)/Q above ``fits.MAX_RELATIVE_SE`` = 10 %.
    """
    if summary.get("clogged"):
        return ["clogged: no grain left over the second half of the run, which ended short of its stop fraction"]
    if "Q_kg_per_s" not in summary:
        return [f"no plateau flow rate: {summary.get('Q_error', 'unknown')}"]
    st = summary.get("flow_steadiness") or {}
    return list(st.get("intermittent", [])) + list(st.get("too_short", []))


def run_summary(run: Run, window=None) -> dict:
    p = run.params
    m = run.measured
    out = {"path": run.path, "silo_diameter_m": p.silo_diameter, "orifice_diameter_m": p.orifice_diameter,
           "orifice_shape": p.orifice_shape, "friction_grain": p.friction_grain,
           "friction_wall": p.friction_wall, "restitution": p.restitution, "seed": p.fill_seed,
           "grains": m.get("grains"), "fill_height_m": m.get("fill_height_m"),
           "bulk_density_kg_per_m3": run.bulk_density, "flags": run.flags,
           "bulk_packing_fraction": _f(m.get("bulk_packing_fraction")), "core_packing_fraction": _f(m.get("core_packing_fraction"))}
    try:
        od = fits.orifice_density(run)
        out["orifice_density_ratio"], out["orifice_density_ratio_grain_mean"] = od.ratio, _f(od.ratio_grain_mean)
        out["orifice_mean_density_ratio"] = _f(od.mean_density_ratio)
        out["orifice_velocity_m_per_s"] = _f(od.mean_velocity)
        out["orifice_velocity_grain_mean_m_per_s"] = _f(od.grain_mean_velocity)
    except ValueError as exc:
        out["orifice_density_ratio"] = out["orifice_density_ratio_grain_mean"] = None
        out["orifice_mean_density_ratio"] = None
        out["orifice_velocity_m_per_s"] = out["orifice_velocity_grain_mean_m_per_s"] = None
        out["orifice_density_error"] = str(exc)
    out.update({"wall_time_s": _f(run.meta.get("wall_time_s")), "grain_steps_per_s": _f(run.meta.get("grain_steps_per_s"))})
    ts = run.timeseries
    out["discharged_fraction_final"] = float(ts["discharged_mass_kg"].iloc[-1] / run.initial_mass)
    out["clogged"] = is_clogged(run)
    window = fits.plateau_window(run) if window is None else window
    out["plateau_window_discharged_fraction"] = list(window)
    try:
        if out["clogged"]:
            raise ValueError("the orifice clogged: no flow rate")
        q = fits.run_plateau(run, window)
        qb = theory.beverloo(run.silo())
        out.update({"Q_kg_per_s": q.value, "Q_stderr_kg_per_s": _f(q.stderr), "Q_fit": q.note,
                    "Q_beverloo_kg_per_s": qb, "Q_over_Q_beverloo": q.value / qb})
        out["flow_steadiness"] = fits.run_steadiness(run, window, q).as_dict()
    except ValueError as exc:
        out["Q_error"] = str(exc)
    out["packing_key"] = run.params.packing_key()
    if out.get("Q_stderr_kg_per_s") is not None:
        out["Q_total_stderr_kg_per_s"] = float(errors.total_stderr(out["Q_kg_per_s"], out["Q_stderr_kg_per_s"],
                                                                   errors.PACKING_TERM.relative))
    out["series_refusal"] = series_refusal(out)
    # the fits over a window of discharged fractions (Walters and [wd] against M) are a free discharge's:
    # a steady row holds one M, its pressures and W_d/Q are held against the model at its head (``steady``)
    if run.has(PRESSURE_COLUMNS) and not p.feed:
        out["tan_delta_fits"] = {}
        for key, which in TAN_DELTA_FITS.items():
            try:
                td = fits.fit_tan_delta([run], pressures=which)
                out["tan_delta_fits"][key] = td.as_dict()          # with bounds, at_bound and is_fit
            except ValueError as exc:
                out["tan_delta_fits"][key] = {"error": str(exc)}
        joint = out["tan_delta_fits"]["joint"]
        if "error" in joint:
            out["tan_delta_error"] = joint["error"]
        else:       # the joint fit's value only where it is one (at a bound: None, and at which)
            out.update({"tan_delta_fit": joint["value"] if joint["is_fit"] else None,
                        "tan_delta_stderr": _f(joint["stderr"]) if joint["is_fit"] else None,
                        "tan_delta_note": joint["note"], "tan_delta_is_fit": joint["is_fit"],
                        "tan_delta_at_bound": joint["at_bound"], "tan_delta_bounds": joint["bounds"]})
        try:
            out["base_stress"] = pressure.base_stress_comparison(run, window)
        except ValueError as exc:
            out["base_stress_error"] = str(exc)
        try:
            out["pressure_ratio"] = pressure.pressure_ratio_summary(run, window)
        except ValueError as exc:
            out["pressure_ratio_error"] = str(exc)
    if "Q_kg_per_s" in out and not p.feed:
        out.update(ode_comparison(run, window))
    if p.feed:
        try:
            out["steady"] = steady.summary(run)
            rho = out["steady"].get("orifice_density_ratio")
            if rho:
                out["orifice_density_ratio"] = rho["value"]
            out["ode_walters_over_dem"] = out["steady"]["ode_over_dem"]
        except ValueError as exc:
            out["steady_error"] = str(exc)
    else:
        heads = [h * p.silo_diameter for h in HEADS_OVER_DS]
        out["flow_at_heads"] = steady.free_flow_at_heads(run, heads, HEAD_HALF_WIDTH_DS * p.silo_diameter)
        if ode_discharge.is_real_discharge(run) and not is_clogged(run):
            try:
                out["ode_along_discharge"] = ode_discharge.along_discharge(run)
            except ValueError as exc:
                out["ode_along_discharge_error"] = str(exc)
    if run.has(ENERGY_COLUMNS):
        wf = work_fractions(run)
        out.update({k: wf[k] for k in ("gravity_work_J", "dissipated_J", "kinetic_out_J")})
        out["dissipated_fraction_of_gravity_work"] = wf["dissipated_over_gravity_work"]
        out["kinetic_out_fraction_of_gravity_work"] = wf["kinetic_out_over_gravity_work"]
        out["energy_system"] = "the grains whose centre is above the orifice plane z = 0 (the paper's)"
        if "dissipated_all_J" in wf:
            out.update({k: wf[k] for k in ("gravity_work_all_J", "dissipated_all_J", "kinetic_removed_J")})
            out["dissipated_all_fraction_of_gravity_work_all"] = wf["dissipated_all_over_gravity_work_all"]
        cmp_ = approach_comparison(run)
        if cmp_:
            out["energy_residual"] = cmp_["relative_difference"]
            out["energy_residual_note"] = ("(Approach 1 - Approach 2)/Approach 2, cumulative dissipation of every "
                                           "grain of the simulation (YADE's counters see every contact)")
            out["approach1"] = cmp_
        else:
            out["energy_residual"] = None
            out["energy_residual_note"] = "Approach 1 off; Approach 2 closes the balance by construction"
        if p.feed:
            return out
        try:
            mass, wq = fits.dissipation_samples(run, window)
            model = theory.dissipated_power_per_flow(mass, run.silo(), theory.ModelParams(mu_wall=p.friction_wall))
            out["dissipation_model_paper_mean_ratio"] = float(np.mean(wq) / np.mean(model))
            out["dissipation_model_note"] = (f"mean measured W_d'/Q over mean [wd] with mu(I) = {PAPER.mu_I:g}, "
                                             f"alpha = {PAPER.alpha:g} (window of the Q fit)")
        except ValueError as exc:
            out["dissipation_model_error"] = str(exc)
        try:
            mu, al = fits.fit_dissipation([run], window=window)
            out["dissipation_fit"] = {"mu_I": mu.value, "mu_I_stderr": _f(mu.stderr), "alpha": al.value,
                                      "alpha_stderr": _f(al.stderr), "mu_I_at_bound": mu.at_bound,
                                      "alpha_at_bound": al.at_bound, "mu_I_bounds": list(mu.bounds),
                                      "alpha_bounds": list(al.bounds), "is_fit": mu.is_fit and al.is_fit}
        except (ValueError, np.linalg.LinAlgError) as exc:
            out["dissipation_fit_error"] = str(exc)
    return out


def ode_comparison(run: Run, window=fits.DEFAULT_WINDOW) -> dict:
    """Mean Q_ODE/Q_DEM over the plateau window, with Walters' and with the measured pressures.

    "Measured pressures": the wall's <s_rr> (``wall_sigma_rr_mean_Pa``) and, for sigma_zz^o, the
    grains' mean sigma_zz over the bottom Rs (``bottom_sigma_zz_grains_Pa``): the paper's
    definition of sigma_zz^o in the dissipation term (not the base force).
    """
    silo = run.silo()
    p = theory.ModelParams(mu_wall=run.params.friction_wall)
    m, q = fits.measured_flow_rate(run)
    frac = 1.0 - m / run.initial_mass
    sel = (frac >= window[0]) & (frac <= window[1])
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out["ode_walters_over_dem"] = float(np.mean(theory.flow_rate(m[sel], silo, p, warn=False)) / np.mean(q[sel]))
        if run.has(PRESSURE_COLUMNS):
            ts = run.timeseries
            F = theory.bracket_measured(silo.column_height(ts["mass_inside_kg"].to_numpy()[sel]),
                                        ts["wall_sigma_rr_mean_Pa"].to_numpy()[sel],
                                        ts["bottom_sigma_zz_grains_Pa"].to_numpy()[sel],
                                        silo, p)
            out["ode_measured_pressures_over_dem"] = float(np.mean(theory.flow_rate_from_bracket(F, silo, p)) / np.mean(q[sel]))
    return out


# ------------------------------------------------------------------------------ study fits
def orifice_table(group, per_run: dict) -> pd.DataFrame:
    """Do, Q, its error, rho_b, d and the packing of the runs of an orifice series that have a Q."""
    rows = [(r, per_run[r.name]) for r in group if "Q_kg_per_s" in per_run[r.name]]
    return pd.DataFrame({"Do": [s["orifice_diameter_m"] for _, s in rows], "Q": [s["Q_kg_per_s"] for _, s in rows],
                         "Q_err": [s["Q_stderr_kg_per_s"] or np.nan for _, s in rows],
                         "rho_b": [s["bulk_density_kg_per_m3"] for _, s in rows],
                         "d": [r.params.grain_diameter for r, _ in rows],
                         # a row whose packing is not known counts as a packing of its own
                         "packing": [s.get("packing_key") or r.name for r, s in rows]})


def _with_packing_term(tab, fit, model_q):
    """``fit`` (fits.fit_k or fits.fit_C_k) with the packing term in the rows' errors: shared by the rows of one
    packing (a common offset) and, the other bound, independent per row; a bound left out where its fit fails.

    The term's covariance is built on ``model_q`` (the fit's own Q at each row), not on the measured Q: a
    relative term scaled by the data pulls a generalised least-squares fit low (Peelle's puzzle).  The model
    is refitted once with the covariance from the first pass."""
    term = errors.PACKING_TERM.relative
    out = {"packing_term": term, "packings": int(tab["packing"].nunique())}
    if not np.all(np.isfinite(tab["Q_err"]) & (tab["Q_err"] > 0)):
        return dict(out, error="a row without a Q error: no fit with the packing term")
    args = (tab["rho_b"], float(tab["d"].iloc[0]))
    for how, shared in (("shared", True), ("independent", False)):
        scale = np.asarray(model_q, float)
        try:
            for _ in range(2):
                cov = errors.covariance(scale, tab["Q_err"], tab["packing"], term, shared=shared)
                res = fit(tab["Do"], tab["Q"], cov, *args)
                C, k = (res[0].value, res[1].value) if isinstance(res, tuple) else (PAPER.C, res.value)
                scale = theory.beverloo_array(tab["Do"], args[1], tab["rho_b"], C, k)
        except (ValueError, RuntimeError, np.linalg.LinAlgError):
            continue
        out[how] = [r.as_dict() for r in res] if isinstance(res, tuple) else res.as_dict()
    return out


def _fit_without_smallest(tab, fit, min_sizes: int):
    """``fit`` (fits.fit_k or fits.fit_C_k) on the series less its smallest orifice, where (Do - k d) is
    least sure; None with fewer than ``min_sizes`` orifice sizes or where the fit fails."""
    if tab["Do"].nunique() < min_sizes:
        return None
    rest = tab[tab["Do"] > tab["Do"].min()]
    try:
        return fit(rest["Do"], rest["Q"], rest["Q_err"], rest["rho_b"], float(tab["d"].iloc[0]))
    except (ValueError, RuntimeError):
        return None


def _fit_k(group, per_run):
    tab = orifice_table(group, per_run)
    k = fits.fit_k(tab["Do"], tab["Q"], tab["Q_err"], tab["rho_b"], float(tab["d"].iloc[0]))
    out = {"k_with_C_fixed": dict(k.as_dict(), Do_m=[float(x) for x in tab["Do"]]), "C_fixed": PAPER.C}
    k2 = _fit_without_smallest(tab, fits.fit_k, 3)
    if k2 is not None:
        out["k_with_C_fixed_without_smallest"] = dict(k2.as_dict(), without_Do_m=float(tab["Do"].min()))
    out["k_with_C_fixed_packing_term"] = _with_packing_term(
        tab, fits.fit_k, theory.beverloo_array(tab["Do"], float(tab["d"].iloc[0]), tab["rho_b"], PAPER.C, k.value))
    return out


def _against(value, stderr, ref, ref_stderr=0.0, fmt=".3f") -> str:
    """How far a value is from a reference: the difference and, where errors are known, in combined errors."""
    diff = value - ref
    err = math.hypot(stderr or 0.0, ref_stderr or 0.0)
    if not (err > 0 and math.isfinite(err)):
        return f"{diff:+{fmt}}"
    return f"{diff:+{fmt}}, {diff / err:+.1f} " + ("combined errors" if ref_stderr else "of our errors")


#: a fit's chi^2 is flagged where its probability under the rows' errors is below that of a 3-sigma
#: (two-sided) excursion: the one k (or C, k) does not describe every row within Q's errors
CHI2_FLAG_P = 0.0027


def _chi2_p(fit) -> float:
    from scipy.stats import chi2
    return float(chi2.sf(fit["chi2"], fit["dof"]))


def _chi2_flag(fit, what: str) -> list:
    if not fit.get("dof") or _chi2_p(fit) >= CHI2_FLAG_P:
        return []
    return [f"- the {what} fit's χ² has p = {_chi2_p(fit):.1g} for {fit['dof']} degrees of freedom (below "
            f"{CHI2_FLAG_P:g}, a 3σ excursion): it does not describe every row within Q's errors; its errors are the "
            f"fit's with Q's errors as given, × √(χ²/dof) = {math.sqrt(fit['chi2'] / fit['dof']):.1f} if the misfit "
            "were noise"]


def _goodness_text(fit, do=None) -> str:
    """'χ²/dof = …' of a weighted fit, with each row's residual in its errors where the Do are given."""
    if not fit.get("dof"):
        return ""
    text = f"χ²/dof = {fit['chi2']:.1f}/{fit['dof']}, p = {_chi2_p(fit):.2g}"
    if do is not None:
        # by Do, rows of one Do in the order of the fit's runs (the table's order)
        text += "; Q − fit in Q's errors: " + ", ".join(
            f"{1e3 * d:g} mm {z:+.1f}" for d, z in sorted(zip(do, fit["residuals_in_errors"]), key=lambda t: t[0]))
    return f" ({text})"


def _render_k(o):
    k = o["k_with_C_fixed"]
    lines = [f"- k with C = π√2/8 fixed: **{k['value']:.3f} ± {k['stderr']:.3f}** "
             f"(paper {PAPER.k:g} ± {PAPER.k_stderr:g}: {_against(k['value'], k['stderr'], PAPER.k, PAPER.k_stderr)}), "
             f"from {len(o['runs'])} runs (refused runs excluded)" + _goodness_text(k, k.get("Do_m"))]
    k2 = o.get("k_with_C_fixed_without_smallest")
    if k2:
        lines.append(f"- without Do = {1e3 * k2['without_Do_m']:g} mm (the smallest): k = {k2['value']:.3f} ± "
                     f"{k2['stderr']:.3f} ({_against(k2['value'], k2['stderr'], PAPER.k, PAPER.k_stderr)})"
                     + _goodness_text(k2))
    return lines + _packing_term_lines(o.get("k_with_C_fixed_packing_term"), "k") + _chi2_flag(k, "C-fixed k")


def _packing_term_lines(pt, what: str) -> list:
    """The fit again with the packing term in Q's errors (``errors.PACKING_TERM``), both bounds."""
    if not pt or not (pt.get("shared") or pt.get("independent")):
        return []
    lines = [f"- with the packing term ({100 * pt['packing_term']:.2g} % of Q, {pt['packings']} packing(s) in the "
             "series; `analysis/measures/errors.py`):"]
    for how, says in (("shared", "the rows of one packing share it (a common offset)"),
                      ("independent", "independent per row (the other bound)")):
        f = pt.get(how)
        if not f:
            continue
        f = f[-1] if isinstance(f, list) else f          # C and k free: k is the second
        lines.append(f"  - {says}: {what} = {f['value']:.3f} ± {f['stderr']:.3f} "
                     f"({_against(f['value'], f['stderr'], PAPER.k, PAPER.k_stderr)})" + _goodness_text(f))
    return lines


def _fit_orifice_rows(group, per_run):
    """Each row of an orifice series beside the paper's numbers: Q with its error, Q/Q_Beverloo, rho_o/rho_b
    (steady rows: with its block error), rho_b and the packing fractions (bulk: M/(As h), core: 2 d from the
    walls, base and surface), and at Do = 6 mm Q against the paper's 3.12 g/s."""
    rows = []
    for r in sorted(group, key=lambda r: r.params.orifice_diameter):
        s = per_run[r.name]
        if "Q_kg_per_s" not in s:
            continue
        rho = (s.get("steady") or {}).get("orifice_density_ratio") or {}
        rho_g = (s.get("steady") or {}).get("orifice_density_ratio_grain_mean") or {}
        if rho.get("value") is None:
            rho = {"value": s.get("orifice_density_ratio"), "stderr": None}
            rho_g = {"value": s.get("orifice_density_ratio_grain_mean"), "stderr": None}
        rows.append({"run": r.name, "Do_m": r.params.orifice_diameter, "grains": s.get("grains"),
                     "packing_key": r.params.packing_key(),
                     "Q_total_stderr_kg_per_s": (None if s.get("Q_stderr_kg_per_s") is None else float(
                         errors.total_stderr(s["Q_kg_per_s"], s["Q_stderr_kg_per_s"], errors.PACKING_TERM.relative))),
                     "head_over_Ds": (s.get("steady") or {}).get("head_over_Ds"),
                     "Q_kg_per_s": s["Q_kg_per_s"], "Q_stderr_kg_per_s": s.get("Q_stderr_kg_per_s"),
                     "Q_over_Q_beverloo": s.get("Q_over_Q_beverloo"),
                     "Q_over_Q_beverloo_stderr": (None if s.get("Q_stderr_kg_per_s") is None
                                                  or s.get("Q_over_Q_beverloo") is None
                                                  else s["Q_over_Q_beverloo"] * s["Q_stderr_kg_per_s"] / s["Q_kg_per_s"]),
                     "rho_ratio": rho["value"], "rho_ratio_stderr": rho.get("stderr"),
                     "rho_ratio_grain_mean": rho_g.get("value"), "rho_ratio_grain_mean_stderr": rho_g.get("stderr"),
                     "mean_density_ratio": s.get("orifice_mean_density_ratio"),
                     "bulk_density_kg_per_m3": s.get("bulk_density_kg_per_m3"),
                     "bulk_packing_fraction": s.get("bulk_packing_fraction"),
                     "core_packing_fraction": s.get("core_packing_fraction"),
                     "rho_ratio_error": ((s.get("steady") or {}).get("orifice_density_error")
                                         if rho.get("stderr") is None else None),
                     "rho_ratio_short_blocks": rho["blocks"] if (rho.get("blocks") or {}).get("short") else None,
                     "drifting": _drifting(s["steady"]) if s.get("steady") else []})
    paper_silo = group and all(abs(r.params.silo_diameter - PAPER.silo_diameter) < 1e-9
                               and abs(r.params.grain_diameter - 1e-3) < 1e-12 for r in group)
    six = [x for x in rows if abs(x["Do_m"] - 6e-3) < 1e-9] if paper_silo else []     # the paper's Q is at Ds = 30 mm
    q6 = None
    if six:
        q = np.array([x["Q_kg_per_s"] for x in six], float)
        se = np.array([x["Q_stderr_kg_per_s"] or np.nan for x in six], float)
        if len(six) > 1 and np.all(np.isfinite(se) & (se > 0)):     # replicates: their weighted mean
            w = 1.0 / se ** 2
            value, stderr = float(np.sum(w * q) / np.sum(w)), float(1.0 / math.sqrt(np.sum(w)))
            chi2 = float(np.sum(w * (q - value) ** 2))
        else:
            value, stderr, chi2 = float(q.mean()), (float(se[0]) if len(six) == 1 else None), None
        v_g = [per_run[x["run"]].get("orifice_velocity_grain_mean_m_per_s") for x in six]
        v_a = [per_run[x["run"]].get("orifice_velocity_m_per_s") for x in six]
        packs = [x["packing_key"] for x in six]
        if np.all(np.isfinite(se) & (se > 0)):
            m, e, c = errors.mean_over_packings(q, se, packs, errors.PACKING_TERM.relative)
            with_term = {"value": m, "stderr": e, "chi2": c, "packings": len(set(packs)),
                         "term": errors.PACKING_TERM.relative,
                         "beverloo_ratio": float(np.mean([x["Q_over_Q_beverloo"] / x["Q_kg_per_s"] for x in six])) * m
                         if all(x.get("Q_over_Q_beverloo") for x in six) else None}
        else:
            with_term = None
        q6 = {"value": value, "stderr": stderr, "paper": PAPER.Q_6mm_kg_per_s, "rows": len(six),
              "replicates_chi2": chi2, "with_packing_term": with_term,
              # v_o of the orifice profile over its window (the rows' mean): the paper's worked example's other number
              "v_o_grain_mean_m_per_s": float(np.mean(v_g)) if all(v is not None for v in v_g) else None,
              "v_o_area_mean_m_per_s": float(np.mean(v_a)) if all(v is not None for v in v_a) else None,
              "v_o_paper_m_per_s": PAPER.v_o_6mm_m_per_s}
    return {"orifice_rows": rows, "Q_at_6mm": q6}


def _render_orifice_rows(o):
    rows = o.get("orifice_rows") or []
    if not rows:
        return []
    lines = ["ρo/ρb = Q/(v_o Ao ρb), Ao = π Do²/4, with v_o the area mean of the profile v_o(r) (the paper's "
             "Appendix C) and, beside it, the mean over the grains in the slab of height d on the orifice (one "
             "reading of the paper's worked example, which gives its 0.55; a volume average of the slab is the "
             "other). Where the grains are sparser and slower at the rim the grain mean is the larger v_o and the "
             "smaller ρo/ρb.", "",
             "⟨ρ(r)⟩/ρb is the other quantity of the paper's Appendix C: the area mean of the density profile "
             "itself over the orifice (the paper: \"about ρb/3\", below its effective 0.55), counted as the "
             "profile counts it: grain centres in the slab of height d. With v_o the grain mean, Q/(v_o Ao) is "
             "that same mean density wherever Q equals the slab's flux (Σ m v_i / d per sample), so those two "
             "columns differ only by how Q is measured (exits against the slab): counted so, the grain-mean "
             "reading of the paper's example cannot give 0.55 and ρb/3 at once.", "",
             f"Q's errors are the run's own; in brackets with the packing term ({100 * errors.PACKING_TERM.relative:.2g} % "
             "of Q, `analysis/measures/errors.py`). Rows of one packing (its key's first 8 digits) share that term.", "",
             "| Do [mm] | grains | H / Ds | Q [g/s] | Q/Q_Bev | ρo/ρb (area mean v_o) | ρo/ρb (grain mean v_o) | "
             "⟨ρ(r)⟩/ρb | ρb [kg/m³] | φ bulk | φ core | packing |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for x in rows:
        lines.append(f"| {1e3 * x['Do_m']:g} | {x['grains'] or '–'} | {_num(x['head_over_Ds'], '.2f')} | "
                     f"{_num(1e3 * x['Q_kg_per_s'], '.3f', None if x['Q_stderr_kg_per_s'] is None else 1e3 * x['Q_stderr_kg_per_s'])}"
                     + (f" ({1e3 * x['Q_total_stderr_kg_per_s']:.3f})" if x.get("Q_total_stderr_kg_per_s") else "") + " | "
                     f"{_num(x['Q_over_Q_beverloo'], err=x['Q_over_Q_beverloo_stderr'])} | "
                     f"{_num(x['rho_ratio'], err=x['rho_ratio_stderr'])} | "
                     f"{_num(x.get('rho_ratio_grain_mean'), err=x.get('rho_ratio_grain_mean_stderr'))} | "
                     f"{_num(x.get('mean_density_ratio'))} | "
                     f"{_num(x['bulk_density_kg_per_m3'], '.0f')} | {_num(x['bulk_packing_fraction'])} | "
                     f"{_num(x['core_packing_fraction'])} | {(x.get('packing_key') or '–')[:8]} |")
    rho = [x["rho_ratio"] for x in rows if x["rho_ratio"] is not None]
    rho_g = [x["rho_ratio_grain_mean"] for x in rows if x.get("rho_ratio_grain_mean") is not None]
    rb = [x["bulk_density_kg_per_m3"] for x in rows if x["bulk_density_kg_per_m3"]]
    span = functools.partial(_span, sep="–")
    ours = [f"area mean {span(rho)}" if rho else "", f"grain mean {span(rho_g)}" if rho_g else ""]
    ours = ", ".join(x for x in ours if x)
    md = [x["mean_density_ratio"] for x in rows if x.get("mean_density_ratio") is not None]
    paper = [f"paper: ρo/ρb = {PAPER.rho_ratio:g}" + (f" (ours {ours})" if ours else ""),
             f"⟨ρ(r)⟩/ρb about 1/3 (ours {span(md)})" if md else "",
             f"ρb = {PAPER.bulk_density:g} kg/m³ (ours {span(rb, '.0f')})" if rb else ""]
    moving = [(x["run"], x["drifting"]) for x in rows if x.get("drifting")]
    no_err = [(x["run"], x["rho_ratio_error"]) for x in rows if x.get("rho_ratio_error")]
    short = [(x["run"], x["rho_ratio_short_blocks"]) for x in rows if x.get("rho_ratio_short_blocks")]
    q6 = o.get("Q_at_6mm")
    if q6:
        reps = (f", the weighted mean of {q6['rows']} rows (χ² = {q6['replicates_chi2']:.1f} between them, "
                f"{q6['rows'] - 1} dof)" if (q6.get("rows") or 1) > 1 and q6.get("replicates_chi2") is not None
                else (f", the mean of {q6['rows']} rows" if (q6.get("rows") or 1) > 1 else ""))
        paper.append(f"Q(Do = 6 mm) = {1e3 * q6['paper']:.2f} g/s (ours {_num(1e3 * q6['value'], '.3f', None if q6['stderr'] is None else 1e3 * q6['stderr'])} g/s{reps}, "
                     f"{100 * (q6['value'] / q6['paper'] - 1):+.1f} %"
                     + (f", {(q6['value'] - q6['paper']) / q6['stderr']:+.1f} of our errors; the paper quotes none"
                        if q6.get("stderr") else "") + ")")
        wt = q6.get("with_packing_term")
        if wt:
            shared = " (rows of one packing share it)" if wt["packings"] < q6["rows"] else ""
            line = (f"with the packing term ({100 * wt['term']:.2g} % of Q{shared}): Q(Do = 6 mm) = "
                    f"{1e3 * wt['value']:.3f} ± {1e3 * wt['stderr']:.3f} g/s, "
                    f"{(wt['value'] - q6['paper']) / wt['stderr']:+.1f} of those errors from the paper's")
            if wt.get("beverloo_ratio"):
                ratio_err = wt["beverloo_ratio"] * wt["stderr"] / wt["value"]
                line += (f"; Q/Q_Bev = {wt['beverloo_ratio']:.3f} ± {ratio_err:.3f}, "
                         f"{(wt['beverloo_ratio'] - 1) / ratio_err:+.1f} errors from Beverloo's k = {PAPER.k:g}")
            paper.append(line)
        if q6.get("v_o_grain_mean_m_per_s") is not None:
            paper.append(f"v_o(Do = 6 mm) = {q6['v_o_paper_m_per_s']:.4f} m/s over the slab of height d on the orifice "
                         f"(ours {q6['v_o_grain_mean_m_per_s']:.4f} m/s the grain mean, "
                         f"{100 * (q6['v_o_grain_mean_m_per_s'] / q6['v_o_paper_m_per_s'] - 1):+.1f} %; "
                         f"{q6['v_o_area_mean_m_per_s']:.4f} m/s the area mean; at each one's own Q, so the gap holds "
                         "Q's gap and ρo's)")
    lines += ["", "- " + "; ".join(x for x in paper if x)]
    if no_err:
        lines += ["", "ρo/ρb without a block error (the value is the whole window's):"]
        lines += [f"- `{n}`: {why.split(': ', 1)[-1]}" for n, why in no_err]
    if short:
        lines += ["", f"ρo/ρb with its error from {fits.MIN_RING_BLOCKS} blocks shorter than Q's (fewer than "
                  f"{fits.MIN_RING_BLOCKS} of Q's blocks hold orifice samples: the profile window opened late). Each block "
                  f"is at least {1e3 * fits.MIN_SHORT_RING_BLOCK_S:g} ms and 5 correlation times of ρo's residual; on "
                  "the Ds = 30 mm Do = 9 and 10 mm rows, cut to the same late window, 13-sample blocks gave 1.8 and 0.85 × the "
                  f"error of Q's 21-sample ones, and from {fits.MIN_RING_BLOCKS} blocks an error is itself good to "
                  "about ± 30 %:"]
        lines += [f"- `{n}`: {b['count']} blocks of {1e3 * b['block_s']:.1f} ms (Q's: {b['q_block_samples']} samples) "
                  f"from t = {b['from_s']:.3f} s" for n, b in short]
    if moving:
        lines += ["", "Still moving over the steady window after their own transients (first third → last third, "
                  f"more than {steady.DRIFT_Z:g} errors apart; Q, M and the pressures checked): averages along a "
                  "relaxation, not steady values:"]
        lines += [f"- `{n}`: " + "; ".join(d) for n, d in moving]
    return lines


def _fit_C_k(group, per_run):
    tab = orifice_table(group, per_run)
    try:
        C, k2 = fits.fit_C_k(tab["Do"], tab["Q"], tab["Q_err"], tab["rho_b"], float(tab["d"].iloc[0]))
        out = {"C_free": C.as_dict(), "k_free": k2.as_dict()}
    except (ValueError, RuntimeError) as exc:
        return {"C_k_free_error": str(exc)}
    ck = _fit_without_smallest(tab, fits.fit_C_k, 4)
    if ck is not None:
        out.update(C_free_without_smallest=ck[0].as_dict(), k_free_without_smallest=ck[1].as_dict(),
                   free_without_Do_m=float(tab["Do"].min()))
    out["C_and_k_free_packing_term"] = _with_packing_term(
        tab, fits.fit_C_k, theory.beverloo_array(tab["Do"], float(tab["d"].iloc[0]), tab["rho_b"], C.value, k2.value))
    return out


def _render_C_k(o):
    if "C_free" not in o:
        return []
    lines = []
    for C, k, head in ((o["C_free"], o["k_free"], "C and k free"),
                       (o.get("C_free_without_smallest"), o.get("k_free_without_smallest"),
                        f"C and k free without Do = {1e3 * (o.get('free_without_Do_m') or 0):g} mm")):
        if C is None:
            continue
        lines.append(f"- {head}: C = {C['value']:.3f} ± {C['stderr']:.3f} (π√2/8 = {theory.C_CIRCLE:.3f}: "
                     f"{_against(C['value'], C['stderr'], theory.C_CIRCLE)}), k = {k['value']:.2f} ± {k['stderr']:.2f} "
                     f"(paper {PAPER.k:g}: {_against(k['value'], k['stderr'], PAPER.k, PAPER.k_stderr, '.2f')})"
                     + _goodness_text(C))
    pt = o.get("C_and_k_free_packing_term") or {}
    for how in ("shared", "independent"):
        if pt.get(how):
            C, k = pt[how]
            lines.append(f"- C and k free with the packing term ({100 * pt['packing_term']:.2g} % of Q, {how}): "
                         f"C = {C['value']:.3f} ± {C['stderr']:.3f} ({_against(C['value'], C['stderr'], theory.C_CIRCLE)}), "
                         f"k = {k['value']:.2f} ± {k['stderr']:.2f}" + _goodness_text(C))
    return lines + _chi2_flag(o["C_free"], "C-and-k")


def _fit_tan_delta(group, per_run):
    # Walters against M: a steady row holds one M (its pressures are held against Walters at its head in
    # the steady tables), so only free discharges enter this fit
    press = [r for r in group if r.has(PRESSURE_COLUMNS) and not r.params.feed]
    if not press:
        return {}
    try:
        out = {"tan_delta_all_runs": fits.fit_tan_delta(press).as_dict()}
    except ValueError as exc:
        return {"tan_delta_all_runs": {"error": str(exc)}}
    for key in ("wall", "base"):
        try:
            out[f"tan_delta_all_runs_{key}"] = fits.fit_tan_delta(press, pressures=TAN_DELTA_FITS[key]).as_dict()
        except ValueError as exc:
            out[f"tan_delta_all_runs_{key}"] = {"error": str(exc)}
    return out


def _td_text(t) -> str:
    if "value" not in t:
        return f"not fitted ({t.get('error')})"
    nofit = fits.bound_text(t)
    if nofit:
        return f"{nofit}: Walters does not describe this pressure"
    se = t["stderr"]
    return f"{t['value']:.3f} ± {'–' if se is None or not math.isfinite(se) else f'{se:.3f}'}"


def _render_tan_delta(o):
    if "tan_delta_all_runs" not in o:
        return []
    lines = [f"- tanδ from ⟨σrr⟩ and base σzz (base force/As) together: {_td_text(o['tan_delta_all_runs'])} "
             f"(paper {PAPER.tan_delta:g})"]
    for key in ("wall", "base"):
        if f"tan_delta_all_runs_{key}" in o:
            lines.append(f"- tanδ from {TAN_DELTA_LABELS[key]}: {_td_text(o[f'tan_delta_all_runs_{key}'])}")
    return lines


def _fit_dissipation(group, per_run):
    # [wd] against M over a discharged-fraction window: free discharges only (a steady row holds one M; its
    # W_d/Q is held against [wd] at its head in the steady tables)
    en = [r for r in group if r.has(ENERGY_COLUMNS) and not r.params.feed]
    if not en:
        return {}
    wins = [tuple(per_run[r.name]["plateau_window_discharged_fraction"]) for r in en]
    window = (max(w[0] for w in wins), min(w[1] for w in wins))
    try:
        mu, al = fits.fit_dissipation(en, window=window)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return {"dissipation_fit_all_runs": {"error": str(exc)}}
    return {"dissipation_fit_all_runs": {"mu_I": mu.as_dict(), "alpha": al.as_dict(), "is_fit": mu.is_fit and al.is_fit}}


def _render_dissipation(o):
    if "dissipation_fit_all_runs" not in o:
        return []
    d = o["dissipation_fit_all_runs"]
    if "error" in d:
        return [f"- dissipation fit: not fitted ({d['error']})"]
    if not d.get("is_fit", True):        # a parameter at its bound: neither is a fit
        return [f"- dissipation fit: μ(I) {fits.bound_text(d['mu_I']) or 'not fitted'}, "
                f"α {fits.bound_text(d['alpha']) or 'not fitted'} (paper {PAPER.mu_I:g}, {PAPER.alpha:g})"]
    loose = any(not (x["stderr"] is not None and x["stderr"] < abs(x["value"])) for x in (d["mu_I"], d["alpha"]))
    return [f"- dissipation fit: μ(I) = {d['mu_I']['value']:.3f} ± {d['mu_I']['stderr']:.3f}, "
            f"α = {d['alpha']['value']:.2f} ± {d['alpha']['stderr']:.2f} (paper {PAPER.mu_I:g}, {PAPER.alpha:g})"
            + (" — unconstrained by these runs (error larger than the value)" if loose else "")]


def _fit_mu_I(group, per_run):
    if group[0].params.feed:             # a series holds one flow mode (studies.Study.key)
        return _fit_mu_I_steady(group, per_run)
    res = {}
    for rule in theory.LOW_FRICTION_RULES:
        per = {}
        rms = []
        for r in sorted(group, key=lambda r: r.params.friction_grain):
            try:
                est, e = fits.fit_mu_I(r, rule)
            except ValueError:
                continue
            per[r.name] = {"mu": r.params.friction_grain, "mu_I": est.value, "mu_I_stderr": _f(est.stderr),
                           "rms_relative_residual": e, "at_bound": est.at_bound, "is_fit": est.is_fit,
                           "bounds": list(est.bounds)}
            rms.append(e)
        res[rule] = {"per_run": per, "mean_rms_relative_residual": float(np.mean(rms)) if rms else None}
    ranked = [k for k in res if res[k]["mean_rms_relative_residual"] is not None]
    best = min(ranked, key=lambda k: res[k]["mean_rms_relative_residual"]) if ranked else None
    return {"rules": res, "best_rule": best}


#: the steady summary's estimates checked for drift, with the names the report gives them
DRIFT_CHECKED = (("Q_kg_per_s", "Q", "{:.4g} kg/s"), ("mass_inside_kg", "M", "{:.4g} kg"),
                 ("base_force_per_silo_area_Pa", "base F/As", "{:.0f} Pa"),
                 ("bottom_sigma_zz_grains_Pa", "bottom σzz", "{:.0f} Pa"), ("wall_sigma_rr_mean_Pa", "⟨σrr⟩", "{:.0f} Pa"))


def _drifting(st: dict) -> list:
    """What of a steady summary is still moving over its window (``steady.drift``): 'name a → b (z)'."""
    out = []
    for key, label, fmt in DRIFT_CHECKED:
        e = st.get(key) if key in ("Q_kg_per_s", "mass_inside_kg") else (st.get("pressures") or {}).get(key)
        d = (e or {}).get("drift") or {}
        if d.get("drifting"):
            out.append(f"{label} {fmt.format(d['first_third'])} → {fmt.format(d['last_third'])} (z = {d['z']:+.1f})")
    try:
        if out:          # how much of the column the window renewed: the fill's stress state goes with its grains
            renewed = st["Q_kg_per_s"]["value"] * st["steady_duration_s"] / st["mass_inside_kg"]["value"]
            out.append(f"the window passed {100 * renewed:.0f} % of the column's mass")
    except (KeyError, TypeError, ZeroDivisionError):
        pass
    return out


def _fit_mu_I_steady(group, per_run):
    """A steady friction series.  Per row (any rule): the wall's measured friction tan(phi)
    (``fits.steady_wall_friction``), measured W_d/Q over the model's energy budget with rho_o/rho_b = 0.5
    and with the row's measured value (``fits.steady_energy_budget``).  Per rule and row: mu(I) from the
    row's Q (``fits.fit_mu_I_steady``; also with the measured rho_o/rho_b, on Do - k d as the paper pairs its
    0.55 and on the full Do it is defined on (``ONE_AREA``), with the ODE's d ln Q / d ln M there), the
    ODE's Q at the paper's mu(I) with the measured rho_o on the full Do over the row's Q
    (``one_area_Q_ode_over_Q``, the ODE's orifice velocity over v_o), the rule's tan(phi) over the
    measured one, its Walters <sigma_rr> against the measured one, [wd] with the measured pressures
    against the measured W_d/Q.  The best rule fits the most rows, then has the smallest rms of
    ln(rule's tan(phi) / measured tan(phi)) over them: a rule is a statement about tan(phi) (and alpha)."""
    rows, res = {}, {}
    for r in sorted(group, key=lambda r: (r.params.friction_grain, r.name)):
        st = per_run[r.name].get("steady")
        row = {"mu": r.params.friction_grain, "steady": bool(st)}
        if st:
            row["Q_over_Q_beverloo"] = st["Q_over_Q_beverloo"]
            row["Q_rel_stderr"] = st["Q_kg_per_s"]["stderr"] / st["Q_kg_per_s"]["value"]
            row["Q_over_Q_beverloo_stderr"] = row["Q_rel_stderr"] * st["Q_over_Q_beverloo"]   # Q's error only
            row["Q_kg_per_s"], row["Q_stderr_kg_per_s"] = st["Q_kg_per_s"]["value"], st["Q_kg_per_s"]["stderr"]
            try:
                w = fits.steady_wall_friction(r, st)
                row["tan_phi_measured"], row["tan_phi_measured_stderr"] = w.value, _f(w.stderr)
                row["tan_phi_measured_drift"] = w.drift
            except ValueError as exc:
                row["tan_phi_measured_error"] = str(exc)
            wd = st.get("dissipation_per_mass_J_per_kg")
            rho = st.get("orifice_density_ratio")
            if wd:
                row["wd_measured_J_per_kg"], row["wd_measured_stderr_J_per_kg"] = wd["value"], _f(wd["stderr"])
                budget = fits.steady_energy_budget(r, st)
                row["wd_over_budget_model_rho"] = wd["value"] / budget
                e = _f(wd["stderr"])
                row["wd_over_budget_model_rho_stderr"] = None if e is None else e / budget     # W_d's error only
                if rho:
                    # the measured rho_o/rho_b is Q / (v_o Ao rho_b) on the full orifice area: paired with it
                    # (k = 0), v = Q / (rho_o Ao) is the measured v_o, not 1/(1 - k d/Do)^2 of it
                    budget = fits.steady_energy_budget(r, st, rho["value"], k=0.0)
                    row["wd_over_budget_measured_rho"] = wd["value"] / budget
                    row["wd_over_budget_measured_rho_stderr"] = None if e is None else e / budget
            if rho:
                row["rho_ratio"], row["rho_ratio_stderr"] = rho["value"], _f(rho["stderr"])
                # the ODE at the paper's mu(I) and alpha with the measured rho_o on its own area, over the row's Q:
                # v_ODE / v_o (rule-free: the paper's constants, Jenike's tan(phi) from the row's wall friction)
                pm = ONE_AREA.replace(mu_wall=r.params.friction_wall, rho_ratio=rho["value"])
                qm = theory.flow_rate(np.array([st["mass_inside_kg"]["value"]]), r.silo(), pm, warn=False)[0]
                row["one_area_Q_ode_over_Q"] = float(qm) / float(st["Q_kg_per_s"]["value"])
            rho_g = st.get("orifice_density_ratio_grain_mean")
            if rho_g:
                row["rho_ratio_grain_mean"], row["rho_ratio_grain_mean_stderr"] = rho_g["value"], _f(rho_g["stderr"])
            if wd:
                try:
                    row["energy_terms"] = fits.steady_energy_terms(r, st)          # the model's: 0.5, Ao of Do - k d
                    if rho:          # the same measured terms; only the model's change with rho_o and Ao
                        row["energy_terms_measured_rho"] = dict(row["energy_terms"], **fits.model_budget_terms(
                            r, st, rho["value"], k=0.0))
                except ValueError as exc:
                    row["energy_terms_error"] = str(exc)
            row["drifting"] = _drifting(st)
        else:
            row["steady_error"] = per_run[r.name].get("steady_error", "no steady summary")
        rows[r.name] = row
    for rule in theory.LOW_FRICTION_RULES:
        per, failed = {}, {}
        for r in sorted(group, key=lambda r: (r.params.friction_grain, r.name)):
            st = per_run[r.name].get("steady")
            if not st:
                failed[r.name] = rows[r.name]["steady_error"]
                continue
            try:
                f = fits.fit_mu_I_steady(r, rule, st)
            except ValueError as exc:
                failed[r.name] = str(exc)
                continue
            f = {k: (_f(v) if isinstance(v, float) else v) for k, v in f.items()}
            # the measured rho_o/rho_b (defined on the full orifice area): on Do - k d as the paper sets its 0.55
            # beside the model's 0.5, and on the full Do it is defined on (ONE_AREA: k = 0 throughout)
            rho = st.get("orifice_density_ratio")
            for key, params in (("mu_I_measured_rho", theory.ModelParams()), ("mu_I_one_area", ONE_AREA)):
                f[key] = f[f"{key}_stderr"] = None
                if rho:
                    try:
                        g = fits.fit_mu_I_steady(r, rule, st, params=params, rho_ratio=rho["value"])
                        f[key], f[f"{key}_stderr"], f[f"{key}_at_bound"] = g["mu_I"], _f(g["mu_I_stderr"]), g["at_bound"]
                        f[f"{key}_is_fit"], f[f"{key}_bounds"] = g["is_fit"], g["bounds"]
                        f[f"{key}_head_slope"], f[f"{key}_bracket_a"] = _f(g["head_slope"]), g["bracket_a"]
                    except ValueError as exc:
                        f[f"{key}_error"] = str(exc)
            tm = rows[r.name].get("tan_phi_measured")
            f["tan_phi_over_measured"] = f["tan_phi"] / tm if tm and tm > 0 else None
            f["wall_drifting"] = bool((rows[r.name].get("tan_phi_measured_drift") or {}).get("drifting"))
            per[r.name] = dict(f, mu=r.params.friction_grain)
        # a wall friction still moving over the window is no steady value to judge a rule by, nor is the
        # tan(phi) of a mu(I) at its bound (no fit: the rule does not reach the row's Q)
        logs = [math.log(v["tan_phi_over_measured"]) for v in per.values()
                if v.get("tan_phi_over_measured") and not v["wall_drifting"] and v.get("is_fit", True)]
        res[rule] = {"per_run": per, "failed": failed,
                     "at_bound": sorted(n for n, v in per.items() if not v.get("is_fit", True)),
                     "tan_phi_log_rms": float(np.sqrt(np.mean(np.square(logs)))) if logs else None}
    ranked = [k for k in res if res[k]["tan_phi_log_rms"] is not None]
    best = min(ranked, key=lambda k: (len(res[k]["failed"]) + len(res[k]["at_bound"]),
                                      res[k]["tan_phi_log_rms"])) if ranked else None
    return {"rules": res, "rows": rows, "best_rule": best, "steady": True}


def _num(x, fmt=".3f", err=None):
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x:{fmt}}" + ("" if err is None or not math.isfinite(err) else f" ± {err:{fmt}}")


def _energy_terms_lines(rows) -> list:
    """Where a steady row's W_d/Q stands against the model's budget g H - v^2/2, term by term
    (``fits.steady_energy_terms``)."""
    terms = {n: x for n, x in rows.items() if x.get("energy_terms")}
    if not terms:
        return []
    lines = ["", "The budget's two terms, measured (per kg discharged, over the window of W_d/Q). Gravity works on a "
             "grain from where the feed puts it back, at the mean height z_in, where the model has the head H of "
             "the mass inside at the settled ρb. The grains carry W_out/Q across the orifice (translational and "
             "rotational kinetic energy of each crossing), where the model has v²/2 with v = Q/(ρo Ao): with the "
             "model's ρo/ρb = 0.5 and Ao of Do − k d (the ODE as the paper runs it), or with the measured ρo/ρb and "
             "the full Ao it is defined on, which makes v the measured v_o (the area mean of v_o(r)). W_d/Q is "
             "W_g/Q − W_out/Q up to the change of the energy inside (the paper's Approach 2 defines it so), so the "
             "two columns of W_g/Q and W_out/Q are the whole of W_d/Q's difference from a budget.", "",
             "| row | H [mm] | z_in [mm] | W_g/Q ÷ g H | W_out/Q [J/kg] | ÷ v²/2 (ρo/ρb 0.5, Do − k d) | "
             "÷ v_o²/2 (measured) | W_d/Q ÷ (g H − v_o²/2) |",
             "|---|---|---|---|---|---|---|---|"]
    for n, x in terms.items():
        t, m = x["energy_terms"], x.get("energy_terms_measured_rho")
        wd = x["wd_measured_J_per_kg"]
        meas = (f"{t['kinetic_out'] / m['model_kinetic_out']:.3f} | "
                f"{wd / (m['model_gravity'] - m['model_kinetic_out']):.3f}") if m else "– | –"
        lines.append(f"| `{n}` | {1e3 * t['head_m']:.2f} | {1e3 * t['entry_height_m']:.2f} | "
                     f"{t['gravity_work'] / t['model_gravity']:.3f} | {t['kinetic_out']:.4f} | "
                     f"{t['kinetic_out'] / t['model_kinetic_out']:.3f} | {meas} |")
    return lines


#: the model with the measured rho_o/rho_b on the orifice area it is defined on: the full Do (k = 0) throughout,
#: in the prefactor's area and in the convergent zone's Do, against the paper's 0.5 on Do - k d
ONE_AREA = theory.ModelParams(k=0.0)


def _falls(x, key) -> bool:
    return (x.get(f"{key}_head_slope") or 0.0) < 0.0


def _mu_I_cell(x, key) -> str:
    """A fitted mu(I) in a table cell: 'no fit (at upper bound 0.204)' where it sits at a bound
    (``fits.bound_side``), '†' where the ODE's Q falls with the head there, '–' where no mu(I) gives the row's Q."""
    if x.get(key) is None:
        return "–"
    nofit = fits.bound_text({"is_fit": x.get(f"{key}_is_fit", True), "at_bound": x.get(f"{key}_at_bound"),
                             "bounds": x.get(f"{key}_bounds")})
    return (nofit or f"{x[key]:.3f}") + ("†" if _falls(x, key) else "")


def _span(v, fmt=".3f", sep=" to ") -> str:
    """'lo to hi' of values as formatted (one value where they print alike)."""
    lo, hi = f"{min(v):{fmt}}", f"{max(v):{fmt}}"
    return lo if lo == hi else f"{lo}{sep}{hi}"


def _render_mu_I_steady(f):
    rows = f["rows"]
    names = list(rows)
    lines = ["Steady rows (one Q per friction coefficient at one head). μ(I): the value that makes the ODE's Q "
             "(Walters closure) at the row's mass equal its Q, ± from Q's error, with the model's ρo/ρb = 0.5 and "
             "[in brackets] with the row's measured ρo/ρb on Do − k d, {in braces} with it on the full Do it is defined on "
             "(k = 0: one area throughout, as the budget's measured column) ('no fit (at … bound …)': Q within "
             f"{fits.FIT_BOUND_SIGMAS:g} errors beyond what the rule reaches, or a μ(I) within "
             f"{100 * fits.BOUND_TOLERANCE:g} % of the span of a bound: the bound, not the row, sets it). "
             "Every rule that reaches a row's Q fits it exactly, and with Walters' pressures "
             "(wd) gives W_d/Q = g z − Q²/(2ρo²Ao²) whatever μ(I), α, tanφ and B (the ODE is the energy balance): "
             "Q and that W_d/Q cannot tell the rules apart on one head. What a rule fixes is tanφ (and B, α): "
             "'tanφ ÷ wall' is the rule's tanφ over the wall's measured friction F_wall,z / (⟨σrr⟩ π Ds z), "
             "'(wd) meas. σ' the measured W_d/Q over (wd) with the row's measured ⟨σrr⟩ and bottom σzz at the "
             "rule's μ(I) and α.", ""]
    lines += ["Errors: one standard error (block means of the steady window); Q/Q_Bev's is Q's alone (Q_Bev from the "
              "row's own ρb), the budget ratios' W_d's alone. A wall tanφ marked 'drifting (a → b)' is still moving "
              f"over the window (its first third's mean a, its last third's b, more than {steady.DRIFT_Z:g} errors "
              "apart): an average along a relaxation, not a steady value, so it judges no rule.", "",
              "ρo/ρb: v_o the area mean of v_o(r) [the mean over the grains in the slab on the orifice, one reading of "
              "the paper's worked example], see the orifice series. Budget: g H − v²/2, v = Q/(ρo Ao), with the "
              "model's ρo/ρb = 0.5 on Ao of Do − k d, or with the measured ρo/ρb on the full Ao it is defined on "
              "(v = v_o). The bracketed μ(I) with the measured ρo/ρb puts it in the ODE in place of 0.5 on Do − k d, "
              "as the paper sets its measured 0.55 beside the model's 0.5, mixing two areas; the braced one keeps ρo's "
              "own area, the full Do, throughout (k = 0 in the prefactor and in the convergent zone's Do alike).", "",
              "| row | μ | Q [g/s] | Q/Q_Bev | ρo/ρb area mean [grain mean] | wall tanφ (measured) | W_d/Q [J/kg] | "
              "÷ budget (ρo/ρb 0.5, Do − k d) | ÷ budget (measured ρo, Do) |",
              "|---|---|---|---|---|---|---|---|---|"]

    def g(x, k, fmt=".3f", scale=1.0):
        v, e = x.get(k), x.get(k.replace("_kg_per_s", "_stderr_kg_per_s") if k.endswith("_kg_per_s") else k + "_stderr")
        return _num(None if v is None else v * scale, fmt, err=None if e is None else e * scale)
    def wall(x):
        d = x.get("tan_phi_measured_drift") or {}
        if x.get("tan_phi_measured") is None:
            return "–"
        return g(x, "tan_phi_measured") + (f" drifting ({d['first_third']:.3f} → {d['last_third']:.3f})"
                                           if d.get("drifting") else "" if d.get("judged") else " (drift not judged)")
    for n, x in rows.items():
        lines.append(f"| `{n}` | {x['mu']:g} | {g(x, 'Q_kg_per_s', '.2f', 1e3)} | {g(x, 'Q_over_Q_beverloo')} | "
                     f"{g(x, 'rho_ratio')}" + (f" [{g(x, 'rho_ratio_grain_mean')}]" if x.get('rho_ratio_grain_mean') else "")
                     + f" | {wall(x)} | "
                     f"{_num(x.get('wd_measured_J_per_kg'), err=x.get('wd_measured_stderr_J_per_kg'))} | "
                     f"{g(x, 'wd_over_budget_model_rho')} | {g(x, 'wd_over_budget_measured_rho')} |")
    lines += _energy_terms_lines(rows)
    moving = [(n, x["drifting"]) for n, x in rows.items() if x.get("drifting")]
    if moving:
        lines += ["", "Still moving over the steady window after their own transients (first third → last third, "
                  f"more than {steady.DRIFT_Z:g} errors apart; Q, M and the pressures checked): their means are "
                  "averages along a relaxation:"]
        lines += [f"- `{n}`: " + "; ".join(d) for n, d in moving]
    best = f.get("best_rule")
    steady_walls = [n for n, x in rows.items() if x.get("tan_phi_measured") is not None
                    and not (x.get("tan_phi_measured_drift") or {}).get("drifting")]
    if best:
        verdict = f"**{best}** (the wall friction of {len(steady_walls)} of {len(rows)} rows judges it)"
    elif any(x.get("tan_phi_measured") is not None for x in rows.values()):
        verdict = "none: every row's measured wall friction drifts over its window"
    else:
        verdict = "none (no row with a measured wall friction)"
    lines += ["", "Best rule (fits the most rows, then the smallest rms of ln(tanφ ÷ wall) over the rows whose wall "
              f"friction does not drift): {verdict}", "",
              "| rule | row | μ(I) [measured ρo] {on Do} | tanφ ÷ wall | ⟨σrr⟩ measured ÷ rule's Walters | W_d/Q ÷ (wd) meas. σ |",
              "|---|---|---|---|---|---|"]
    for rule, v in f["rules"].items():
        for n in names:
            x = v["per_run"].get(n)
            if x is None:
                if n in v["failed"]:
                    lines.append(f"| {rule} | `{n}` | no μ(I) gives the row's Q | – | – | – |")
                continue
            meas = (f" [{_mu_I_cell(x, 'mu_I_measured_rho')}] {{{_mu_I_cell(x, 'mu_I_one_area')}}}"
                    if x.get("mu_I_measured_rho") is not None or x.get("mu_I_one_area") is not None else "")
            lines.append(f"| {rule} | `{n}` | {fits.bound_text(x) or _num(x['mu_I'], err=x.get('mu_I_stderr'))}{meas} | "
                         f"{_num(x.get('tan_phi_over_measured'))}{' (wall drifting)' if x.get('wall_drifting') else ''} | "
                         f"{_num(x.get('sigma_rr_ratio'))} | "
                         f"{_num(x.get('wd_ratio_measured_pressures'), err=x.get('wd_ratio_measured_pressures_stderr'))} |")
        lines.append(f"| {rule} | rms ln(tanφ ÷ wall) | {_num(v['tan_phi_log_rms'])} | | | |")
    falling = [(f"{rule} μ = {x['mu']:g} {br[0]}{br[1]}", x[f"{key}_head_slope"], x[f"{key}_bracket_a"])
               for rule, v in f["rules"].items() for x in v["per_run"].values()
               for key, br in (("mu_I_measured_rho", "[]"), ("mu_I_one_area", "{}")) if _falls(x, key)]
    if falling:
        lines += ["", "†: at this μ(I) the ODE's Q falls as the head rises, at the row's own head (d ln Q/d ln M "
                  "there: " + ", ".join(f"{what}: {sl:+.2f}" for what, sl, _ in falling) + "; 0 on a "
                  "plateau, +1/2 for Q ∝ √H). With a = 1 − μ(I)/tanφ < 0 (here "
                  + ", ".join(sorted({f"{a:.2f}" for *_, a in falling})) + ") the bracket F = (Ds/4B)[a x + "
                  "b (1 − e^{−x})] peaks at x = ln(−b/a) and the flow stops at a finite head. A row at one head cannot "
                  "test that; the head study's rows compare Q across heads."]
    ratio = [x["one_area_Q_ode_over_Q"] for x in rows.values() if x.get("one_area_Q_ode_over_Q")]
    stopped = [x["mu"] for x in rows.values() if x.get("one_area_Q_ode_over_Q") == 0.0]
    if stopped:
        lines += ["", f"With the measured ρo/ρb on the full Do and the paper's μ(I) = {theory.PAPER.mu_I:g}, the ODE "
                  f"gives no flow at μ = {', '.join(f'{m:g}' for m in stopped)} (the bracket F ≤ 0 at the row's "
                  "head)."]
    if ratio:
        side = ("above" if min(ratio) > 1 else "below" if max(ratio) < 1 else "on both sides of")
        lines += ["", f"With the measured ρo/ρb on the full Do and the paper's μ(I) = {theory.PAPER.mu_I:g}, α = "
                  f"{theory.PAPER.alpha:g}, the ODE gives {_span(ratio, '.2f')} × the rows' Q ({side} 1): that ratio is "
                  "the ODE's orifice velocity over the grains' measured v_o (Q = ρo v_o Ao by ρo's definition)"
                  + ("; to bring it down to the rows' Q the ODE needs more dissipation (a larger μ(I) or α)."
                     if min(ratio) > 1 else ".")]
    failed = {(rule, n): why for rule, v in f["rules"].items() for n, why in v["failed"].items()}
    if failed:
        lines += [""] + [f"- {rule}, `{n}`: {why}" for (rule, n), why in failed.items()]
    return lines


def _render_mu_I(f):
    if f.get("steady"):
        return _render_mu_I_steady(f)
    first = next(iter(f["rules"].values()))["per_run"]
    lines = [f"Best low-friction rule (smallest mean rms residual of Q(M)): **{f['best_rule']}**", "",
             "| rule | " + " | ".join(f"μ = {v['mu']:g}" for v in first.values()) + " | mean rms |",
             "|---|" + "---|" * (len(first) + 1)]
    for rule, v in f["rules"].items():
        cells = " | ".join(fits.bound_text(x) or f"{x['mu_I']:.3f}" for x in v["per_run"].values())
        mean = v["mean_rms_relative_residual"]
        lines.append(f"| {rule} | {cells} | {'–' if mean is None else f'{mean:.3f}'} |")
    return lines


#: heads at which a free discharge's Q is measured for the validation of steady Q(H) [Ds]: a grid
#: of HEAD_GRID_DS steps (a steady head is matched with the nearest), each over the samples whose
#: column height is within HEAD_HALF_WIDTH_DS of it: +- 0.25 Ds holds about 0.5 Ds of grains (on
#: Ds = 15 mm, Do = 6 mm about 1400 exits, 0.6 s)
HEAD_GRID_DS = 0.125
HEADS_OVER_DS = tuple(HEAD_GRID_DS * i for i in range(4, 81))
HEAD_HALF_WIDTH_DS = 0.25
#: a free discharge validates steady Q(H) when it started at least this many Ds above the base
VALIDATION_MIN_COLUMN_DS = 3.9


def _same_silo(a: dict, b: dict) -> bool:
    keys = ("silo_diameter_m", "orifice_diameter_m", "orifice_shape", "friction_grain", "friction_wall", "restitution")
    return all(a.get(k) == b.get(k) for k in keys)


def _fit_q_of_head(group, per_run):
    """Steady Q at each head (the mean column height z = M/(rho_b As) of the steady window) against the
    tallest head's, beside the ODE's Q(H)/Q_inf (Walters closure), W_d/Q against (wd) and the pressures
    against Walters at that head; and the validation: a free discharge of the same silo from at least
    ``VALIDATION_MIN_COLUMN_DS`` Ds, its Q while its column passes each head (``steady.free_flow_at_heads``)."""
    rows = []
    for r in group:
        s = per_run[r.name]
        st = s.get("steady")
        if not st:
            continue
        silo, mass = r.silo(), st["mass_inside_kg"]["value"]
        model = theory.ModelParams(mu_wall=r.params.friction_wall)
        q_ode = float(theory.flow_rate(np.array([mass]), silo, model, warn=False)[0])
        q_inf = float(theory.asymptotic_flow_rate(np.array([mass]), silo, model)[0])  # eq-q-asint
        row = {"run": r.name, "head_m": st["head_m"], "head_over_Ds": st["head_over_Ds"],
               "Q_kg_per_s": st["Q_kg_per_s"]["value"], "Q_stderr_kg_per_s": st["Q_kg_per_s"]["stderr"],
               "Q_over_Q_beverloo": st["Q_over_Q_beverloo"], "ode_Q_over_Q_inf": q_ode / q_inf, "ode_Q": q_ode,
               "steady_duration_s": st["steady_duration_s"], "grains": s.get("grains")}
        if "orifice_density_ratio" in st:
            row["rho_ratio"], row["rho_ratio_stderr"] = st["orifice_density_ratio"]["value"], st["orifice_density_ratio"]["stderr"]
        if "orifice_density_ratio_grain_mean" in st:
            x = st["orifice_density_ratio_grain_mean"]
            row["rho_ratio_grain_mean"], row["rho_ratio_grain_mean_stderr"] = x["value"], x["stderr"]
        wd = st.get("dissipation_per_mass_J_per_kg")
        if wd:
            row.update(wd_J_per_kg=wd["value"], wd_stderr_J_per_kg=wd["stderr"], wd_over_model=wd["ratio_walters"],
                       wd_over_model_stderr=wd["ratio_walters_stderr"], wd_model_J_per_kg=wd["model_walters_J_per_kg"],
                       wd_over_model_measured_pressures=wd.get("ratio_measured_pressures"),
                       landing_share_at_most=wd["landing_share_at_most"])
        for col, pr in (st.get("pressures") or {}).items():
            row[f"{col}_over_walters"], row[f"{col}_over_walters_stderr"] = pr["ratio"], pr["ratio_stderr"]
        row["drifting"] = _drifting(st)
        rows.append(row)
    rows.sort(key=lambda row: row["head_m"])
    if rows:
        top = rows[-1]
        for row in rows:
            row["ode_Q_over_Q_ode_tallest"] = row["ode_Q"] / top["ode_Q"]       # normalised as the DEM's
            row["Q_over_Q_tallest"] = row["Q_kg_per_s"] / top["Q_kg_per_s"]
            row["Q_over_Q_tallest_stderr"] = row["Q_over_Q_tallest"] * math.hypot(
                row["Q_stderr_kg_per_s"] / row["Q_kg_per_s"], top["Q_stderr_kg_per_s"] / top["Q_kg_per_s"]) \
                if row is not top else 0.0
    return {"q_of_head": rows, "validation": _head_validation(group, per_run, rows)}


def _head_validation(group, per_run, rows) -> list:
    """Steady Q at each head beside the free discharge's Q at that column height (same silo)."""
    if not group or not rows:
        return []
    ref = per_run[group[0].name]
    out = []
    for name, s in per_run.items():
        if not s.get("flow_at_heads") or not _same_silo(s, ref) or s.get("series_refusal"):
            continue            # a free discharge that clogged or flowed intermittently validates nothing
        if (s.get("fill_height_m") or 0.0) < VALIDATION_MIN_COLUMN_DS * s["silo_diameter_m"]:
            continue
        free = s["flow_at_heads"]
        for row in rows:
            near = min(free, key=lambda f: abs(f["head_m"] - row["head_m"]))
            if abs(near["head_m"] - row["head_m"]) > 0.5 * HEAD_GRID_DS * ref["silo_diameter_m"] + 1e-12:
                continue
            diff = row["Q_kg_per_s"] - near["Q_kg_per_s"]
            err = math.hypot(row["Q_stderr_kg_per_s"], near["Q_stderr_kg_per_s"])
            out.append({"free_run": name, "head_over_Ds": row["head_over_Ds"], "steady_Q_kg_per_s": row["Q_kg_per_s"],
                        "steady_Q_stderr_kg_per_s": row["Q_stderr_kg_per_s"],
                        "free_head_over_Ds": near["head_m"] / ref["silo_diameter_m"],
                        "free_Q_kg_per_s": near["Q_kg_per_s"], "free_Q_stderr_kg_per_s": near["Q_stderr_kg_per_s"],
                        "relative_difference": diff / near["Q_kg_per_s"], "difference_over_error": diff / err})
    return out


def _pm(r: dict, key: str, fmt: str = "{:.3f}") -> str:
    v, e = r.get(key), r.get(f"{key}_stderr")
    if v is None or not math.isfinite(v):
        return "–"
    return fmt.format(v) + ("" if e is None or not math.isfinite(e) else " ± " + fmt.format(e))


def _render_q_of_head(o):
    lines = ["| run | grains | H / Ds | steady s | Q [g/s] | Q / Q(tallest) | ODE: Q / Q(tallest) | ODE: Q / Q_inf | "
             "Q/Q_Bev | ρo/ρb | ρo/ρb (grain mean v_o) | W_d/Q ÷ (wd) | W_d/Q ÷ (wd, measured σ) | ⟨σrr⟩ ÷ Walters | "
             "base F/As ÷ Walters |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in o.get("q_of_head", []):
        wdm = r.get("wd_over_model_measured_pressures")
        lines.append(f"| {r['run']} | {r.get('grains')} | {r['head_over_Ds']:.2f} | {r['steady_duration_s']:.2f} | "
                     f"{1e3 * r['Q_kg_per_s']:.3f} ± {1e3 * r['Q_stderr_kg_per_s']:.3f} | "
                     f"{_pm(r, 'Q_over_Q_tallest')} | {r['ode_Q_over_Q_ode_tallest']:.3f} | {r['ode_Q_over_Q_inf']:.3f} | "
                     f"{r['Q_over_Q_beverloo']:.3f} | "
                     f"{_pm(r, 'rho_ratio')} | {_pm(r, 'rho_ratio_grain_mean')} | {_pm(r, 'wd_over_model')} | {'–' if wdm is None else f'{wdm:.3f}'} | "
                     f"{_pm(r, 'wall_sigma_rr_mean_Pa_over_walters')} | {_pm(r, 'base_force_per_silo_area_Pa_over_walters')} |")
    lines += ["", "H: the mean column height M/(ρb As) over the steady window (after the start-up transient, MSER-5); "
              "errors: block means of at least 5 correlation times (pressures: sd √(τ/n) where fewer than "
              f"{steady.MIN_BLOCKS} blocks fit). (wd) and Walters with μ(I) = {PAPER.mu_I:g}, α = {PAPER.alpha:g}, "
              f"tanδ = {PAPER.tan_delta:g} at that head; W_d/Q of the grains above the orifice plane (the paper's "
              "system), the fed grains' landing included (at most m g feed_gap each)."]
    moving = [(r["run"], r["drifting"]) for r in o.get("q_of_head", []) if r.get("drifting")]
    if moving:
        lines += ["", "Still moving over the steady window after their own transients (first third → last third, "
                  f"more than {steady.DRIFT_Z:g} errors apart; Q, M and the pressures checked): the means above are "
                  "averages along a relaxation (the fill's stress state, carried by grains the window has not yet "
                  "renewed):"]
        lines += [f"- `{n}`: " + "; ".join(d) for n, d in moving]
    val = o.get("validation") or []
    if val:
        lines += ["", "Validation against a free discharge of the same silo (Q while its column passes the head, "
                  f"column height within ± {HEAD_HALF_WIDTH_DS:g} Ds):", "",
                  "| free discharge | H / Ds | steady Q [g/s] | free Q [g/s] | difference | difference / error |",
                  "|---|---|---|---|---|---|"]
        for v in val:
            lines.append(f"| {v['free_run']} | {v['head_over_Ds']:.2f} (free {v['free_head_over_Ds']:.2f}) | "
                         f"{1e3 * v['steady_Q_kg_per_s']:.3f} ± {1e3 * v['steady_Q_stderr_kg_per_s']:.3f} | "
                         f"{1e3 * v['free_Q_kg_per_s']:.3f} ± {1e3 * v['free_Q_stderr_kg_per_s']:.3f} | "
                         f"{100 * v['relative_difference']:+.1f} % | {v['difference_over_error']:+.1f} |")
    return lines


#: fit name (as in ``studies.Study.fits``) -> (compute(series, per_run) -> dict, render(result) -> lines)
#: per-row tables of a series: shown whatever the number of rows (the fits need two values of what it varies)
ROW_TABLES = ("orifice_rows",)
STUDY_FITS = {
    "orifice_rows": (_fit_orifice_rows, _render_orifice_rows),
    "k_with_C_fixed": (_fit_k, _render_k),
    "C_and_k_free": (_fit_C_k, _render_C_k),
    "tan_delta": (_fit_tan_delta, _render_tan_delta),
    "dissipation": (_fit_dissipation, _render_dissipation),
    "mu_I_per_rule": (_fit_mu_I, _render_mu_I),
    "q_of_head": (_fit_q_of_head, _render_q_of_head),
}


def series_key(study: studies.Study) -> str:
    """The summary.json key of a study's results."""
    return f"{study.name}_series"


def _series_fits(study: studies.Study, group, per_run: dict) -> dict:
    accepted = [r for r in group if not per_run[r.name]["series_refusal"]]
    o = {"silo_diameter_m": group[0].params.silo_diameter, "steady_flow": bool(group[0].params.feed),
         "runs": [r.name for r in accepted],
         "refused": {r.name: per_run[r.name]["series_refusal"] for r in group if per_run[r.name]["series_refusal"]}}
    for name in study.fits:
        if name in ROW_TABLES:
            o.update(STUDY_FITS[name][0](accepted, per_run))
    if len({study.value(r.params) for r in accepted}) < 2:
        o["fits_skipped"] = (f"fewer than two values of {', '.join(study.varies)} among the "
                             f"{len(accepted)} accepted run(s)")
    else:
        for name in study.fits:
            if name not in ROW_TABLES:
                o.update(STUDY_FITS[name][0](accepted, per_run))
    return o


def across_runs(runs, per_run: dict) -> dict:
    """For each study with a series: its main series (``Study.main_series``: the largest silo), the runs
    refused from it and the fits; its other series (smaller silos, other materials, the other flow mode) under
    ``<study>_series_other``, each fitted on its own, never mixed with the main one.

    A series' fits use only the runs that ``series_refusal`` accepts, and need two distinct values of
    what the study varies among them.  ``refused``: {run name: [reasons]}.
    """
    out = {}
    for study in studies.STUDIES:
        group = study.main_series(runs)
        if not group:
            continue
        out[series_key(study)] = _series_fits(study, group, per_run)
        main = [r.name for r in group]
        others = [g for g in study.series(runs) if [r.name for r in g] != main]
        if others:
            out[series_key(study) + "_other"] = [_series_fits(study, g, per_run) for g in others]
    return out


def build_summary(runs) -> dict:
    """{"paper": ..., "runs": {name: run_summary}, "across_runs": {f"{study}_series": ...}}."""
    per_run = {}
    for r in runs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            per_run[r.name] = run_summary(r)
    refused = {name: s["series_refusal"] for name, s in per_run.items() if s["series_refusal"]}
    return {"paper": PAPER.as_dict(), "runs": per_run, "across_runs": across_runs(runs, per_run),
            "refused_runs": refused, "series_refusal_criteria": REFUSAL_CRITERIA}


#: the criteria of ``series_refusal`` (summary.json and the report state them)
REFUSAL_CRITERIA = {
    "clogged": "no grain left over the second half of the run (more than 10 samples), ended short of its stop fraction",
    "block_s": fits.BLOCK_S, "max_block_cv": fits.MAX_BLOCK_CV, "min_block_over_median": fits.MIN_BLOCK_OVER_MEDIAN,
    "min_blocks": fits.MIN_BLOCKS, "max_relative_se": fits.MAX_RELATIVE_SE,
    "text": (f"the plateau window is cut into equal blocks of at least {fits.BLOCK_S:g} s; a run is refused as "
             f"intermittent when the coefficient of variation of the block flow rates exceeds {fits.MAX_BLOCK_CV:g} "
             f"or a block flows below {fits.MIN_BLOCK_OVER_MEDIAN:g} x the median block, and as too short with "
             f"fewer than {fits.MIN_BLOCKS} blocks or a relative standard error of Q above "
             f"{100 * fits.MAX_RELATIVE_SE:g} %"),
}


def _cell(r: dict, k, fmt="{:.3g}", scale=1.0):
    v = r.get(k) if isinstance(k, str) else k
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    return fmt.format(v * scale) if ok else "–"


def _td_cell(r: dict, key: str) -> str:
    t = (r.get("tan_delta_fits") or {}).get(key) or {}
    if "value" not in t:
        return "–"
    return fits.bound_text(t) or f"{t['value']:.3f}"


def markdown(summary: dict, skipped) -> str:
    g = _cell
    lines = ["# silo-dem analysis report", "",
             "Generated by `make analyse` from the complete runs in `results/runs`. Paper values from Darias, "
             f"Madrid & Pugnaloni (Ds = {PAPER.silo_diameter * 1e3:g} mm, z0 = 10 Ds, LIGGGHTS).", ""]
    lines += ["## Runs", "", "| run | grains | ρb [kg/m³] | Q [g/s] | ±SE | ±SE with packing term | Q/Q_Bev | ρo/ρb | tanδ fit | "
              "W_d/W_g (plane) | W_out/W_g (plane) | W_d/W_g (all grains) | "
              "W_d/Q ÷ (wd) | Q_ODE/Q (Walters) | Q_ODE/Q (measured σ) | energy residual (all grains) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in summary["runs"].items():
        qcell = "clogged" if r.get("clogged") else g(r, 'Q_kg_per_s', '{:.4f}', 1e3)
        tdcell = _td_cell(r, "joint") if "tan_delta_fits" in r else g(r, 'tan_delta_fit', '{:.3f}')
        lines.append(f"| {name} | {r.get('grains')} | {g(r, 'bulk_density_kg_per_m3', '{:.0f}')} | "
                     f"{qcell} | {g(r, 'Q_stderr_kg_per_s', '{:.4f}', 1e3)} | {g(r, 'Q_total_stderr_kg_per_s', '{:.4f}', 1e3)} | "
                     f"{g(r, 'Q_over_Q_beverloo', '{:.3f}')} | {g(r, 'orifice_density_ratio', '{:.3f}')} | "
                     f"{tdcell} | {g(r, 'dissipated_fraction_of_gravity_work', '{:.3f}')} | "
                     f"{g(r, 'kinetic_out_fraction_of_gravity_work', '{:.3f}')} | "
                     f"{g(r, 'dissipated_all_fraction_of_gravity_work_all', '{:.3f}')} | "
                     f"{g(r, 'dissipation_model_paper_mean_ratio', '{:.3f}')} | {g(r, 'ode_walters_over_dem', '{:.3f}')} | "
                     f"{g(r, 'ode_measured_pressures_over_dem', '{:.3f}')} | {g(r, 'energy_residual', '{:+.4f}')} |")
    lines += ["", "ρb: the paper's bulk density M0/(As × free-surface height), the free surface from the packing-"
              "fraction profile (what Beverloo and the ODE use). "
              "Q: linear fit of M(t) over the discharged fraction 0.15–0.75 (shrunk to 0.25–0.95 of what a "
              "shorter run discharged), SE from 5 blocks. tanδ fit: ⟨σrr⟩ and base σzz (base force/As) together. "
              "Energy: the system is the paper's, the grains whose centre is above the orifice plane z = 0: W_g is the "
              "gravity work on them while above the plane, W_out the kinetic energy carried across it (net of grains "
              "that came back), W_d the balance (Approach 2); W_d/W_g (all grains) is the same balance over every grain "
              "of the simulation down to the removal plane. "
              f"W_d/Q ÷ (wd): measured dissipated power per flow rate (plane system) over the paper's model with "
              f"μ(I) = {PAPER.mu_I:g}, α = {PAPER.alpha:g} (Walters pressures, tanδ = {PAPER.tan_delta:g}). ρo/ρb: Q "
              "over the profile window / (mean orifice velocity × Ao) / ρb. Q_ODE/Q: the ODE (diff) closed by Walters "
              "or by the pressures this run measured (⟨σrr⟩ of the wall and, for σzz^o, the grains' mean σzz over the "
              "bottom Rs, the paper's definition), over the DEM's Q, in the same window. Energy residual: (Approach 1 − "
              "Approach 2)/Approach 2 where Approach 1 was tracked; YADE's counters see every contact, so Approach 2 "
              "here is the all-grains balance.", "",
              f"Paper: ρo/ρb = {PAPER.rho_ratio:g}, tanδ = {PAPER.tan_delta:g}, Q(Do = 6 mm) = "
              f"{PAPER.Q_6mm_kg_per_s * 1e3:g} g/s, Q/Q_Bev ≈ 1 on the plateau, W_d/Q follows (wd) "
              f"with μ(I) = {PAPER.mu_I:g} and α = {PAPER.alpha:g}.", ""]
    lines += _base_stress_lines(summary) + _pressure_ratio_lines(summary) + _ode_along_lines(summary)
    a = summary["across_runs"]
    for study in studies.STUDIES:
        o = a.get(series_key(study))
        if o is None:
            continue
        lines += [f"## {study.title}" + _ds_label(o), ""]
        lines += _series_lines(study, o)
        for other in a.get(series_key(study) + "_other", []):
            lines += [f"### {study.title}{_ds_label(other)}: another series, fitted on its own", ""]
            lines += _series_lines(study, other)
    lines += ["## Runs refused by the series fits", "",
              f"Criteria: clogged ({REFUSAL_CRITERIA['clogged']}); {REFUSAL_CRITERIA['text']}.", ""]
    refused = summary.get("refused_runs") or {}
    lines += ([f"- `{n}`: " + "; ".join(why) for n, why in refused.items()] if refused else ["None."]) + [""]
    flagged = {n: r["flags"] for n, r in summary["runs"].items() if r.get("flags")}
    if flagged:
        lines += ["## Flagged runs (used: --allow-flagged)", "",
                  "Their resolution indicators are past the thresholds of `yade_scripts/contract/accuracy.py`: their "
                  "numbers may be off by more than the bench's accuracy.", ""]
        lines += [f"- `{n}`: " + "; ".join(why) for n, why in flagged.items()] + [""]
    if skipped:
        lines += ["## Skipped runs", ""] + [f"- `{p}`: {why}" for p, why in skipped] + [""]
    return "\n".join(lines)


def _ode_along_lines(summary: dict) -> list:
    """The ODE along each real discharge (``ode_discharge``): Q(H) against both closures, the drop, M(t)."""
    lines = []
    for name, r in summary["runs"].items():
        o = r.get("ode_along_discharge")
        if r.get("ode_along_discharge_error"):
            lines += [f"## The ODE along a real discharge: `{name}`", "", "Not compared: " + r["ode_along_discharge_error"], ""]
        if not o:
            continue
        lo, hi = o["reference_window_over_Ds"]
        lines += [f"## The ODE along a real discharge: `{name}`", "",
                  f"A free discharge from {o['initial_column_over_Ds']:.2f} Ds down to {o['final_column_over_Ds']:.2f} Ds. "
                  f"Q at each head H: the DEM's over the samples whose column height is within ± "
                  f"{o['band_half_width_Ds']:g} Ds of H, the ODE's on the same samples (the measured closure's from their "
                  f"mean bracket F); '/ ref': divided by its own value over the reference window, column heights "
                  f"{lo:.2f}–{hi:.2f} Ds (the top after the start-up; DEM there "
                  f"{1e3 * o['reference_Q_kg_per_s']:.3f} ± {1e3 * o['reference_Q_stderr_kg_per_s']:.3f} g/s). Errors of "
                  "DEM / ref combine both as independent (overstated within the reference window).", "",
                  "| H / Ds | Q DEM [g/s] | DEM / ref | ODE Walters / ref | ODE Walters / Q_inf | ODE measured σ / ref | "
                  "ODE Walters / DEM | ODE measured σ / DEM |", "|---|---|---|---|---|---|---|---|"]
        step = max(1, round(0.25 / o["head_step_Ds"]))       # every 0.25 Ds
        for i, x in enumerate(o["rows"]):
            if i % step and i != len(o["rows"]) - 1:
                continue
            lines.append(f"| {x['head_over_Ds']:.3f} | {1e3 * x['Q_kg_per_s']:.3f} ± {1e3 * x['Q_stderr_kg_per_s']:.3f} | "
                         f"{x['Q_over_Q_ref']:.3f} ± {x['Q_over_Q_ref_stderr']:.3f} | {x['ode_walters_over_ref']:.3f} | "
                         f"{x['ode_walters_over_Q_inf']:.3f} | {_cell(x, 'ode_measured_over_ref', '{:.3f}')} | "
                         f"{x['ode_walters_over_dem']:.3f} | {_cell(x, 'ode_measured_over_dem', '{:.3f}')} |")
        d, t, stop = o["drop_head_over_Ds"], o["time_to_final_mass_s"], o.get("ode_stopped_at_column_over_Ds") or {}

        def dh(k):
            if k not in d:
                return "–"
            return (f"not below {o['lowest_head_over_Ds']:.2f} Ds (the lowest head)" if d[k] is None
                    else f"{d[k]:.2f} Ds")

        def tt(k):
            if k in stop:
                return f"never (it stops at {stop[k]:.2f} Ds)"
            return "–" if t.get(k) is None else f"{t[k]:.3f} s"
        lines += ["", f"Where Q first falls {100 * o['drop']:g} % below its reference value, reading down from the top: "
                  f"DEM {dh('dem')} (below by more than {o['drop_sigmas']:g} standard errors; resolution ± "
                  f"{o['band_half_width_Ds']:g} Ds, the band), ODE with Walters {dh('ode_walters')} (against its own "
                  f"tall-column limit Q_inf: {dh('ode_walters_against_Q_inf')}), ODE with the measured pressures "
                  f"{dh('ode_measured')}.", "",
                  f"Time from M0 to the run's last mass ({1e3 * o['final_mass_kg']:.2f} g): DEM {tt('dem')}, ODE with "
                  f"Walters {tt('ode_walters')}, ODE with the measured pressures {tt('ode_measured')} (the ODE with the "
                  f"paper's constants, ρo/ρb = 0.5 as in C = π√2/8, k = {PAPER.k:g}).", ""]
    return lines


def _ds_label(o: dict) -> str:
    """The series' silo and, where the summary says, its flow mode."""
    mode = {True: " (steady flow)", False: " (free discharges)"}.get(o.get("steady_flow"), "")
    return (f", Ds = {1e3 * o['silo_diameter_m']:g} mm" if o.get("silo_diameter_m") else "") + mode


def _series_lines(study: studies.Study, o: dict) -> list:
    lines = []
    if o.get("refused"):
        lines.append("Refused from this series' fits: " + "; ".join(
            f"`{n}` ({', '.join(why)})" for n, why in o["refused"].items()))
        lines.append("")
    for name in study.fits:
        if name in ROW_TABLES:
            lines += STUDY_FITS[name][1](o) + [""]
    if o.get("fits_skipped"):
        lines.append(f"- no fits: {o['fits_skipped']}")
    else:
        for name in study.fits:
            if name not in ROW_TABLES:
                lines += STUDY_FITS[name][1](o)
    lines.append("")
    return lines


def _base_stress_lines(summary: dict) -> list:
    rows = [(n, r) for n, r in summary["runs"].items() if "base_stress" in r]
    if not rows:
        return []
    lines = ["## Base stress", "",
             f"Mean ratio measured/Walters over the plateau window (tanδ = {PAPER.tan_delta:g}, tanφ by Jenike's rule). "
             "Two measured stresses stand for σzz at the bottom: the base force / As, a cross-section mean at the base, "
             "compared with eq-szzo (Walters at ζ = z); and the grains' mean σzz from the base to Rs, compared with "
             "Walters' σzz averaged over the same layer (the whole column when z < Rs). The tanδ fits use the first "
             "(like with like: the base value); the ODE with measured pressures uses the second (the paper's "
             "definition of σzz^o in the dissipation term).", "",
             "| run | base force/As ÷ eq-szzo | σzz grains 0–Rs ÷ Walters mean 0–Rs | ⟨σrr⟩ ÷ eq-walters2 | samples |",
             "|---|---|---|---|---|"]
    for name, r in rows:
        b = r["base_stress"]
        lines.append(f"| {name} | {_cell({}, b['base_force_per_silo_area_Pa']['mean_ratio'], '{:.3f}')} | "
                     f"{_cell({}, b['bottom_sigma_zz_grains_Pa']['mean_ratio'], '{:.3f}')} | "
                     f"{_cell({}, b['wall_sigma_rr_mean_Pa']['mean_ratio'], '{:.3f}')} | "
                     f"{b['base_force_per_silo_area_Pa']['samples']} |")
    return lines + [""]


def _pressure_ratio_lines(summary: dict) -> list:
    rows = [(n, r) for n, r in summary["runs"].items() if "tan_delta_fits" in r]
    if not rows:
        return []
    lines = ["## Pressure ratio", "",
             "K = σrr/σzz per band of wall facets (the band's wall stress over the mean σzz of the grains whose "
             "centres are in its height range), mean(σrr)/mean(σzz) over the plateau window for the bands wholly "
             "below the free surface, averaged over the bands (weighted by samples); Walters' K = B/tanφ is the same "
             f"at every depth (tanδ = {PAPER.tan_delta:g}, tanφ by Jenike's rule). tanδ fitted to each pressure "
             "alone and to both (“no fit (at … bound …)”: the optimum sits at or within "
             f"{100 * fits.BOUND_TOLERANCE:g} % of the span of a bound of the fit's range, Walters cannot "
             "fit that pressure). Figure `fig_pressure_ratio`: K(z) of the run with the tallest column.", "",
             "| run | K (bands) | K Walters | K/K_W | bands | tanδ ⟨σrr⟩ and base | tanδ ⟨σrr⟩ alone | tanδ base alone |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in rows:
        k = r.get("pressure_ratio") or {}
        nb = len(k.get("bands", {}).get("K", [])) if k else 0
        lines.append(f"| {name} | {_cell(k, 'K_mean', '{:.3f}')} | {_cell(k, 'K_walters', '{:.3f}')} | "
                     f"{_cell(k, 'K_mean_over_walters', '{:.3f}')} | {nb or '–'} | {_td_cell(r, 'joint')} | "
                     f"{_td_cell(r, 'wall')} | {_td_cell(r, 'base')} |")
    bound = [f"`{n}` ({', '.join(TAN_DELTA_LABELS[k] for k, v in r['tan_delta_fits'].items() if v.get('at_bound'))})"
             for n, r in rows if any(v.get("at_bound") for v in r["tan_delta_fits"].values())]
    lines += ["", "At the fit's bound: " + ("; ".join(bound) if bound else "none.")]
    return lines + [""]
