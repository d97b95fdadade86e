"""Across-run numbers: clogged runs are flagged and kept out of the series fits."""
import numpy as np
import pytest

from analysis.report import report
from analysis.model import theory
from analysis.runs.io import find_runs, load_run
from analysis.studies import orifice
from synthetic import RHO_B, write_run


def clogging_run(folder, q=1.5e-3, m0=8e-3, stop_at=0.3, orifice=4e-3):
    """Flows at Q until ``stop_at`` of the mass has left, half way through the run, then nothing moves."""
    t_stop = stop_at * m0 / q
    t = np.arange(0, 2 * t_stop, 2.5e-3)
    mass = m0 - q * np.minimum(t, t_stop)
    return write_run(folder, q=q, m0=m0, t=t, mass=mass, orifice=orifice)


def test_a_run_that_stops_flowing_is_flagged_clogged(tmp_path):
    run = load_run(clogging_run(str(tmp_path / "clog")))
    s = report.run_summary(run)
    assert s["clogged"] is True and "Q_kg_per_s" not in s and "clogged" in s["Q_error"]
    flowing = report.run_summary(load_run(write_run(str(tmp_path / "ok"))))
    assert flowing["clogged"] is False and flowing["Q_kg_per_s"] == pytest.approx(2e-3, rel=1e-6)


def test_a_clogged_run_is_left_out_of_the_orifice_series_fit(tmp_path):
    root = tmp_path / "runs"
    names = []
    for do in (5e-3, 6e-3, 7e-3):
        q = theory.beverloo(theory.Silo(20e-3, do, 1e-3, RHO_B))
        names.append(f"Do{do * 1e3:g}")
        write_run(str(root / names[-1]), q=q, m0=8e-3, orifice=do, seed=int(do * 1e4))
    clogging_run(str(root / "Do4_clogged"), orifice=4e-3)
    runs, _ = find_runs(str(root))
    summary = report.build_summary(runs)
    series = summary["across_runs"]["orifice_series"]
    assert "Do4_clogged" not in series["runs"] and sorted(series["runs"]) == sorted(names)
    assert summary["runs"]["Do4_clogged"]["clogged"] is True
    assert series["k_with_C_fixed"]["value"] == pytest.approx(theory.PAPER.k, abs=1e-3)
    assert "| Do4_clogged | " in report.markdown(summary, []) and "clogged" in report.markdown(summary, [])


def test_run_summary_takes_rho_o_from_the_analysis(tmp_path):
    from test_io_fits import _profile
    do, q = 6e-3, 2e-3
    v0 = q / (0.6 * RHO_B * np.pi * do ** 2 / 4)
    s = report.run_summary(load_run(write_run(str(tmp_path / "r"), q=q, orifice=do, log_orifice_profile=True,
                                              tables={"orifice_profile.csv": _profile(v0)})))
    assert s["orifice_density_ratio"] == pytest.approx(0.6, rel=1e-6)
    s = report.run_summary(load_run(write_run(str(tmp_path / "n"))))
    assert s["orifice_density_ratio"] is None and "no orifice profile" in s["orifice_density_error"]


def test_run_summary_reports_the_plane_system_and_all_grains_and_the_base_stress(tmp_path):
    from analysis.report import figures
    run = load_run(write_run(str(tmp_path / "r"), noise=1e-7, log_energy=True, contact_dissipation=True,
                             pressures=theory.PAPER.tan_delta, pressure_noise=0.0))
    s = report.run_summary(run)
    ts = run.timeseries
    assert s["dissipated_fraction_of_gravity_work"] == pytest.approx(
        ts["dissipated_cum_J"].iloc[-1] / ts["gravity_work_cum_J"].iloc[-1])
    assert s["kinetic_out_fraction_of_gravity_work"] == pytest.approx(
        ts["kinetic_out_cum_J"].iloc[-1] / ts["gravity_work_cum_J"].iloc[-1])
    assert s["dissipated_all_fraction_of_gravity_work_all"] == pytest.approx(
        ts["dissipated_all_cum_J"].iloc[-1] / ts["gravity_work_all_cum_J"].iloc[-1])
    assert s["energy_residual"] == pytest.approx(0.0, abs=1e-6)          # A1 = the all-grains balance here
    assert s["base_stress"]["base_force_per_silo_area_Pa"]["mean_ratio"] == pytest.approx(1.0, rel=1e-6)
    assert s["base_stress"]["bottom_sigma_zz_grains_Pa"]["mean_ratio"] == pytest.approx(1.0, rel=1e-6)
    assert s["pressure_ratio"]["K_mean_over_walters"] == pytest.approx(1.0, rel=1e-6)
    assert s["tan_delta_fits"]["base"]["value"] == pytest.approx(theory.PAPER.tan_delta, abs=1e-3)
    text = report.markdown({"runs": {"r": s}, "across_runs": {}, "refused_runs": {}}, [])
    assert "| run | base force/As ÷ eq-szzo | σzz grains 0–Rs ÷ Walters mean 0–Rs |" in text
    assert "the grains whose centre is above the orifice plane z = 0" in text
    fig = figures.fig_energy_budget(run)
    assert "above the orifice plane" in fig.axes[0].get_title()
    fig = figures.fig_pressure_ratio(run)
    assert "Walters B/tanφ" in " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    fig = figures.fig_pressures([run])
    labels = " ".join(t.get_text() for t in fig.axes[1].get_legend().get_texts())
    assert "base force / As" in labels and "grains' σzz, base to Rs" in labels


def test_a_smaller_silos_series_is_fitted_apart_and_labelled_by_its_size(tmp_path):
    root = tmp_path / "runs"
    for ds, k in ((20e-3, theory.PAPER.k), (10e-3, 1.2)):          # the smaller silo follows another k
        for do in (3e-3, 3.5e-3, 4e-3):
            q = theory.beverloo(theory.Silo(ds, do, 1e-3, RHO_B), k=k)
            write_run(str(root / f"Ds{ds * 1e3:g}_Do{do * 1e3:g}"), q=q, m0=8e-3, orifice=do, silo_diameter=ds,
                      seed=int(do * 1e4))
    runs, _ = find_runs(str(root))
    summary = report.build_summary(runs)
    main, (other,) = summary["across_runs"]["orifice_series"], summary["across_runs"]["orifice_series_other"]
    assert main["silo_diameter_m"] == 20e-3 and all(n.startswith("Ds20_") for n in main["runs"])
    assert other["silo_diameter_m"] == 10e-3 and all(n.startswith("Ds10_") for n in other["runs"])
    assert main["k_with_C_fixed"]["value"] == pytest.approx(theory.PAPER.k, abs=1e-3)     # not mixed
    assert other["k_with_C_fixed"]["value"] == pytest.approx(1.2, abs=1e-3)
    text = report.markdown(summary, [])
    assert "## Orifice series, Ds = 20 mm (free discharges)" in text
    assert "### Orifice series, Ds = 10 mm (free discharges): another series" in text


def test_fig6_draws_the_smaller_series_apart_labelled_by_their_silo_size():
    import pandas as pd
    from analysis.model import theory
    def table(dos, ratio):
        d = 1e-3
        q = theory.beverloo_array(np.array(dos), d, 1450.0, theory.C_CIRCLE, theory.PAPER.k) * ratio
        return pd.DataFrame({"Do": dos, "Q": q, "Q_err": 0.01 * q, "rho_b": 1450.0, "d": d})
    main, small = table([6e-3, 8e-3, 10e-3], 1.05), table([3e-3, 4e-3], 0.8)
    small.loc[0, "Do"] = 1.5e-3                               # below k d: no Beverloo flow, left out
    fig = orifice.fig_beverloo(main, 1.6, None, "Ds = 30 mm", [(small, "Ds = 10 mm")])
    a, b = fig.axes
    labels = b.get_legend_handles_labels()[1]
    assert "DEM, Ds = 30 mm" in labels and "DEM, Ds = 10 mm" in labels
    ys = [np.asarray(c[0].get_ydata(), float) for c in b.containers]     # Q / Q_Beverloo of each series, at the paper's k
    assert np.allclose(ys[0], 1.05) and len(ys[1]) == 1 and np.allclose(ys[1], 0.8)
    assert len(a.containers) == 1                            # panel (a): the main series only
    assert np.allclose(np.asarray(b.containers[1][0].get_xdata(), float), [4.0])    # other orifices: drawn where they are
    # a series at an orifice the main one has (another material's fills at 6 mm) is drawn beside it, and says so
    fills = table([6e-3, 6e-3], 1.04)
    fig = orifice.fig_beverloo(main, 1.6, None, "Ds = 30 mm", [(fills, "Ds = 30 mm, Y = 7 MPa")])
    b = fig.axes[1]
    assert np.allclose(np.asarray(b.containers[1][0].get_xdata(), float), [6.08, 6.08])
    assert "DEM, Ds = 30 mm, Y = 7 MPa (drawn at Do + 0.08 mm)" in b.get_legend_handles_labels()[1]


def test_the_orifice_profiles_figure_scales_each_run_by_its_own_orifice(tmp_path):
    from test_io_fits import _profile
    runs = []
    for do, v in ((6e-3, 0.1), (8e-3, 0.2)):
        runs.append(load_run(write_run(str(tmp_path / f"Do{do * 1e3:g}"), orifice=do, silo_diameter=30e-3,
                                       log_orifice_profile=True, tables={"orifice_profile.csv": _profile(v, do=do)})))
    fig = orifice.fig_orifice_profiles(runs[::-1], {runs[0].name: 0.4})
    a, b = fig.axes
    lines = [l for l in a.get_lines() if l.get_label().startswith("Do =")]
    assert [l.get_label() for l in lines] == ["Do = 6 mm", "Do = 8 mm"]          # ordered by Do
    for line, (do, v) in zip(lines, ((6e-3, 0.1), (8e-3, 0.2))):
        x, y = line.get_xdata(), line.get_ydata()
        inside = x < 1.0
        assert np.allclose(y[inside], v / np.sqrt(9.81 * do)) and x.max() <= 1.5
    dens = [l for l in b.get_lines() if l.get_label().startswith("Do =")]
    assert np.allclose(dens[0].get_ydata(), 0.3 * 2500.0 / runs[0].bulk_density)
    assert any(len(l.get_ydata()) == 2 and np.allclose(l.get_ydata(), 0.4) for l in b.get_lines())   # its mean level
    with pytest.raises(ValueError, match="no run of the series logged an orifice profile"):
        orifice.fig_orifice_profiles([load_run(write_run(str(tmp_path / "plain")))])
