"""The orifice-plane ledger: crossings reconstructed exactly for free flight, each counted once."""
import math

import numpy as np
import pytest

from yade_scripts.measure.crossings import BALLISTIC, LINEAR, PlaneLedger, crossing_offset

M, I, G, T = 1.309e-6, 1.309e-13, 9.81, 2.5e-3


def free_fall(z0, v0, t):
    return z0 + v0 * t - 0.5 * G * t * t, v0 - G * t


def sample(ledger, t, ids, zs, vzs, vx=0.01, w=5.0):
    n = len(ids)
    pos = np.column_stack([np.full(n, 1e-4), np.zeros(n), zs])
    vel = np.column_stack([np.full(n, vx), np.zeros(n), vzs])
    ang = np.column_stack([np.full(n, w), np.zeros(n), np.zeros(n)])
    return ledger.update(t, T, ids, pos, vel, ang)


def test_a_falling_grain_crosses_once_at_the_exact_time_and_speed():
    z0, v0 = 0.4e-3, -0.3
    led = PlaneLedger([7], [z0], M, I, G)
    tc = (v0 + math.sqrt(v0 * v0 + 2 * G * z0)) / G          # z(tc) = 0
    for k in range(1, 4):
        z, v = free_fall(z0, v0, k * T)
        sample(led, k * T, [7], [z], [v])
    assert len(led.rows) == 1 and led.net_out == 1
    row = led.rows[0]
    assert row["direction"] == 1 and row["ballistic"] == BALLISTIC
    assert row["time_s"] == pytest.approx(tc, rel=1e-9)
    vzc = free_fall(z0, v0, tc)[1]
    assert row["vz_m_per_s"] == pytest.approx(vzc, rel=1e-9)
    assert row["kinetic_translational_J"] == pytest.approx(0.5 * M * (0.01 ** 2 + vzc ** 2), rel=1e-9)
    assert row["kinetic_rotational_J"] == pytest.approx(0.5 * I * 25.0)
    assert led.kinetic_out == pytest.approx(row["kinetic_translational_J"] + row["kinetic_rotational_J"])
    assert led.momentum_z_out == pytest.approx(M * vzc)
    assert row["x_m"] == pytest.approx(1e-4 + 0.01 * (tc - T), rel=1e-9)     # seen at t = T, back along vx


def test_a_grain_that_bounces_back_is_neither_lost_nor_counted_twice():
    led = PlaneLedger([1, 2], [1e-3, 2e-3], M, I, G)
    sample(led, T, [1, 2], [-0.2e-3, 2e-3], [-0.2, 0.0])       # 1 goes out
    sample(led, 2 * T, [1, 2], [0.1e-3, 2e-3], [0.3, 0.0])       # 1 comes back in
    sample(led, 3 * T, [1, 2], [0.3e-3, 2e-3], [0.1, 0.0])       # stays in
    assert [r["direction"] for r in led.rows] == [1, -1] and led.net_out == 0
    kin = [r["kinetic_translational_J"] + r["kinetic_rotational_J"] for r in led.rows]
    assert led.kinetic_out == pytest.approx(kin[0] - kin[1])
    assert led.inside == {1: True, 2: True}


def test_a_crossing_down_and_up_within_one_interval_is_not_seen():
    led = PlaneLedger([1], [0.2e-3], M, I, G)
    sample(led, T, [1], [0.1e-3], [0.2])
    assert led.rows == [] and led.net_out == 0 and led.kinetic_out == 0.0


def test_where_free_flight_cannot_explain_the_crossing_the_time_is_interpolated():
    # below the plane, moving up too slowly to have come from z = 0 in free flight within T
    tau, method = crossing_offset(-0.5e-3, 0.01, 0.5e-3, T, G)
    assert method == LINEAR and tau == pytest.approx(-0.5 * T)


def test_removing_a_grain_that_is_still_inside_is_an_error():
    led = PlaneLedger([1, 2], [1e-3, -1e-3], M, I, G)
    led.forget([2])
    with pytest.raises(ValueError, match="grain 1 was removed while still above the orifice plane"):
        led.forget([1])
