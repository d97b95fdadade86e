"""Read the runs that ``yade_scripts/silo_run.py`` writes (the one output schema).

A run is a folder with ``meta.json`` and CSV files whose columns carry units.  Columns
are read by name; a run that is incomplete, or whose files are missing or corrupt, is
refused with a ``RunError`` that names the file and the reason.
"""
from __future__ import annotations

import json
import math
import os
import warnings
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import pandas as pd

from .theory import Silo

REQUIRED_COLUMNS = ("time_s", "mass_inside_kg", "grains_inside", "discharged_mass_kg", "mass_flow_rate_kg_per_s")
ENERGY_COLUMNS = ("potential_energy_J", "kinetic_translational_J", "kinetic_rotational_J", "elastic_normal_J",
                  "elastic_tangential_J", "gravity_work_cum_J", "kinetic_out_cum_J", "dissipated_cum_J")
PRESSURE_COLUMNS = ("column_height_m", "wall_sigma_rr_mean_Pa", "base_sigma_zz_Pa", "bottom_sigma_zz_grains_Pa")
SUPPORTED_SCHEMA = (1,)


class RunError(ValueError):
    """A run folder that cannot be used (the message names the file and why)."""


@dataclass
class Run:
    path: str
    meta: dict
    timeseries: pd.DataFrame
    exits: Optional[pd.DataFrame] = None
    wall_bands: Optional[pd.DataFrame] = None
    orifice_profile: Optional[pd.DataFrame] = None
    snapshots: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.meta.get("run_name", os.path.basename(self.path))

    @property
    def params(self) -> dict:
        return self.meta["parameters"]

    @property
    def summary(self) -> dict:
        return self.meta.get("summary", {})

    @property
    def bulk_density(self) -> float:
        return float(self.summary["bulk_density_kg_per_m3"])

    @property
    def initial_mass(self) -> float:
        return float(self.summary["initial_mass_kg"])

    def silo(self) -> Silo:
        p = self.params
        return Silo(silo_diameter=p["silo_diameter"], orifice_diameter=p["orifice_diameter"],
                    grain_diameter=p["grain_diameter"], bulk_density=self.bulk_density, gravity=p["gravity"],
                    orifice_shape=p.get("orifice_shape", "circle"))

    def has(self, columns) -> bool:
        return all(c in self.timeseries.columns and self.timeseries[c].notna().all() for c in columns)


def _read_csv(path: str, required=()) -> pd.DataFrame:
    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise RunError(f"{path}: file is missing") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise RunError(f"{path}: not a readable CSV ({exc})") from None
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise RunError(f"{path}: missing column(s) {missing}")
    for c in df.columns:
        if df[c].dtype == object:
            raise RunError(f"{path}: column {c!r} holds non-numeric values")
    return df


def load_run(path: str, require_complete: bool = True, snapshots: bool = False) -> Run:
    """Load one run folder; refuse it unless ``meta.json`` says ``complete`` (by default)."""
    meta_path = os.path.join(path, "meta.json")
    try:
        with open(meta_path) as fh:
            meta = json.load(fh)
    except FileNotFoundError:
        raise RunError(f"{meta_path}: file is missing (not a run folder?)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RunError(f"{meta_path}: corrupt JSON ({exc})") from None
    if not isinstance(meta, dict) or "status" not in meta or "parameters" not in meta:
        raise RunError(f"{meta_path}: lacks 'status' or 'parameters'")
    if meta.get("schema_version") not in SUPPORTED_SCHEMA:
        raise RunError(f"{meta_path}: schema_version {meta.get('schema_version')!r} not in {SUPPORTED_SCHEMA}")
    if require_complete and meta["status"] != "complete":
        why = f" ({meta['error']})" if meta.get("error") else ""
        raise RunError(f"{meta_path}: run status is {meta['status']!r}, not 'complete'{why}")
    ts = _read_csv(os.path.join(path, "timeseries.csv"), REQUIRED_COLUMNS)
    if len(ts) < 2:
        raise RunError(f"{os.path.join(path, 'timeseries.csv')}: fewer than 2 rows")
    t = ts["time_s"].to_numpy()
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise RunError(f"{os.path.join(path, 'timeseries.csv')}: time_s is not finite and increasing")
    if require_complete:
        for key in ("bulk_density_kg_per_m3", "initial_mass_kg"):
            v = meta.get("summary", {}).get(key)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise RunError(f"{meta_path}: summary.{key} = {v!r} is not a positive number")
    run = Run(path=path, meta=meta, timeseries=ts)
    opt = {"exits": "exits.csv", "wall_bands": "wall_bands.csv", "orifice_profile": "orifice_profile.csv"}
    for attr, fname in opt.items():
        fp = os.path.join(path, fname)
        if os.path.exists(fp):
            setattr(run, attr, _read_csv(fp))
    if snapshots:
        fp = os.path.join(path, "snapshots.npz")
        if os.path.exists(fp):
            try:
                with np.load(fp) as z:
                    run.snapshots = {k: z[k] for k in z.files}
            except (OSError, ValueError) as exc:
                raise RunError(f"{fp}: corrupt snapshot file ({exc})") from None
    return run


def find_runs(root: str, snapshots: bool = False) -> tuple[list[Run], list[tuple[str, str]]]:
    """Every complete run under ``root``; the others come back as (path, reason) and warn."""
    runs, skipped = [], []
    if not os.path.isdir(root):
        return runs, skipped
    for dirpath, dirnames, filenames in sorted(os.walk(root)):
        dirnames.sort()
        if "meta.json" not in filenames:
            continue
        try:
            runs.append(load_run(dirpath, snapshots=snapshots))
        except RunError as exc:
            skipped.append((dirpath, str(exc)))
            warnings.warn(f"skipping run {dirpath}: {exc}", stacklevel=2)
        dirnames[:] = []
    return runs, skipped
