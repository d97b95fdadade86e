"""Where the repository and its results are: the one definition both sides use (standard library only).

``REPO_ROOT`` is the folder above ``yade_scripts/``: a checkout's root (or site-packages for an
installed copy, where ``analysis.paths`` puts the results under the current directory instead).
An entry script run by YADE (``silo_run.py``, ``tools/packings.py``, ...) finds the root from its
own path once, to put the repository on ``sys.path`` before it can import this module; every other
path is built here.
"""
import os

#: the folder above ``yade_scripts/``
REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
#: the name of the results folder under a checkout's root
RESULTS_DIR = "results"


def results_path(*parts: str, root: str = REPO_ROOT) -> str:
    """``<root>/results/<parts...>``: runs, packings, cache, analysis, benchmarks."""
    return os.path.join(root, RESULTS_DIR, *parts)
