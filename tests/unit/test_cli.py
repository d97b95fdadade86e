"""The console command on synthetic runs: files written, bad runs skipped and named."""
import json
import os

import numpy as np

from analysis import cli, theory
from test_io_fits import write_run


def test_analyse_writes_summary_report_and_figures(tmp_path):
    runs = tmp_path / "runs"
    for do in (5e-3, 6e-3, 7e-3):
        q = theory.beverloo(theory.Silo(20e-3, do, 1e-3, 1400.0))
        write_run(str(runs / f"Do{do * 1e3:g}"), q=q, m0=8e-3, noise=1e-7, orifice=do, pressures=0.25, seed=int(do * 1e4))
    write_run(str(runs / "broken"), status="interrupted")
    out = tmp_path / "analysis"
    doc = cli.analyse(str(runs), str(out))
    with open(out / "summary.json") as fh:
        saved = json.load(fh)
    assert saved == doc
    k = saved["across_runs"]["orifice_series"]["k_with_C_fixed"]
    assert abs(k["value"] - 1.72) < 0.05
    assert saved["skipped"][0]["path"].endswith("broken") and "interrupted" in saved["skipped"][0]["reason"]
    for name in ("fig4_pressures.png", "fig6_beverloo.png", "fig7_flow_rate.png", "fig4_pressures.pdf"):
        assert (out / name).stat().st_size > 1000, name
    assert "k with C = π√2/8 fixed" in (out / "report.md").read_text()
    td = saved["across_runs"]["orifice_series"]["tan_delta_all_runs"]["value"]
    assert abs(td - 0.25) < 0.02


def test_quick_prints_the_ratio(tmp_path, capsys):
    q = theory.beverloo(theory.Silo(20e-3, 6e-3, 1e-3, 1400.0))
    write_run(str(tmp_path / "r"), q=q, m0=8e-3)
    assert cli.main(["quick", str(tmp_path), "--latest"]) == 0
    assert "Q/Q_Beverloo = 1.000" in capsys.readouterr().out
