"""The console command on synthetic runs: files written, bad runs skipped and named."""
import json
import shutil
import math
import os

import numpy as np
import pytest

from analysis import cli, studies
from analysis.model import theory
from analysis.studies import orifice
from synthetic import RHO_B, write_run
from test_io_fits import _profile


def test_analyse_writes_summary_report_and_figures(tmp_path):
    runs = tmp_path / "runs"
    for do in (5e-3, 6e-3, 7e-3):
        q = theory.beverloo(theory.Silo(20e-3, do, 1e-3, RHO_B))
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
    stems = [f.rsplit(".", 1)[0] for f in saved["figures"]]
    assert stems == sorted(stems) == (["fig4_pressures"] * 2 + ["fig6_beverloo"] * 2 + ["fig7_flow_rate"] * 2
                                      + ["fig_pressure_ratio"] * 2)
    text = (out / "report.md").read_text()
    for section in ("k with C = π√2/8 fixed", "## Base stress", "## Pressure ratio", "## Runs refused by the series fits",
                    "W_d/W_g (plane)", "W_d/W_g (all grains)", "tanδ from ⟨σrr⟩ alone", "blocks of at least 0.05 s"):
        assert section in text, section
    series = saved["across_runs"]["orifice_series"]
    for key in ("tan_delta_all_runs", "tan_delta_all_runs_wall", "tan_delta_all_runs_base"):
        assert abs(series[key]["value"] - 0.25) < 0.02, key
    assert series["refused"] == {} and saved["refused_runs"] == {}
    rows = series["orifice_rows"]                                   # the per-row table beside the paper's numbers
    assert [r["Do_m"] for r in rows] == [5e-3, 6e-3, 7e-3] and all(r["bulk_density_kg_per_m3"] == RHO_B for r in rows)
    assert rows[1]["Q_kg_per_s"] == pytest.approx(theory.beverloo(theory.Silo(20e-3, 6e-3, 1e-3, RHO_B)), rel=0.02)
    assert series["Q_at_6mm"] is None and "g/s (ours " not in text      # the paper's 3.12 g/s is of Ds = 30 mm
    assert text.count("| Do [mm] | grains |") == 1
    assert saved["series_refusal_criteria"]["max_block_cv"] == 0.4
    assert saved["paper"]["k"] == [theory.PAPER.k, theory.PAPER.k_stderr]
    # a figure no longer drawn from what is there is removed, not left stale beside the new report
    (out / "notes.png").write_bytes(b"x")                          # not one of ours: kept
    shutil.rmtree(runs / "Do6")
    shutil.rmtree(runs / "Do7")
    again = cli.analyse(str(runs), str(out))
    assert "fig6_beverloo.png" not in again["figures"]
    assert not (out / "fig6_beverloo.png").exists() and not (out / "fig6_beverloo.pdf").exists()
    assert (out / "notes.png").exists() and (out / "fig7_flow_rate.png").exists()
    assert set(saved["figures"]) <= cli._known_figure_files()


def test_analyse_draws_the_friction_study(tmp_path):
    runs = tmp_path / "runs"
    silo = theory.Silo(20e-3, 6e-3, 1e-3, RHO_B)
    for mu in (0.1, 0.3):
        p = theory.apply_low_friction_rule(theory.ModelParams(mu_wall=mu), 0.1 + 0.1 * mu, "tanphi_equals_muI")
        m0 = float(silo.mass(0.05))
        sol = theory.solve_discharge(m0, silo, p)
        t = np.arange(0, 0.9 * sol.t[-1], 2.5e-3)
        m = np.interp(t, sol.t, sol.mass)
        write_run(str(runs / f"mu{mu:g}"), m0=m0, mu=mu, t=t, mass=m)
    doc = cli.analyse(str(runs), str(tmp_path / "out"))
    fr = doc["across_runs"]["friction_series"]
    assert sorted(fr["runs"]) == ["mu0.1", "mu0.3"] and fr["best_rule"] == "tanphi_equals_muI"
    assert "fig8_friction.png" in doc["figures"] and "orifice_series" not in doc["across_runs"]
    assert "## Friction series" in (tmp_path / "out" / "report.md").read_text()


def test_rows_of_the_papers_silo_are_tabled_beside_the_papers_q_at_6_mm(tmp_path):
    runs = tmp_path / "runs"
    q = {do: theory.beverloo(theory.Silo(30e-3, do, 1e-3, RHO_B)) for do in (6e-3, 7e-3)}
    prof = {do: _profile(0.1, do=do) for do in q}
    for ring in prof[6e-3]:                     # Do = 6 mm: the outer rings sparser and slower, as at the rim
        if ring["r_low_m"] >= 2e-3 - 1e-12:
            ring.update(velocity_z_down_m_per_s=0.05 if ring["r_high_m"] <= 3e-3 + 1e-12 else 50.0, grain_samples=5)
    for do in q:
        write_run(str(runs / f"Do{do * 1e3:g}"), q=q[do], m0=20e-3, noise=1e-7, orifice=do, silo_diameter=30e-3,
                  seed=int(do * 1e4), log_orifice_profile=True, tables={"orifice_profile.csv": prof[do]})
    doc = cli.analyse(str(runs), str(tmp_path / "out"))
    series = doc["across_runs"]["orifice_series"]
    assert [r["Do_m"] for r in series["orifice_rows"]] == [6e-3, 7e-3]
    mean_rho = 0.3 * 2500.0 / RHO_B                        # the profiles' phi = 0.3 throughout
    assert [r["mean_density_ratio"] for r in series["orifice_rows"]] == pytest.approx([mean_rho] * 2, rel=1e-9)
    assert series["Q_at_6mm"]["value"] == pytest.approx(q[6e-3], rel=0.02) and series["Q_at_6mm"]["paper"] == 3.12e-3
    text = (tmp_path / "out" / "report.md").read_text()
    assert "Q(Do = 6 mm) = 3.12 g/s (ours " in text and "| 6 | " in text and "| 7 | " in text
    assert f"⟨ρ(r)⟩/ρb about 1/3 (ours {mean_rho:.3f})" in text and text.count(f"| {mean_rho:.3f} | ") == 2
    assert "fig_orifice_profiles.png" in doc["figures"]           # the series' profiles side by side
    # each comparison with the paper says by how much, in errors where there are errors
    k = series["k_with_C_fixed"]
    z = (k["value"] - 1.72) / math.hypot(k["stderr"], 0.02)
    assert f"(paper 1.72 ± 0.02: {k['value'] - 1.72:+.3f}, {z:+.1f} combined errors)" in text
    q6 = series["Q_at_6mm"]
    assert f"{(q6['value'] - 3.12e-3) / q6['stderr']:+.1f} of our errors; the paper quotes none" in text
    # the worked example's v_o beside the Do = 6 mm row's: rings of 0.5 mm, 0.1 m/s and 10 grains inside r = 2 mm,
    # 0.05 m/s and 5 grains from 2 to 3 mm: area mean (0.1 x 4 + 0.05 x 5) / 9, grain mean (0.1 x 40 + 0.05 x 10) / 50
    va, vg = (0.1 * 4 + 0.05 * 5) / 9, (0.1 * 40 + 0.05 * 10) / 50
    assert q6["v_o_area_mean_m_per_s"] == pytest.approx(va) and q6["v_o_grain_mean_m_per_s"] == pytest.approx(vg)
    assert (f"v_o(Do = 6 mm) = 0.1353 m/s over the slab of height d on the orifice (ours {vg:.4f} m/s the grain mean, "
            f"{100 * (vg / 0.1353 - 1):+.1f} %; {va:.4f} m/s the area mean") in text
    for r in series["orifice_rows"]:                        # Q/Q_Bev carries Q's relative error
        assert r["Q_over_Q_beverloo_stderr"] == pytest.approx(r["Q_over_Q_beverloo"] * r["Q_stderr_kg_per_s"]
                                                              / r["Q_kg_per_s"], rel=1e-9)
        assert f"{r['Q_over_Q_beverloo']:.3f} ± {r['Q_over_Q_beverloo_stderr']:.3f}" in text


def test_fig6_gets_the_smaller_orifice_series_apart_from_the_papers_silo(tmp_path, monkeypatch):
    runs = tmp_path / "runs"
    for ds, dos in ((30e-3, (6e-3, 7e-3)), (10e-3, (3e-3, 4e-3))):
        for do in dos:
            q = theory.beverloo(theory.Silo(ds, do, 1e-3, RHO_B))
            write_run(str(runs / f"Ds{ds * 1e3:g}Do{do * 1e3:g}"), q=q, m0=20e-3 * ds / 30e-3, noise=1e-7, orifice=do,
                      silo_diameter=ds, seed=int(do * 1e4))
    seen = {}
    real = orifice.fig_beverloo

    def spy(table, k_fit=None, Ck_fit=None, label=None, others=()):
        seen.update(main=list(table["Do"]), label=label, others=[(list(t["Do"]), s) for t, s in others])
        return real(table, k_fit, Ck_fit, label, others)
    monkeypatch.setattr(orifice, "fig_beverloo", spy)
    doc = cli.analyse(str(runs), str(tmp_path / "out"))
    assert seen == {"main": [6e-3, 7e-3], "label": "Ds = 30 mm, μ = 0.5, free", "others": [([3e-3, 4e-3], "Ds = 10 mm, μ = 0.5, free")]}
    assert doc["across_runs"]["orifice_series"]["silo_diameter_m"] == 30e-3
    assert "fig6_beverloo.png" in doc["figures"]


def test_quick_prints_the_numbers_of_the_run(tmp_path, capsys):
    q, do = theory.beverloo(theory.Silo(20e-3, 6e-3, 1e-3, RHO_B)), 6e-3
    v0 = q / (0.55 * RHO_B * math.pi * do ** 2 / 4)
    write_run(str(tmp_path / "r"), q=q, m0=8e-3, orifice=do, log_orifice_profile=True,
              tables={"orifice_profile.csv": _profile(v0)})
    assert cli.main(["quick", str(tmp_path), "--latest"]) == 0
    out = capsys.readouterr().out
    for text in ("r: 6112 grains", "rho_b = 1400.0 kg/m^3", f"Q = {q:.4e} +- ", "Q_Beverloo (C = 0.5554, k = 1.72)",
                 "Q/Q_Beverloo = 1.000", "rho_o/rho_b = 0.550", "wall time 2 s"):
        assert text in out, text


def test_quick_names_a_run_it_cannot_read(tmp_path, capsys):
    write_run(str(tmp_path / "r"), status="failed", meta={"error": "boom"})
    assert cli.main(["quick", str(tmp_path)]) == 1
    assert "run status is 'failed', not 'complete' (boom)" in capsys.readouterr().err


def test_the_free_c_and_k_are_set_beside_theory_and_the_paper_in_errors():
    """C has no reference error (pi sqrt2/8 is theory): its distance is in our errors; k's in combined errors."""
    line = orifice._render_C_k({"C_free": {"value": 0.60, "stderr": 0.02}, "k_free": {"value": 1.5, "stderr": 0.1}})[0]
    assert "C = 0.600 ± 0.020 (π√2/8 = 0.555: +0.045, +2.2 of our errors)" in line
    assert f"k = 1.50 ± 0.10 (paper 1.72: -0.22, {-0.22 / math.hypot(0.1, 0.02):+.1f} combined errors)" in line
    assert orifice._render_C_k({"C_k_free_error": "too few rows"}) == []


def test_every_figure_analyse_draws_is_one_it_knows_to_remove_when_stale():
    """The stale-figure removal knows the figures by name: a figure added to ``_figure_jobs`` must be named there."""
    import inspect
    import re
    names = set(re.findall(r'jobs\.append\(\("([a-z0-9_]+)"', inspect.getsource(cli._figure_jobs)))
    assert names and names <= set(cli.figure_names())
    assert {f.name for s in studies.STUDIES for f in s.figures} <= set(cli.figure_names())


def test_replicate_rows_at_6_mm_give_their_weighted_mean_beside_the_papers_q(tmp_path):
    """Two Do = 6 mm rows of the paper's silo (a replicate) and one at 7 mm: Q(6 mm) is the two rows' weighted mean
    with its error 1/sqrt(sum w), and the report says how many rows and how far apart they are (chi^2)."""
    runs = tmp_path / "runs"
    q = {do: theory.beverloo(theory.Silo(30e-3, do, 1e-3, RHO_B)) for do in (6e-3, 7e-3)}
    for name, do, f, seed in (("Do6", 6e-3, 1.0, 1), ("Do6b", 6e-3, 1.04, 2), ("Do7", 7e-3, 1.0, 3)):
        write_run(str(runs / name), q=f * q[do], m0=20e-3, noise=1e-7, orifice=do, silo_diameter=30e-3, seed=seed,
                  log_orifice_profile=True, tables={"orifice_profile.csv": _profile(0.1, do=do)})
    doc = cli.analyse(str(runs), str(tmp_path / "out"))
    series = doc["across_runs"]["orifice_series"]
    six = [r for r in series["orifice_rows"] if r["Do_m"] == 6e-3]
    w = np.array([1 / r["Q_stderr_kg_per_s"] ** 2 for r in six])
    qs = np.array([r["Q_kg_per_s"] for r in six])
    q6 = series["Q_at_6mm"]
    assert q6["rows"] == 2 and q6["value"] == pytest.approx(np.sum(w * qs) / w.sum(), rel=1e-12)
    assert q6["stderr"] == pytest.approx(1 / math.sqrt(w.sum()), rel=1e-12) and q6["stderr"] < min(r["Q_stderr_kg_per_s"] for r in six)
    assert min(qs) < q6["value"] < max(qs)
    text = (tmp_path / "out" / "report.md").read_text()
    assert f"the weighted mean of 2 rows (χ² = {q6['replicates_chi2']:.1f} between them, 1 dof)" in text


# ------------------------------------------------------------------------------ the front door
@pytest.mark.parametrize("name", sorted(cli.DRIVERS))
def test_each_driver_is_a_subcommand_with_its_own_usage_line(name, capsys):
    with pytest.raises(SystemExit) as exc:       # the argparse drivers exit; packing-for returns its status
        raise SystemExit(cli.main([name, "--help"]))
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: silo-analysis {name}")


def test_the_subcommand_runs_the_drivers_own_main(tmp_path, capsys):
    rc = cli.main(["study", "orifice", "--status", "--results", str(tmp_path / "runs")])
    assert rc == 0
    assert "orifice-pilot.table: 0 of 3 rows complete" in capsys.readouterr().out


def test_version_is_the_distributions(capsys):
    from importlib import metadata
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    try:
        want = metadata.version("silo-dem")
    except metadata.PackageNotFoundError:
        want = "0.1.0"
    assert capsys.readouterr().out.strip() == f"silo-analysis (silo-dem) {want}" == f"silo-analysis (silo-dem) {cli.version()}"


def test_help_lists_the_drivers_and_the_limits(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = capsys.readouterr().out
    assert all(name in out for name in cli.DRIVERS)
    assert "monodisperse spheres" in out and "no hoppers" in out


def test_the_study_tables_are_package_data():
    import os
    import tomllib
    import yade_scripts
    from analysis import studies
    with open(os.path.join(os.path.dirname(os.path.dirname(cli.__file__)), "pyproject.toml"), "rb") as fh:
        data = tomllib.load(fh)["tool"]["setuptools"]["package-data"]["yade_scripts"]
    assert set(data) == {"studies/*.table", "studies/single/*.table"}
    assert studies.TABLE_DIR == os.path.join(os.path.dirname(yade_scripts.__file__), "studies")


def test_a_run_whose_snapshots_hold_no_scene_draws_no_grain_slice(tmp_path):
    """A steady row logs its orifice rings in snapshots.npz and no whole-scene snapshot: the representative run's
    grain slice is then not drawn (it was drawn and raised)."""
    runs = tmp_path / "runs"
    folder = write_run(str(runs / "steady"), q=3e-3, m0=20e-3, noise=1e-7, silo_diameter=30e-3)
    np.savez(os.path.join(folder, "snapshots.npz"), orifice_ring_times=np.zeros(3))
    doc = cli.analyse(str(runs), str(tmp_path / "out"))
    assert "grains_slice.png" not in doc["figures"] and (tmp_path / "out" / "report.md").exists()
