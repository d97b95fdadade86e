"""The machine's row queue: every row not complete runs once, pinned, with the chosen code; locks
keep two workers off one row and one packing; a failed row is not retried; SIGTERM reaches rows."""
import json
import os
import shutil
import signal
import subprocess
import threading
import time

import pytest

from analysis import paths, studies
from analysis.drivers import queue, study_rows
from yade_scripts.contract.words import split_words
from yade_scripts.contract.params import SiloParams


def _mark(results, p, status):
    os.makedirs(os.path.join(results, p.name), exist_ok=True)
    with open(os.path.join(results, p.name, "meta.json"), "w") as fh:
        json.dump({"status": status, "parameters": p.to_dict()}, fh)


def _cache(results, p):
    cache = os.path.join(os.path.dirname(results), "cache")
    os.makedirs(cache, exist_ok=True)
    for ext in (".yade.gz", ".json"):
        open(os.path.join(cache, f"packing-{p.packing_key()}{ext}"), "w").close()


class FakeRuns:
    """Stands in for YADE: a run command marks its row with ``outcome(p)``; records every command."""

    def __init__(self, results, outcome=lambda p: "complete", block=None, pair=False, fill_gate=None, fill_rc=0,
                 rows=()):
        """``pair``: each run waits until a second run has started (two workers, however loaded the machine)."""
        self.results, self.outcome, self.block = results, outcome, block
        self.pair, self.runs_started = (threading.Event() if pair else None), 0
        self.fill_gate, self.fill_rc, self.rows = fill_gate, fill_rc, rows
        self.calls, self.lock, self.procs = [], threading.Lock(), []

    def packing_params(self, cmd):
        """A restore command names its packing file: the first queued row with that packing."""
        key = os.path.basename(cmd[-2])[len("packing-"):-len(".npz")]
        return next(p for _, _, p in self.rows if p.packing_key() == key)

    def params(self, cmd):
        values, _ = split_words([w for w in cmd if "=" in w], {"results_dir": "", "cache_dir": "", "fill_only": "0"})
        return SiloParams.from_dict(values)

    def popen(self, cmd, stdout=None, stderr=None, env=None, **kw):
        runs = self
        fill = "fill_only=1" in cmd or "restore" in cmd

        class Proc:
            def __init__(self):
                self.signals, self.kw = [], kw
                with runs.lock:
                    runs.calls.append((cmd, env))
                    if len(runs.calls) > 50:
                        raise AssertionError("the queue keeps starting rows")
                    if not fill:
                        runs.runs_started += 1
                        if runs.pair is not None and runs.runs_started >= 2:
                            runs.pair.set()
                self.p = runs.packing_params(cmd) if fill and "restore" in cmd else runs.params(cmd)

            def wait(self):
                if fill:
                    if runs.fill_gate is not None:
                        runs.fill_gate.wait(30)
                    if self.signals:                 # YADE stopped by SIGTERM ends with -15
                        return -15
                    if runs.fill_rc == 0:
                        _cache(runs.results, self.p)
                    return runs.fill_rc
                if runs.block is not None:
                    runs.block.wait(30)
                if runs.pair is not None:
                    runs.pair.wait(30)
                st = runs.outcome(self.p) if not self.signals else "interrupted"
                _mark(runs.results, self.p, st)
                return 0 if st == "complete" else 1

            def poll(self):
                return None

            def send_signal(self, sig):
                self.signals.append(sig)
        proc = Proc()
        self.procs.append(proc)
        return proc


def _stop_once_started(q, fake, gate, before_release=None):
    """Run ``q`` in a thread, stop it as soon as its first process starts, then open ``gate``; the
    queue must end.  ``before_release``: checks made while the process is still held."""
    t = threading.Thread(target=q.run)
    t.start()
    for _ in range(1500):                  # bounds of 30 s: a loaded machine may stall a thread for seconds
        if fake.procs:
            break
        time.sleep(0.02)
    q.stop()
    if before_release:
        before_release()
    gate.set()
    t.join(30)
    assert not t.is_alive()


@pytest.fixture(autouse=True)
def no_real_processes(monkeypatch):
    """No test of the queue may start YADE: a test that forgets its fake fails instead."""
    def refuse(*a, **kw):
        raise AssertionError(f"a test started a real process: {a[0] if a else kw}")
    monkeypatch.setattr(subprocess, "Popen", refuse)
    monkeypatch.setattr(subprocess, "run", refuse)


@pytest.fixture
def frozen(tmp_path):
    """A second copy of the repository's scripts (a frozen worktree), as far as the queue looks."""
    code = tmp_path / "frozen"
    shutil.copytree(os.path.join(paths.REPO, "yade_scripts", "contract"), code / "yade_scripts" / "contract",
                    ignore=shutil.ignore_patterns("__pycache__"))
    (code / "yade_scripts" / "silo_run.py").write_text("")
    return str(code)


def test_every_row_not_complete_runs_once_pinned_with_the_chosen_code(tmp_path, monkeypatch, frozen):
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot", "orifice-pilot.table"])      # one table named twice: queued once
    assert len(rows) == 3
    params = [p for _, _, p in rows]
    _mark(results, params[0], "complete")
    fake = FakeRuns(results, rows=rows)
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    handlers = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    assert queue.main(["orifice:pilot", "--cores", "0,1", "--results", results, "--code", frozen]) == 0
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == handlers   # given back
    fills = [c for c, _ in fake.calls if "fill_only=1" in c or "restore" in c]
    runs = [(c, e) for c, e in fake.calls if c not in fills]
    assert len(fills) == 1                                      # the pilot rows share one packing, made once
    assert fills[0][:3] == ["taskset", "-c", fills[0][2]]
    assert sorted(fake.params(c).name for c, _ in runs) == sorted(p.name for p in params[1:])
    for proc in fake.procs:
        assert proc.kw["start_new_session"] and len(proc.kw["pass_fds"]) >= 1    # its own session, holding its lock
    for cmd, env in runs:
        assert cmd[:3] == ["taskset", "-c", cmd[2]] and cmd[2] in ("0", "1")
        assert cmd[3:8] == ["yade", "-n", "-j", "1", "-x"] and cmd[8] == os.path.join(frozen, "yade_scripts", "silo_run.py")
        assert env["PYTHONPATH"].split(os.pathsep)[0] == frozen and env["OMP_NUM_THREADS"] == "1"
        assert f"results_dir={results}" in cmd
    q = queue.Queue(rows, results, [0])
    assert all(q.row_lock(p).holder() is None for p in params)                       # every lock released


def test_a_worker_on_two_cores_runs_two_thread_yade_pinned_to_both(tmp_path, monkeypatch, frozen):
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot"])
    fake = FakeRuns(results, rows=rows)
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert queue.main(["orifice:pilot", "--cores", "0+1", "--results", results, "--code", frozen]) == 0
    assert len(fake.calls) == 1 + len(rows)                     # one packing, then every row, one after another
    for cmd, env in fake.calls:
        fill = "fill_only=1" in cmd or "restore" in cmd
        assert cmd[:3] == ["taskset", "-c", "0,1"] and cmd[3:5] == ["yade", "-n"]
        assert cmd[5:7] == ["-j", "1" if fill else "2"]       # a fill on one thread: its note records no threads
        assert env["OMP_NUM_THREADS"] == "2"
    assert all(study_rows.status(results, p) == "complete" for _, _, p in rows)
    assert queue.parse_cores("0,1", 2) == [(0,), (1,)] and queue.parse_cores("1+0", 2) == [(1, 0)]


def test_a_held_row_or_packing_is_skipped_and_a_stale_lock_taken_over(tmp_path, monkeypatch):
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["friction:full"], ["mu0.5", "mu0.1", "mu0.2"])
    p5, p1, p2 = (p for _, _, p in rows)
    q = queue.Queue(rows, results, [0])
    held = q.row_lock(p5)
    assert held.acquire("another worker")                  # this process holds mu0.5
    assert q.packing_lock(p1).acquire("another worker")    # and is making mu0.1's packing
    stale = q.row_lock(p2)
    os.makedirs(os.path.dirname(stale.path), exist_ok=True)
    with open(stale.path, "w") as fh:
        fh.write("999999999 a worker that died\n")          # a lock file nobody holds
    fake = FakeRuns(results, rows=rows)
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    taken = q.next_row(0)
    assert taken is not None and taken[0] == p2             # mu0.5 held, mu0.1's packing held: mu0.2
    assert taken[1].holder() == os.getpid()
    assert q.row_lock(p1).holder() is None                  # the row skipped for its packing was let go
    assert q.next_row(0) is queue.WAIT                      # nothing else can start before mu0.1's packing
    q.packing_lock(p1).release()
    _cache(results, p1)
    assert q.next_row(0)[0] == p1                           # then mu0.1 can
    assert q.next_row(0) is None                            # and nothing is left to take


def test_a_failed_row_is_not_retried_and_the_queue_says_so(tmp_path, monkeypatch):
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot"])
    bad = rows[0][2]
    for _, _, p in rows:
        _cache(results, p)
    fake = FakeRuns(results, outcome=lambda p: "failed" if p == bad else "complete")
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    q = queue.Queue(rows, results, [0])
    assert q.run() == 1
    ran = [fake.params(c).name for c, _ in fake.calls]
    assert ran.count(bad.name) == 1 and len(ran) == 3
    assert q.failed == {bad.name}


def test_stop_sends_sigterm_to_running_rows_and_starts_no_new_one(tmp_path, monkeypatch):
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot"])
    for _, _, p in rows:
        _cache(results, p)
    gate = threading.Event()
    fake = FakeRuns(results, block=gate)
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    q = queue.Queue(rows, results, [0])
    _stop_once_started(q, fake, gate)
    assert len(fake.procs) == 1 and fake.procs[0].signals      # the running row got SIGTERM
    assert study_rows.status(results, rows[0][2]) == "interrupted"   # and is not counted complete
    assert all(study_rows.status(results, p) == "missing" for _, _, p in rows[1:])


def test_bad_arguments_are_refused_by_name(tmp_path, frozen):
    with pytest.raises(SystemExit, match="--cores '0,0'"):
        queue.main(["orifice", "--cores", "0,0", "--status"])
    with pytest.raises(SystemExit, match=r"--cores '999999': each core once, from 0 to"):
        queue.main(["orifice", "--cores", "999999", "--status"])
    with pytest.raises(SystemExit, match=r"--cores '0\+0': each core once"):
        queue.main(["orifice", "--cores", "0+0", "--status"])
    with pytest.raises(SystemExit, match=r"--cores '0\+x': expected core numbers"):
        queue.main(["orifice", "--cores", "0+x", "--status"])
    with pytest.raises(SystemExit, match="no yade_scripts/silo_run.py there"):
        queue.main(["orifice", "--code", str(tmp_path), "--status"])
    assert queue.main(["orifice", "--code", frozen, "--status"]) == 0
    with open(os.path.join(frozen, "yade_scripts", "contract", "params.py"), "a") as fh:
        fh.write("# edited\n")
    with pytest.raises(SystemExit, match=r"its run contract differs from this copy's \(params.py\)"):
        queue.main(["orifice", "--code", frozen, "--status"])
    with pytest.raises(SystemExit, match=r"--rows mu0\.6: not a row of friction:full"):
        queue.main(["friction:full", "--rows", "mu0.6", "--status"])
    with pytest.raises(SystemExit, match="'nope' is neither a study"):
        queue.main(["nope", "--status"])
    assert queue.resolve_item("single/discharge-4ds").endswith(os.path.join("single", "discharge-4ds.table"))
    assert queue.resolve_item("friction:full") == studies.get("friction").table_path("full")


def test_a_row_running_outside_the_queue_is_left_alone(tmp_path, monkeypatch):
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot"])
    for _, _, p in rows:
        _cache(results, p)
    busy, idle = rows[0][2], rows[1][2]
    _mark(results, busy, "running")                      # written just now by a process the queue does not know
    _mark(results, idle, "interrupted")
    old = time.time() - 2 * queue.RECENT_S
    os.utime(os.path.join(results, idle.name, "meta.json"), (old, old))     # interrupted long ago
    q = queue.Queue(rows, results, [0])
    taken = q.next_row(0)
    assert taken is not None and taken[0] == idle


def test_a_worker_that_breaks_fails_the_queue(tmp_path, monkeypatch):
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot"])
    for _, _, p in rows:
        _cache(results, p)

    def no_taskset(*a, **kw):
        raise FileNotFoundError("taskset")
    monkeypatch.setattr(subprocess, "Popen", no_taskset)
    q = queue.Queue(rows, results, [0])
    assert q.run() == 1 and q.failed == {"worker on core 0"}
    assert all(q.row_lock(p).holder() is None for _, _, p in rows)      # its lock released


def test_a_worker_waits_for_the_shared_packing_instead_of_leaving(tmp_path, monkeypatch):
    """Rows sharing one packing: the worker that is not making it waits, then takes a row."""
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot"])
    gate = threading.Event()                                # the packing takes a while
    fake = FakeRuns(results, pair=True, fill_gate=gate, rows=rows)     # a row runs until the other worker runs one
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    q = queue.Queue(rows, results, [0, 1])
    q.poll_s = 0.05
    t = threading.Thread(target=q.run)
    t.start()
    threading.Event().wait(0.5)
    gate.set()
    t.join(30)
    fills = [c for c, _ in fake.calls if "fill_only=1" in c or "restore" in c]
    assert not t.is_alive() and len(fills) == 1
    cores = {c[2] for c, _ in fake.calls if c not in fills}
    assert cores == {"0", "1"}                              # both workers ran rows


def test_a_lock_is_exclusive_between_threads_and_processes_and_never_stale(tmp_path):
    path = str(tmp_path / "q" / "row.lock")
    wins, start = [], threading.Barrier(8)

    def grab():
        lk = study_rows.Lock(path)
        start.wait()
        if lk.acquire("t"):
            wins.append(lk)
    for _ in range(20):                                     # eight threads race for it, twenty times
        threads = [threading.Thread(target=grab) for _ in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert len(wins) == 1
        wins.pop().release()
    held = study_rows.Lock(path)
    assert held.acquire("parent") and study_rows.Lock(path).holder() == os.getpid()

    def in_child(fn) -> int:
        pid = os.fork()
        if pid == 0:
            os._exit(fn())
        return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
    assert in_child(lambda: 1 if study_rows.Lock(path).acquire("child") else 0) == 0      # another process: refused
    held.release()
    assert study_rows.Lock(path).holder() is None                # released with its descriptor: never stale
    assert in_child(lambda: 0 if study_rows.Lock(path).acquire("child") else 1) == 0      # and the child gets it
    assert study_rows.Lock(path).holder() is None                # which ended with the child


def test_stop_during_a_packing_starts_no_row(tmp_path, monkeypatch, capsys):
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot"])
    gate = threading.Event()
    fake = FakeRuns(results, fill_gate=gate, rows=rows)
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    q = queue.Queue(rows, results, [0])

    def fill_signalled():                                   # stopped while the packing is being made
        assert fake.procs and fake.procs[0].signals         # the fill got SIGTERM
    _stop_once_started(q, fake, gate, fill_signalled)
    assert len(fake.procs) == 1                             # and no row started after it
    assert not q.failed and not q.failed_packings           # stopped is not failed
    assert "failed" not in capsys.readouterr().out


def test_a_row_the_queue_itself_ran_is_not_taken_for_one_running_elsewhere(tmp_path, monkeypatch):
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot"])
    for _, _, p in rows:
        _cache(results, p)
    gate = threading.Event()
    fake = FakeRuns(results, block=gate)
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    q = queue.Queue(rows, results, [0])
    _stop_once_started(q, fake, gate)                       # the row checkpoints and stops: interrupted
    first = rows[0][2]
    assert study_rows.status(results, first) == "interrupted"
    again = queue.Queue(rows, results, [0])                 # a queue restarted at once takes it again
    assert again.next_row(0)[0] == first


def test_a_row_finished_while_a_worker_took_its_lock_is_not_run_again(tmp_path, monkeypatch):
    """Status is read before the lock is taken: a row another worker completes in between (it held the
    lock, marked the row complete, let go) must not start a second time (found as a flaky CI failure)."""
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot"])
    first = rows[0][2]
    _cache(results, first)
    real = study_rows.Lock.acquire

    def acquire(self, note=""):
        ok = real(self, note)
        if ok and self.path.endswith(f"{first.name}.lock"):
            _mark(results, first, "complete")            # the other worker's run ended just now
        return ok
    monkeypatch.setattr(study_rows.Lock, "acquire", acquire)
    q = queue.Queue(rows, results, [0])
    p, lock = q.next_row(0)
    try:
        assert p.name == rows[1][2].name
        assert q.row_lock(first).holder() is None       # the finished row's lock was let go
    finally:
        lock.release()


def test_a_packing_made_while_a_worker_took_its_lock_is_not_made_again(tmp_path, monkeypatch):
    """The cache is read before the packing lock is taken: a packing another worker finishes in between
    must be used as it is, with no command run (found as a CI failure: an empty command was started)."""
    results = str(tmp_path / "runs")
    rows = queue.queued_rows(["orifice:pilot"])
    first = rows[0][2]
    real = study_rows.Lock.acquire

    def acquire(self, note=""):
        ok = real(self, note)
        if ok and self.path.endswith(f"packing-{first.packing_key()}.lock"):
            _cache(results, first)                      # the other worker's packing landed just now
        return ok
    monkeypatch.setattr(study_rows.Lock, "acquire", acquire)
    fake = FakeRuns(results, rows=rows)
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    q = queue.Queue(rows, results, [0])
    p, lock = q.next_row(0)
    try:
        assert p.name == first.name and fake.calls == []       # the row is taken, nothing was started
        assert q.packing_lock(first).holder() is None
    finally:
        lock.release()


def test_a_row_or_packing_failed_while_a_worker_took_its_lock_is_not_tried_again(tmp_path, monkeypatch):
    """Failure is read before the locks are taken: a row another worker failed in between, or a packing
    whose fill failed in between, must not start again (each is a set the workers share)."""
    rows = queue.queued_rows(["orifice:pilot"])
    first, second = rows[0][2], rows[1][2]
    real = study_rows.Lock.acquire

    def queue_where(results, lock_name, fail):
        q = queue.Queue(rows, results, [0])

        def acquire(self, note=""):
            ok = real(self, note)
            if ok and self.path.endswith(lock_name):
                fail(q)                                     # the other worker's run or fill failed just now
            return ok
        monkeypatch.setattr(study_rows.Lock, "acquire", acquire)
        return q
    fake = FakeRuns(str(tmp_path / "a" / "runs"), rows=rows)
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    _cache(fake.results, first)                              # the packing is there: only the row's lock matters
    q = queue_where(fake.results, f"{first.name}.lock", lambda q: q.failed.add(first.name))
    p, lock = q.next_row(0)
    lock.release()
    assert p.name == second.name and fake.calls == [] and q.row_lock(first).holder() is None
    fake = FakeRuns(str(tmp_path / "b" / "runs"), rows=rows)
    monkeypatch.setattr(subprocess, "Popen", fake.popen)
    q = queue_where(fake.results, f"packing-{first.packing_key()}.lock",
                    lambda q: q.failed_packings.add(first.packing_key()))
    assert q.next_row(0) is None and fake.calls == []       # every pilot row shares the failed packing
    assert {p.name for _, _, p in rows} <= q.failed
    assert all(q.row_lock(p).holder() is None for _, _, p in rows) and q.packing_lock(first).holder() is None


def test_a_lock_probed_by_holder_at_that_moment_is_still_acquired(tmp_path, monkeypatch):
    """``holder`` takes a shared lock for a moment; an acquire in that moment waits it out."""
    path = str(tmp_path / "q" / "row.lock")
    first = study_rows.Lock(path)
    assert first.acquire("before")                         # the lock file exists, free
    first.release()
    fd = os.open(path, os.O_RDONLY)
    import fcntl
    fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)          # a probe in progress
    slept = []

    def sleep(s):                                           # the probe ends while acquire waits its first retry
        if not slept:
            os.close(fd)
        slept.append(s)
    monkeypatch.setattr(study_rows.time, "sleep", sleep)
    lk = study_rows.Lock(path)
    try:
        assert lk.acquire("worker") and slept == [study_rows.ACQUIRE_RETRY_S]
    finally:
        lk.release()
    held = study_rows.Lock(path)
    assert held.acquire("holder")
    try:
        assert not study_rows.Lock(path).acquire("worker")          # an exclusive holder still refuses
    finally:
        held.release()


def test_a_failed_packing_fails_the_queue_and_starts_none_of_its_rows(tmp_path, monkeypatch, capsys):
    results = str(tmp_path / "runs")
    for chosen in ([], ["Do5mm"]):                          # three rows on the packing, or one (the last scanned)
        rows = queue.queued_rows(["orifice:pilot"], chosen)
        fake = FakeRuns(results, fill_rc=3, rows=rows)
        monkeypatch.setattr(subprocess, "Popen", fake.popen)
        monkeypatch.setattr(os, "cpu_count", lambda: 2)
        assert queue.main(["orifice:pilot", "--cores", "0", "--results", results, "--rows", ",".join(chosen)]) == 1
        (fill, _), = fake.calls                             # the pilot rows' one packing (not committed): filled once
        assert "fill_only=1" in fill and "failed (rc 3)" in capsys.readouterr().out
