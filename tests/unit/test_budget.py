"""The YADE tier's budget: slots that keep heavy YADE processes within the cores, and timeouts that scale."""
import os
import subprocess
import sys

import pytest

REGRESSION = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "regression")
sys.path.insert(0, REGRESSION)
import budget  # noqa: E402


@pytest.fixture
def slots(tmp_path, monkeypatch):
    monkeypatch.setattr(budget, "SLOT_DIR", str(tmp_path / "slots"))
    monkeypatch.setattr(budget, "SLOTS", 2)
    return budget


def _held_elsewhere(b, n):
    """A child process that holds ``n`` slots until its stdin closes."""
    code = (f"import sys; sys.path.insert(0, {REGRESSION!r}); import budget; budget.SLOT_DIR = {b.SLOT_DIR!r}; "
            f"budget.SLOTS = 2\nwith budget.yade_slots({n}):\n    print('held', flush=True); sys.stdin.read()")
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_slots_held_by_another_process_are_not_free_and_come_back_when_it_ends(slots):
    assert slots.free_slots() == 2
    other = _held_elsewhere(slots, 1)
    assert slots.free_slots() == 1
    with slots.yade_slots(1) as n:
        assert n == 1 and slots.free_slots() == 0
    assert slots.free_slots() == 1
    other.stdin.close()
    other.wait(timeout=60)
    assert slots.free_slots() == 2


def test_a_process_that_holds_every_slot_takes_none_more_and_two_takers_in_one_process_hold_two(slots):
    with slots.yade_slots(2):
        with slots.yade_slots(1) as inner:          # a module holds them all: its own YADE runs take none
            assert inner == 0
    assert slots.free_slots() == 2
    with slots.yade_slots(1), slots.yade_slots(1) as second:
        assert second == 1 and slots.free_slots() == 0
    assert slots.free_slots() == 2


def test_a_taker_of_every_slot_holds_them_all_and_asks_for_no_more_than_there_are(slots):
    with slots.yade_slots(5) as n:
        assert n == 2 and slots.free_slots() == 0
    assert slots.free_slots() == 2


def test_timeouts_scale_with_the_measured_factor_and_the_environment_overrides_it(monkeypatch):
    monkeypatch.setattr(budget, "_factor", None)
    monkeypatch.setenv("SILO_TIME_FACTOR", "3")
    assert budget.factor() == 3.0
    assert budget.timeout(100) == pytest.approx(300 * budget.SAFETY)
    monkeypatch.setattr(budget, "_factor", None)
    monkeypatch.setenv("SILO_TIME_FACTOR", "0.2")                # a fast machine never shortens a net
    assert budget.factor() == 1.0


def test_a_taker_of_several_holds_none_while_it_waits(slots, monkeypatch):
    """All or nothing: with one slot held elsewhere, a taker of two keeps the free one free while it waits, so a
    taker of one elsewhere (or a seed that needs it) is never shut out by a half-held pair."""
    import threading
    other = _held_elsewhere(slots, 1)
    tried, took, probed = threading.Event(), threading.Event(), threading.Event()
    real_sleep = slots.time.sleep

    def sleep(s):                       # the taker tried, found too few, and waits: held there while the test
        tried.set()                     # probes (a probe during a try would see the slot it tries for a moment)
        probed.wait(timeout=60)
        real_sleep(0.01)
    monkeypatch.setattr(slots.time, "sleep", sleep)

    def take():
        with slots.yade_slots(2):
            took.set()
    t = threading.Thread(target=take, daemon=True)
    t.start()
    assert tried.wait(timeout=60)
    assert slots.free_slots() == 1 and not took.is_set()
    probed.set()
    other.stdin.close()
    other.wait(timeout=60)
    assert took.wait(timeout=60)
    t.join(timeout=60)
    assert slots.free_slots() == 2


def test_the_precision_seeds_take_a_slot_each_and_give_every_one_back(slots, tmp_path, monkeypatch):
    import precision
    fake = tmp_path / "yade"
    fake.write_text("#!/bin/sh\nsleep 0.2\n")
    fake.chmod(0o755)
    monkeypatch.setattr(precision, "yade_executable", lambda: str(fake))
    folders = precision.run_seeds(str(tmp_path / "root"), [101, 102, 103], jobs=2)
    assert [os.path.basename(f) for f in folders] == ["seed101", "seed102", "seed103"]
    assert slots.free_slots() == 2 and budget._held_here == 0
    fake.write_text("#!/bin/sh\nexit 3\n")                       # a seed that fails: reported, slots given back
    with pytest.raises(RuntimeError, match="seed 201 .* failed, rc 3"):
        precision.run_seeds(str(tmp_path / "root2"), [201], jobs=2)
    assert slots.free_slots() == 2 and budget._held_here == 0


def test_with_one_slot_the_precision_seeds_run_one_at_a_time(slots, tmp_path, monkeypatch):
    """One slot (``SILO_YADE_SLOTS=1``, or one core to use): the seed that holds it must not carry the next seed
    along (a process that holds every slot takes none more), so the seeds run one after the other."""
    import precision
    monkeypatch.setattr(slots, "SLOTS", 1)
    log = tmp_path / "log"
    fake = tmp_path / "yade"
    fake.write_text(f"#!/bin/sh\necho start >> {log}\nsleep 0.3\necho end >> {log}\n")
    fake.chmod(0o755)
    monkeypatch.setattr(precision, "yade_executable", lambda: str(fake))
    precision.run_seeds(str(tmp_path / "root"), [101, 102, 103], jobs=2)
    assert log.read_text().split() == ["start", "end"] * 3
    assert slots.free_slots() == 1 and budget._held_here == 0


def _tickets(b):
    return [x for x in os.listdir(b.SLOT_DIR) if x.startswith("ticket-")]


def _taker_elsewhere(b, n):
    """A child process that takes ``n`` slots (waiting its turn), prints 'held' and ends."""
    code = (f"import sys; sys.path.insert(0, {REGRESSION!r}); import budget; budget.SLOT_DIR = {b.SLOT_DIR!r}; "
            f"budget.SLOTS = 2\nwith budget.yade_slots({n}):\n    print('held', flush=True)")
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)


def _take_in_thread(b, n):
    """An event set once a thread of this process holds ``n`` slots (it gives them back at once)."""
    import threading
    took = threading.Event()

    def take():
        with b.yade_slots(n):
            took.set()
    threading.Thread(target=take, daemon=True).start()
    return took


def test_takers_are_served_in_the_order_they_asked(slots):
    """A taker of every slot that waits is not passed by a taker of one that asked later, although a slot is free
    (the worker that asks again the moment it gives a slot back starved the MPI and precision tiers)."""
    import threading
    import time
    other = _held_elsewhere(slots, 1)
    took = threading.Event()

    def take_all():
        with slots.yade_slots(2):
            took.set()
            time.sleep(0.5)
    t = threading.Thread(target=take_all, daemon=True)
    t.start()
    while not _tickets(slots):
        time.sleep(0.01)
    later = _taker_elsewhere(slots, 1)
    while len(_tickets(slots)) < 2:                       # the later taker is in line
        assert later.poll() is None, "the later taker took the free slot without waiting in line"
        time.sleep(0.01)
    time.sleep(1.0)                                       # five of its polls: it stays behind the taker of two
    assert later.poll() is None and not took.is_set()
    other.stdin.close()
    other.wait(timeout=60)
    assert took.wait(timeout=60)
    out, _ = later.communicate(timeout=60)                # served once the taker of two is done
    assert out.strip() == "held"
    t.join(timeout=60)


def test_a_ticket_left_by_a_killed_taker_does_not_block_the_line(slots):
    os.makedirs(slots.SLOT_DIR, exist_ok=True)
    open(os.path.join(slots.SLOT_DIR, "ticket-000000000001"), "w").close()     # nobody holds its lock
    with open(os.path.join(slots.SLOT_DIR, "counter"), "w") as fh:
        fh.write("1")
    with slots.yade_slots(1) as n:
        assert n == 1
    assert _tickets(slots) == []


def test_a_holder_that_asks_again_is_not_queued_behind_a_taker_that_waits_for_its_slot(slots):
    """Nested takers (``with yade_slots(1), yade_slots(1)``) while another process waits in line for every slot:
    the holder takes the free slot at once (behind the waiting taker it would wait for ever)."""
    import time
    with slots.yade_slots(1):
        waiter = _taker_elsewhere(slots, 2)
        while not _tickets(slots):
            time.sleep(0.01)
        assert _take_in_thread(slots, 1).wait(timeout=30)
    out, _ = waiter.communicate(timeout=60)
    assert out.strip() == "held"


def test_a_waiting_process_gives_back_the_slots_of_its_ended_children(slots):
    """A process that waits for a slot while one of its own YADE processes has ended gives that slot back: the
    precision tier waits for its second seed's slot while its first seed may be done."""
    other = _held_elsewhere(slots, 1)
    child = slots.popen([sys.executable, "-c", "pass"], 1)    # ends at once; nobody calls release() for it
    child.wait(timeout=60)
    assert _take_in_thread(slots, 1).wait(timeout=30)
    assert child.silo_slots is None
    other.stdin.close()
    other.wait(timeout=60)
