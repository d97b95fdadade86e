"""What the YADE tier may spend: timeouts from the machine's measured speed, and YADE slots.

No verdict of the tier depends on wall time.  A timeout is a safety net against a hung process,
never a check: ``timeout(base)`` is ``base`` (seconds the job needs on a fast day, with room)
times the machine's time factor times ``SAFETY``.  The time factor is measured once per test run
by ``calibrate.py`` (a fixed amount of contact work: ``FAST_GRAIN_STEPS_PER_S`` over the rate
measured, at least 1) or given as ``SILO_TIME_FACTOR`` (CI may set it).

Heavy YADE processes never outnumber the cores: a test module holds ``yade_slots(n)`` (file locks
shared by the xdist workers) for as long as it runs YADE; the MPI and cluster modules and the
precision tier, which run several processes at once, hold every slot they start processes for.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
#: the calibration's rate on a fast day of this machine (one thread; estimated 2026-12-20 from the
#: 2.3-2.8e5 measured while the default run ran 3.1 times slower than its committed run did)
FAST_GRAIN_STEPS_PER_S = 8.0e5
#: headroom of every timeout over the time a job needs on a day of the measured speed
SAFETY = 2.5
#: how many heavy YADE processes may run at once (the cores, unless SILO_YADE_SLOTS says)
SLOTS = max(1, int(os.environ.get("SILO_YADE_SLOTS") or os.cpu_count() or 1))
SLOT_DIR = os.path.join(tempfile.gettempdir(), f"silo-yade-slots-{os.getuid()}")

_factor = None
_held_here = 0          # slots this process holds (a taker in a process that holds all of them takes none)
_mine: set = set()      # the slot files this process holds (flock would let it take one of them twice)


def measure_factor() -> float:
    """The time factor of this machine now: ``SILO_TIME_FACTOR``, else from one calibration run."""
    given = os.environ.get("SILO_TIME_FACTOR")
    if given:
        return max(1.0, float(given))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    try:
        proc = subprocess.run(["yade", "-n", "-j", "1", "-x", os.path.join(HERE, "calibrate.py")], capture_output=True,
                              text=True, timeout=900, env=env)
        line = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1]
        rate = float(json.loads(line)["grain_steps_per_s"])
    except (OSError, subprocess.SubprocessError, IndexError, ValueError, KeyError) as exc:
        print(f"[budget] speed calibration failed ({type(exc).__name__}): time factor 4", file=sys.stderr)
        return 4.0
    return max(1.0, FAST_GRAIN_STEPS_PER_S / rate)


def set_factor(value: float) -> None:
    global _factor
    _factor = float(value)


def factor() -> float:
    global _factor
    if _factor is None:
        _factor = measure_factor()
    return _factor


def timeout(base_s: float) -> float:
    """The safety net of a job that needs about ``base_s`` seconds on a fast day."""
    return base_s * factor() * SAFETY


def _slot_dir() -> str:
    os.makedirs(SLOT_DIR, exist_ok=True)
    return SLOT_DIR


def _slot_files():
    return [os.path.join(_slot_dir(), f"slot-{i}") for i in range(SLOTS)]


@contextlib.contextmanager
def yade_slots(n: int = 1):
    """Hold ``n`` of the ``SLOTS`` YADE slots (at most all of them) while the block runs.

    Slots are taken all at once or not at all (a taker never holds part of what it asks for while it
    waits), and takers of several queue behind a mutex: no two takers can each hold what the other
    waits for.  A process that holds every slot (a module that holds them all) takes none more."""
    global _held_here
    if _held_here >= SLOTS:
        yield 0
        return
    n = max(1, min(n, SLOTS))
    held = None
    mutex = open(os.path.join(_slot_dir(), "mutex"), "w") if n > 1 else None
    try:
        if mutex is not None:
            fcntl.flock(mutex, fcntl.LOCK_EX)
        while held is None:
            held = _take(n)
            if held is None:
                time.sleep(0.2)
        if mutex is not None:
            mutex.close()
            mutex = None
        _held_here += len(held)
        try:
            yield len(held)
        finally:
            _held_here -= len(held)
    finally:
        if mutex is not None:
            mutex.close()
        for fh in held or []:
            _mine.discard(fh.name)
            fh.close()


def _take(n: int):
    """``n`` slot files locked by this process, or None (and none kept) when fewer are free."""
    got = []
    for path in _slot_files():
        if len(got) == n:
            break
        if path in _mine:
            continue
        fh = open(path, "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            got.append(fh)
        except BlockingIOError:
            fh.close()
    if len(got) < n:
        for fh in got:
            fh.close()
        return None
    for fh in got:
        _mine.add(fh.name)
    return got


def popen(cmd, slots: int = 1, **kwargs) -> subprocess.Popen:
    """``subprocess.Popen`` once ``slots`` YADE slots are held; ``finish(proc)`` (or the process object's
    end) gives them back."""
    stack = contextlib.ExitStack()
    stack.enter_context(yade_slots(slots))
    try:
        proc = subprocess.Popen(cmd, **kwargs)
    except BaseException:
        stack.close()
        raise
    proc.silo_slots = stack
    return proc


def release(proc) -> None:
    """Give back the slots ``popen`` took for ``proc``."""
    stack = getattr(proc, "silo_slots", None)
    if stack is not None:
        stack.close()
        proc.silo_slots = None


def free_slots() -> int:
    """How many slots no process holds now (a probe: it takes and gives back each free one)."""
    free = 0
    for path in _slot_files():
        with open(path, "w") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                free += 1
            except BlockingIOError:
                pass
    return free
