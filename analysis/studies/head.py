"""The head study: steady flow at constant head, Q against the head, validated by a free discharge.

Its fit ``q_of_head``: each head's Q against the tallest head's beside the ODE's, W_d/Q against (wd)
and the pressures against Walters at that head; the validation against a free discharge of the same
silo while its column passes each head (``steady.free_flow_at_heads`` over ``HEADS_OVER_DS``, which
``analysis.report.per_run.run_summary`` measures on every free discharge).  Figure fig_q_of_head.
"""
from __future__ import annotations

import math

import numpy as np

from analysis.measures import steady
from analysis.model import theory
from analysis.studies import common

PAPER = theory.PAPER


#: heads at which a free discharge's Q is measured for the validation of steady Q(H) [Ds]: a grid
#: of HEAD_GRID_DS steps (a steady head is matched with the nearest), each over the samples whose
#: column height is within HEAD_HALF_WIDTH_DS of it: +- 0.25 Ds holds about 0.5 Ds of grains (on
#: Ds = 15 mm, Do = 6 mm about 1400 exits, 0.6 s)
HEAD_GRID_DS = 0.125


HEADS_OVER_DS = tuple(HEAD_GRID_DS * i for i in range(4, 81))


HEAD_HALF_WIDTH_DS = 0.25


#: a free discharge validates steady Q(H) when it started at least this many Ds above the base
VALIDATION_MIN_COLUMN_DS = 3.9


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
        row["drifting"] = common.drifting(st)
        rows.append(row)
    rows.sort(key=lambda row: row["head_m"])
    if rows:
        top = rows[-1]
        for row in rows:
            # normalised as the DEM's; where the ODE has the flow stopped at the tallest head (a = 1 - mu(I)/tan phi
            # < 0 on a smooth wall: Q(M) falls to 0 above some mass) there is nothing to normalise by
            row["ode_Q_over_Q_ode_tallest"] = row["ode_Q"] / top["ode_Q"] if top["ode_Q"] > 0 else None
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
        if not s.get("flow_at_heads") or not common.same_silo(s, ref) or s.get("series_refusal"):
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


def _nan(x):
    return float("nan") if x is None else x


def _ode_ratio(r) -> str:
    x = r["ode_Q_over_Q_ode_tallest"]
    return "– (the ODE's flow stops at the tallest head)" if x is None else common.num(x)


def _render_q_of_head(o):
    lines = ["| run | grains | H / Ds | steady s | Q [g/s] | Q / Q(tallest) | ODE: Q / Q(tallest) | ODE: Q / Q_inf | "
             "Q/Q_Bev | ρo/ρb | ρo/ρb (grain mean v_o) | W_d/Q ÷ (wd) | W_d/Q ÷ (wd, measured σ) | ⟨σrr⟩ ÷ Walters | "
             "base F/As ÷ Walters |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in o.get("q_of_head", []):
        wdm = r.get("wd_over_model_measured_pressures")
        lines.append(f"| {r['run']} | {r.get('grains')} | {r['head_over_Ds']:.2f} | {r['steady_duration_s']:.2f} | "
                     f"{1e3 * r['Q_kg_per_s']:.3f} ± {1e3 * r['Q_stderr_kg_per_s']:.3f} | "
                     f"{common.pm(r, 'Q_over_Q_tallest')} | {_ode_ratio(r)} | {r['ode_Q_over_Q_inf']:.3f} | "
                     f"{r['Q_over_Q_beverloo']:.3f} | "
                     f"{common.pm(r, 'rho_ratio')} | {common.pm(r, 'rho_ratio_grain_mean')} | {common.pm(r, 'wd_over_model')} | {'–' if wdm is None else f'{wdm:.3f}'} | "
                     f"{common.pm(r, 'wall_sigma_rr_mean_Pa_over_walters')} | {common.pm(r, 'base_force_per_silo_area_Pa_over_walters')} |")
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


def _fig_q_of_head(group, result, summary, runs=()):
    """The head study: (a) Q / Q(tallest head) beside the ODE's (and its Q / Q_inf); (b) Q against the head, steady
    and, where there is one, a free discharge of the same silo while its column passes each head;
    (c) W_d/Q against (wd) at each head; (d) the wall's sigma_rr(z) at each head against Walters.
    """
    rows = result.get("q_of_head") or []
    if not rows:
        return None
    plt = common.pyplot()
    fig, ax = plt.subplots(2, 2, figsize=(10, 7.5))
    ds = group[0].params.silo_diameter
    _panel_relative_q(ax[0, 0], rows, (summary.get("across_runs") or {}).get("head_series_other") or [])
    _panel_q_of_head(ax[0, 1], rows, result, summary, ds)
    _panel_dissipation(ax[1, 0], rows)
    _panel_wall_profiles(ax[1, 1], rows, summary)
    fig.suptitle(f"Steady flow at constant head, Ds = {1e3 * ds:g} mm, Do = {1e3 * group[0].params.orifice_diameter:g} mm")
    fig.tight_layout()
    return fig


def _panel_relative_q(a, rows, others=()) -> None:
    """(a) Q / Q(tallest head), the DEM's beside the ODE's, and the ODE's Q / Q_inf; each other series of the study
    with two heads or more (another silo) beside them, its DEM and its ODE in one colour."""
    h = np.array([r["head_over_Ds"] for r in rows])
    a.errorbar(h, [r["Q_over_Q_tallest"] for r in rows], yerr=[r["Q_over_Q_tallest_stderr"] for r in rows],
               fmt="o", capsize=3, label="DEM, steady flow: Q / Q(tallest head)")
    a.plot(h, [_nan(r["ode_Q_over_Q_ode_tallest"]) for r in rows], "s--", label="ODE (Walters): Q / Q(tallest head)")
    a.plot(h, [r["ode_Q_over_Q_inf"] for r in rows], "x:", color="C1", label="ODE (Walters): Q / Q_inf")
    for k, o in enumerate(x for x in others if len(x.get("q_of_head") or []) >= 2):
        orow, colour = o["q_of_head"], f"C{4 + k}"
        oh = [r["head_over_Ds"] for r in orow]
        mu = (o.get("mu_I_of_heads") or {}).get("mu")
        ds = f"Ds = {1e3 * o['silo_diameter_m']:g} mm" + ("" if mu is None else f", μ = {mu:g}")
        a.errorbar(oh, [r["Q_over_Q_tallest"] for r in orow], yerr=[r["Q_over_Q_tallest_stderr"] for r in orow],
                   fmt="D", mfc="none", color=colour, capsize=3, label=f"DEM, {ds}")
        a.plot(oh, [_nan(r["ode_Q_over_Q_ode_tallest"]) for r in orow], "--", color=colour, label=f"ODE (Walters), {ds}")
    a.set_xlabel("head H / Ds")
    a.set_ylabel("relative flow rate")
    a.set_title("(a) Q against the head, relative")
    a.legend(fontsize=8)


def _panel_q_of_head(a, rows, result, summary, ds: float) -> None:
    """(b) Q against the head: the steady rows, the ODE's at the paper's mu(I) and at the mu(I) fitted over the heads
    (rule fixed, ``mu_of_heads``), and each free discharge of the validation passing those heads."""
    h = np.array([r["head_over_Ds"] for r in rows])
    a.errorbar(h, [1e3 * r["Q_kg_per_s"] for r in rows], yerr=[1e3 * r["Q_stderr_kg_per_s"] for r in rows],
               fmt="o", capsize=3, label="steady flow at head H")
    a.plot(h, [1e3 * r["ode_Q"] for r in rows], "s--", color="C2", label=f"ODE (Walters), μ(I) = {PAPER.mu_I:g}")
    fixed = ((result.get("mu_I_of_heads") or {}).get("rules") or {}).get("fixed") or {}
    if fixed.get("ode_Q_at_fit_kg_per_s") and fixed["over_heads"].get("is_fit", True):
        mh = result["mu_I_of_heads"]["heads_over_Ds"]
        a.plot(mh, [1e3 * q for q in fixed["ode_Q_at_fit_kg_per_s"]], "d:", color="C3",
               label=f"ODE (Walters), μ(I) = {fixed['over_heads']['value']:.3f} fitted over the heads")
    free_runs = sorted({v["free_run"] for v in result.get("validation") or []})
    for name in free_runs:
        f = summary["runs"][name]["flow_at_heads"]
        fh = np.array([x["head_m"] for x in f]) / ds
        fq, fe = np.array([x["Q_kg_per_s"] for x in f]) * 1e3, np.array([x["Q_stderr_kg_per_s"] for x in f]) * 1e3
        z0 = summary["runs"][name].get("fill_height_m")
        a.plot(fh, fq, "-", color="C1", label="free discharge" + (f" from {z0 / ds:.2g} Ds" if z0 else "")
               + ", its column passing H")
        a.fill_between(fh, fq - fe, fq + fe, color="C1", alpha=0.25)
    a.set_xlabel("head H / Ds (column height M / (ρb As))")
    a.set_ylabel("Q [g/s]")
    a.set_title("(b) Q against the head")
    lo, hi = a.get_ylim()
    a.set_ylim(lo - 0.5 * (hi - lo), hi)            # room for the legend below the points
    a.legend(fontsize=6.5, loc="lower center")


def _panel_dissipation(a, rows) -> None:
    """(c) W_d/Q at each head against (wd) with Walters' and with the measured pressures."""
    wd = [r for r in rows if "wd_J_per_kg" in r]
    if wd:
        hw = [r["head_over_Ds"] for r in wd]
        a.errorbar(hw, [r["wd_J_per_kg"] for r in wd], yerr=[r["wd_stderr_J_per_kg"] for r in wd], fmt="o",
                   capsize=3, label="DEM: W_d / Q (grains above the orifice plane)")
        a.plot(hw, [r["wd_model_J_per_kg"] for r in wd], "s--", label="(wd), Walters, μ(I) = 0.2, α = 2.5")
        mp = [r for r in wd if r.get("wd_over_model_measured_pressures")]
        if mp:
            a.plot([r["head_over_Ds"] for r in mp], [r["wd_J_per_kg"] / r["wd_over_model_measured_pressures"] for r in mp],
                   "^:", label="(wd), measured pressures")
        a.legend(fontsize=8)
    a.set_xlabel("head H / Ds")
    a.set_ylabel("W_d / Q [J/kg]")
    a.set_title("(c) dissipation per mass discharged")


def _panel_wall_profiles(a, rows, summary) -> None:
    """(d) the wall's sigma_rr(z) band by band at each head against Walters' profile."""
    for i, r in enumerate(rows):
        prof = (summary["runs"][r["run"]].get("steady") or {}).get("wall_profile")
        if not prof:
            continue
        z = 1e3 * np.array(prof["band_z_mid_m"])
        a.errorbar(prof["wall_sigma_rr_Pa"], z, xerr=prof["wall_sigma_rr_stderr_Pa"], fmt="o", ms=3, capsize=2,
                   color=f"C{i}", label=f"H = {r['head_over_Ds']:.2f} Ds")
        a.plot(prof["walters_sigma_rr_Pa"], z, "--", color=f"C{i}")
    a.set_xlabel("wall σrr [Pa]  (points: DEM per band; dashed: Walters)")
    a.set_ylabel("z [mm]")
    a.set_title("(d) wall pressure at each head")
    if a.get_legend_handles_labels()[0]:
        a.legend(fontsize=8)
    else:
        a.text(0.5, 0.5, "no wall pressures logged", ha="center", va="center", transform=a.transAxes)
