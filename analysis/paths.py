"""Where the repository and its results are (one definition for the drivers).

In a checkout (or an editable install) the results are the repository's ``results/``.  Installed
outside a checkout (``pip install .``: the package in site-packages, no ``results/`` beside it), a
driver that needs a results folder uses ``./results`` under the current directory instead, as
``RESULTS`` says; the study tables are the installed ``yade_scripts`` package's
(``analysis.studies.TABLE_DIR``).

A runs folder (``results/runs`` or one a driver is given) has its cache and its scratch beside it
(``<runs>/../cache``, ``<runs>/../scratch``), as ``yade_scripts/silo_run.py`` places the cache:
``cache_beside`` and ``scratch_beside`` say where.
"""
import os

from yade_scripts.contract.paths import REPO_ROOT, RESULTS_DIR, results_path

#: the repository root (the folder above ``analysis/`` and ``yade_scripts/``), ``yade_scripts.contract.paths``
REPO = REPO_ROOT
#: the folder above ``analysis/`` holds ``results/``: a checkout, not an installed copy
IN_CHECKOUT = os.path.isdir(results_path())
#: the committed results: run folders, packings, studies, benchmarks; outside a checkout ``./results``
RESULTS = results_path() if IN_CHECKOUT else os.path.abspath(RESULTS_DIR)
RUNS = os.path.join(RESULTS, "runs")
#: the committed packings (``packing-<key>.npz``), restored instead of refilled
PACKINGS = os.path.join(RESULTS, "packings")
#: the benchmarks' tables and figures (one folder per bench)
BENCHMARKS = os.path.join(RESULTS, "benchmarks")
#: what the study rows cost (``costs.csv``, ``README.md``)
STUDY_RESULTS = os.path.join(RESULTS, "studies")


def cache_beside(runs: str) -> str:
    """The packing cache of the runs folder ``runs``: ``<runs>/../cache``."""
    return os.path.join(os.path.dirname(runs), "cache")


def scratch_beside(runs: str) -> str:
    """The scratch folder of the runs folder ``runs`` (locks, logs, batch tables): ``<runs>/../scratch``."""
    return os.path.join(os.path.dirname(runs), "scratch")


#: the packing cache of the committed runs (``results/cache``, not committed)
CACHE = cache_beside(RUNS)
