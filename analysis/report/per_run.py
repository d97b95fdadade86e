"""One run's numbers (``run_summary``): its flow rate and steadiness, the orifice density, the pressure and
dissipation fits, the ODE against it, and why a series fit would refuse it (``series_refusal``).

Which measured pressure is which (``analysis.measures.pressure``): the tan(delta) fits compare the
base force / As with eq-szzo (like with like: the base value); the ODE "with measured
pressures" uses the grains' mean sigma_zz over the bottom Rs (the paper's definition of
sigma_zz^o in the dissipation term) and the wall's <s_rr>.
"""
from __future__ import annotations

import warnings

import numpy as np

from analysis.measures import errors, fits, ode_discharge, pressure, steadiness, steady
from analysis.measures.energy import approach_comparison, work_fractions
from analysis.model import theory
from analysis.runs.io import ENERGY_COLUMNS, PRESSURE_COLUMNS, Run
from analysis.studies import common
from analysis.studies.head import HEAD_HALF_WIDTH_DS, HEADS_OVER_DS

PAPER = theory.PAPER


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


def series_refusal(summary: dict) -> list:
    """Why a run is kept out of every series fit ([] when it is not), from its ``run_summary``.

    (a) it clogged (``is_clogged``), or has no plateau flow rate; (b) its flow is
    intermittent and (c) its steady window is too short, both by ``steadiness.flow_steadiness``
    over the plateau window: blocks of at least ``steadiness.BLOCK_S`` = 0.05 s, intermittent when
    the blocks' coefficient of variation exceeds ``steadiness.MAX_BLOCK_CV`` = 0.4 or a block flows
    below ``steadiness.MIN_BLOCK_OVER_MEDIAN`` = 0.25 x the median block; too short with fewer
    than ``steadiness.MIN_BLOCKS`` = 4 blocks or SE(Q)/Q above ``steadiness.MAX_RELATIVE_SE`` = 10 %.
    """
    if summary.get("clogged"):
        return ["clogged: no grain left over the second half of the run, which ended short of its stop fraction"]
    if "Q_kg_per_s" not in summary:
        return [f"no plateau flow rate: {summary.get('Q_error', 'unknown')}"]
    st = summary.get("flow_steadiness") or {}
    return list(st.get("intermittent", [])) + list(st.get("too_short", []))


def run_summary(run: Run, window=None) -> dict:
    """One run's numbers (summary.json's ``runs`` entry): flow rate, steadiness and refusal, orifice density,
    pressures and tan(delta), the ODE against it, steady means (a fed run) or Q at heads (a free discharge),
    energy and dissipation fits; each part that cannot be measured leaves a ``*_error`` key saying why.
    ``window``: the plateau window (default ``fits.plateau_window``).  Each part adds its keys in the order
    the file shows them.
    """
    p = run.params
    out = _run_identity(run)
    _add_orifice_density(out, run)
    out.update({"wall_time_s": common.finite(run.meta.get("wall_time_s")), "grain_steps_per_s": common.finite(run.meta.get("grain_steps_per_s"))})
    ts = run.timeseries
    out["discharged_fraction_final"] = float(ts["discharged_mass_kg"].iloc[-1] / run.initial_mass)
    out["clogged"] = is_clogged(run)
    window = fits.plateau_window(run) if window is None else window
    out["plateau_window_discharged_fraction"] = list(window)
    _add_flow_rate(out, run, window)
    out["series_refusal"] = series_refusal(out)
    # the fits over a window of discharged fractions (Walters and [wd] against M) are a free discharge's:
    # a steady row holds one M, its pressures and W_d/Q are held against the model at its head (``steady``)
    if run.has(PRESSURE_COLUMNS) and not p.feed:
        _add_pressure_fits(out, run, window)
    if "Q_kg_per_s" in out and not p.feed:
        out.update(ode_comparison(run, window))
    if p.feed:
        _add_steady(out, run)
    else:
        _add_free_discharge(out, run)
    if run.has(ENERGY_COLUMNS):
        _add_energy(out, run)
        if not p.feed:
            _add_dissipation(out, run, window)
    return out


def _run_identity(run: Run) -> dict:
    """What the run is: its path, geometry, friction, seed, grains, fill, bulk density and packing fractions."""
    p = run.params
    m = run.measured
    return {"path": run.path, "silo_diameter_m": p.silo_diameter, "orifice_diameter_m": p.orifice_diameter,
            "orifice_shape": p.orifice_shape, "friction_grain": p.friction_grain,
            "friction_wall": p.friction_wall, "restitution": p.restitution, "seed": p.fill_seed,
            "grains": m.get("grains"), "fill_height_m": m.get("fill_height_m"),
            "bulk_density_kg_per_m3": run.bulk_density, "flags": run.flags,
            "bulk_packing_fraction": common.finite(m.get("bulk_packing_fraction")), "core_packing_fraction": common.finite(m.get("core_packing_fraction"))}


def _add_orifice_density(out: dict, run: Run) -> None:
    """rho_o/rho_b and v_o on the orifice (``fits.orifice_density``), or None and why not."""
    try:
        od = fits.orifice_density(run)
        out["orifice_density_ratio"], out["orifice_density_ratio_grain_mean"] = od.ratio, common.finite(od.ratio_grain_mean)
        out["orifice_mean_density_ratio"] = common.finite(od.mean_density_ratio)
        out["orifice_velocity_m_per_s"] = common.finite(od.mean_velocity)
        out["orifice_velocity_grain_mean_m_per_s"] = common.finite(od.grain_mean_velocity)
    except ValueError as exc:
        out["orifice_density_ratio"] = out["orifice_density_ratio_grain_mean"] = None
        out["orifice_mean_density_ratio"] = None
        out["orifice_velocity_m_per_s"] = out["orifice_velocity_grain_mean_m_per_s"] = None
        out["orifice_density_error"] = str(exc)


def _add_flow_rate(out: dict, run: Run, window) -> None:
    """The plateau Q over ``window`` against Beverloo, its steadiness, the packing and Q's total error."""
    try:
        if out["clogged"]:
            raise ValueError("the orifice clogged: no flow rate")
        q = fits.run_plateau(run, window)
        qb = theory.beverloo(run.silo())
        out.update({"Q_kg_per_s": q.value, "Q_stderr_kg_per_s": common.finite(q.stderr), "Q_fit": q.note,
                    "Q_beverloo_kg_per_s": qb, "Q_over_Q_beverloo": q.value / qb})
        out["flow_steadiness"] = steadiness.run_steadiness(run, window, q).as_dict()
    except ValueError as exc:
        out["Q_error"] = str(exc)
    out["packing_key"] = run.params.packing_key()
    if out.get("Q_stderr_kg_per_s") is not None:
        out["Q_total_stderr_kg_per_s"] = float(errors.total_stderr(out["Q_kg_per_s"], out["Q_stderr_kg_per_s"],
                                                                   errors.PACKING_TERM.relative))


def _add_pressure_fits(out: dict, run: Run, window) -> None:
    """A free discharge's tan(delta) fits (each pressure pairing; the joint one's value where it is a fit),
    its base stress and its pressure ratio over ``window``."""
    out["tan_delta_fits"] = {}
    for key, which in common.TAN_DELTA_FITS.items():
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
                    "tan_delta_stderr": common.finite(joint["stderr"]) if joint["is_fit"] else None,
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


def _add_steady(out: dict, run: Run) -> None:
    """A fed run's steady means (``steady.summary``); its measured rho_o/rho_b replaces the whole run's."""
    try:
        out["steady"] = steady.summary(run)
        rho = out["steady"].get("orifice_density_ratio")
        if rho:
            out["orifice_density_ratio"] = rho["value"]
        out["ode_walters_over_dem"] = out["steady"]["ode_over_dem"]
    except ValueError as exc:
        out["steady_error"] = str(exc)


def _add_free_discharge(out: dict, run: Run) -> None:
    """A free discharge's Q while its column passes the head study's heads, and the ODE along the discharge."""
    p = run.params
    heads = [h * p.silo_diameter for h in HEADS_OVER_DS]
    out["flow_at_heads"] = steady.free_flow_at_heads(run, heads, HEAD_HALF_WIDTH_DS * p.silo_diameter)
    if ode_discharge.is_real_discharge(run) and not is_clogged(run):
        try:
            out["ode_along_discharge"] = ode_discharge.along_discharge(run)
        except ValueError as exc:
            out["ode_along_discharge_error"] = str(exc)


def _add_energy(out: dict, run: Run) -> None:
    """Gravity's work, the dissipation and the kinetic energy out (of the paper's system and of every grain),
    and the residual between the two approaches."""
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


def _add_dissipation(out: dict, run: Run, window) -> None:
    """A free discharge's measured W_d'/Q against [wd] at the paper's constants, and mu(I), alpha fitted to it."""
    p = run.params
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
        out["dissipation_fit"] = {"mu_I": mu.value, "mu_I_stderr": common.finite(mu.stderr), "alpha": al.value,
                                  "alpha_stderr": common.finite(al.stderr), "mu_I_at_bound": mu.at_bound,
                                  "alpha_at_bound": al.at_bound, "mu_I_bounds": list(mu.bounds),
                                  "alpha_bounds": list(al.bounds), "is_fit": mu.is_fit and al.is_fit}
    except (ValueError, np.linalg.LinAlgError) as exc:
        out["dissipation_fit_error"] = str(exc)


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
