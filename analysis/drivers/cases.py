"""Named cases of one scene, run one per core and reported: what the steady bench and the stress test share,
and what every bench reads and writes of its cases (``read_meta``, ``write_csv``).

A case is a name and its ``SiloParams``; its run folder is ``<out>/runs/<name>``, its log
``<out>/logs/<name>.log``.  A case is done when its folder holds a complete run of those
parameters, or one the guard stopped (``unstable``: a verdict, not a failure to run again).
"""
from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time

from yade_scripts.contract import schema
from yade_scripts.contract.params import ParameterError, SiloParams
from yade_scripts.contract.words import to_words

from analysis.drivers import prog
from analysis import paths
from analysis.paths import REPO
from .study_rows import SILO_RUN, read_json, yade_env

ENDED = (schema.COMPLETE, schema.UNSTABLE)


def read_meta(folder: str) -> dict:
    """The run's meta.json, {} when it is missing or unreadable."""
    return read_json(os.path.join(folder, schema.META))


def write_csv(path, rows):
    """``rows`` (dicts) as a CSV file, its columns every key in the order first seen."""
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def is_done(folder: str, want: SiloParams) -> bool:
    """A run of ``want`` that ended complete or unstable (the override of the step's refusal changes
    no result: not compared)."""
    meta = read_meta(folder)
    if meta.get("status") not in ENDED:
        return False
    try:
        have = SiloParams.from_dict(meta["parameters"])
    except (ParameterError, KeyError, TypeError):
        return False
    return have.replace(accept_inaccurate_timestep=want.accept_inaccurate_timestep) == want


def run_cases(out: str, cases: dict, cores=(0, 1)) -> list:
    """Run the cases (name -> SiloParams) not done yet, one per core of ``cores`` at a time, one
    thread each; return the names whose run ended neither complete nor unstable."""
    todo = [n for n, p in cases.items() if not is_done(os.path.join(out, "runs", n), p)]
    os.makedirs(os.path.join(out, "logs"), exist_ok=True)
    procs = []
    for name in todo:
        while len([q for q in procs if q[1].poll() is None]) >= len(cores):
            time.sleep(2.0)
        busy = {q[2] for q in procs if q[1].poll() is None}
        core = next(c for c in cores if c not in busy)
        words = to_words(cases[name]) + [f"results_dir={os.path.join(out, 'runs')}",
                                         f"cache_dir={paths.CACHE}"]
        cmd = ["taskset", "-c", str(core % (os.cpu_count() or 1)), "yade", "-n", "-j", "1", "-x", SILO_RUN] + words
        log = open(os.path.join(out, "logs", f"{name}.log"), "a")
        print(f"[cases] {name} on core {core}", flush=True)
        procs.append((name, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=REPO,
                                             env=yade_env(OMP_NUM_THREADS="1")), core, log))
    for _, proc, _, log in procs:
        proc.wait()
        log.close()
    # is_done again: a folder of another run (refused by silo_run.py) may still say complete
    return [n for n in todo if not is_done(os.path.join(out, "runs", n), cases[n])]


def cases_main(argv, doc: str, cases: dict, report, out: str, tag: str) -> int:
    """The command line of a case driver: ``run | report | all [--cases a,b] [--cores 0,1] [--out DIR]``."""
    ap = argparse.ArgumentParser(prog=prog(tag), description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("run", "report", "all"))
    ap.add_argument("--cases", default="", help="comma-separated case names (default: all)")
    ap.add_argument("--cores", default="0,1", help="cores to run on, one case each at a time (default 0,1)")
    ap.add_argument("--out", default=out)
    args = ap.parse_args(argv)
    names = [n for n in args.cases.split(",") if n] or list(cases)
    unknown = set(names) - set(cases)
    if unknown:
        ap.error(f"unknown case(s) {sorted(unknown)}; known: {list(cases)}")
    rc = 0
    if args.what in ("run", "all"):
        failed = run_cases(args.out, {n: cases[n] for n in names}, [int(c) for c in args.cores.split(",")])
        if failed:
            print(f"[{tag}] ended without a verdict: {failed} (see {args.out}/logs)", file=sys.stderr)
            rc = 1
    if args.what in ("report", "all"):
        rc = report(args.out) or rc
    return rc
