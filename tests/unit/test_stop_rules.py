"""The discharge's stop rules (``yade_scripts/sim/loop.py``: one table, no YADE needed to check it).

Each rule is checked on a stand-in run just short of and just past its threshold; the table's
names are the schema's stop reasons, so a complete run's ``stop_reason`` is always one of them.
"""
import types

import pytest

from yade_scripts.contract import schema
from yade_scripts.contract.params import SiloParams
from yade_scripts.sim import loop


def _run(**changes):
    p = SiloParams(**{"stop_discharged_fraction": 0.75, "stop_time": 1.0, "clog_time": 0.2, **changes})
    run = types.SimpleNamespace(p=p, ids=[1, 2, 3], last_exit=(0.5, 10), rows=[{}] * 7, error=float("inf"))
    run.steady_error = lambda: run.error
    return run


def test_the_rules_are_the_schema_stop_reasons():
    assert sorted(n for n, _ in loop.STOP_RULES) == sorted(schema.STOP_REASONS)


def test_nothing_stops_a_flowing_run_before_its_limits():
    assert loop.stop_reason(_run(), 0.6, 0.5) is None


@pytest.mark.parametrize("why, run, t, frac", [
    ("discharged_fraction", _run(), 0.6, 0.75),
    ("stop_time", _run(), 1.0, 0.5),
    ("empty", types.SimpleNamespace(**{**vars(_run()), "ids": []}), 0.6, 0.5),
    ("clogged", _run(), 0.7, 0.5),          # nothing crossed since t = 0.5: 0.2 s = clog_time
])
def test_each_rule_stops_the_run_at_its_threshold(why, run, t, frac):
    assert loop.stop_reason(run, t, frac) == why


def test_the_clog_rule_waits_for_clog_time_and_is_off_at_zero():
    assert loop.stop_reason(_run(), 0.69, 0.5) is None
    assert loop.stop_reason(_run(clog_time=0.0, stop_time=10.0), 5.0, 0.5) is None


def test_the_relative_error_rule_is_read_every_20_samples_of_steady_flow():
    run = _run(feed=True, stop_relative_error=0.02, stop_discharged_fraction=1.0)
    run.error = 0.019
    run.rows = [{}] * 39
    assert loop.stop_reason(run, 0.6, 0.5) is None          # not a multiple of 20 samples
    run.rows = [{}] * 40
    assert loop.stop_reason(run, 0.6, 0.5) == "relative_error"
    run.error = 0.021
    assert loop.stop_reason(run, 0.6, 0.5) is None


def test_the_first_rule_that_holds_names_the_stop():
    # past the fraction and the time at once: the table's order decides
    assert loop.stop_reason(_run(), 1.5, 0.8) == "discharged_fraction"


def test_an_interrupt_starts_without_a_signal():
    assert loop.Interrupt().signum is None


def test_a_forced_run_stops_when_its_lid_comes_down_to_two_grain_diameters():
    run = _run(surcharge_pressure=1e3, timestep_fraction=0.25)
    d = run.p.grain_diameter
    run.rows = [{"lid_height_m": 2.01 * d}]
    assert loop.stop_reason(run, 0.6, 0.5) is None
    run.rows = [{"lid_height_m": 1.99 * d}]
    assert loop.stop_reason(run, 0.6, 0.5) == "lid_down"
    run.rows = [{}]                                  # no lid: the rule never fires
    assert loop.stop_reason(run, 0.6, 0.5) is None


def test_the_time_left_of_a_free_discharge_is_read_at_its_flow_rate_now():
    """A column that speeds up (a surcharge) after a slow start: the fraction left at the recent rate, not at the
    mean since the opening; before five samples, and for no flow, the mean since the opening."""
    n0, dt = 1000, 0.01
    times = [dt * i for i in range(1, 101)]
    fracs = [0.3 * (t / 1.0) ** 2 for t in times]      # d frac/dt = 0.6 t: 0.6 /s at t = 1 s
    run = _run(stop_discharged_fraction=0.9, stop_time=10.0)
    run.rows = [{"time_s": t, "grains_inside": n0 * (1 - f)} for t, f in zip(times, fracs)]
    run.n0 = n0
    rate = loop.recent_fraction_rate(run, 1.0, 0.3)
    assert rate == pytest.approx(0.6 * (1 - loop.RECENT_SHARE / 2), rel=0.02)   # the mean slope over [0.8, 1] s
    # the mean since the opening (0.3 /s) would say 2 s of flow left; the rate now about 1.1 s
    assert (0.9 - 0.3) / rate == pytest.approx(1.11, rel=0.02)
    assert loop.recent_fraction_rate(run, 1.0, fracs[-1]) is not None
    run.rows = run.rows[:4]
    assert loop.recent_fraction_rate(run, 0.04, fracs[3]) is None                 # fewer than five samples
    run.rows = [{"time_s": t, "grains_inside": n0} for t in times]
    assert loop.recent_fraction_rate(run, 1.0, 0.0) is None                       # nothing flows


def test_the_progress_line_of_a_free_discharge_gives_the_time_left_at_the_rate_now():
    """``progress_line`` on a stand-in run: 1 s of flow in 100 s of wall time, nothing for 0.5 s and then 0.6 /s,
    30 % discharged: 1 s of flow to 90 %, 100 s of wall time, where the mean since the opening (0.3 /s) said 200 s."""
    n0 = 1000
    times = [0.01 * i for i in range(1, 101)]
    fracs = [max(0.0, 0.3 * (t - 0.5) / 0.5) for t in times]       # nothing for 0.5 s, then 0.6 /s
    run = _run(stop_discharged_fraction=0.9, stop_time=10.0)
    run.rows = [{"time_s": t, "grains_inside": n0 * (1 - f)} for t, f in zip(times, fracs)]
    run.n0, run.wall_time, run._w_segment, run._w_stretch, run._steps_stretch = n0, 100.0, 0.0, 0.0, 0
    run.sim_iter = lambda: 1000
    run.resolution = types.SimpleNamespace(progress_text=lambda: "res")
    run.grain_steps_per_second = lambda spent, partial=False: 1.0e5
    line = loop.progress_line(run, 1.0, fracs[-1], 0.0)
    eta_min = float(line.rsplit("ETA ", 1)[1].split()[0])
    assert eta_min == pytest.approx(100.0 * (0.9 - 0.3) / 0.6 / 60, rel=0.02)   # at 0.6 /s: 1 s of flow, 100 s
    assert "discharged  30.0 %" in line
