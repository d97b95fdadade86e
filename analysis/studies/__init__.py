"""Studies as data: what each study varies, its tables, its fits and its figures.

A study is a table of runs (one per size: ``mini``, ``pilot``, ``full``; the files in
``yade_scripts/studies/``) and one entry of ``STUDIES`` saying which parameter fields it
varies, which across-run fits ``analysis.report.report`` makes of a series and which figures
``analysis.cli`` draws.  A *series* is a group of runs that agree on every field of
``PHYSICS_FIELDS`` except the varied ones, share one flow mode (steady flow at constant head, or
free discharges) and have at least two distinct values of the varied fields.  The study driver (``python -m analysis.drivers.study NAME``), the
report and the CLI iterate this registry; nothing else knows the studies by name.

Standard library and the contract only, so the study driver imports it cheaply.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, fields

from analysis.paths import REPO
from yade_scripts.contract.params import SiloParams

TABLE_DIR = os.path.join(REPO, "yade_scripts", "studies")
SIZES = ("mini", "pilot", "full")

#: the fields that define the physics of a run (material and geometry); runs of one series
#: agree on all of these except the study's varied fields, and on the flow mode (``feed``).
#: Seeds, numerics, stop criteria and logging may differ within a series.
PHYSICS_FIELDS = ("grain_diameter", "grain_density", "young_modulus", "poisson_ratio", "restitution",
                  "friction_grain", "friction_wall", "gravity",
                  "silo_diameter", "orifice_diameter", "orifice_shape", "fill_height")


@dataclass(frozen=True)
class Study:
    name: str                # summary.json key: f"{name}_series"
    title: str               # report section
    varies: tuple            # SiloParams fields the study varies
    tables: tuple            # ((size, file name in yade_scripts/studies), ...)
    fits: tuple              # names of analysis.report.report.STUDY_FITS, in report order
    figures: tuple           # names of analysis.cli.STUDY_FIGURES (also the figure file names)
    together: bool = False   # the varied fields take one common value in every run
    where: tuple = ()        # ((field, value), ...) a run must have to belong to the study
    overview: bool = False   # its largest series of free discharges is what figures 4, 5 and 7 show

    def __post_init__(self):
        known = {f.name for f in fields(SiloParams)}
        bad = [f for f in self.varies + tuple(k for k, _ in self.where) if f not in known]
        if bad:
            raise ValueError(f"study {self.name!r}: {bad} are not SiloParams fields")
        if not set(self.varies) <= set(PHYSICS_FIELDS):
            raise ValueError(f"study {self.name!r}: varies {self.varies}, not all in PHYSICS_FIELDS")

    # ------------------------------------------------------------------ tables
    @property
    def sizes(self) -> tuple:
        return tuple(size for size, _ in self.tables)

    def table_path(self, size: str = "pilot") -> str:
        table = dict(self.tables)
        if size not in table:
            raise KeyError(f"study {self.name!r} has no {size!r} table; sizes: {list(table)}")
        return os.path.join(TABLE_DIR, table[size])

    # ------------------------------------------------------------------ series
    def admits(self, params: SiloParams) -> bool:
        if any(getattr(params, k) != v for k, v in self.where):
            return False
        return not self.together or len({getattr(params, f) for f in self.varies}) == 1

    def value(self, params: SiloParams):
        """What the study varies, for one run: the common value if ``together``, else a tuple."""
        values = tuple(getattr(params, f) for f in self.varies)
        return values[0] if self.together or len(values) == 1 else values

    def key(self, params: SiloParams) -> tuple:
        """The physics fields a series shares (every one except the varied ones), and the flow mode: a
        steady-flow row (constant head) and a free discharge (a draining column) never share a series."""
        return tuple((f, getattr(params, f)) for f in PHYSICS_FIELDS if f not in self.varies) + (("feed", params.feed),)

    def series(self, runs) -> list:
        """Groups of runs (or of ``SiloParams``) that differ only in what the study varies.

        Each group keeps the order of ``runs``, holds runs of one YADE version (``meta.json`` ``yade``)
        and has at least two distinct values of the varied fields; groups come in the order of their first run.
        """
        groups: dict = {}
        for r in runs:
            p = _params(r)
            if self.admits(p):        # runs of two YADE versions never share a series
                groups.setdefault(self.key(p) + (("engine", _engine(r)),), []).append(r)
        return [g for g in groups.values() if len({self.value(_params(r)) for r in g}) >= 2]

    def main_series(self, runs) -> list:
        """The series of the largest silo (the paper-size one where there is one), among series of one
        silo the one with most runs (the first of those of equal size); [] when there is none.  The
        other series are kept apart (``series``): a smaller silo never mixes into its fits."""
        series = self.series(runs)
        return max(series, key=lambda g: (_params(g[0]).silo_diameter, len(g))) if series else []


def _params(item) -> SiloParams:
    return item if isinstance(item, SiloParams) else item.params


def _engine(item):
    """The YADE version of a run (None for bare parameters)."""
    meta = getattr(item, "meta", None) or {}
    return (meta.get("yade") or {}).get("version") if isinstance(meta.get("yade"), dict) else None


STUDIES = (
    Study(name="orifice", title="Orifice series", varies=("orifice_diameter",),
          tables=(("mini", "orifice-mini.table"), ("pilot", "orifice-pilot.table"), ("full", "orifice.table")),
          fits=("orifice_rows", "k_with_C_fixed", "C_and_k_free", "tan_delta", "dissipation"), figures=("fig6_beverloo", "fig_orifice_profiles"),
          where=(("orifice_shape", "circle"),), overview=True),
    Study(name="friction", title="Friction series", varies=("friction_grain", "friction_wall"),
          tables=(("pilot", "friction-pilot.table"), ("full", "friction.table")),
          fits=("mu_I_per_rule",), figures=("fig8_friction",), together=True),
    Study(name="head", title="Steady flow against the head", varies=("fill_height",),
          tables=(("mini", "head-ds10.table"), ("pilot", "head.table")), fits=("q_of_head",), figures=("fig_q_of_head",), where=(("feed", True),)),
)


def get(name: str) -> Study:
    for s in STUDIES:
        if s.name == name:
            return s
    raise KeyError(f"no study {name!r}; studies: {[s.name for s in STUDIES]}")
