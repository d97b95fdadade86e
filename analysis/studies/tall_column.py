"""The energy budget of a tall column put together from steady rows: the paper's Fig. 3 at any z0.

A steady row at head H gives the energy terms per kilogram that leaves (the paper's system, the grains
above the orifice plane): w_g = dW_g/dM (gravity's work: the fed grains fall from the surface),
w_out = dW_out/dM (kinetic energy carried across the plane) and w_d = dW_d/dM, over its steady window.
A free discharge that passes head z slowly enough is, at each moment, such a steady flow (the head
study's validation of Q(H)), so its whole budget from z0 down to z1 is

    W_x = rho_b As * integral_{z1}^{z0} w_x(z) dz,      x = g, out, d,

with w_x(z) the straight line through the rows' (H, w_x) (least squares; w_g is close to g z, w_out
close to a constant).  ``fit`` gives the lines, the fractions W_out/W_g and W_d/W_g for z0 = 1 to
``Z0_MAX_DS`` Ds (to the empty silo, z1 = 0, the lines extended below the lowest row) and, for each
free discharge of the same silo, the same fractions over its own window (z0 to the column it stopped
at) beside what it measured.  Registered in the head study (``analysis.studies``); figure
``fig3_energy_budget_tall``.
"""
from __future__ import annotations

import numpy as np

from analysis.studies import common

Z0_MAX_DS = 10.0
#: timeseries column of each term (cumulative, the paper's system)
TERMS = {"g": "gravity_work_cum_J", "out": "kinetic_out_cum_J", "d": "dissipated_cum_J"}


def per_kilogram(run, steady_from_s: float) -> dict:
    """w_g, w_out, w_d [J/kg] of a steady row over its steady window: each cumulative term's rise over the
    discharged mass's rise (the first and last samples of the window)."""
    ts = run.timeseries
    win = ts[ts["time_s"] >= steady_from_s - 1e-12]
    dm = float(win["discharged_mass_kg"].iloc[-1] - win["discharged_mass_kg"].iloc[0])
    if dm <= 0:
        raise ValueError(f"{run.name}: nothing left over the steady window")
    return {x: float(win[col].iloc[-1] - win[col].iloc[0]) / dm for x, col in TERMS.items()}


def _line(h, w) -> tuple:
    """(intercept, slope) of the least-squares line w = a + b h (b = 0 from a single row)."""
    if len(h) < 2:
        return float(np.mean(w)), 0.0
    b, a = np.polyfit(h, w, 1)
    return float(a), float(b)


def budget(lines: dict, z0: float, z1: float = 0.0) -> dict:
    """W_out/W_g and W_d/W_g of a discharge from z0 to z1 with per-kilogram terms w_x = a + b z (the
    common factor rho_b As cancels)."""
    def integral(x):
        a, b = lines[x]
        return a * (z0 - z1) + 0.5 * b * (z0 ** 2 - z1 ** 2)
    wg = integral("g")
    return {"W_out_over_W_g": integral("out") / wg, "W_d_over_W_g": integral("d") / wg}


def _free_discharges(rows_silo: dict, per_run: dict) -> list:
    """(name, summary) of the free discharges of the rows' silo (``common.same_silo``) that have a budget."""
    return [(name, s) for name, s in per_run.items() if "steady" not in s
            and "kinetic_out_fraction_of_gravity_work" in s and common.same_silo(s, rows_silo)]


def fit(group, per_run) -> dict:
    rows = []
    for r in sorted(group, key=lambda r: r.params.fill_height):
        st = per_run[r.name].get("steady") or {}
        if not st or not r.has(tuple(TERMS.values())):
            continue
        w = per_kilogram(r, st["steady_from_s"])
        rows.append({"run": r.name, "head_m": st["head_m"], **{f"w_{x}": v for x, v in w.items()}})
    if len(rows) < 2:
        return {}
    h = np.array([row["head_m"] for row in rows])
    lines = {x: _line(h, np.array([row[f"w_{x}"] for row in rows])) for x in TERMS}
    ds = group[0].params.silo_diameter
    curve = [dict(z0_over_Ds=float(z), **budget(lines, z * ds)) for z in np.arange(1.0, Z0_MAX_DS + 0.01, 0.5)]
    checks = []
    for name, s in _free_discharges(per_run[group[0].name], per_run):
        z0 = float(s["fill_height_m"])
        z1 = z0 * (1.0 - float(s.get("discharged_fraction_final", 1.0)))
        pred = budget(lines, z0, z1)
        checks.append({"run": name, "z0_over_Ds": z0 / ds, "z1_over_Ds": z1 / ds,
                       "measured_W_out_over_W_g": s["kinetic_out_fraction_of_gravity_work"],
                       "measured_W_d_over_W_g": s["dissipated_fraction_of_gravity_work"], **{f"composed_{k}": v
                                                                                           for k, v in pred.items()}})
    return {"tall_column": {"rows": rows, "lines": {x: list(v) for x, v in lines.items()}, "curve": curve,
                            "free_discharges": sorted(checks, key=lambda c: c["z0_over_Ds"]), "Ds_m": ds}}


def render(o) -> list:
    t = o.get("tall_column")
    if not t:
        return []
    def line(x, digits):
        a, b = t["lines"][x]
        return f"{a:.4f} {'+' if b >= 0 else '−'} {abs(b):.{digits}f} z"
    lines = ["", "The energy budget of a tall column from these rows (the paper's Fig. 3 at any z0): per kilogram that "
             f"leaves, w_g = {line('g', 3)}, w_out = {line('out', 4)}, w_d = {line('d', 3)} "
             "[J/kg, z in m] (least squares over the rows' steady windows); a free discharge from z0 to z1 then has "
             "W_x = ρb As ∫ w_x dz (quasi-steady). Figure `fig3_energy_budget_tall`.", "",
             "| z0 / Ds | W_out / W_g | W_d / W_g |", "|---|---|---|"]
    for c in t["curve"]:
        if c["z0_over_Ds"] in (1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0):
            lines.append(f"| {c['z0_over_Ds']:g} | {c['W_out_over_W_g']:.3f} | {c['W_d_over_W_g']:.3f} |")
    if t["free_discharges"]:
        lines += ["", "Composed against the free discharges of the same silo, over each one's own window (z0 to the "
                  "column it stopped at):", "",
                  "| run | z0 / Ds → z1 / Ds | W_out / W_g measured | composed | W_d / W_g measured | composed |",
                  "|---|---|---|---|---|---|"]
        for c in t["free_discharges"]:
            lines.append(f"| {c['run']} | {c['z0_over_Ds']:.2f} → {c['z1_over_Ds']:.2f} | "
                         f"{c['measured_W_out_over_W_g']:.3f} | {c['composed_W_out_over_W_g']:.3f} | "
                         f"{c['measured_W_d_over_W_g']:.3f} | {c['composed_W_d_over_W_g']:.3f} |")
    return lines


def figure(group, result, summary, runs=()):
    """fig3_energy_budget_tall: (a) the rows' w_g, w_out, w_d against H with their lines; (b) W_out/W_g and
    W_d/W_g of a discharge from z0 to empty against z0/Ds, and the free discharges measured and composed."""
    t = result.get("tall_column")
    if not t:
        return None
    plt = common.pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.5, 4.4))
    ds = t["Ds_m"]
    h = np.array([row["head_m"] for row in t["rows"]])
    hh = np.linspace(0.0, max(h.max(), 0.01) * 1.1, 50)
    for k, (x, label) in enumerate((("g", "w_g (gravity)"), ("out", "w_out (kinetic, out)"), ("d", "w_d (dissipated)"))):
        a, b = t["lines"][x]
        ax.plot(h / ds, [row[f"w_{x}"] for row in t["rows"]], "os^"[k], color=f"C{k}", label=label)
        ax.plot(hh / ds, a + b * hh, "-", color=f"C{k}", lw=1)
    ax.set_xlabel("head H / Ds (steady rows)")
    ax.set_ylabel("energy per kilogram that leaves [J/kg]")
    ax.set_title("(a) the budget per kilogram against the head", fontsize=9)
    ax.legend(fontsize=7)
    z = [c["z0_over_Ds"] for c in t["curve"]]
    bx.plot(z, [c["W_d_over_W_g"] for c in t["curve"]], "-", color="C2", label="W_d / W_g, composed (z0 → empty)")
    bx.plot(z, [c["W_out_over_W_g"] for c in t["curve"]], "-", color="C1", label="W_out / W_g, composed (z0 → empty)")
    for c in t["free_discharges"]:
        for key, col in (("W_d_over_W_g", "C2"), ("W_out_over_W_g", "C1")):
            bx.plot([c["z0_over_Ds"]], [c[f"measured_{key}"]], "o", color=col, ms=7)
            bx.plot([c["z0_over_Ds"]], [c[f"composed_{key}"]], "x", color="k", ms=7)
    bx.plot([], [], "o", color="gray", label="free discharge, measured (to where it stopped)")
    bx.plot([], [], "x", color="k", label="composed over the same window")
    bx.set_xlabel("z0 / Ds")
    bx.set_ylabel("fraction of gravity's work")
    bx.set_ylim(0, 1.05)
    bx.set_title("(b) a tall column's budget (the paper's Fig. 3: W_out ≪ W_g)", fontsize=9)
    bx.legend(fontsize=7, loc="center right")
    fig.suptitle(f"Energy budget of a tall column from steady rows, Ds = {ds * 1e3:g} mm", fontsize=10)
    fig.tight_layout()
    return fig
