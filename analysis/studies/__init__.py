"""Studies as data: what each study varies, its tables, its fits and its figures.

A study is a table of runs (one per size: ``mini``, ``pilot``, ``full``; the files in
``yade_scripts/studies/``) and one entry of ``STUDIES`` saying which parameter fields it
varies, which across-run fits ``analysis.report.report`` makes of a series and which figures
``analysis.cli`` draws (``Fit`` and ``Figure`` entries: the functions themselves).  A *series* is a group of runs that agree on every field of
``PHYSICS_FIELDS`` except the varied ones, share one flow mode (steady flow at constant head, or
free discharges) and have at least two distinct values of the varied fields.  The study driver (``python -m analysis.drivers.study NAME``), the
report and the CLI iterate this registry; nothing else knows the studies by name.

Each study is a module of this package holding its entry (``STUDY``), its fits, their markdown and
its figures: ``orifice``, ``friction``, ``head``; ``common`` holds what they share, ``base`` the
``Study`` entry itself.
"""
from __future__ import annotations

from analysis.studies import friction, head, orifice
from analysis.studies.base import PHYSICS_FIELDS, SIZES, TABLE_DIR, Figure, Fit, Study, series_key

__all__ = ["PHYSICS_FIELDS", "SIZES", "STUDIES", "TABLE_DIR", "Figure", "Fit", "Study", "get", "series_key"]

STUDIES = (orifice.STUDY, friction.STUDY, head.STUDY)


def get(name: str) -> Study:
    for s in STUDIES:
        if s.name == name:
            return s
    raise KeyError(f"no study {name!r}; studies: {[s.name for s in STUDIES]}")
