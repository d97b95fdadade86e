"""The report's sections about single runs: the base stress, the pressure ratio and the ODE along a real
discharge (markdown lines from ``build_summary``'s per-run summaries)."""
from __future__ import annotations

from analysis.measures import fits
from analysis.model import theory
from analysis.studies import common

PAPER = theory.PAPER


def td_cell(r: dict, key: str) -> str:
    t = (r.get("tan_delta_fits") or {}).get(key) or {}
    if "value" not in t:
        return "–"
    return fits.bound_text(t) or f"{t['value']:.3f}"


def ode_along_lines(summary: dict) -> list:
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
                         f"{x['ode_walters_over_Q_inf']:.3f} | {common.cell(x, 'ode_measured_over_ref', '{:.3f}')} | "
                         f"{x['ode_walters_over_dem']:.3f} | {common.cell(x, 'ode_measured_over_dem', '{:.3f}')} |")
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


def base_stress_lines(summary: dict) -> list:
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
        lines.append(f"| {name} | {common.cell({}, b['base_force_per_silo_area_Pa']['mean_ratio'], '{:.3f}')} | "
                     f"{common.cell({}, b['bottom_sigma_zz_grains_Pa']['mean_ratio'], '{:.3f}')} | "
                     f"{common.cell({}, b['wall_sigma_rr_mean_Pa']['mean_ratio'], '{:.3f}')} | "
                     f"{b['base_force_per_silo_area_Pa']['samples']} |")
    return lines + [""]


def pressure_ratio_lines(summary: dict) -> list:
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
        lines.append(f"| {name} | {common.cell(k, 'K_mean', '{:.3f}')} | {common.cell(k, 'K_walters', '{:.3f}')} | "
                     f"{common.cell(k, 'K_mean_over_walters', '{:.3f}')} | {nb or '–'} | {td_cell(r, 'joint')} | "
                     f"{td_cell(r, 'wall')} | {td_cell(r, 'base')} |")
    bound = [f"`{n}` ({', '.join(common.TAN_DELTA_LABELS[k] for k, v in r['tan_delta_fits'].items() if v.get('at_bound'))})"
             for n, r in rows if any(v.get("at_bound") for v in r["tan_delta_fits"].values())]
    lines += ["", "At the fit's bound: " + ("; ".join(bound) if bound else "none.")]
    return lines + [""]
