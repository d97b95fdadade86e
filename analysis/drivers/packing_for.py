"""Restore the committed packing of one run before it starts (``make run-yade`` calls this).

    silo-analysis packing-for [name=value ...] [results_dir=DIR] [cache_dir=DIR]

The words are those of ``yade_scripts/silo_run.py``: the ``SiloParams`` fields decide the packing
key; ``results_dir`` and ``cache_dir`` say where the cache is (as silo_run.py reads them); any
other run option (``timing=1``, ...) is ignored here.  When the cache lacks the run's packing and
``results/packings`` holds it, the packing is restored (``yade_scripts/tools/packings.py``:
about a minute per 10 000 grains, against a fill of minutes to an hour); otherwise nothing is
done and silo_run.py fills as before.  A restore that fails leaves the fill to silo_run.py.

Exit status: 0 (restored, already cached, nothing committed, or any other failure: the run then fills), 2 bad
words (silo_run.py would refuse them too).
"""
from __future__ import annotations

import os
import subprocess
import sys

from yade_scripts.contract.params import ParameterError, SiloParams
from yade_scripts.contract.words import split_words

from analysis import paths
from analysis.drivers import prog
from analysis.paths import REPO
from .study_rows import fill_command, restores, yade_env

PLACES = {"results_dir": paths.RUNS, "cache_dir": ""}


def plan(words: list) -> tuple:
    """(params, cache folder, command or [] when nothing is to be restored) for silo_run.py's words."""
    fields = set(SiloParams().to_dict())
    kept = [w for w in words if "=" not in w or w.split("=", 1)[0] in fields or w.split("=", 1)[0] in PLACES]
    values, places = split_words(kept, PLACES)
    p = SiloParams.from_dict(values)
    cache = places["cache_dir"] or paths.cache_beside(os.path.abspath(places["results_dir"]))
    cmd = fill_command(p, cache, 1)
    return p, cache, (cmd if restores(cmd) else [])


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("-h", "--help"):
        print(f"usage: {prog('packing-for')} [name=value ...] [results_dir=DIR] [cache_dir=DIR]\n\n{__doc__}")
        return 0
    try:
        p, cache, cmd = plan(argv)
    except ParameterError as exc:
        print(f"[packing] error: {exc}", file=sys.stderr, flush=True)
        return 2
    except Exception as exc:            # never in the way of the run: silo_run.py fills, and refuses bad words itself
        print(f"[packing] no restore ({type(exc).__name__}: {exc}): the run fills its packing", file=sys.stderr, flush=True)
        return 0
    if not cmd:
        return 0
    print(f"[packing] restoring the committed packing {p.packing_key()} of {p.name} into {cache} "
          f"(instead of a fill)", flush=True)
    os.makedirs(cache, exist_ok=True)
    if subprocess.run(cmd, env=yade_env(REPO, OMP_NUM_THREADS="1")).returncode != 0:
        print(f"[packing] the restore failed: {p.name} fills its packing instead", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
