"""Synthetic run folders written by the contract's own writer (``yade_scripts.contract.runfiles``).

``write_run`` builds a run folder the way the simulation does: a real ``SiloParams``, the
files and columns the schema defines for its switches, ``meta.json`` with every key of
``schema.META_KEYS`` and every measurement of ``schema.MEASURED_KEYS``.  M(t) is
M0 - Q t, plus a random walk of step ``noise`` (the noise of a discharge is in the flow
rate, so M(t) wanders like a random walk).
"""
import os

import numpy as np

from analysis import theory
from yade_scripts.contract import runfiles, schema
from yade_scripts.contract.params import SiloParams

D = 1e-3
RHO_B = 1400.0
SILO_DIAMETER = 20e-3


def run_params(orifice=6e-3, mu=0.5, seed=0, **changes) -> SiloParams:
    """The synthetic runs' parameters; every logging switch off unless asked for."""
    values = dict(silo_diameter=SILO_DIAMETER, orifice_diameter=orifice, grain_diameter=D, friction_grain=mu,
                  friction_wall=mu, restitution=0.95, fill_seed=seed, fill_height=20e-3, log_energy=False,
                  log_pressure=False, log_orifice_profile=False, contact_dissipation=False)
    values.update(changes)
    return SiloParams(**values)


def walters_pressures(mass, params: SiloParams, tan_delta: float, rng, rel_noise=0.03) -> dict:
    """The pressure group for M(t) from Walters' closed forms with ``tan_delta`` (3 % noise)."""
    silo = theory.Silo.from_params(params, RHO_B)
    tphi = theory.jenike_tan_phi(params.friction_wall, tan_delta)
    B = theory.walters_B(tan_delta, tphi)
    z = silo.column_height(mass)
    base = theory.base_pressure(z, silo, B) * (1 + rel_noise * rng.standard_normal(z.size))
    return {"column_height_m": z,
            "wall_sigma_rr_mean_Pa": theory.mean_sigma_rr(z, silo, B, tphi) * (1 + rel_noise * rng.standard_normal(z.size)),
            "base_sigma_zz_Pa": base, "bottom_sigma_zz_grains_Pa": base}


def default_meta(folder, status, params: SiloParams, measured: dict) -> dict:
    values = {"schema_version": schema.SCHEMA_VERSION, "status": status, "run_name": os.path.basename(folder),
              "parameters": params.to_dict(),
              "derived": {"rayleigh_time_s": params.rayleigh_time, "timestep_s": params.timestep,
                          "damping_ratio": params.damping_ratio, "grain_mass_kg": params.grain_mass,
                          "silo_area_m2": params.silo_area, "orifice_area_m2": params.orifice_area,
                          "packing_key": params.packing_key()},
              "yade": {"version": "synthetic", "revision": "", "features": []}, "git": {"commit": "0" * 40, "dirty": False},
              "threads": 1, "seed": params.fill_seed, "start_time": "2026-01-01T00:00:00Z", "command": ["synthetic"]}
    assert set(values) == set(schema.META_KEYS), "the fixture must fill every key of schema.META_KEYS"
    values["measured"] = measured
    if status == schema.COMPLETE:
        values.update({"stop_reason": "discharged_fraction", "steps": 1000, "discharge_wall_time_s": 1.0,
                       "grain_steps_per_s": 1e6, "wall_time_s": 2.0, "packing_reused": False})
    return values


def write_run(folder, status="complete", q=2e-3, m0=5e-3, noise=0.0, seed=0, orifice=6e-3, mu=0.5, pressures=None,
              t=None, mass=None, columns=None, tables=None, measured=None, meta=None, **param_changes):
    """Write a synthetic run folder and return its path.

    ``t``/``mass``: the time series (default M0 - Q t + random walk, sampled every 2.5 ms
    to 90 % of the mass).  ``pressures``: tan(delta) of Walters' pressures to log (turns
    ``log_pressure`` on).  ``columns``: values of further time-series columns by name (their
    group's switch must be on, via ``param_changes``).  ``tables``: rows (dicts by column) of
    the other schema tables by file name.  ``measured``/``meta``: entries that replace the
    defaults.  Every column the schema asks for must get values, and no other.
    """
    os.makedirs(folder, exist_ok=True)
    rng = np.random.default_rng(seed)
    if t is None:
        t = np.arange(0, 0.9 * m0 / q, 2.5e-3)
    if mass is None:
        mass = m0 - q * t - noise * np.cumsum(rng.standard_normal(t.size))
    t, mass = np.asarray(t, float), np.asarray(mass, float)
    param_changes.setdefault("log_pressure", pressures is not None)
    params = run_params(orifice, mu, seed, **param_changes)
    grain_mass = params.grain_mass
    values = {"time_s": t, "mass_inside_kg": mass, "grains_inside": np.round(mass / grain_mass),
              "discharged_mass_kg": m0 - mass}
    if pressures is not None:
        values.update(walters_pressures(mass, params, pressures, rng))
    values.update(columns or {})
    names = schema.TIMESERIES.columns(params)
    missing, extra = [n for n in names if n not in values], sorted(set(values) - set(names))
    if missing or extra:
        raise ValueError(f"write_run: no values for columns {missing}; columns not in this run's schema {extra}")
    tables = dict(tables or {})
    for table in schema.TABLES:
        if table is schema.TIMESERIES:
            rows = [{n: float(values[n][i]) for n in names} for i in range(t.size)]
        elif table.file in tables:
            if not table.present(params):
                raise ValueError(f"write_run: {table.file} is off for these parameters ({table.switch})")
            rows = tables.pop(table.file)
        else:
            continue
        runfiles.write_table(folder, table, params, rows)
    if tables:
        raise ValueError(f"write_run: {sorted(tables)} are not schema tables")
    fill = m0 / (RHO_B * params.silo_area)
    meas = {"grains": int(round(m0 / grain_mass)), "initial_mass_kg": m0, "bulk_density_kg_per_m3": RHO_B,
            "fill_height_m": fill, "column_top_m": fill + D, "reseat_ke_per_grain_J": 1e-12}
    assert set(meas) == set(schema.MEASURED_KEYS), "the fixture must fill every key of schema.MEASURED_KEYS"
    meas.update(measured or {})
    doc = default_meta(folder, status, params, meas)
    doc.update(meta or {})
    runfiles.write_meta(folder, doc)
    return folder
