"""Read the run folders the simulation writes, by the contract's schema (``yade_scripts.contract``).

A run is a folder with ``meta.json`` and CSV files whose columns carry units; the file
names, the column groups and the status values are those of
``yade_scripts.contract.schema``, and the parameters come back as the run's
``SiloParams``.  Columns are read by name; a run that is incomplete, of a schema version
this reader does not know, or whose files are missing or corrupt, is refused with a
``RunError`` that names the file and the reason.

Schema 3 only: the system of the mass and energy columns is the grains whose centre is
above the orifice plane z = 0 (the paper's); ``crossings.csv`` (one row per crossing of that
plane) and ``removals.csv`` (grains removed below z = -removal_depth) replace schema 2's
``exits.csv``.  A table file that is absent comes back as ``None``.
"""
from __future__ import annotations

import io
import json
import math
import os
import warnings
import zipfile
import zlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Optional

import numpy as np
import pandas as pd

from yade_scripts.command_words import check_types
from yade_scripts.contract import schema
from yade_scripts.contract.params import ParameterError, SiloParams

if TYPE_CHECKING:                   # imported where it is used: a refused run is refused before scipy loads
    from analysis.model.theory import Silo

SUPPORTED_SCHEMA = (schema.SCHEMA_VERSION,)

#: time-series column groups (names from the schema; a group is there when its switch is on)
MASS_COLUMNS = schema.TIMESERIES.group("mass")
ENERGY_COLUMNS = schema.TIMESERIES.group("energy")
ENERGY_ALL_COLUMNS = schema.TIMESERIES.group("energy_all")
PRESSURE_COLUMNS = schema.TIMESERIES.group("pressure")
CONTACT_DISSIPATION_COLUMNS = schema.TIMESERIES.group("contact_dissipation")
LID_COLUMNS = schema.TIMESERIES.group("lid")

#: the optional tables: Run attribute -> schema table
OPTIONAL_TABLES = {"crossings": schema.CROSSINGS, "removals": schema.REMOVALS, "wall_bands": schema.WALL_BANDS,
                   "orifice_profile": schema.ORIFICE_PROFILE, "insertions": schema.INSERTIONS}


class RunError(ValueError):
    """A run folder that cannot be used (the message names the file and why)."""


class RunIncomplete(RunError):
    """A run folder whose ``meta.json`` says the run did not finish (its files are not at fault)."""


@dataclass
class Run:
    path: str
    meta: dict
    params: SiloParams
    timeseries: pd.DataFrame
    crossings: Optional[pd.DataFrame] = None      # crossings.csv: one row per crossing of the orifice plane
    removals: Optional[pd.DataFrame] = None       # removals.csv: grains removed below z = -removal_depth
    wall_bands: Optional[pd.DataFrame] = None
    orifice_profile: Optional[pd.DataFrame] = None
    insertions: Optional[pd.DataFrame] = None     # insertions.csv (steady flow): grains put back on the surface
    snapshots: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.meta.get("run_name", os.path.basename(self.path))

    @property
    def identity(self) -> str:
        """The run's identity (``yade_scripts.contract.identity``): stored in ``meta.json``, or from its parameters."""
        from yade_scripts.contract.identity import of_meta
        return of_meta(self.meta)["digest"]

    @property
    def flags(self) -> list:
        """Why the run's own resolution indicators say it may be inaccurate: ``measure.resolution.flags``
        of ``meta.json`` ``resolution`` against the thresholds in force now (a recalibration applies to
        old runs too); the stored ``flags`` where the indicators are absent; empty for runs from before them."""
        res = self.meta.get("resolution")
        if not isinstance(res, dict):
            return []
        if "min_steps_per_contact" in res:          # recomputed: the thresholds in force now decide
            from yade_scripts.measure.resolution import flags
            return flags(res)
        return list(res.get("flags") or [])

    @property
    def measured(self) -> dict:
        """The simulation's measurements of the settled column (``schema.MEASURED``)."""
        return self.meta.get("measured") or {}

    @property
    def bulk_density(self) -> float:
        """The paper's rho_b = M0 / (As x free surface height) (what Beverloo and the ODE use)."""
        return float(self.measured["bulk_density_kg_per_m3"])

    @property
    def initial_column_height(self) -> float:
        """z0 = M0 / (rho_b As) [m]."""
        return self.initial_mass / (self.bulk_density * self.params.silo_area)

    @property
    def initial_mass(self) -> float:
        return float(self.measured["initial_mass_kg"])

    def silo(self) -> "Silo":
        from analysis.model.theory import Silo
        return Silo.from_params(self.params, self.bulk_density)

    def has(self, columns) -> bool:
        return all(c in self.timeseries.columns and self.timeseries[c].notna().all() for c in columns)


def _read_csv(path: str, required=()) -> pd.DataFrame:
    """A run's CSV table: every line with the header's number of fields, ending in a line break (the writer
    writes whole files at once, so a short line or a missing last line break is a damaged copy), and every
    column numeric.  Empty cells and ``nan``/``inf`` are numbers here (what they mean is the reader's to check).
    A refusal names the file, and the line (the header is line 1), column and value where there is one."""
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise RunError(f"{path}: file is missing") from None
    except UnicodeDecodeError as exc:
        raise RunError(f"{path}: not a readable CSV (not UTF-8 text: {exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise RunError(f"{path}: cannot be read ({exc.strerror})") from None
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise RunError(f"{path}: not a readable CSV (no header line)")
    n = lines[0].count(",") + 1
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.count(",") + 1 != n:
            what = "is empty" if not line.strip() else f"has {line.count(',') + 1} fields for {n} columns"
            raise RunError(f"{path}: line {number} {what} (truncated or corrupt file?)")
    if not text.endswith(("\n", "\r")):
        raise RunError(f"{path}: line {len(lines)} ends without a line break (truncated file?)")
    try:
        df = pd.read_csv(io.StringIO(text))
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as exc:
        raise RunError(f"{path}: not a readable CSV ({' '.join(str(exc).split())})") from None
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise RunError(f"{path}: missing column(s) {missing}")
    if df.empty:                 # a header only (no grain ever crossed: a silo clogged at once) is valid
        return df.astype(float)
    for c in df.columns:
        if not pd.api.types.is_numeric_dtype(df[c].dtype):
            raise RunError(f"{path}: {_first_non_number(df[c])}")
    return df


def _first_non_number(col: pd.Series) -> str:
    """Where a column that pandas did not read as numbers holds its first non-number (row i is line i + 2)."""
    bad = col.notna() & pd.to_numeric(col, errors="coerce").isna()
    if not bad.any():
        return f"column {col.name!r} holds non-numeric values"
    i = int(np.flatnonzero(bad.to_numpy())[0])
    return f"line {i + 2}, column {col.name!r}: {col.iloc[i]!r} is not a number"


def _positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def load_run(path: str, require_complete: bool = True, snapshots: bool = False) -> Run:
    """Load one run folder; refuse it unless ``meta.json`` says ``complete`` (by default).

    Parameters
    ----------
    path : str
        A run folder (``results/runs/<run>``) holding ``meta.json`` and ``timeseries.csv``.
    require_complete : bool
        Refuse (``RunIncomplete``) a run whose status is not ``complete``.
    snapshots : bool
        Also read ``snapshots.npz`` (grain positions, slice frames, orifice rings).

    Returns
    -------
    Run
        ``params`` (``SiloParams``), ``measured`` (grains, M0, rho_b), ``timeseries``, ``crossings``,
        ``wall_bands``, ``orifice_profile`` and the rest; ``run.silo()`` for the theory.  A bad file is
        refused (``RunError``) naming the file, line, column and value where known.

    Examples
    --------
    >>> run = load_run("results/runs/Ds15mm_Do6mm_z15mm_mu0.5-0.5_e0.95_seed1_idc9565dec")
    >>> run.params.orifice_diameter, run.measured["grains"]
    (0.006, 2812)
    """
    meta_path = os.path.join(path, schema.META)
    try:
        with open(meta_path) as fh:
            meta = json.load(fh)
    except FileNotFoundError:
        raise RunError(f"{meta_path}: file is missing (not a run folder?)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RunError(f"{meta_path}: corrupt JSON ({exc})") from None
    except OSError as exc:
        raise RunError(f"{meta_path}: cannot be read ({exc.strerror})") from None
    if not isinstance(meta, dict) or "status" not in meta or not isinstance(meta.get("parameters"), dict):
        raise RunError(f"{meta_path}: lacks 'status' or 'parameters'")
    if meta.get("schema_version") not in SUPPORTED_SCHEMA:
        raise RunError(f"{meta_path}: schema_version {meta.get('schema_version')!r} not in {SUPPORTED_SCHEMA}")
    if require_complete and meta["status"] != schema.COMPLETE:
        why = f" ({meta['error']})" if meta.get("error") else ""
        raise RunIncomplete(f"{meta_path}: run status is {meta['status']!r}, not {schema.COMPLETE!r}{why}")
    try:
        with warnings.catch_warnings():     # the run warned about its parameters when it ran
            warnings.simplefilter("ignore", UserWarning)
            check_types(meta["parameters"])     # a value of the wrong type, named (not a TypeError)
            params = SiloParams.from_dict(meta["parameters"])
    except (ParameterError, TypeError) as exc:
        raise RunError(f"{meta_path}: parameters are not valid SiloParams ({exc})") from None
    measured = meta.get("measured")
    if measured is not None and not isinstance(measured, dict):
        raise RunError(f"{meta_path}: 'measured' is not an object")
    if require_complete:
        for key in schema.REQUIRED_MEASURED:
            v = (measured or {}).get(key)
            if not _positive(v):
                raise RunError(f"{meta_path}: measured.{key} = {v!r} is not a positive number")
    ts_path = os.path.join(path, schema.TIMESERIES.file)
    ts = _read_csv(ts_path, schema.TIMESERIES.columns(params))
    if len(ts) < 2:
        raise RunError(f"{ts_path}: fewer than 2 rows")
    t = ts["time_s"].to_numpy()
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise RunError(f"{ts_path}: time_s is not finite and increasing")
    run = Run(path=path, meta=meta, params=params, timeseries=ts)
    for attr, table in OPTIONAL_TABLES.items():
        fp = os.path.join(path, table.file)
        if os.path.exists(fp):
            setattr(run, attr, _read_csv(fp, table.columns(params)))
    if snapshots:
        fp = os.path.join(path, schema.SNAPSHOTS)
        if os.path.exists(fp):
            try:
                with np.load(fp) as z:
                    run.snapshots = {k: z[k] for k in z.files}
            except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
                raise RunError(f"{fp}: corrupt snapshot file ({' '.join(str(exc).split())})") from None
    return run


def find_runs(root: str, snapshots: bool = False, allow_flagged: bool = False,
              flagged: list | None = None) -> tuple[list[Run], list[tuple[str, str]]]:
    """Every complete run under ``root``; the others come back as (path, reason) and warn.

    A complete run that its resolution indicators flagged (``Run.flags``) is skipped too,
    unless ``allow_flagged``: its numbers may be off by more than the bench's accuracy.  Two folders
    of one run (one name, or one identity: a copy) are never merged: the second is skipped, naming
    the first.  Hidden folders (a complete run's ``.rerun`` copy) are not searched.

    Parameters
    ----------
    root : str
        A folder of run folders (``results/runs``).
    snapshots : bool
        Also read each run's ``snapshots.npz``.
    allow_flagged : bool
        Keep the runs that their resolution indicators flagged as inaccurate.
    flagged : list, optional
        Where the flagged runs that were skipped go too (loaded, for a study that reads some of them:
        ``Study.reads_flagged``).

    Returns
    -------
    (list of Run, list of (str, str))
        The runs it could use, and (path, reason) for each folder it skipped.

    Examples
    --------
    >>> runs, skipped = find_runs("results/runs")
    >>> steady = [r for r in runs if r.params.feed]         # the steady-flow runs
    """
    runs, skipped = [], []
    if not os.path.isdir(root):
        return runs, skipped
    seen: dict = {}
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        if schema.META not in filenames:
            continue
        dirnames[:] = []                     # a run folder's subfolders (checkpoint, vtk) are not runs
        try:
            run = load_run(dirpath, snapshots=snapshots)
            if run.flags and not allow_flagged:
                if flagged is not None and not any(r.identity == run.identity for r in flagged):
                    flagged.append(run)
                raise RunError(f"flagged as inaccurate by its resolution indicators ({'; '.join(run.flags)}); "
                               "use it anyway with --allow-flagged")
            for key in (("name", run.name), ("identity", run.identity)):
                if key in seen:
                    raise RunError(f"the same run as {seen[key]} ({key[0]} {key[1]}): two folders of one run are "
                                   "never merged; remove one")
            seen[("name", run.name)] = seen[("identity", run.identity)] = dirpath
            runs.append(run)
        except RunError as exc:
            skipped.append((dirpath, str(exc)))
            warnings.warn(f"skipping run {dirpath}: {exc}", stacklevel=2)
    order = sorted(range(len(runs)), key=lambda i: runs[i].path)
    return [runs[i] for i in order], sorted(skipped)
