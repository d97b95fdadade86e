"""Resumable studies with yade-batch: run the rows of a study table whose run is not complete.

    python -m analysis.drivers.study orifice --size pilot --jobs 1 --results results/runs
    python -m analysis.drivers.study friction --status          (each row's status; runs nothing)
    python -m analysis.drivers.study yade_scripts/studies/orifice-mini.table
    python -m analysis.drivers.study friction --size full --rows mu0.5,mu0.1   (those rows only)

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
import json
import os
import shlex
import subprocess
import sys
import warnings

from yade_scripts.contract import identity, schema
from yade_scripts.contract.params import ParameterError, SiloParams
from yade_scripts.command_words import check_types
from yade_scripts.contract.words import params_from_cells, parse_value, to_words

from analysis import studies

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SILO_RUN = os.path.join(REPO, "yade_scripts", "silo_run.py")


class Row(dict):
    """One row of a table, column -> cell text, that knows its line in the table file (``line``)."""
    line = 0


def read_table(path):
    """(header, rows): a yade-batch table, rows as ``Row`` dicts column -> cell text.  A file that cannot be
    read, a line shlex cannot split, a column named twice or a row of another length than the header is
    refused (SystemExit naming the file and the line)."""
    rows, header = [], None
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.read().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise SystemExit(f"{path}: cannot be read as a table ({getattr(exc, 'strerror', None) or exc})") from None
    for number, line in enumerate(lines, start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            words = shlex.split(line)
        except ValueError as exc:
            raise SystemExit(f"{path}, line {number}: {exc}: {line}") from None
        if header is None:
            twice = sorted({w for w in words if words.count(w) > 1})
            if twice:
                raise SystemExit(f"{path}, line {number}: column(s) {', '.join(twice)} named twice")
            header = words
            continue
        if len(words) != len(header):
            raise SystemExit(f"{path}, line {number}: {len(words)} values for {len(header)} columns "
                             f"({' '.join(header)}): {line}")
        row = Row(zip(header, words))
        row.line = number
        rows.append(row)
    return header, distinct_rows(path, rows)


def distinct_rows(path, rows: list) -> list:
    """``rows``, refused (SystemExit naming both rows) when two of them are one run: the same identity,
    or the same folder (an explicit ``run_name``).  A row whose parameters are bad is left to ``row_params``."""
    seen = {}
    for row in rows:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                p = row_params(row)
        except (ParameterError, TypeError, ValueError):
            continue
        for what, key in (("identity", p.identity()), ("folder", p.name)):
            if (what, key) in seen:
                raise SystemExit(f"{path}: rows {seen[what, key]!r} and {row.get('description', '?')!r} are one run "
                                 f"({what} {key}): a study table's rows must differ in a field of the run's identity")
            seen[what, key] = row.get("description", "?")
    return rows


def check_row(table: str, row) -> SiloParams:
    """``row_params(row)``, or SystemExit naming the table, the row's line and description, and the value
    (of the wrong type too: ``command_words.check_types``).  Its warnings are for the loop that lists it."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            check_types({k: parse_value(v) for k, v in row.items()})
            return row_params(row)
    except (ParameterError, TypeError, ValueError) as exc:
        where = f"line {row.line}" if getattr(row, "line", 0) else "row"
        raise SystemExit(f"{table}, {where} ({row.get('description', '?')}): {exc}") from None


def row_params(row) -> SiloParams:
    """One table row as parameters (``description`` and yade-batch's ``!`` columns are not)."""
    return params_from_cells(row)


def resolve_table(study: str, size: str = "pilot") -> str:
    """A study name of the registry (with its size), or a path to a table file."""
    try:
        return studies.get(study).table_path(size)
    except KeyError as exc:
        if os.path.isfile(study):
            return study
        raise SystemExit(f"{study!r} is neither a study nor a table file: {exc.args[0]}") from None


def select_rows(table: str, rows: list, chosen: list) -> list:
    """The rows of ``table`` whose description is in ``chosen``, in the table's order."""
    known = [r.get("description") for r in rows]
    unknown = [c for c in chosen if c not in known]
    if unknown:
        raise SystemExit(f"--rows {','.join(unknown)}: not a row of {table}; its rows are {', '.join(map(str, known))}")
    return [r for r in rows if r.get("description") in chosen]


def read_json(path) -> dict:
    """A JSON object from a file, {} when it is missing, unreadable or not an object."""
    try:
        with open(path) as fh:
            out = json.load(fh)
        return out if isinstance(out, dict) else {}
    except (OSError, json.JSONDecodeError):
        return {}


def other_run_reason(results_dir, p: SiloParams) -> str:
    """Why ``p``'s folder is refused (``status`` gave ``OTHER_RUN``): the fields that differ."""
    try:
        identity.check_folder(os.path.join(results_dir, p.name), p)
    except identity.IdentityMismatch as exc:
        return str(exc)
    return "it holds this run now"


#: the status of a row whose folder holds a run of another identity (never run over, never taken as done)
OTHER_RUN = "another run"


def status(results_dir, p: SiloParams) -> str:
    """The status of ``p``'s run folder: its ``meta.json`` status when it holds ``p``'s run (its identity),
    ``missing`` when there is none, ``OTHER_RUN`` when it holds another run."""
    try:
        meta = identity.check_folder(os.path.join(results_dir, p.name), p)
    except identity.IdentityMismatch:
        return OTHER_RUN
    return "missing" if meta is None else str(meta.get("status", "unknown"))


def progress(results_dir, p: SiloParams) -> str:
    """How far an unfinished row got: its checkpoint and its last progress line ('' when neither)."""
    folder = os.path.join(results_dir, p.name)
    cur = read_json(os.path.join(folder, schema.CHECKPOINT_DIR, "current.json"))
    prog = read_json(os.path.join(folder, schema.PROGRESS))
    resumes = len(read_json(os.path.join(folder, schema.META)).get("resumes") or [])
    out = []
    if cur:
        out.append(f"checkpoint at discharge t = {cur.get('discharge_time_s', float('nan')):.4g} s "
                   f"(step {cur.get('iter')}, written {cur.get('written')}): resumes from there")
    if prog:
        seen = f"last seen at discharge t = {prog.get('time_s', float('nan')):.4g} s"
        if "discharged" in prog:         # a resume's own first record has no fraction yet
            seen += f", {100 * prog['discharged']:.1f} % discharged"
        out.append(seen)
    if resumes:
        out.append(f"resumed {resumes} time(s)")
    return "; ".join(out)


def yade_env(code: str = REPO, **extra) -> dict:
    """The environment of a YADE process: the repository root (``code``: the copy whose
    ``yade_scripts`` run) first on PYTHONPATH."""
    path = os.environ.get("PYTHONPATH")
    return dict(os.environ, PYTHONPATH=code + (os.pathsep + path if path else ""), **extra)


PACKINGS_TOOL = os.path.join(REPO, "yade_scripts", "tools", "packings.py")
PACKINGS_DIR = os.path.join(REPO, "results", "packings")


def fill_command(p: SiloParams, cache: str, jobs: int, code: str = REPO) -> list:
    """The command that makes a row's packing: restored from ``results/packings`` where one was
    committed (``yade_scripts/tools/packings.py``), else filled; nothing when it is in the cache.
    ``code``: the repository copy whose scripts run (a frozen worktree for study rows)."""
    base = os.path.join(cache, f"packing-{p.packing_key()}")
    if os.path.exists(base + ".yade.gz") and os.path.exists(base + ".json"):     # cached as sim.packing reads it
        return []
    committed = os.path.join(PACKINGS_DIR, f"packing-{p.packing_key()}.npz")
    if os.path.exists(committed):
        return ["yade", "-n", "-j", str(jobs), "-x", _in(code, PACKINGS_TOOL), "restore", committed, cache]
    return _fill(p, cache, jobs, code)


def _in(code: str, path: str) -> str:
    """``path`` (a file of this repository) in the repository copy ``code``."""
    return os.path.join(code, os.path.relpath(path, REPO))


def _fill(p: SiloParams, cache: str, jobs: int, code: str = REPO) -> list:
    return (["yade", "-n", "-j", str(jobs), "-x", _in(code, SILO_RUN)] + to_words(p)
            + [f"cache_dir={cache}", "fill_only=1"])


def row_lock(results: str, p: SiloParams):
    """The row's lock of the row queue (``analysis.drivers.queue``): a driver that runs the row holds it too."""
    from .queue import Lock             # the queue imports this module
    return Lock(os.path.join(os.path.dirname(results), "scratch", "queue", f"{p.name}.lock"))


def make_packing(p: SiloParams, cache: str, jobs: int, code: str = REPO, prefix=(), **run) -> int:
    """Run ``fill_command`` (after ``prefix``, e.g. ``taskset -c 1``; ``run``: more arguments of
    ``subprocess.run``); a committed packing that fails to restore is filled instead.  Raises
    CalledProcessError when the fill fails."""
    cmd = fill_command(p, cache, jobs, code)
    env = yade_env(code, OMP_NUM_THREADS=str(jobs))
    if cmd and cmd[5] == _in(code, PACKINGS_TOOL):
        if subprocess.run(list(prefix) + cmd, env=env, **run).returncode == 0:
            return 0
        print(f"[study] restoring the committed packing {p.packing_key()} failed: filling it instead", flush=True)
        cmd = _fill(p, cache, jobs, code)
    if cmd:
        subprocess.run(list(prefix) + cmd, check=True, env=env, **run)
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (its own print the usage block before them)."""

    def error(self, message):
        self.exit(2, f"[study] error: {' '.join(message.split())} (see --help)\n")


def main(argv=None):
    ap = _Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study", help=f"a study ({', '.join(s.name for s in studies.STUDIES)}) or a table file")
    ap.add_argument("--size", default="pilot", choices=studies.SIZES, help="which table of the study (default pilot)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--results", default=os.path.join(REPO, "results", "runs"))
    ap.add_argument("--status", action="store_true", help="list each row's status and run nothing")
    ap.add_argument("--rows", default="", help="comma-separated row descriptions: run (or list) only these, "
                    "e.g. to give each core its own row of one table")
    args = ap.parse_args(argv)
    table = resolve_table(args.study, args.size)
    results = os.path.abspath(args.results)
    cache = os.path.join(os.path.dirname(results), "cache")
    header, rows = read_table(table)
    chosen = [r for r in args.rows.split(",") if r]
    if chosen:
        rows = select_rows(table, rows, chosen)
    for row in rows:                # every row's parameters, before anything is listed or run
        check_row(table, row)
    pending, held, locks, other = [], [], [], []      # locks: the rows this driver runs, held until it ends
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
            if args.status or not lock.acquire(f"study driver {os.path.basename(table)}"):
                holder = lock.holder()
            else:
                locks.append(lock)
        if holder is not None:
            more = (more + "; " if more else "") + f"held by the row queue, process {holder}: not run here"
            held.append(p.name)
        print(f"[study] {row.get('description', p.name)}: {p.name} is {st}" + (f" ({more})" if more else ""))
        if st != schema.COMPLETE and holder is None:
            pending.append((row, p))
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
    built = set()
    for row, p in pending:          # one packing at a time, before the parallel jobs
        if p.packing_key() in built:
            continue
        built.add(p.packing_key())
        make_packing(p, cache, args.jobs)
    scratch = os.path.join(os.path.dirname(results), "scratch")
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
    cmd = ["yade-batch", "-j", str(args.jobs), "--log", log, pend_path, SILO_RUN]
    print("[study] " + " ".join(cmd), flush=True)
    # a copy of silo_run.py finds the package too; yade-batch holds the rows' locks while it runs
    rc = subprocess.run(cmd, env=yade_env(), pass_fds=tuple(lk.fd for lk in locks)).returncode
    for lk in locks:
        lk.release()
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
