"""A queue of study rows for one machine: a worker per core, each running the next row that is
not complete and that no other worker holds, until none is left.

    silo-analysis queue orifice:full friction:full single/discharge-4ds --cores 0,1
    silo-analysis queue orifice:full friction:full --status       (runs nothing)
    silo-analysis queue friction:full --rows mu0.5,mu0.1 --code /work/rows
    silo-analysis queue orifice:full --cores 0+1 --code /work/rows   (one worker, -j2)

Items are studies (``name`` or ``name:size``, size ``pilot`` by default) or table files (a path,
or one relative to ``yade_scripts/studies``); their rows are queued in the order given.  Each
worker is pinned to its cores (``taskset``) and runs YADE on as many threads: one core per worker
by default (``--cores 0,1``: two one-thread rows side by side, 1.5-1.7x one row's throughput here),
or several (``--cores 0+1``: one worker, ``-j2`` rows one after another, 1.1-1.4x one thread's
speed, ``results/benchmarks/speed``): the way to finish one row sooner when it would not finish
in one stretch on one core.  Fills run on one thread (the cost table reads a fill's CPU time
from its packing's note, which does not record threads).
A worker takes the first row in queue order that is not complete and not held (a lock file
under ``results/scratch/queue/``, naming its process; a lock whose process is gone is stale and
taken over), makes its packing if it is not cached (restored from ``results/packings`` where
committed, else filled; a packing's own lock keeps two workers from filling it twice: the other
worker moves on to a row it can start, or waits for the packing when none), then runs ``yade_scripts/silo_run.py`` on the row, which
resumes from the row's checkpoint by itself.  A row that fails is not retried by this queue
(its log says why) and the queue's exit status is 1.  A row whose run folder changed in the last
15 minutes without a lock of the queue's is left alone: it may be running outside the queue.

``--code DIR`` runs the rows with the ``yade_scripts`` of another copy of this repository, e.g. a
git worktree frozen at one commit: a checkpoint's key digests the simulation code, so rows that
span sessions must not see development edits (``yade_scripts/sim/checkpoint.py``).

Locks are ``flock`` s, passed to the YADE they guard, so a row stays held while its YADE runs even
if the queue dies, and no lock outlives its holders.  SIGTERM or Ctrl-C: each running row or fill
is sent SIGTERM (a row stops at its next scheduled checkpoint, or checkpoints at its next sample when it has no schedule), no new row or fill starts, and
the queue waits for them; the children run in sessions of their own, so a Ctrl-C reaches only the
queue.  Logs: ``<results>/../scratch/queue/<row>.log``.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time

from yade_scripts.contract import schema
from yade_scripts.contract.words import to_words

from analysis.drivers import prog
from analysis import paths, studies
from analysis.paths import REPO
from .study_rows import OTHER_RUN, ROW_ENV, SILO_RUN, Lock, fill_command, fill_only_command, in_copy, other_run_reason, \
    packing_lock, progress, queue_dir, read_table, resolve_table, restores, row_lock, row_params, status, yade_env


#: what ``Queue.next_row`` returns while the rows left wait for a packing another worker is making
WAIT = "wait"

#: a row whose run folder changed this recently, with no lock of the queue's, may be running outside it [s]
RECENT_S = 900.0

def resolve_item(item: str) -> str:
    """``study[:size]`` or a table path -> a table file."""
    name, _, size = item.partition(":")
    if name in {s.name for s in studies.STUDIES}:
        return resolve_table(name, size or "pilot")
    for path in (item, os.path.join(studies.TABLE_DIR, item), os.path.join(studies.TABLE_DIR, item + ".table")):
        if os.path.isfile(path):
            return path
    raise SystemExit(f"{item!r} is neither a study ({', '.join(s.name for s in studies.STUDIES)}, with an optional "
                     f":size) nor a table file (a path, or one under {studies.TABLE_DIR})")


def queued_rows(items: list, chosen: list = ()) -> list:
    """[(table, row, params)] in queue order; a run that two items both name is queued once;
    ``chosen``: only rows with these descriptions (each must name a row of some item)."""
    out, seen, known = [], set(), []
    for item in items:
        table = resolve_item(item)
        rows = read_table(table)[1]
        known += [r.get("description") for r in rows]
        for row in (r for r in rows if not chosen or r.get("description") in chosen):
            p = row_params(row)
            if p.name not in seen:
                seen.add(p.name)
                out.append((table, row, p))
    missing = [c for c in chosen if c not in known]
    if missing:
        raise SystemExit(f"--rows {','.join(missing)}: not a row of {', '.join(items)}; "
                         f"their rows are {', '.join(map(str, known))}")
    return out


def contract_differences(code: str) -> list:
    """The files of ``yade_scripts/contract`` that differ between this copy and ``code`` (or exist in one only)."""
    here = os.path.join(REPO, "yade_scripts", "contract")
    there = os.path.join(code, "yade_scripts", "contract")

    def files(d):
        return {f for f in os.listdir(d) if f.endswith(".py")} if os.path.isdir(d) else set()

    def read(path):
        with open(path, "rb") as fh:
            return fh.read()
    a, b = files(here), files(there)
    return sorted((a ^ b) | {f for f in a & b if read(os.path.join(here, f)) != read(os.path.join(there, f))})


def _as_cores(core) -> tuple:
    """A worker's cores: a tuple (one core may be given as its number)."""
    return tuple(core) if isinstance(core, (tuple, list)) else (core,)


def _name(core) -> str:
    """A worker's cores as its log lines name them: ``core 1``, ``cores 0+1``."""
    core = _as_cores(core)
    return f"core {core[0]}" if len(core) == 1 else "cores " + "+".join(map(str, core))


def parse_cores(text: str, n: int) -> list:
    """``--cores``: workers separated by commas, a worker's cores joined by ``+`` (``0,1``: two one-core
    workers; ``0+1``: one worker on both) -> [tuple of cores] per worker; each core once, 0 to n - 1."""
    try:
        workers = [tuple(int(c) for c in w.split("+")) for w in text.split(",") if w.strip()]
    except ValueError:
        raise SystemExit(f"--cores {text!r}: expected core numbers, workers separated by commas and a worker's "
                         "cores joined by +, e.g. 0,1 (two workers) or 0+1 (one worker on two cores)") from None
    cores = [c for w in workers for c in w]
    if not cores or len(set(cores)) != len(cores) or any(c < 0 or c >= n for c in cores):
        raise SystemExit(f"--cores {text!r}: each core once, from 0 to {n - 1} on this machine")
    return workers


class Queue:
    def __init__(self, rows: list, results: str, cores: list, code: str = REPO):
        self.rows, self.results, self.code = rows, results, code
        self.cores = [_as_cores(c) for c in cores]    # per worker: its cores
        self.cache = paths.cache_beside(results)
        self.dir = queue_dir(results)
        self.failed: set = set()
        self.warned: set = set()
        self.failed_packings: set = set()
        self.poll_s = 20.0                   # how often a worker waiting for a packing looks again [s]
        self.stopping = threading.Event()
        self.procs: dict = {}
        self.mutex = threading.RLock()       # the signal handler takes it too

    def row_lock(self, p) -> Lock:
        return row_lock(self.results, p)

    def packing_lock(self, p) -> Lock:
        return packing_lock(self.results, p)

    def active_elsewhere(self, p) -> bool:
        """Whether the row's folder (meta, progress, checkpoint) changed in the last ``RECENT_S``: a run
        started outside this queue (a study driver, another shell) holds no lock of the queue's."""
        folder = os.path.join(self.results, p.name)
        paths = [os.path.join(folder, f) for f in (schema.META, schema.PROGRESS, schema.CHECKPOINT_DIR)]
        paths.append(os.path.join(folder, schema.CHECKPOINT_DIR, "current.json"))
        times = [os.path.getmtime(f) for f in paths if os.path.exists(f)]
        if not times or time.time() - max(times) >= RECENT_S:
            return False
        try:                                   # changed, but by a run of a queue that has ended since
            return max(times) > os.path.getmtime(self.stamp(p)) + 1.0
        except FileNotFoundError:
            return True

    def stamp(self, p) -> str:
        """Written when a queue's run of the row ends."""
        return os.path.join(self.dir, f"{p.name}.ended")

    def log(self, p) -> str:
        return os.path.join(self.dir, f"{p.name}.log")

    def run_command(self, p, jobs: int = 1) -> list:
        return (["yade", "-n", "-j", str(jobs), "-x", in_copy(self.code, SILO_RUN)] + to_words(p)
                + [f"results_dir={self.results}", f"cache_dir={self.cache}"])

    def _call(self, core, cmd, log_path: str, key: str, locks=(), env=None):
        """Run ``cmd`` pinned to ``core`` (a tuple of cores: one worker's) in a session of its own (a Ctrl-C reaches the queue, which sends
        SIGTERM), its output appended to ``log_path``, holding ``locks`` while it runs; its return code, or
        None when the queue is stopping (nothing started)."""
        core = _as_cores(core)
        with open(log_path, "a") as log, self.mutex:
            if self.stopping.is_set():
                return None
            proc = subprocess.Popen(["taskset", "-c", ",".join(map(str, core))] + cmd, stdout=log,
                                    stderr=subprocess.STDOUT, env=yade_env(self.code, OMP_NUM_THREADS=str(len(core)), **(env or {})),
                                    start_new_session=True,
                                    pass_fds=tuple(lk.fd for lk in locks if lk.fd is not None))
            self.procs[key] = proc
        try:
            return proc.wait()
        finally:
            with self.mutex:
                self.procs.pop(key, None)

    def make_packing(self, core, p, locks) -> bool:
        """The row's packing, restored from ``results/packings`` where committed, else filled; False when it failed."""
        cmd = fill_command(p, self.cache, 1, self.code)       # one thread: a packing note does not say how many
        restore = restores(cmd, self.code)
        rc = self._call(core, cmd, self.log(p), f"packing {p.packing_key()}", locks)
        if self.stopping.is_set():            # stopped, not failed: nothing more starts, nothing is marked
            return False
        if rc not in (0, None) and restore:
            self.say(core, f"restoring the committed packing {p.packing_key()} failed: filling it instead")
            rc = self._call(core, fill_only_command(p, self.cache, 1, self.code), self.log(p), f"packing {p.packing_key()}", locks)
        if rc not in (0, None) and not self.stopping.is_set():
            self.say(core, f"the packing {p.packing_key()} for {p.name} failed (rc {rc}); log {self.log(p)}")
            self.failed_packings.add(p.packing_key())
        return rc == 0

    def next_row(self, core):
        """Take the first row that is not complete, failed or held; make its packing.  None when none
        is left, WAIT when the only rows left wait for a packing another worker is making."""
        waiting = False
        for _, _, p in self.rows:
            if self.stopping.is_set():
                return None
            st = status(self.results, p)
            if p.name in self.failed or st == schema.COMPLETE:
                continue
            if st == OTHER_RUN:                  # silo_run.py would refuse it: fail it before filling its packing
                self.failed.add(p.name)
                self.say(core, f"refuses {p.name}: {other_run_reason(self.results, p)}")
                continue
            if p.packing_key() in self.failed_packings:
                self.failed.add(p.name)
                continue
            if self.row_lock(p).holder() is None and self.active_elsewhere(p):
                if p.name not in self.warned:
                    self.warned.add(p.name)
                    self.say(core, f"skips {p.name}: its run folder changed in the last {RECENT_S / 60:.0f} min, "
                                   "so it may be running outside this queue (rerun the queue later to take it)")
                continue
            lock = self.row_lock(p)
            if not lock.acquire(_name(core)):
                continue
            if p.name in self.failed or status(self.results, p) == schema.COMPLETE:    # ended by another worker since we looked
                lock.release()
                continue
            if fill_command(p, self.cache, 1, self.code):
                plock = self.packing_lock(p)
                if not plock.acquire(f"{_name(core)} for {p.name}"):
                    lock.release()             # another worker is making this packing: a row that can start
                    waiting = True
                    continue
                try:
                    made = True
                    if p.packing_key() in self.failed_packings:         # failed in another worker since we looked
                        made = False
                    elif fill_command(p, self.cache, 1, self.code):     # still missing now that we hold its lock
                        self.say(core, f"packing {p.packing_key()} for {p.name}")
                        made = self.make_packing(core, p, (lock, plock))
                except BaseException:
                    lock.release()
                    raise
                finally:
                    plock.release()
                if not made:
                    lock.release()
                    if self.stopping.is_set():
                        return None
                    self.failed.add(p.name)        # its packing failed: the queue's exit status says so
                    continue
            if self.stopping.is_set():
                lock.release()
                return None
            return p, lock
        return WAIT if waiting else None

    def say(self, core, text: str) -> None:
        print(f"[queue] {time.strftime('%H:%M:%S')} {_name(core)}: {text}", flush=True)

    def worker(self, core) -> None:
        try:
            self._work(core)
        except Exception as exc:                # a worker that breaks says so and fails the queue
            self.say(core, f"stopped by {type(exc).__name__}: {exc}")
            self.failed.add(f"worker on {_name(core)}")

    def _work(self, core) -> None:
        while not self.stopping.is_set():
            taken = self.next_row(core)
            if taken is None:
                self.say(core, "no row left to take")
                return
            if taken is WAIT:                  # the rows left share a packing being made: take one once it is
                self.stopping.wait(self.poll_s)
                continue
            p, lock = taken
            try:
                self.say(core, f"runs {p.name} (log {self.log(p)})")
                t0 = time.time()
                rc = self._call(core, self.run_command(p, len(_as_cores(core))), self.log(p), p.name, (lock,),
                                env=ROW_ENV)
                if rc is None:                 # stopping: not started
                    return
                with open(self.stamp(p), "w") as fh:     # what the row's folder holds now, the queue wrote
                    fh.write(f"{time.time()}\n")
                st = status(self.results, p)
                self.say(core, f"{p.name} ended: rc {rc}, {st}, {(time.time() - t0) / 3600:.2f} h")
                if st != schema.COMPLETE and not self.stopping.is_set():
                    self.failed.add(p.name)
            finally:
                lock.release()

    def stop(self, *_):
        """No new row; SIGTERM to every running one (it stops at its next checkpoint)."""
        self.stopping.set()
        with self.mutex:
            for proc in self.procs.values():
                if proc.poll() is None:
                    proc.send_signal(signal.SIGTERM)

    def run(self) -> int:
        threads = [threading.Thread(target=self.worker, args=(c,), daemon=True) for c in self.cores]
        for t in threads:
            t.start()
        for t in threads:
            while t.is_alive():
                t.join(1.0)
        return 1 if self.failed else 0

    def status_lines(self) -> list:
        lines, done = [], 0
        for table, row, p in self.rows:
            st = status(self.results, p)
            held = self.row_lock(p).holder()
            more = progress(self.results, p) if st != schema.COMPLETE else ""
            done += st == schema.COMPLETE
            where = (f", running in a queue (process {held})" if held else
                     ", changed in the last 15 min (running outside a queue?)" if st != schema.COMPLETE
                     and self.active_elsewhere(p) else "")
            lines.append(f"[queue] {os.path.basename(table)} {row.get('description', '')}: {p.name} is {st}"
                         + where + (f" ({more})" if more else ""))
        lines.append(f"[queue] {done} of {len(self.rows)} rows complete")
        return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=prog("queue"), description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("items", nargs="+", help="studies (name or name:size) or table files, in queue order")
    ap.add_argument("--cores", default="0,1", help="the cores to run on, one worker (one row) each (default 0,1); "
                                                    "0+1: one worker on both cores, running -j2")
    ap.add_argument("--rows", default="", help="comma-separated row descriptions: queue only these")
    ap.add_argument("--results", default=paths.RUNS)
    ap.add_argument("--code", default=REPO, help="the repository copy whose yade_scripts run the rows")
    ap.add_argument("--status", action="store_true", help="list each queued row's status and run nothing")
    args = ap.parse_args(argv)
    cores = parse_cores(args.cores, os.cpu_count() or 1)
    code = os.path.abspath(args.code)
    if not os.path.isfile(in_copy(code, SILO_RUN)):
        raise SystemExit(f"--code {code}: no {os.path.relpath(SILO_RUN, REPO)} there")
    differ = contract_differences(code)
    if differ:
        raise SystemExit(f"--code {code}: its run contract differs from this copy's ({', '.join(differ)}): the queue "
                         "names rows and passes their parameters with this copy's contract, so it would not find or "
                         "start that copy's runs")
    rows = queued_rows(args.items, [r for r in args.rows.split(",") if r])
    q = Queue(rows, os.path.abspath(args.results), cores, code)
    if args.status:
        print("\n".join(q.status_lines()))
        return 0
    before = {sig: signal.signal(sig, q.stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        print(f"[queue] {len(rows)} rows, workers {', '.join(map(_name, cores))}, code {code}, results {q.results}",
              flush=True)
        return q.run()
    finally:
        for sig, handler in before.items():         # a caller in the same process (tests) gets its own back
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
