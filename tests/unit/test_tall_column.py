"""A tall column's energy budget put together from steady rows' per-kilogram terms."""
import types

import numpy as np
import pandas as pd
import pytest

from analysis.studies import tall_column as tc


def test_the_budget_integrates_the_per_kilogram_lines_over_the_column():
    g, c = 9.81, 0.02                       # w_g = g z, w_out = c, w_d = g z - c
    lines = {"g": (0.0, g), "out": (c, 0.0), "d": (-c, g)}
    for z0, z1 in ((0.15, 0.0), (0.06, 0.015)):
        b = tc.budget(lines, z0, z1)
        assert b["W_out_over_W_g"] == pytest.approx(c * (z0 - z1) / (0.5 * g * (z0 ** 2 - z1 ** 2)))
        assert b["W_out_over_W_g"] + b["W_d_over_W_g"] == pytest.approx(1.0)
    # a taller column gives gravity more to do, and the carried-out energy less of it: the paper's W_out << W_g
    assert tc.budget(lines, 1.5)["W_out_over_W_g"] < 0.1 * tc.budget(lines, 0.015)["W_out_over_W_g"]


def test_per_kilogram_terms_are_the_steady_windows_rises_over_the_mass_that_left():
    t = np.linspace(0.0, 1.0, 11)
    m = 0.003 * t                           # 3 g/s
    ts = pd.DataFrame({"time_s": t, "discharged_mass_kg": m, "gravity_work_cum_J": 0.2 * m + 5.0 * (t < 0.3),
                       "kinetic_out_cum_J": 0.02 * m, "dissipated_cum_J": 0.18 * m})
    run = types.SimpleNamespace(name="r", timeseries=ts)
    w = tc.per_kilogram(run, steady_from_s=0.3)     # the transient's jump before 0.3 s is left out
    assert w == pytest.approx({"g": 0.2, "out": 0.02, "d": 0.18})
    with pytest.raises(ValueError, match="nothing left"):
        tc.per_kilogram(types.SimpleNamespace(name="r", timeseries=ts.assign(discharged_mass_kg=0.0)), 0.3)
