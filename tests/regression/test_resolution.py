"""The run knows when it is inaccurate: one small case of each kind that must be flagged or stopped, and one not.

A tiny steady flow (Ds 10 mm, Do 6 mm, head 5 mm, about 430 grains, 0.05 s) with the paper's
material is accurate by its own indicators at the default step; the same scene at 1.5 t_R is
flagged for too few steps per contact (on the steady bench a grain blew out of the column
there after 1.8 s), soft grains for their overlap, elastic frictionless grains at 1.0 t_R are stopped by the
energy guard, and a 2 d orifice ends as clogged (never as a flow rate).  The thresholds are those of
``yade_scripts/contract/accuracy.py``; the indicators' values are compared with them, not with
numbers written here.
"""
import json
import os

import pytest

from scenes import discharge, run_yade

from yade_scripts.contract import accuracy

pytestmark = pytest.mark.yade

TINY = {"silo_diameter": 10.0e-3, "orifice_diameter": 6.0e-3, "fill_height": 5.0e-3, "feed": True,
        "stop_time": 0.05, "profile_window": [0.02, 1.0], "snapshot_times": [], "slice_interval": 0.0,
        "log_pressure": False}
SOFT_MODULUS = 1.0e6           # 7 times softer than the softest grain of the steady bench (1.2 % d there; 2 MPa gave 1.16 % d here)


def _meta(folder):
    with open(os.path.join(folder, "meta.json")) as fh:
        return json.load(fh)


def _run(workdir, name, expect_fail=False, **changes):
    root = os.path.join(workdir, "resolution")
    try:
        folder = discharge(root, name, **dict(TINY, **changes))
    except RuntimeError:
        if not expect_fail:
            raise
        folder = os.path.join(root, name)
    return _meta(folder)


def test_the_default_step_is_accurate_by_its_own_indicators(workdir):
    m = _run(workdir, "accurate")
    res = m["resolution"]
    assert m["status"] == "complete" and m["flagged"] is False and res["flags"] == []
    assert res["min_steps_per_contact"] >= accuracy.THRESHOLDS["min_steps_per_contact"]
    assert res["contacts_sampled"] > 1000 and 0 < res["max_overlap_fraction"] < accuracy.THRESHOLDS["max_overlap_fraction"]
    assert 0.01 < res["max_impact_speed_grain_grain_m_per_s"] < 1.0


def test_a_long_step_completes_flagged_for_its_steps_per_contact(workdir):
    m = _run(workdir, "long_step", timestep_fraction=1.5, accept_inaccurate_timestep=True)
    assert m["status"] == "complete" and m["flagged"] is True
    assert any(f.startswith("min_steps_per_contact") for f in m["resolution"]["flags"])
    assert m["resolution"]["min_steps_per_contact"] < accuracy.THRESHOLDS["min_steps_per_contact"]


def test_without_the_override_a_step_past_the_accurate_range_is_refused_before_yade_starts(workdir):
    root = os.path.join(workdir, "resolution")
    words = [f"{k}={json.dumps(v)}" for k, v in dict(TINY, timestep_fraction=0.5, run_name="refused").items()]
    proc = run_yade("silo_run.py", words + [f"results_dir={root}"], timeout=120)
    assert proc.returncode == 2, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "[params] error: timestep_fraction = 0.5 is not allowed" in proc.stderr
    assert f"at least {accuracy.MIN_STEPS_AT_REFERENCE:g} are needed" in proc.stderr
    assert "accept_inaccurate_timestep" in proc.stderr
    assert not os.path.exists(os.path.join(root, "refused", "meta.json"))


def test_soft_grains_complete_flagged_for_their_overlap(workdir):
    m = _run(workdir, "soft", young_modulus=SOFT_MODULUS, timestep_fraction=0.2)   # within its step limit (0.25)
    assert m["status"] == "complete" and m["flagged"] is True
    assert any(f.startswith("max_overlap_fraction") for f in m["resolution"]["flags"])


def test_elastic_frictionless_grains_at_the_rayleigh_time_are_stopped_by_the_guard(workdir):
    """Nothing dissipates, so the integration's energy shows: at 1.0 t_R the guard stops the run (here at
    t = 0.06 s; at 0.5 and 0.7 t_R the growth stayed at 2e-4 and 5e-5 of W_g over 0.1 s, under the flag)."""
    m = _run(workdir, "energy", expect_fail=True, restitution=1.0, friction_grain=0.0, friction_wall=0.0,
             pour_damping=0.3, timestep_fraction=1.0, accept_inaccurate_timestep=True, stop_time=0.1)
    assert m["status"] == "unstable" and "energy grows without a source" in m["error"] and "1.00 t_R" in m["error"]


def test_a_two_grain_orifice_ends_clogged_not_as_a_flow_rate(workdir):
    m = _run(workdir, "clog", orifice_diameter=2.0e-3, stop_time=0.3)
    assert m["status"] == "complete" and m["stop_reason"] == "clogged"
