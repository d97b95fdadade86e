"""Numbers from runs: per-run and across-run summaries, and the markdown report.

Across runs, every study of ``analysis.studies.STUDIES`` contributes its largest series
and the fits the registry names (``STUDY_FITS``: each computes numbers for the
summary and renders its lines of the report).
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd

from . import fits, studies, theory
from .energy import approach_comparison
from .io import ENERGY_COLUMNS, PRESSURE_COLUMNS, Run

PAPER = theory.PAPER


def _f(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)


def is_clogged(run: Run) -> bool:
    """The flow stopped: over the second half of the run (more than 10 samples) no grain left,
    and the run ended short of its stop fraction."""
    ts = run.timeseries
    final = float(ts["discharged_mass_kg"].iloc[-1] / run.initial_mass)
    tail = ts[ts["time_s"] >= 0.5 * ts["time_s"].iloc[-1]]
    return bool(len(tail) > 10 and tail["discharged_mass_kg"].iloc[-1] == tail["discharged_mass_kg"].iloc[0]
                and final < run.params.stop_discharged_fraction)


def run_summary(run: Run, window=None) -> dict:
    p = run.params
    m = run.measured
    out = {"path": run.path, "silo_diameter_m": p.silo_diameter, "orifice_diameter_m": p.orifice_diameter,
           "orifice_shape": p.orifice_shape, "friction_grain": p.friction_grain,
           "friction_wall": p.friction_wall, "restitution": p.restitution, "seed": p.fill_seed,
           "grains": m.get("grains"), "fill_height_m": m.get("fill_height_m"),
           "bulk_density_kg_per_m3": run.bulk_density}
    try:
        out["orifice_density_ratio"] = fits.orifice_density(run).ratio
    except ValueError as exc:
        out["orifice_density_ratio"] = None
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
    except ValueError as exc:
        out["Q_error"] = str(exc)
    if run.has(PRESSURE_COLUMNS):
        try:
            td = fits.fit_tan_delta([run])
            out["tan_delta_fit"] = td.value
            out["tan_delta_stderr"] = _f(td.stderr)
            out["tan_delta_note"] = td.note
        except ValueError as exc:
            out["tan_delta_error"] = str(exc)
    if "Q_kg_per_s" in out:
        out.update(ode_comparison(run, window))
    if run.has(ENERGY_COLUMNS):
        wg = float(ts["gravity_work_cum_J"].iloc[-1])
        out["gravity_work_J"] = wg
        out["dissipated_J"] = float(ts["dissipated_cum_J"].iloc[-1])
        out["kinetic_out_J"] = float(ts["kinetic_out_cum_J"].iloc[-1])
        out["dissipated_fraction_of_gravity_work"] = out["dissipated_J"] / wg if wg else None
        cmp_ = approach_comparison(run)
        if cmp_:
            out["energy_residual"] = cmp_["relative_difference"]
            out["energy_residual_note"] = "(Approach 1 - Approach 2)/Approach 2, cumulative dissipation"
            out["approach1"] = cmp_
        else:
            out["energy_residual"] = None
            out["energy_residual_note"] = "Approach 1 off; Approach 2 closes the balance by construction"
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
                                      "alpha_stderr": _f(al.stderr)}
        except (ValueError, np.linalg.LinAlgError) as exc:
            out["dissipation_fit_error"] = str(exc)
    return out


def ode_comparison(run: Run, window=fits.DEFAULT_WINDOW) -> dict:
    """Mean Q_ODE/Q_DEM over the plateau window, with Walters' and with the measured pressures."""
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
                                        ts["wall_sigma_rr_mean_Pa"].to_numpy()[sel], ts["base_sigma_zz_Pa"].to_numpy()[sel],
                                        silo, p)
            out["ode_measured_pressures_over_dem"] = float(np.mean(theory.flow_rate_from_bracket(F, silo, p)) / np.mean(q[sel]))
    return out


# ------------------------------------------------------------------------------ study fits
def orifice_table(group, per_run: dict) -> pd.DataFrame:
    """Do, Q, its error, rho_b and d of the runs of an orifice series that have a Q."""
    rows = [(r, per_run[r.name]) for r in group if "Q_kg_per_s" in per_run[r.name]]
    return pd.DataFrame({"Do": [s["orifice_diameter_m"] for _, s in rows], "Q": [s["Q_kg_per_s"] for _, s in rows],
                         "Q_err": [s["Q_stderr_kg_per_s"] or np.nan for _, s in rows],
                         "rho_b": [s["bulk_density_kg_per_m3"] for _, s in rows],
                         "d": [r.params.grain_diameter for r, _ in rows]})


def _fit_k(group, per_run):
    tab = orifice_table(group, per_run)
    k = fits.fit_k(tab["Do"], tab["Q"], tab["Q_err"], tab["rho_b"], float(tab["d"].iloc[0]))
    return {"k_with_C_fixed": k.as_dict(), "C_fixed": PAPER.C}


def _render_k(o):
    k = o["k_with_C_fixed"]
    return [f"- k with C = π√2/8 fixed: **{k['value']:.3f} ± {k['stderr']:.3f}** "
            f"(paper {PAPER.k:g} ± {PAPER.k_stderr:g}), from {len(o['runs'])} flowing runs (clogged runs excluded)"]


def _fit_C_k(group, per_run):
    tab = orifice_table(group, per_run)
    try:
        C, k2 = fits.fit_C_k(tab["Do"], tab["Q"], tab["Q_err"], tab["rho_b"], float(tab["d"].iloc[0]))
        return {"C_free": C.as_dict(), "k_free": k2.as_dict()}
    except (ValueError, RuntimeError) as exc:
        return {"C_k_free_error": str(exc)}


def _render_C_k(o):
    if "C_free" not in o:
        return []
    return [f"- C and k free: C = {o['C_free']['value']:.3f} ± {o['C_free']['stderr']:.3f}, "
            f"k = {o['k_free']['value']:.2f} ± {o['k_free']['stderr']:.2f}"]


def _fit_tan_delta(group, per_run):
    press = [r for r in group if r.has(PRESSURE_COLUMNS)]
    return {"tan_delta_all_runs": fits.fit_tan_delta(press).as_dict()} if press else {}


def _render_tan_delta(o):
    if "tan_delta_all_runs" not in o:
        return []
    t = o["tan_delta_all_runs"]
    return [f"- tanδ from ⟨σrr⟩ and σzz: {t['value']:.3f} ± {t['stderr']:.3f} (paper {PAPER.tan_delta:g})"
            + (" — at the fit's bound: Walters does not describe these pressures" if "AT THE BOUND" in t["note"] else "")]


def _fit_dissipation(group, per_run):
    en = [r for r in group if r.has(ENERGY_COLUMNS)]
    if not en:
        return {}
    wins = [tuple(per_run[r.name]["plateau_window_discharged_fraction"]) for r in en]
    window = (max(w[0] for w in wins), min(w[1] for w in wins))
    mu, al = fits.fit_dissipation(en, window=window)
    return {"dissipation_fit_all_runs": {"mu_I": mu.as_dict(), "alpha": al.as_dict()}}


def _render_dissipation(o):
    if "dissipation_fit_all_runs" not in o:
        return []
    d = o["dissipation_fit_all_runs"]
    loose = any(not (x["stderr"] is not None and x["stderr"] < abs(x["value"])) for x in (d["mu_I"], d["alpha"]))
    return [f"- dissipation fit: μ(I) = {d['mu_I']['value']:.3f} ± {d['mu_I']['stderr']:.3f}, "
            f"α = {d['alpha']['value']:.2f} ± {d['alpha']['stderr']:.2f} (paper {PAPER.mu_I:g}, {PAPER.alpha:g})"
            + (" — unconstrained by these runs (error larger than the value)" if loose else "")]


def _fit_mu_I(group, per_run):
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
                           "rms_relative_residual": e}
            rms.append(e)
        res[rule] = {"per_run": per, "mean_rms_relative_residual": float(np.mean(rms)) if rms else None}
    ranked = [k for k in res if res[k]["mean_rms_relative_residual"] is not None]
    best = min(ranked, key=lambda k: res[k]["mean_rms_relative_residual"]) if ranked else None
    return {"rules": res, "best_rule": best}


def _render_mu_I(f):
    first = next(iter(f["rules"].values()))["per_run"]
    lines = [f"Best low-friction rule (smallest mean rms residual of Q(M)): **{f['best_rule']}**", "",
             "| rule | " + " | ".join(f"μ = {v['mu']:g}" for v in first.values()) + " | mean rms |",
             "|---|" + "---|" * (len(first) + 1)]
    for rule, v in f["rules"].items():
        cells = " | ".join(f"{x['mu_I']:.3f}" for x in v["per_run"].values())
        mean = v["mean_rms_relative_residual"]
        lines.append(f"| {rule} | {cells} | {'–' if mean is None else f'{mean:.3f}'} |")
    return lines


#: fit name (as in ``studies.Study.fits``) -> (compute(series, per_run) -> dict, render(result) -> lines)
STUDY_FITS = {
    "k_with_C_fixed": (_fit_k, _render_k),
    "C_and_k_free": (_fit_C_k, _render_C_k),
    "tan_delta": (_fit_tan_delta, _render_tan_delta),
    "dissipation": (_fit_dissipation, _render_dissipation),
    "mu_I_per_rule": (_fit_mu_I, _render_mu_I),
}


def series_key(study: studies.Study) -> str:
    """The summary.json key of a study's results."""
    return f"{study.name}_series"


def across_runs(runs, per_run: dict) -> dict:
    """For each study with a series among the flowing runs: its largest series and its fits."""
    out = {}
    flowing = [r for r in runs if "Q_kg_per_s" in per_run[r.name]]
    for study in studies.STUDIES:
        group = study.main_series(flowing)
        if not group:
            continue
        o = {"runs": [r.name for r in group]}
        for name in study.fits:
            o.update(STUDY_FITS[name][0](group, per_run))
        out[series_key(study)] = o
    return out


def build_summary(runs) -> dict:
    """{"paper": ..., "runs": {name: run_summary}, "across_runs": {f"{study}_series": ...}}."""
    per_run = {}
    for r in runs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            per_run[r.name] = run_summary(r)
    return {"paper": PAPER.as_dict(), "runs": per_run, "across_runs": across_runs(runs, per_run)}


def markdown(summary: dict, skipped) -> str:
    lines = ["# silo-dem analysis report", "",
             "Generated by `make analyse` from the complete runs in `results/runs`. Paper values from Darias, "
             f"Madrid & Pugnaloni (Ds = {PAPER.silo_diameter * 1e3:g} mm, z0 = 10 Ds, LIGGGHTS).", ""]
    lines += ["## Runs", "", "| run | grains | ρb [kg/m³] | Q [g/s] | ±SE | Q/Q_Bev | ρo/ρb | tanδ fit | W_d/W_g | "
              "W_d/Q ÷ (wd) | Q_ODE/Q (Walters) | Q_ODE/Q (measured σ) | energy residual |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in summary["runs"].items():
        def g(k, fmt="{:.3g}", scale=1.0):
            v = r.get(k)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            return fmt.format(v * scale) if ok else "–"
        qcell = "clogged" if r.get("clogged") else g('Q_kg_per_s', '{:.4f}', 1e3)
        tdcell = "at bound" if "AT THE BOUND" in r.get("tan_delta_note", "") else g('tan_delta_fit', '{:.3f}')
        lines.append(f"| {name} | {r.get('grains')} | {g('bulk_density_kg_per_m3', '{:.0f}')} | "
                     f"{qcell} | {g('Q_stderr_kg_per_s', '{:.4f}', 1e3)} | "
                     f"{g('Q_over_Q_beverloo', '{:.3f}')} | {g('orifice_density_ratio', '{:.3f}')} | "
                     f"{tdcell} | {g('dissipated_fraction_of_gravity_work', '{:.3f}')} | "
                     f"{g('dissipation_model_paper_mean_ratio', '{:.3f}')} | {g('ode_walters_over_dem', '{:.3f}')} | "
                     f"{g('ode_measured_pressures_over_dem', '{:.3f}')} | {g('energy_residual', '{:+.4f}')} |")
    lines += ["", "Q: linear fit of M(t) over the discharged fraction 0.15–0.75 (shrunk to 0.25–0.95 of what a "
              "shorter run discharged), SE from 5 blocks. "
              f"W_d/Q ÷ (wd): measured dissipated power per flow rate over the paper's model with μ(I) = {PAPER.mu_I:g}, "
              f"α = {PAPER.alpha:g} (Walters pressures, tanδ = {PAPER.tan_delta:g}). ρo/ρb: Q over the profile window "
              "/ (mean orifice velocity × Ao) / ρb. Q_ODE/Q: the ODE (diff) closed by Walters or by the pressures "
              "this run measured, over the DEM's Q, in the same window. Energy residual: (Approach 1 − Approach 2)/"
              "Approach 2 where Approach 1 was tracked.", "",
              f"Paper: ρo/ρb = {PAPER.rho_ratio:g}, tanδ = {PAPER.tan_delta:g}, Q(Do = 6 mm) = "
              f"{PAPER.Q_6mm_kg_per_s * 1e3:g} g/s, Q/Q_Bev ≈ 1 on the plateau, W_d/Q follows (wd) "
              f"with μ(I) = {PAPER.mu_I:g} and α = {PAPER.alpha:g}.", ""]
    a = summary["across_runs"]
    for study in studies.STUDIES:
        o = a.get(series_key(study))
        if o is None:
            continue
        lines += [f"## {study.title}", ""]
        for name in study.fits:
            lines += STUDY_FITS[name][1](o)
        lines.append("")
    if skipped:
        lines += ["## Skipped runs", ""] + [f"- `{p}`: {why}" for p, why in skipped] + [""]
    return "\n".join(lines)
