"""The run folder: file names, columns with units, status values (standard library only).

The simulation (``yade_scripts.sim.discharge``) writes a run folder, ``analysis.io``
reads it and the test fixtures fake it, all three by iterating the definitions here.
A column group is present in a file exactly when its switch (a boolean field of
``SiloParams``) is on; columns are always read by name.

Bump ``SCHEMA_VERSION`` whenever a file, a column or a ``meta.json`` key changes
meaning; readers refuse versions they do not know.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Optional

SCHEMA_VERSION = 2

# ----------------------------------------------------------------------------- status
RUNNING = "running"
COMPLETE = "complete"          # reached its stop criterion: the only status readers accept
INTERRUPTED = "interrupted"    # a signal (SIGTERM, Ctrl-C) ended it
FAILED = "failed"              # an error ended it (the sidecar's "error" says which)
UNSTABLE = "unstable"          # the stability guard stopped it (the message names the cause)
STATUSES = (RUNNING, COMPLETE, INTERRUPTED, FAILED, UNSTABLE)

#: why a complete discharge stopped (``meta.json`` ``stop_reason``)
STOP_REASONS = ("discharged_fraction", "stop_time", "empty")


@dataclass(frozen=True)
class Column:
    name: str          # ends with its unit: _s, _kg, _J, _Pa, _m, _m_per_s; no suffix = dimensionless
    description: str


@dataclass(frozen=True)
class Group:
    name: str
    switch: Optional[str]          # SiloParams boolean that turns the group on; None = always
    columns: tuple


@dataclass(frozen=True)
class Table:
    file: str
    switch: Optional[str]          # the whole file exists only when this is on; None = always
    groups: tuple

    def columns(self, params=None) -> list:
        """Column names in file order for a run with ``params`` (all groups when None)."""
        return [c.name for g in self.groups if params is None or _on(params, g.switch) for c in g.columns]

    def group(self, name: str) -> tuple:
        """Column names of one group."""
        for g in self.groups:
            if g.name == name:
                return tuple(c.name for c in g.columns)
        raise KeyError(f"{self.file} has no column group {name!r}")

    def present(self, params) -> bool:
        return _on(params, self.switch)


def _on(params, switch: Optional[str]) -> bool:
    return switch is None or bool(getattr(params, switch))


def _cols(*pairs) -> tuple:
    return tuple(Column(n, d) for n, d in pairs)


# ----------------------------------------------------------------------------- files
META = "meta.json"
SNAPSHOTS = "snapshots.npz"
SNAPSHOT_COLUMNS = ("x_m", "y_m", "z_m", "vx_m_per_s", "vy_m_per_s", "vz_m_per_s")
VTK_DIR = "vtk"

TIMESERIES = Table("timeseries.csv", None, (
    Group("mass", None, _cols(
        ("time_s", "time since the plug was removed"),
        ("mass_inside_kg", "mass of the grains still in the system"),
        ("grains_inside", "number of grains still in the system"),
        ("discharged_mass_kg", "mass of the grains removed so far"))),
    Group("energy", "log_energy", _cols(
        ("potential_energy_J", "sum of m g z of the grains inside (z = 0 at the base)"),
        ("kinetic_translational_J", "translational kinetic energy of the grains inside"),
        ("kinetic_rotational_J", "rotational kinetic energy of the grains inside"),
        ("elastic_normal_J", "Hertz elastic energy stored in all contacts"),
        ("elastic_tangential_J", "tangential spring energy stored in all contacts"),
        ("gravity_work_cum_J", "work of gravity on the grains while inside, since the start"),
        ("kinetic_out_cum_J", "kinetic energy carried out by the removed grains, since the start"),
        ("dissipated_cum_J", "dissipation by the balance (the paper's Approach 2), since the start"),
        ("max_overlap_m", "largest contact overlap"))),
    Group("pressure", "log_pressure", _cols(
        ("column_height_m", "z = M / (rho_b As)"),
        ("wall_sigma_rr_mean_Pa", "lateral wall force / (circumference x column height)"),
        ("base_sigma_zz_Pa", "vertical force on the base and plug / their area"),
        ("bottom_sigma_zz_grains_Pa", "mean vertical stress in the grains from the base to Rs"))),
    Group("contact_dissipation", "contact_dissipation", _cols(
        ("dissipation_normal_damping_yade_J", "YADE's normal dashpot work (Approach 1)"),
        ("dissipation_shear_damping_yade_J", "YADE's tangential dashpot work (Approach 1)"),
        ("dissipation_friction_yade_J", "YADE's friction work (Approach 1)"))),
))

WALL_BANDS = Table("wall_bands.csv", "log_pressure", (
    Group("band", None, _cols(
        ("time_s", "time of the sample"),
        ("band_z_low_m", "bottom of the band of side-wall facets"),
        ("band_z_high_m", "top of the band"),
        ("wall_sigma_rr_Pa", "normal force on the band / its area"))),
))

EXITS = Table("exits.csv", None, (
    Group("exit", None, _cols(
        ("time_s", "sample time at which the grain was removed"),
        ("mass_kg", "its mass"),
        ("kinetic_translational_J", "its translational kinetic energy when removed"),
        ("kinetic_rotational_J", "its rotational kinetic energy when removed"),
        ("z_m", "its height when removed"))),
))

ORIFICE_PROFILE = Table("orifice_profile.csv", "log_orifice_profile", (
    Group("bin", None, _cols(
        ("r_low_m", "inner radius of the ring"),
        ("r_high_m", "outer radius of the ring"),
        ("velocity_z_down_m_per_s", "mean downward velocity of the grain centres in the ring"),
        ("packing_fraction", "solid fraction in the ring (a slab of height d on the orifice plane)"),
        ("grain_samples", "grain centres counted over all samples"))),
))

TABLES = (TIMESERIES, WALL_BANDS, EXITS, ORIFICE_PROFILE)

# ----------------------------------------------------------------------------- meta.json
#: keys of ``meta.json`` every run has from its start
META_KEYS = ("schema_version", "status", "run_name", "parameters", "derived", "yade", "git", "threads",
             "seed", "start_time", "command")

#: measurements of the settled column that the run writes into ``meta["measured"]``
#: (measurements only: every fitted number is the analysis package's)
MEASURED = (
    ("grains", "grains in the silo when the plug opened"),
    ("initial_mass_kg", "their mass"),
    ("bulk_density_kg_per_m3", "grain mass with centres in [2d, top - 2d] / that slab's volume"),
    ("fill_height_m", "initial_mass / (bulk_density As)"),
    ("column_top_m", "highest grain top when the plug opened"),
    ("reseat_ke_per_grain_J", "kinetic energy per grain when re-seating on the holed base ended"),
)
MEASURED_KEYS = tuple(k for k, _ in MEASURED)

#: the simulation's measurements that a complete run must have (positive numbers)
REQUIRED_MEASURED = ("grains", "initial_mass_kg", "bulk_density_kg_per_m3")


def float_text(value) -> str:
    """How every CSV cell is written: floats with 9 significant digits, the rest as they are."""
    return f"{value:.9g}" if isinstance(value, float) else str(value)


def row_cells(row: dict, names: Iterable[str]) -> list:
    """A row (a dict by column name) in file order; a column the row lacks is NaN."""
    return [row.get(n, float("nan")) for n in names]
