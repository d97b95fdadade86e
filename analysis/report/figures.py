"""Figures: each function takes data and returns a matplotlib Figure (only the CLI writes files).

Numbering follows the paper: Fig. 3 energy budget, 4 pressures, 5 dissipation, 7 Q(M) and M(t);
plus the local pressure ratio K(z), the ODE along a real discharge, a slice of grains, the orifice
profile of one run and a prediction without DEM.  The studies' own figures (6 Beverloo, 8 friction,
the head study's, the orifice profiles of a series) are in their modules of ``analysis.studies``.  Every label says which measured quantity
is drawn (see ``analysis.measures.pressure`` for which pressure is compared with which).
"""
from __future__ import annotations

import textwrap
import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
import numpy as np  # noqa: E402

from analysis.measures import fits, ode_discharge, pressure  # noqa: E402
from analysis.model import theory  # noqa: E402
from analysis.model.predict import title  # noqa: E402
from analysis.measures.energy import DEFAULT_WINDOW_S, powers, smoothed  # noqa: E402
from analysis.runs.io import Run  # noqa: E402
from analysis.studies.common import run_label  # noqa: E402


def _own_fits(fits_by_run, what: str) -> dict:
    """{run name: fit dict} of a figure's per-run fits; a single value for every run is refused."""
    if fits_by_run is None:
        return {}
    if not isinstance(fits_by_run, dict):
        raise TypeError(f"{what}: give each run's own fit, {{run name: fit dict}}, not one value for every run")
    return fits_by_run


def _is_fit(fit) -> bool:
    """A fit dict to draw as a fit: it says ``is_fit`` True (``fits.bound_side``: not at a bound)."""
    return isinstance(fit, dict) and fit.get("is_fit") is True


def fig_energy_budget(run: Run, window_s: float = DEFAULT_WINDOW_S):
    """Fig. 3: powers of the work-energy balance of the grains above the orifice plane against time."""
    pw = powers(run, window_s)
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    series = [("gravity_power_W", r"$\dot W_g$ (gravity on the system)"),
              ("dissipated_power_W", r"$\dot W_d$ (Approach 2)"),
              ("outflow_power_W", r"$\dot W_{out}$ (kinetic energy across $z = 0$)"),
              ("elastic_power_W", r"$|\dot W_{el}|$"), ("kinetic_power_W", r"$|\dot K_{in}|$")]
    for col, lab in series:
        y = pw[col].abs() if col in ("elastic_power_W", "kinetic_power_W") else pw[col]
        ax.semilogy(pw["time_s"], np.clip(y, 1e-12, None), label=lab)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("power [W]")
    ax.set_title(f"Energy budget of the grains above the orifice plane z = 0\n({run_label(run)}; smoothing "
                 f"{window_s * 1e3:g} ms)", fontsize=9)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    return fig


def fig_pressures(runs, tan_delta_fits: dict | None = None, series_fit: dict | None = None):
    """Fig. 4: <sigma_rr> and the two bottom sigma_zz against M, with Walters lines.

    ``tan_delta_fits``: {run name: that run's own joint tan(delta) fit} (``fits.fit_tan_delta(...).as_dict()``):
    each run gets a solid Walters line at its own fit, in its colour, labelled with it, only where the fit
    says ``is_fit``; a run whose tan(delta) sits at a bound gets none, its legend entry says so.
    ``series_fit``: the series' fit over all runs together, stated in the title (drawn over no run).
    Right panel: dots, base force / As against eq-szzo (lines); crosses, the grains' mean
    sigma_zz over the bottom Rs against Walters averaged over that layer (dotted, paper's tan delta).
    The two panels share each run's colour: ``_pressure_points`` then ``_pressure_walters_lines`` draw one run
    on both.
    """
    own = _own_fits(tan_delta_fits, "fig_pressures")
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    drawn = 0
    for n, run in enumerate(runs):
        c = colors[n % len(colors)]
        fit = own.get(run.name)
        td_fit = float(fit["value"]) if _is_fit(fit) else None
        nofit = fits.bound_text(fit) if isinstance(fit, dict) and "value" in fit else None
        _pressure_points(axes, run, n, c, nofit)
        drawn += _pressure_walters_lines(axes, run, n, c, td_fit)
    axes[0].set_ylabel(r"$\langle\sigma_{rr}\rangle$ (wall) [Pa]")
    axes[1].set_ylabel(r"$\sigma_{zz}$ at the bottom [Pa]")
    axes[1].set_title("dots: base force / As vs eq-szzo (lines); x: grains' σzz 0–Rs vs Walters' layer mean (dotted)",
                      fontsize=7)
    for ax in axes:
        ax.set_xlabel("mass in the silo M [g]")
    note = f"Walters: dashed tanδ = {theory.PAPER.tan_delta:g} (paper)"
    if drawn:
        note += ", solid: each run's own tanδ fit to ⟨σrr⟩ and base force/As"
    if isinstance(series_fit, dict) and "value" in series_fit:
        note += ("\nseries fit over all runs: tanδ = "
                 + (f"{series_fit['value']:.3f}" if _is_fit(series_fit) else fits.bound_text(series_fit) or "no fit"))
    axes[0].set_title(note, fontsize=8)
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    return fig


def _pressure_points(axes, run: Run, n: int, c, nofit) -> None:
    """One run's measured <sigma_rr> (left), base force / As and the grains' bottom sigma_zz (right)."""
    m, srr, szz = fits.pressure_samples(run)
    axes[0].plot(m * 1e3, srr, ".", ms=2, color=c, alpha=0.5,
                 label=run_label(run) + (f" (tanδ: {nofit})" if nofit else ""))
    axes[1].plot(m * 1e3, szz, ".", ms=2, color=c, alpha=0.5,
                 label="base force / As" if n == 0 else None)
    ts = run.timeseries
    frac = 1 - ts["mass_inside_kg"] / run.initial_mass
    sel = (frac > 0.02) & (frac < 0.98)
    axes[1].plot(ts.loc[sel, "mass_inside_kg"] * 1e3, ts.loc[sel, "bottom_sigma_zz_grains_Pa"], "x", ms=2,
                 color=c, alpha=0.3, label="grains' σzz, base to Rs" if n == 0 else None)


def _pressure_walters_lines(axes, run: Run, n: int, c, td_fit) -> int:
    """One run's Walters lines at the paper's tan(delta) (dashed) and at its own fit ``td_fit`` (solid), and
    Walters' mean sigma_zz over the bottom Rs (dotted); the number of solid lines drawn (0 or 1)."""
    silo = run.silo()
    drawn = 0
    mm = np.linspace(1e-6, run.initial_mass, 200)
    z = silo.column_height(mm)
    for td, ls in ((theory.PAPER.tan_delta, "--"), (td_fit, "-")):
        if td is None:
            continue
        tphi = theory.jenike_tan_phi(run.params.friction_wall, td)
        B = theory.walters_B(td, tphi)
        label = f"tanδ = {td:.3f} (fit to this run)" if ls == "-" else None
        axes[0].plot(mm * 1e3, theory.mean_sigma_rr(z, silo, B, tphi), ls, color=c, lw=1, label=label)
        axes[1].plot(mm * 1e3, theory.base_pressure(z, silo, B), ls, color=c, lw=1, label=label)
        drawn += ls == "-"
    B, _ = pressure.walters_closure(run)
    axes[1].plot(mm * 1e3, theory.layer_mean_sigma_zz(z, silo, B), ":", color=c, lw=1.2,
                 label=f"Walters mean over the bottom Rs (tanδ = {theory.PAPER.tan_delta:g})" if n == 0 else None)
    return drawn


def fig_pressure_ratio(run: Run, window=None, tan_delta: float = theory.PAPER.tan_delta):
    """K(z) = sigma_rr/sigma_zz per wall band (plateau window) against z/Ds, with Walters' B/tan(phi)."""
    window = fits.plateau_window(run) if window is None else window
    k = pressure.local_pressure_ratio(run, window)
    if k.empty:
        raise ValueError(f"{run.path}: no wall band wholly below the free surface in the window {tuple(window)}")
    ds = run.params.silo_diameter
    fig, ax = plt.subplots(figsize=(5.8, 4.2))
    ax.errorbar(k["z_mid_m"] / ds, k["K"], yerr=k["K_stderr"], fmt="o", ms=4,
                label="DEM: wall band σrr / grains' σzz in the band")
    kw = pressure.walters_K(run, tan_delta)
    ax.axhline(kw, color="k", ls="--", label=f"Walters B/tanφ = {kw:.3f} (tanδ = {tan_delta:g}, Jenike)")
    ax.set_xlabel(r"height of the band's middle $z/D_s$")
    ax.set_ylabel(r"$K = \sigma_{rr}/\sigma_{zz}$")
    ax.set_ylim(bottom=0)
    ax.set_title(f"Local pressure ratio over discharged fraction {window[0]:.2f}–{window[1]:.2f}\n({run_label(run)})",
                 fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def fig_dissipation(runs, dissipation_fits: dict | None = None, series_fit: dict | None = None,
                    params: theory.ModelParams = theory.ModelParams()):
    """Fig. 5: W_d/Q against M with [wd] (the paper's mu(I) and alpha by default) and its two terms.

    ``dissipation_fits``: {run name: that run's own fit of mu(I) and alpha} (the run summary's
    ``dissipation_fit``): a dotted [wd] line at it, in the run's colour and labelled, only where it says
    ``is_fit`` (neither parameter at its bound); none for a run without one.  ``series_fit``: the series'
    fit over all runs together (``dissipation_fit_all_runs``), stated in the title (drawn over no run)."""
    own = _own_fits(dissipation_fits, "fig_dissipation")
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    drawn = 0
    for n, run in enumerate(runs):
        c = colors[n % len(colors)]
        m, wq = fits.dissipation_samples(run, window=(0.02, 0.98))
        fit = own.get(run.name)
        nofit = "no fit (μ(I) or α at a bound)" if isinstance(fit, dict) and fit.get("is_fit") is False else None
        ax.plot(m * 1e3, wq, ".", ms=3, color=c, alpha=0.6, label=run_label(run) + (f" ({nofit})" if nofit else ""))
        silo = run.silo()
        mm = np.linspace(1e-6, run.initial_mass, 200)
        p = params.replace(mu_wall=run.params.friction_wall)
        tot, t1, t2 = theory.dissipated_power_per_flow(mm, silo, p, terms=True)
        ax.plot(mm * 1e3, tot, "-", color=c, lw=1.2)
        ax.plot(mm * 1e3, t1, "--", color=c, lw=0.8)
        ax.plot(mm * 1e3, t2, "-.", color=c, lw=0.8)
        if _is_fit(fit):
            pf = p.replace(mu_I=float(fit["mu_I"]), alpha=float(fit["alpha"]))
            ax.plot(mm * 1e3, theory.dissipated_power_per_flow(mm, silo, pf), ":", color=c, lw=1.2,
                    label=f"fit to this run: μ(I) = {fit['mu_I']:.3f}, α = {fit['alpha']:.2f}")
            drawn += 1
    ax.set_xlabel("mass in the silo M [g]")
    ax.set_ylabel(r"$\dot W_d / Q$ [J/kg]")
    t = f"[wd] μ(I) = {params.mu_I:g}, α = {params.alpha:g}: solid total, dashed wall, dash-dot converging"
    if drawn:
        t += "\ndotted: each run's own fit of μ(I) and α"
    if isinstance(series_fit, dict) and "mu_I" in series_fit:
        t += ("\nseries fit over all runs: " + (f"μ(I) = {series_fit['mu_I']['value']:.3f}, α = "
                                               f"{series_fit['alpha']['value']:.2f}" if series_fit.get("is_fit") is True
                                               else "no fit (μ(I) or α at a bound)"))
    ax.set_title(t, fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def fig_flow_rate(runs, params: theory.ModelParams = theory.ModelParams(), window_s: float = DEFAULT_WINDOW_S):
    """Fig. 7: Q(M)/Q_Beverloo with the ODE (Walters and measured pressures), and M(t)."""
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.2))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, run in enumerate(runs):
        c = colors[n % len(colors)]
        silo = run.silo()
        p = params.replace(mu_wall=run.params.friction_wall)
        qb = theory.beverloo(silo, k=p.k)
        m, q = fits.measured_flow_rate(run, window_s)
        axes[0].plot(m * 1e3, q / qb, ".", ms=2, color=c, alpha=0.5, label=run_label(run))
        mm = np.linspace(1e-7, run.initial_mass, 300)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            axes[0].plot(mm * 1e3, theory.flow_rate(mm, silo, p, warn=False) / qb, "-", color=c, lw=1.2)
        if run.has(("wall_sigma_rr_mean_Pa", "bottom_sigma_zz_grains_Pa")):
            ts = run.timeseries      # sigma_zz^o: the grains' mean over the bottom Rs (the paper's definition)
            Fm = theory.bracket_measured(silo.column_height(ts["mass_inside_kg"]), ts["wall_sigma_rr_mean_Pa"],
                                         ts["bottom_sigma_zz_grains_Pa"], silo, p)
            qm = theory.flow_rate_from_bracket(Fm, silo, p)
            axes[0].plot(ts["mass_inside_kg"] * 1e3, smoothed(ts["time_s"], qm, window_s) / qb, "--", color=c, lw=1)
        ts = run.timeseries
        axes[1].plot(ts["time_s"], ts["mass_inside_kg"] * 1e3, "-", color=c, lw=2, alpha=0.5)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = theory.solve_discharge(run.initial_mass, silo, p)
        axes[1].plot(sol.t, sol.mass * 1e3, "--", color="k", lw=0.8)
    axes[0].set_xlabel("mass in the silo M [g]")
    axes[0].set_ylabel(r"$Q / Q_{Beverloo}$")
    axes[0].set_title("ODE (diff): solid Walters closure, dashed measured pressures\n"
                      "(wall ⟨σrr⟩, grains' σzz over the bottom Rs)", fontsize=8)
    axes[0].set_ylim(bottom=0)
    axes[0].legend(fontsize=7)
    t_dem = max(float(r.timeseries["time_s"].iloc[-1]) for r in runs)
    axes[1].set_xlim(0, 1.5 * t_dem)
    axes[1].set_xlabel("time t [s]")
    axes[1].set_ylabel("M [g]")
    axes[1].set_title("M(t): DEM (thick) and ODE (dashed)", fontsize=9)
    fig.tight_layout()
    return fig


def fig_ode_along_discharge(run: Run, along: dict):
    """The ODE along a real discharge (``ode_discharge.along_discharge``): (a) Q(H) relative to the reference head,
    DEM against [diff] with Walters and with the measured pressures, the drop level; (b) Q_ODE / Q_DEM at each
    head; (c) M(t), DEM and both ODEs from the run's initial mass."""
    rows = along["rows"]
    h = np.array([r["head_over_Ds"] for r in rows])
    has_m = "ode_measured_over_ref" in rows[0]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.3))
    a = ax[0]
    a.errorbar(h, [r["Q_over_Q_ref"] for r in rows], yerr=[r["Q_over_Q_ref_stderr"] for r in rows], fmt="o", ms=3,
               capsize=2, color="k", label="DEM (column passing H)")
    a.plot(h, [r["ode_walters_over_ref"] for r in rows], "-", color="C0", label="ODE, Walters closure")
    a.plot(h, [r["ode_walters_over_Q_inf"] for r in rows], ":", color="C0", label="ODE, Walters: Q / Q_inf")
    if has_m:
        a.plot(h, [r["ode_measured_over_ref"] for r in rows], "--", color="C3", label="ODE, measured pressures")
    a.axhline(1.0 - along["drop"], color="0.6", lw=0.8, ls=":")
    for key, c in (("dem", "k"), ("ode_walters", "C0"), ("ode_measured", "C3")):
        x = along["drop_head_over_Ds"].get(key)
        if x is not None:
            a.axvline(x, color=c, lw=0.8, ls=":")
    a.set_xlabel("head H / Ds (column height M / (ρb As))")
    lo, hi = along["reference_window_over_Ds"]
    a.axvspan(lo, hi, color="0.9", zorder=0)
    a.set_ylabel(f"Q / Q(reference window {lo:.2f}-{hi:.2f} Ds, shaded)")
    a.set_title(f"(a) shape of Q(H); dotted: {100 * along['drop']:g} % drop", fontsize=9)
    a.legend(fontsize=7)
    a = ax[1]
    a.plot(h, [r["ode_walters_over_dem"] for r in rows], "-", color="C0", label="Walters closure")
    if has_m:
        a.plot(h, [r["ode_measured_over_dem"] for r in rows], "--", color="C3", label="measured pressures")
    a.axhline(1.0, color="0.6", lw=0.8)
    a.set_xlabel("head H / Ds")
    a.set_ylabel("Q_ODE / Q_DEM")
    a.set_title("(b) absolute: ODE with the paper's constants over the DEM", fontsize=9)
    a.legend(fontsize=7)
    a = ax[2]
    ts = run.timeseries
    a.plot(ts["time_s"], ts["mass_inside_kg"] * 1e3, "-", color="k", lw=2, alpha=0.5, label="DEM")
    sols = ode_discharge.ode_solutions(run)          # both closures, solved once
    for key, style in (("ode_walters", ("-", "C0")), ("ode_measured", ("--", "C3"))):
        sol = sols.get(key) if key == "ode_walters" or has_m else None
        if sol is not None:
            a.plot(sol.t, sol.mass * 1e3, style[0], color=style[1], lw=1,
                   label="ODE, " + ("Walters" if key == "ode_walters" else "measured pressures"))
    a.axhline(along["final_mass_kg"] * 1e3, color="0.6", lw=0.8, ls=":")
    a.text(0.02, along["final_mass_kg"] * 1e3, " the run's last mass (below: the ODE alone)", fontsize=7, va="bottom",
           transform=a.get_yaxis_transform())
    a.set_xlim(0, 1.3 * float(ts["time_s"].iloc[-1]))
    a.set_xlabel("time t [s]")
    a.set_ylabel("M [g]")
    a.set_title("(c) M(t) from the run's M0", fontsize=9)
    a.legend(fontsize=7)
    fig.suptitle(f"The ODE along a real discharge: {run_label(run)}, column {along['initial_column_over_Ds']:.1f} Ds "
                 f"to {along['final_column_over_Ds']:.2f} Ds", fontsize=10)
    fig.tight_layout()
    return fig


def fig_slice(run: Run, half_width: float | None = None):
    """Grains in a vertical slice through the axis, coloured by speed, at the snapshot times."""
    snaps = {k: v for k, v in run.snapshots.items() if k.startswith("t")}
    if not snaps:
        raise ValueError(f"{run.path}: no snapshots (snapshots.npz missing or empty)")
    keys = sorted(snaps, key=lambda k: float(k[1:]))
    p = run.params
    r = p.grain_radius
    hw = half_width if half_width is not None else 1.5 * p.grain_diameter
    fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 5.0), squeeze=False, sharey=True)
    ztop = max(float(snaps[k][:, 2].max()) for k in keys) * 1e3 + 2
    vmax = max(float(np.max(np.linalg.norm(snaps[k][:, 3:6], axis=1), initial=0.0)) for k in keys) or 1.0
    for ax, k in zip(axes[0], keys):
        a = snaps[k]
        sel = np.abs(a[:, 1]) < hw
        speed = np.linalg.norm(a[sel, 3:6], axis=1)
        circles = [Circle((x * 1e3, z * 1e3), r * 1e3) for x, z in zip(a[sel, 0], a[sel, 2])]
        pc = PatchCollection(circles, cmap="inferno", norm=matplotlib.colors.Normalize(0, vmax))
        pc.set_array(speed)
        ax.add_collection(pc)
        rs, ro = p.silo_radius * 1e3, 0.5 * p.orifice_diameter * 1e3
        ax.plot([-rs, -rs, -ro], [ztop, 0, 0], "k-", lw=2)
        ax.plot([rs, rs, ro], [ztop, 0, 0], "k-", lw=2)
        ax.set_xlim(-rs - 1, rs + 1)
        ax.set_ylim(-p.removal_depth * 1e3 - 1, ztop)
        ax.set_aspect("equal")
        ax.set_title(f"t = {float(k[1:]):.2f} s, slice |y| < {hw * 1e3:g} mm", fontsize=8)
        ax.set_xlabel("x [mm]")
    axes[0][0].set_ylabel("z [mm]")
    fig.colorbar(pc, ax=axes[0].tolist(), label="speed [m/s]", shrink=0.8)
    return fig


def fig_orifice_profile(run: Run):
    """v_z(r) and packing fraction at the orifice plane (Appendix C)."""
    prof = run.orifice_profile
    if prof is None:
        raise ValueError(f"{run.path}: no orifice_profile.csv")
    r = 0.5 * (prof["r_low_m"] + prof["r_high_m"]) * 1e3
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(r, prof["velocity_z_down_m_per_s"], "o-", label=r"$v_o(r)$ [m/s]")
    ax.plot(r, prof["packing_fraction"], "s-", label="packing fraction")
    ax.axvline(0.5 * run.params.orifice_diameter * 1e3, color="gray", ls=":")
    ax.set_xlabel("r [mm]")
    try:
        od = fits.orifice_density(run)
        ratio, ratio_g, v_a, v_g = od.ratio, od.ratio_grain_mean, od.mean_velocity, od.grain_mean_velocity
    except ValueError:
        ratio = ratio_g = v_a = v_g = float("nan")
    for v, ls, what in ((v_a, "--", "area mean"), (v_g, "-.", "grain mean")):
        if np.isfinite(v):
            ax.axhline(v, color="C0", ls=ls, lw=0.8, label=f"v_o, {what}: {v:.3f} m/s")
    ax.set_title(f"orifice plane, {run_label(run)}\nρo/ρb = {ratio:.3f} (area mean v_o), {ratio_g:.3f} (grain mean)",
                 fontsize=8)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def fig_prediction(pred):
    """A prediction without DEM (``analysis.model.predict``): Q(M), M(t) and the pressure profiles."""
    inp, d = pred.inputs, pred.discharge
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(13.5, 4.3))
    m_grid = np.linspace(max(d.mass_stop, 1e-9 * inp.mass0), inp.mass0, 300)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        q = theory.flow_rate(m_grid, inp.silo, inp.model, warn=False)
        qa = theory.asymptotic_flow_rate(m_grid, inp.silo, inp.model)
    a1.plot(m_grid, q, "k-", label="ODE [diff], Walters closure")
    a1.plot(m_grid, qa, "k--", lw=1, label="tall-column asymptote")
    a1.axhline(pred.beverloo, color="tab:orange", lw=1.2, label=f"Beverloo, k = {inp.k:g}")
    if d.mass_stop > 0:
        a1.axvline(d.mass_stop, color="tab:red", lw=1, ls=":", label=f"flow stops, {d.mass_stop:.3g} kg left")
    a1.set_xlabel("mass inside M [kg]")
    a1.set_ylabel("flow rate Q [kg/s]")
    a1.set_ylim(bottom=0)
    a1.legend(fontsize=7)
    a2.plot(d.t, d.mass, "k-")
    a2.set_xlabel("time t [s]")
    a2.set_ylabel("mass inside M [kg]")
    a2.set_title(f"discharge time {pred.discharge_time:.3g} s", fontsize=9)
    pr = pred.pressures
    h = pr["height_m"]
    a3.plot(pr["janssen_wall_Pa"] / 1e3, h, "tab:blue", ls="--", label=f"wall, Janssen at rest (K = {inp.janssen_K_value:.2f})")
    a3.plot(pr["walters_wall_Pa"] / 1e3, h, "tab:blue", label="wall σ_rr, Walters in discharge")
    a3.plot(pr["janssen_vertical_Pa"] / 1e3, h, "tab:green", ls="--", label="vertical, Janssen at rest")
    a3.plot(pr["walters_vertical_Pa"] / 1e3, h, "tab:green", label="vertical σ_zz, Walters in discharge")
    a3.set_xlabel("pressure [kPa]")
    a3.set_ylabel("height above the base [m]")
    a3.legend(fontsize=7)
    notes = [textwrap.shorten(w, 150) for w in pred.warnings if not w.startswith("spheres")]
    fig.suptitle("\n".join([title(pred.inputs)] + [f"warning: {w}" for w in notes[:3]]), fontsize=8)
    fig.tight_layout()
    return fig

