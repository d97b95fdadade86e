"""Study rows as the drivers see them: a table read into rows and parameters, a row's status, its
packing, its lock.

The study driver (``study``), the row queue (``queue``), the SLURM driver (``slurm``) and the cost
table (``costs``) share these, so a row is read, named, judged complete and locked the same way by
each:

* tables: ``read_table`` (a yade-batch table, refused with the file and line where it is bad),
  ``row_params``, ``check_row``, ``resolve_table`` (a study name of ``analysis.studies`` or a path);
* status: ``status`` of a row's run folder, by identity (``yade_scripts.contract.identity``): its
  ``meta.json`` status when it holds the row's run, ``missing`` when there is none, ``OTHER_RUN``
  when it holds another run; ``progress`` says how far an unfinished one got;
* packings: ``fill_command`` (nothing when cached, a restore of a committed packing, else a fill),
  ``make_packing``, ``yade_env`` and the scripts YADE runs (``SILO_RUN``, ``PACKINGS_TOOL``);
* locks: ``Lock`` (an ``flock`` on a file naming its holder), ``row_lock`` and ``packing_lock``
  under ``<scratch>/queue``, where the queue and the study driver both look.
"""
from __future__ import annotations

import fcntl
import json
import os
import shlex
import subprocess
import time
import warnings

from yade_scripts.command_words import check_types
from yade_scripts.contract import identity, schema
from yade_scripts.contract.params import ParameterError, SiloParams
from yade_scripts.contract.words import params_from_cells, parse_value, to_words

from analysis import paths, studies
from analysis.paths import REPO

#: the run script of one row (and of a fill: ``fill_only=1``)
SILO_RUN = os.path.join(REPO, "yade_scripts", "silo_run.py")
#: the tool that restores a committed packing into a cache
PACKINGS_TOOL = os.path.join(REPO, "yade_scripts", "tools", "packings.py")

#: the status of a row whose folder holds a run of another identity (never run over, never taken as done)
OTHER_RUN = "another run"

#: ``Lock.acquire`` tries this often, this far apart [s], before it calls a lock held: ``Lock.holder``
#: probes with a shared lock for a moment, which must not turn a free row away
ACQUIRE_TRIES, ACQUIRE_RETRY_S = 3, 0.02


# --- tables ---------------------------------------------------------------------------------------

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


# --- status ---------------------------------------------------------------------------------------

def other_run_reason(results_dir, p: SiloParams) -> str:
    """Why ``p``'s folder is refused (``status`` gave ``OTHER_RUN``): the fields that differ."""
    try:
        identity.check_folder(os.path.join(results_dir, p.name), p)
    except identity.IdentityMismatch as exc:
        return str(exc)
    return "it holds this run now"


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


# --- packings and the commands YADE runs ----------------------------------------------------------

#: what a study row's YADE process gets beyond ``yade_env``: glibc's malloc on transparent huge pages (with the
#: kernel's THP on ``madvise``, as Debian's is).  Measured on the bare silo, one repeat each, interleaved
#: (results/benchmarks/speed, "Levers at size"): 1.08x at 3k grains, 1.19x at 12k, 1.33x at 23k, growing with
#: the scene as the memory-bound share of a step does.  The physics is untouched: two short scenes (a free
#: discharge with every log, a steady flow) wrote every data file byte for byte the same with and without it;
#: meta.json's resolution summary differed in the last digit of one value (a numpy reduction over arrays
#: placed elsewhere).  Fills and the default run keep glibc's defaults (their committed bytes are compared).
ROW_ENV = {"GLIBC_TUNABLES": "glibc.malloc.hugetlb=1"}


def yade_env(code: str = REPO, **extra) -> dict:
    """The environment of a YADE process: the repository root (``code``: the copy whose
    ``yade_scripts`` run) first on PYTHONPATH."""
    path = os.environ.get("PYTHONPATH")
    return dict(os.environ, PYTHONPATH=code + (os.pathsep + path if path else ""), **extra)


def in_copy(code: str, path: str) -> str:
    """``path`` (a file of this repository) in the repository copy ``code``."""
    return os.path.join(code, os.path.relpath(path, REPO))


def packing_file(p: SiloParams, folder: str, ext: str) -> str:
    """The file of ``p``'s packing in ``folder`` (a cache or the committed packings): ``packing-<key><ext>``."""
    return os.path.join(folder, f"packing-{p.packing_key()}{ext}")


def committed_packing(p: SiloParams) -> str:
    """Where ``p``'s packing is when it is committed (``results/packings``; it may not be)."""
    return packing_file(p, paths.PACKINGS, ".npz")


def fill_command(p: SiloParams, cache: str, jobs: int, code: str = REPO) -> list:
    """The command that makes a row's packing: restored from ``results/packings`` where one was
    committed (``yade_scripts/tools/packings.py``), else filled; nothing when it is in the cache.
    ``code``: the repository copy whose scripts run (a frozen worktree for study rows)."""
    base = packing_file(p, cache, "")
    if os.path.exists(base + ".yade.gz") and os.path.exists(base + ".json"):     # cached as sim.packing reads it
        return []
    committed = committed_packing(p)
    if os.path.exists(committed):
        return ["yade", "-n", "-j", str(jobs), "-x", in_copy(code, PACKINGS_TOOL), "restore", committed, cache]
    return fill_only_command(p, cache, jobs, code)


def fill_only_command(p: SiloParams, cache: str, jobs: int, code: str = REPO) -> list:
    """The command that fills a row's packing (``silo_run.py ... fill_only=1``), never a restore."""
    return (["yade", "-n", "-j", str(jobs), "-x", in_copy(code, SILO_RUN)] + to_words(p)
            + [f"cache_dir={cache}", "fill_only=1"])


def restores(cmd: list, code: str = REPO) -> bool:
    """Whether ``cmd`` (of ``fill_command``) restores a committed packing rather than fills one."""
    return bool(cmd) and cmd[5] == in_copy(code, PACKINGS_TOOL)


def make_packing(p: SiloParams, cache: str, jobs: int, code: str = REPO, prefix=(), **run) -> int:
    """Run ``fill_command`` (after ``prefix``, e.g. ``taskset -c 1``; ``run``: more arguments of
    ``subprocess.run``); a committed packing that fails to restore is filled instead.  Raises
    CalledProcessError when the fill fails."""
    cmd = fill_command(p, cache, jobs, code)
    env = yade_env(code, OMP_NUM_THREADS=str(jobs))
    if restores(cmd, code):
        if subprocess.run(list(prefix) + cmd, env=env, **run).returncode == 0:
            return 0
        print(f"[study] restoring the committed packing {p.packing_key()} failed: filling it instead", flush=True)
        cmd = fill_only_command(p, cache, jobs, code)
    if cmd:
        subprocess.run(list(prefix) + cmd, check=True, env=env, **run)
    return 0


# --- locks ----------------------------------------------------------------------------------------

class Lock:
    """An exclusive ``flock`` on a lock file, held while its descriptor is open: the kernel lets it go
    when every process holding it ends (the queue passes it to the YADE it starts, so a row stays held
    while its YADE runs, even if the queue dies), so a lock is never stale.  The file names its holder."""

    def __init__(self, path: str):
        self.path = path
        self.fd = None

    def holder(self):
        """The process that holds the lock (as its file says; 0 when unreadable), None when it is free."""
        if self.fd is not None:
            return os.getpid()
        try:
            fd = os.open(self.path, os.O_RDONLY)
        except FileNotFoundError:
            return None
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                try:
                    return int(os.pread(fd, 64, 0).split()[0])
                except (ValueError, IndexError):
                    return 0
            return None
        finally:
            os.close(fd)

    def acquire(self, note: str = "") -> bool:
        os.makedirs(os.path.dirname(self.path), exist_ok=True)
        fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
        for attempt in range(ACQUIRE_TRIES):      # ``holder`` probes with a brief shared lock: try again
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if attempt == ACQUIRE_TRIES - 1:
                    os.close(fd)
                    return False
                time.sleep(ACQUIRE_RETRY_S)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {note}\n".encode(), 0)
        self.fd = fd
        return True

    def release(self) -> None:
        if self.fd is not None:
            fd, self.fd = self.fd, None
            os.close(fd)                      # a child that inherited it holds it until it ends


def queue_dir(results: str) -> str:
    """The row queue's folder of the runs folder ``results``: its locks, logs and stamps."""
    return os.path.join(paths.scratch_beside(results), "queue")


def row_lock(results: str, p: SiloParams) -> Lock:
    """The row's lock of the row queue (``analysis.drivers.queue``): a driver that runs the row holds it too."""
    return Lock(os.path.join(queue_dir(results), f"{p.name}.lock"))


def packing_lock(results: str, p: SiloParams) -> Lock:
    """The lock of the row's packing: one worker makes it, the others wait or take another row."""
    return Lock(os.path.join(queue_dir(results), f"packing-{p.packing_key()}.lock"))
