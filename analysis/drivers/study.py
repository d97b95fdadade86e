"""Resumable studies with yade-batch: run the rows of a study table whose run is not complete.

    silo-analysis study orifice --size pilot --jobs 1 --results results/runs
    silo-analysis study friction --status          (each row's status; runs nothing)
    silo-analysis study yade_scripts/studies/orifice-mini.table
    silo-analysis study friction --size full --rows mu0.5,mu0.1   (those rows only)

The study name is looked up in ``analysis.studies.STUDIES`` (which table each size
uses); a path to a table file is accepted too.  A row's run folder is
``<results>/<SiloParams.name>`` (the name is derived from its parameters), so a complete
run is never run again and an unfinished one is rerun: it resumes from its checkpoint when it
has one (``silo_run.py`` does that by itself), and ``--status`` shows how far it got.  Packings are built first, one at
a time (``yade_scripts/silo_run.py ... fill_only=1``), so parallel jobs never fill the same
packing twice; a packing committed under ``results/packings`` is restored instead of refilled
(``yade_scripts/tools/packings.py``).  YADE is launched with the repository root on ``PYTHONPATH`` so that its
scripts import ``yade_scripts.contract``.  yade-batch shows its status page on
http://localhost:9080 while it runs.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys

from yade_scripts.contract import schema

from analysis.drivers import prog
from analysis import paths, studies
from .study_rows import OTHER_RUN, ROW_ENV, SILO_RUN, check_row, make_packing, other_run_reason, progress, read_table, \
    resolve_table, row_lock, row_params, select_rows, status, yade_env


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (its own print the usage block before them)."""

    def error(self, message):
        self.exit(2, f"[study] error: {' '.join(message.split())} (see --help)\n")


def parser() -> argparse.ArgumentParser:
    ap = _Parser(prog=prog("study"), description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study", help=f"a study ({', '.join(s.name for s in studies.STUDIES)}) or a table file")
    ap.add_argument("--size", default="pilot", choices=studies.SIZES, help="which table of the study (default pilot)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--results", default=paths.RUNS)
    ap.add_argument("--status", action="store_true", help="list each row's status and run nothing")
    ap.add_argument("--rows", default="", help="comma-separated row descriptions: run (or list) only these, "
                    "e.g. to give each core its own row of one table")
    return ap


def list_rows(table: str, rows: list, results: str, listing: bool):
    """Say each row's status; (pending [(row, params)], held, locks, other): the rows to run, those the
    row queue holds, the locks of the rows this driver runs (taken unless ``listing``; held until it
    ends) and the rows whose folders hold other runs."""
    pending, held, locks, other = [], [], [], []
    for row in rows:
        p = row_params(row)
        st = status(results, p)
        if st == OTHER_RUN:
            print(f"[study] {row.get('description', p.name)}: refused: {other_run_reason(results, p)}", file=sys.stderr)
            other.append(p.name)
            continue
        more = progress(results, p) if st != schema.COMPLETE else ""
        holder = None
        if st != schema.COMPLETE:
            lock = row_lock(results, p)
            if listing or not lock.acquire(f"study driver {os.path.basename(table)}"):
                holder = lock.holder()
            else:
                locks.append(lock)
        if holder is not None:
            more = (more + "; " if more else "") + f"held by the row queue, process {holder}: not run here"
            held.append(p.name)
        print(f"[study] {row.get('description', p.name)}: {p.name} is {st}" + (f" ({more})" if more else ""))
        if st != schema.COMPLETE and holder is None:
            pending.append((row, p))
    return pending, held, locks, other


def run_batch(table: str, header: list, pending: list, locks: list, results: str, jobs: int, chosen: list) -> int:
    """Make the pending rows' packings, one at a time, then run the rows with yade-batch (holding
    ``locks`` while it runs); its return code."""
    cache = paths.cache_beside(results)
    built = set()
    for row, p in pending:          # one packing at a time, before the parallel jobs
        if p.packing_key() in built:
            continue
        built.add(p.packing_key())
        make_packing(p, cache, jobs)
    scratch = paths.scratch_beside(results)
    os.makedirs(scratch, exist_ok=True)
    name = os.path.splitext(os.path.basename(table))[0] + ("." + "+".join(chosen) if chosen else "")
    pend_path = os.path.join(scratch, f"{name}.pending.table")
    cols = list(header) + ["results_dir", "cache_dir"]
    with open(pend_path, "w") as fh:
        fh.write(" ".join(cols) + "\n")
        for row, p in pending:
            # yade-batch evaluates each cell as Python: paths go in as string literals
            fh.write(" ".join([row[c] for c in header] + [repr(results), repr(cache)]) + "\n")
    log = os.path.join(scratch, f"{name}.@.log")
    cmd = ["yade-batch", "-j", str(jobs), "--log", log, pend_path, SILO_RUN]
    print("[study] " + " ".join(cmd), flush=True)
    # a copy of silo_run.py finds the package too; yade-batch holds the rows' locks while it runs
    rc = subprocess.run(cmd, env=yade_env(**ROW_ENV), pass_fds=tuple(lk.fd for lk in locks)).returncode
    for lk in locks:
        lk.release()
    return rc


def main(argv=None):
    args = parser().parse_args(argv)
    table = resolve_table(args.study, args.size)
    results = os.path.abspath(args.results)
    header, rows = read_table(table)
    chosen = [r for r in args.rows.split(",") if r]
    if chosen:
        rows = select_rows(table, rows, chosen)
    for row in rows:                # every row's parameters, before anything is listed or run
        check_row(table, row)
    pending, held, locks, other = list_rows(table, rows, results, args.status)
    note = f", {len(held)} held by the row queue" if held else ""
    note += f", {len(other)} refused (their folders hold other runs)" if other else ""
    if args.status:
        print(f"[study] {table}: {len(rows) - len(pending) - len(held) - len(other)} of {len(rows)} rows complete{note}")
        return 2 if other else 0
    if not pending and other:
        return 2
    if not pending:
        print("[study] every run is complete; nothing to do" if not held else
              f"[study] nothing to run here: the rows left are held by the row queue ({', '.join(held)})")
        return 1 if held else 0
    rc = run_batch(table, header, pending, locks, results, args.jobs, chosen)
    left = [p.name for _, p in pending if status(results, p) != schema.COMPLETE]
    if left or held:
        print(f"[study] incomplete after the batch: {left + held} (rerun the target to resume"
              + ("; held by the row queue: " + ", ".join(held) if held else "") + ")", file=sys.stderr)
        return 1
    return rc


def command(argv=None) -> int:
    """``main`` as a command: a refusal (a bad table, row, value or argument) is one line
    ``[study] error: ...`` on stderr and exit status 2."""
    try:
        return main(argv)
    except SystemExit as exc:
        if not isinstance(exc.code, str):
            raise
        print(f"[study] error: {exc.code}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(command())
