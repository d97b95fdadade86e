"""Numbers from runs: per-run and across-run summaries, and the markdown report."""
from __future__ import annotations

import math
import warnings
from collections import defaultdict

import numpy as np
import pandas as pd

from . import fits, theory
from .energy import approach_comparison
from .io import ENERGY_COLUMNS, PRESSURE_COLUMNS, Run

PAPER = {"k": (1.72, 0.02), "rho_ratio": 0.55, "tan_delta": 0.204, "mu_I": 0.2, "alpha": 2.5,
         "Q_6mm_kg_per_s": 3.12e-3, "C": theory.C_CIRCLE}


def _f(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)


def run_summary(run: Run, window=None) -> dict:
    p = run.params
    out = {"path": run.path, "silo_diameter_m": p["silo_diameter"], "orifice_diameter_m": p["orifice_diameter"],
           "orifice_shape": p.get("orifice_shape", "circle"), "friction_grain": p["friction_grain"],
           "friction_wall": p["friction_wall"], "restitution": p["restitution"], "seed": p["fill_seed"],
           "grains": run.summary.get("grains"), "fill_height_m": run.summary.get("fill_height_m"),
           "bulk_density_kg_per_m3": run.bulk_density,
           "orifice_density_ratio": _f(run.summary.get("orifice_density_ratio")),
           "wall_time_s": _f(run.meta.get("wall_time_s")), "grain_steps_per_s": _f(run.meta.get("grain_steps_per_s"))}
    ts = run.timeseries
    out["discharged_fraction_final"] = float(ts["discharged_mass_kg"].iloc[-1] / run.initial_mass)
    tail = ts[ts["time_s"] >= 0.5 * ts["time_s"].iloc[-1]]
    out["clogged"] = bool(len(tail) > 10 and tail["discharged_mass_kg"].iloc[-1] == tail["discharged_mass_kg"].iloc[0]
                          and out["discharged_fraction_final"] < p.get("stop_discharged_fraction", 1.0))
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
        ts = run.timeseries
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
            m, wq = fits.dissipation_samples(run, window)
            model = theory.dissipated_power_per_flow(m, run.silo(), theory.ModelParams(mu_wall=p["friction_wall"]))
            out["dissipation_model_paper_mean_ratio"] = float(np.mean(wq) / np.mean(model))
            out["dissipation_model_note"] = "mean measured W_d'/Q over mean [wd] with mu(I) = 0.2, alpha = 2.5 (window of the Q fit)"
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
    p = theory.ModelParams(mu_wall=run.params["friction_wall"])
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


def _series_key(run: Run, drop: str) -> tuple:
    p = dict(run.params)
    keep = ("silo_diameter", "orifice_diameter", "friction_grain", "friction_wall", "restitution", "fill_height",
            "grain_diameter", "orifice_shape")
    return tuple((k, p.get(k)) for k in keep if k != drop and not (drop == "friction_grain" and k == "friction_wall"))


def orifice_series(runs):
    """Groups of runs that differ only in the orifice (at least two orifice sizes)."""
    groups = defaultdict(list)
    for r in runs:
        if r.params.get("orifice_shape", "circle") == "circle":
            groups[_series_key(r, "orifice_diameter")].append(r)
    return [g for g in groups.values() if len({r.params["orifice_diameter"] for r in g}) >= 2]


def friction_series(runs):
    groups = defaultdict(list)
    for r in runs:
        if r.params["friction_grain"] == r.params["friction_wall"]:
            groups[_series_key(r, "friction_grain")].append(r)
    return [g for g in groups.values() if len({r.params["friction_grain"] for r in g}) >= 2]


def across_runs(runs, per_run: dict) -> dict:
    out = {}
    flowing = [r for r in runs if "Q_kg_per_s" in per_run[r.name]]
    series = orifice_series(flowing)
    if series:
        g = max(series, key=len)
        rows = [per_run[r.name] for r in g if "Q_kg_per_s" in per_run[r.name]]
        tab = pd.DataFrame({"Do": [r["orifice_diameter_m"] for r in rows], "Q": [r["Q_kg_per_s"] for r in rows],
                            "Q_err": [r["Q_stderr_kg_per_s"] or np.nan for r in rows],
                            "rho_b": [r["bulk_density_kg_per_m3"] for r in rows],
                            "d": [g[0].params["grain_diameter"]] * len(rows)})
        k = fits.fit_k(tab["Do"], tab["Q"], tab["Q_err"], tab["rho_b"], float(tab["d"].iloc[0]))
        o = {"runs": [r.name for r in g], "k_with_C_fixed": k.as_dict(), "C_fixed": theory.C_CIRCLE}
        try:
            C, k2 = fits.fit_C_k(tab["Do"], tab["Q"], tab["Q_err"], tab["rho_b"], float(tab["d"].iloc[0]))
            o["C_free"], o["k_free"] = C.as_dict(), k2.as_dict()
        except (ValueError, RuntimeError) as exc:
            o["C_k_free_error"] = str(exc)
        press = [r for r in g if r.has(PRESSURE_COLUMNS)]
        if press:
            td = fits.fit_tan_delta(press)
            o["tan_delta_all_runs"] = td.as_dict()
        en = [r for r in g if r.has(ENERGY_COLUMNS)]
        if en:
            wins = [tuple(per_run[r.name]["plateau_window_discharged_fraction"]) for r in en]
            window = (max(w[0] for w in wins), min(w[1] for w in wins))
            mu, al = fits.fit_dissipation(en, window=window)
            o["dissipation_fit_all_runs"] = {"mu_I": mu.as_dict(), "alpha": al.as_dict()}
        out["orifice_series"] = o
        out["_orifice_table"] = tab
    fseries = friction_series(flowing)
    if fseries:
        g = max(fseries, key=len)
        res = {}
        for rule in theory.LOW_FRICTION_RULES:
            per = {}
            rms = []
            for r in sorted(g, key=lambda r: r.params["friction_grain"]):
                try:
                    est, e = fits.fit_mu_I(r, rule)
                except ValueError:
                    continue
                per[r.name] = {"mu": r.params["friction_grain"], "mu_I": est.value, "mu_I_stderr": _f(est.stderr),
                               "rms_relative_residual": e}
                rms.append(e)
            res[rule] = {"per_run": per, "mean_rms_relative_residual": float(np.mean(rms)) if rms else None}
        ranked = [k for k in res if res[k]["mean_rms_relative_residual"] is not None]
        best = min(ranked, key=lambda k: res[k]["mean_rms_relative_residual"]) if ranked else None
        out["friction_series"] = {"runs": [r.name for r in g], "rules": res, "best_rule": best}
    return out


def build_summary(runs) -> dict:
    per_run = {}
    for r in runs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            per_run[r.name] = run_summary(r)
    across = across_runs(runs, per_run)
    tab = across.pop("_orifice_table", None)
    return {"paper": PAPER, "runs": per_run, "across_runs": across}, tab


def markdown(summary: dict, skipped) -> str:
    lines = ["# silo-dem analysis report", "",
             "Generated by `make analyse` from the complete runs in `results/runs`. Paper values from Darias, "
             "Madrid & Pugnaloni (Ds = 30 mm, z0 = 10 Ds, LIGGGHTS).", ""]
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
              "W_d/Q ÷ (wd): measured dissipated power per flow rate over the paper's model with μ(I) = 0.2, α = 2.5 "
              "(Walters pressures, tanδ = 0.204). Q_ODE/Q: the ODE (diff) closed by Walters or by the pressures "
              "this run measured, over the DEM's Q, in the same window. Energy residual: (Approach 1 − Approach 2)/"
              "Approach 2 where Approach 1 was tracked.", "",
              "Paper: ρo/ρb = 0.55, tanδ = 0.204, Q(Do = 6 mm) = 3.12 g/s, Q/Q_Bev ≈ 1 on the plateau, W_d/Q follows (wd) "
              "with μ(I) = 0.2 and α = 2.5.", ""]
    a = summary["across_runs"]
    if "orifice_series" in a:
        o = a["orifice_series"]
        k = o["k_with_C_fixed"]
        lines += ["## Orifice series", "", f"- k with C = π√2/8 fixed: **{k['value']:.3f} ± {k['stderr']:.3f}** "
                  f"(paper 1.72 ± 0.02), from {len(o['runs'])} flowing runs (clogged runs excluded)"]
        if "C_free" in o:
            lines.append(f"- C and k free: C = {o['C_free']['value']:.3f} ± {o['C_free']['stderr']:.3f}, "
                         f"k = {o['k_free']['value']:.2f} ± {o['k_free']['stderr']:.2f}")
        if "tan_delta_all_runs" in o:
            t = o["tan_delta_all_runs"]
            lines.append(f"- tanδ from ⟨σrr⟩ and σzz: {t['value']:.3f} ± {t['stderr']:.3f} (paper 0.204)"
                         + (" — at the fit's bound: Walters does not describe these pressures" if "AT THE BOUND" in t["note"] else ""))
        if "dissipation_fit_all_runs" in o:
            d = o["dissipation_fit_all_runs"]
            loose = any(not (x["stderr"] is not None and x["stderr"] < abs(x["value"])) for x in (d["mu_I"], d["alpha"]))
            lines.append(f"- dissipation fit: μ(I) = {d['mu_I']['value']:.3f} ± {d['mu_I']['stderr']:.3f}, "
                         f"α = {d['alpha']['value']:.2f} ± {d['alpha']['stderr']:.2f} (paper 0.2, 2.5)"
                         + (" — unconstrained by these runs (error larger than the value)" if loose else ""))
        lines.append("")
    if "friction_series" in a:
        f = a["friction_series"]
        lines += ["## Friction series", "", f"Best low-friction rule (smallest mean rms residual of Q(M)): "
                  f"**{f['best_rule']}**", "", "| rule | " + " | ".join(
                      f"μ = {v['mu']:g}" for v in next(iter(f['rules'].values()))['per_run'].values()) + " | mean rms |",
                  "|---|" + "---|" * (len(next(iter(f['rules'].values()))['per_run']) + 1)]
        for rule, v in f["rules"].items():
            cells = " | ".join(f"{x['mu_I']:.3f}" for x in v["per_run"].values())
            lines.append(f"| {rule} | {cells} | {v['mean_rms_relative_residual']:.3f} |")
        lines.append("")
    if skipped:
        lines += ["## Skipped runs", ""] + [f"- `{p}`: {why}" for p, why in skipped] + [""]
    return "\n".join(lines)
