"""Steady rows' pressures at size: the settled fill against Janssen at rest, the table of the comparisons."""
import types

import numpy as np
import pandas as pd
import pytest

from analysis.model import predict
from analysis.studies import steady_pressures as sp
from yade_scripts.contract.params import SiloParams


def test_a_fill_at_janssens_stresses_reads_one_and_the_orifice_column_is_not_counted_on_the_base():
    p = SiloParams(silo_diameter=0.03, orifice_diameter=0.01, fill_height=0.03, feed=True)
    rho_b, height = 1470.0, 0.029
    inputs = predict.PredictInputs(silo_diameter=0.03, orifice_diameter=0.01, fill_height=height, bulk_density=rho_b,
                                   mu_wall=p.friction_wall)
    depth = np.linspace(0.0, height, 20001)
    sv, sh = predict.janssen_at_rest(depth, inputs)
    base_force = sv[-1] * (p.silo_area - p.orifice_area)       # the base facets carry the annulus only
    ts = pd.DataFrame({"base_force_N": [base_force, 0.0], "wall_sigma_rr_mean_Pa": [sh.mean(), 0.0]})
    run = types.SimpleNamespace(params=p, timeseries=ts)
    out = sp.janssen_at_rest(run, {"fill_height_m": height, "bulk_density_kg_per_m3": rho_b})
    assert out["base_force_per_silo_area_Pa"]["ratio"] == pytest.approx(1.0, rel=1e-9)
    assert out["wall_sigma_rr_mean_Pa"]["ratio"] == pytest.approx(1.0, rel=1e-4)
    # the same force over all of As would read low by Ao/As = 1/9
    assert base_force / p.silo_area / out["base_force_per_silo_area_Pa"]["janssen_Pa"] == pytest.approx(8 / 9)


def test_the_table_gives_each_row_its_ratios_with_errors():
    row = {"run": "r1", "Do_m": 0.006, "Ds_m": 0.03, "head_over_Ds": 0.98,
           "at_head": {c: {"value": 1.0, "stderr": 0.1, "walters_Pa": 1.0, "ratio": 0.5 + k, "ratio_stderr": 0.01}
                       for k, c in enumerate(sp.AT_HEAD)},
           "at_rest": {"base_force_per_silo_area_Pa": {"ratio": 1.2}, "wall_sigma_rr_mean_Pa": {"ratio": 1.03}}}
    lines = sp.render({"pressures_at_head": [row]})
    assert "| r1 | 0.98 | 0.500 ± 0.010 | 1.500 ± 0.010 | 2.500 ± 0.010 | 1.200 | 1.030 |" in lines
    assert sp.render({}) == []


def test_a_row_without_a_settled_sample_keeps_its_flowing_ratios():
    row = {"run": "r2", "Do_m": 0.006, "Ds_m": 0.03, "head_over_Ds": 1.0, "at_rest_error": "KeyError: 'fill_height_m'",
           "at_head": {c: {"value": 1.0, "stderr": 0.1, "walters_Pa": 1.0, "ratio": 1.0, "ratio_stderr": 0.01}
                       for c in sp.AT_HEAD}}
    lines = sp.render({"pressures_at_head": [row]})
    assert any(line.startswith("| r2 | 1.00 | 1.000 ± 0.010") and "KeyError" in line for line in lines)
