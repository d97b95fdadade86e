"""A study's entry: what it varies, its tables, how its runs group into series, its fits and figures.

Standard library and the contract only: the registry (``analysis.studies.STUDIES``) names each fit's and
figure's functions as ``"module:function"`` of a study module (``StudyFunction``), which is imported on
the first call, so the study drivers start without numpy, scipy or pandas.
"""
from __future__ import annotations

import importlib
import os
from dataclasses import dataclass, fields
from typing import Callable

from yade_scripts.contract.params import SiloParams

TABLE_DIR = os.path.join(os.path.dirname(importlib.import_module("yade_scripts").__file__), "studies")   # the installed tables
#: table sizes: ``mini`` and ``pilot`` scaled-down silos, ``full`` the paper's, ``fast`` the paper's silo in the
#: ``fast`` preset's material (Y = 7 MPa: a third of the steps; its own series, never the paper's)
SIZES = ("mini", "pilot", "full", "fast")

#: the fields that define the physics of a run (material, geometry, the surcharge); runs of one series
#: agree on all of these except the study's varied fields, and on the flow mode (``feed``).
#: Seeds, numerics, stop criteria and logging may differ within a series.
PHYSICS_FIELDS = ("grain_diameter", "grain_density", "young_modulus", "poisson_ratio", "restitution",
                  "friction_grain", "friction_wall", "gravity",
                  "silo_diameter", "orifice_diameter", "orifice_shape", "fill_height", "surcharge_pressure")


class StudyFunction:
    """A function of a study module named ``"module:function"`` (``module`` in ``analysis.studies``), called
    through: the module is imported on the first call (or on ``.function``), not when the registry is."""
    __slots__ = ("ref", "_function")

    def __init__(self, ref: str):
        module, sep, name = ref.partition(":")
        if not (sep and module and name):
            raise ValueError(f"{ref!r}: a study function is named 'module:function'")
        self.ref, self._function = ref, None

    @property
    def function(self) -> Callable:
        if self._function is None:
            module, _, name = self.ref.partition(":")
            self._function = getattr(importlib.import_module(f"analysis.studies.{module}"), name)
        return self._function

    def __call__(self, *args, **kwargs):
        return self.function(*args, **kwargs)

    def __eq__(self, other) -> bool:
        return isinstance(other, StudyFunction) and other.ref == self.ref

    def __hash__(self) -> int:
        return hash(self.ref)

    def __repr__(self) -> str:
        return f"StudyFunction({self.ref!r})"


def _function(f):
    """``f`` itself, or the ``StudyFunction`` its ``"module:function"`` names."""
    return StudyFunction(f) if isinstance(f, str) else f


@dataclass(frozen=True)
class Fit:
    """An across-run fit of a study: ``compute(accepted runs of a series, {run name: run_summary})`` gives
    its numbers for summary.json (a dict merged into the series' results), ``render(series results)`` its
    markdown lines.  A ``per_row`` fit is a table of the series' rows, made and shown whatever the number
    of distinct values of what the study varies (the others need two)."""
    name: str
    compute: Callable        # or "module:function" (a StudyFunction)
    render: Callable         # or "module:function"
    per_row: bool = False

    def __post_init__(self):
        object.__setattr__(self, "compute", _function(self.compute))
        object.__setattr__(self, "render", _function(self.render))


@dataclass(frozen=True)
class Figure:
    """A figure of a study: ``draw(series runs, series results, summary, every run)`` gives a matplotlib
    Figure or None (nothing to draw); ``name`` is its file name (without extension)."""
    name: str
    draw: Callable           # or "module:function" (a StudyFunction)

    def __post_init__(self):
        object.__setattr__(self, "draw", _function(self.draw))


@dataclass(frozen=True)
class Study:
    name: str                # summary.json key: f"{name}_series"
    title: str               # report section
    varies: tuple            # SiloParams fields the study varies
    tables: tuple            # ((size, file name in yade_scripts/studies), ...)
    fits: tuple              # Fit entries, in report order
    figures: tuple           # Figure entries (their names are the figure file names)
    together: bool = False   # the varied fields take one common value in every run
    where: tuple = ()        # ((field, value), ...) a run must have to belong to the study
    overview: bool = False   # its largest series of free discharges is what figures 4, 5 and 7 show
    main_by: str = "silo"    # how ``main_series`` ranks: "silo" (the largest silo first) or "runs" (most runs first)
    #: "module:function" (run) -> bool: a run flagged by its resolution indicators that this study can read
    #: accurately all the same (its flag concerns samples the study does not use); None: it reads none
    reads_flagged: object = None
    #: "module:function" (main series' results, [other series' results], [] where there are none) -> dict merged
    #: into the main one's: what the study sets side by side across its series (the surcharge study: rows in
    #: other grains at the same P, and the papers' claims each read in the series that can test it)
    compare: object = None
    #: a group at one value of what the study varies is a series too where its runs stand on two or more
    #: packings (independent fills): its per-row fits are made (the packing term measured over the fills,
    #: ``analysis.studies.fills``), the fits across values are not
    replicate_fills: bool = False
    #: "module:function" (every run the study admits, those its series refused and those in no series included)
    #: -> dict merged into the main series' results: what the study reads from runs its fits cannot use (the
    #: surcharge study: the columns that jammed under the lid, whatever their series)
    every_run: object = None

    def __post_init__(self):
        known = {f.name for f in fields(SiloParams)}
        bad = [f for f in self.varies + tuple(k for k, _ in self.where) if f not in known]
        if bad:
            raise ValueError(f"study {self.name!r}: {bad} are not SiloParams fields")
        if not set(self.varies) <= set(PHYSICS_FIELDS):
            raise ValueError(f"study {self.name!r}: varies {self.varies}, not all in PHYSICS_FIELDS")
        if self.main_by not in ("silo", "runs"):
            raise ValueError(f"study {self.name!r}: main_by = {self.main_by!r}, use 'silo' or 'runs'")
        for name in ("reads_flagged", "compare", "every_run"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _function(getattr(self, name)))

    def flagged_it_reads(self, flagged) -> list:
        """Of the runs their resolution indicators flagged, those this study reads all the same (``reads_flagged``)."""
        return [r for r in flagged if self.reads_flagged is not None and self.reads_flagged(r)]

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
        and has at least two distinct values of the varied fields, or, with ``replicate_fills``, runs on at least
        two packings; groups come in the order of their first run.
        """
        groups: dict = {}
        for r in runs:
            p = _params(r)
            if self.admits(p):        # runs of two YADE versions never share a series
                groups.setdefault(self.key(p) + (("engine", _engine(r)),), []).append(r)
        return [g for g in groups.values() if len({self.value(_params(r)) for r in g}) >= 2
                or (self.replicate_fills and len({_params(r).packing_key() for r in g}) >= 2)]

    def main_series(self, runs) -> list:
        """The series of the largest silo (the paper-size one where there is one), among series of one
        silo the one in the paper's material (Young's modulus the default's: a series in the ``fast``
        preset's softer grains never stands for the paper), then the one with most runs (the first of
        those of equal size); [] when there is none.  With ``main_by="runs"`` the series with most runs comes
        first, then the silo (a study whose main series is its longest one, whatever other silos join it).  The
        other series are kept apart (``series``): a smaller silo never mixes into its fits."""
        series = self.series(runs)
        paper_y = SiloParams().young_modulus

        def rank(g):
            p = _params(g[0])
            silo = (p.silo_diameter, p.young_modulus == paper_y)
            return (len(g),) + silo if self.main_by == "runs" else silo + (len(g),)
        return max(series, key=rank) if series else []


def _params(item) -> SiloParams:
    return item if isinstance(item, SiloParams) else item.params


def _engine(item):
    """The YADE version of a run (None for bare parameters)."""
    meta = getattr(item, "meta", None) or {}
    return (meta.get("yade") or {}).get("version") if isinstance(meta.get("yade"), dict) else None


def series_key(study: Study) -> str:
    """The summary.json key of a study's results (its main series; ``+ "_other"``: its other series)."""
    return f"{study.name}_series"
