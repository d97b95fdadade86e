"""The speed bench: ratios within one repeat, medians over repeats, the tables it writes."""
import os

import numpy as np
import pytest

from analysis.drivers import speed, speed_sizes


def rows_of(values, group="scenes"):
    """values: {case: [grain-steps/s per repeat]} -> bench rows."""
    return [{"case": c, "group": group, "repeat": float(k), "grain_steps_per_s": float(v), "status": "ok"}
            for c, vs in values.items() for k, v in enumerate(vs)]


def test_ratios_are_taken_within_a_repeat_then_the_median():
    # the machine is twice as fast in repeat 1: within-repeat ratios stay 0.5, pooled medians would not
    rows = rows_of({"default": [1.0, 2.0, 1.1], "box": [2.0, 4.0, 2.2]})
    m, lo, hi, n = speed.paired_ratio(rows, "default", "box", "scenes")
    assert (m, lo, hi, n) == (pytest.approx(0.5), pytest.approx(0.5), pytest.approx(0.5), 3)
    rows = rows_of({"default": [1.0, 3.0, 1.0], "box": [2.0, 4.0, 1.0]})
    assert speed.paired_ratio(rows, "default", "box", "scenes")[0] == pytest.approx(0.75)
    assert speed.paired_ratio(rows, "default", "missing", "scenes")[3] == 0


def test_summary_tables_carry_the_measured_ratios(tmp_path):
    rows = rows_of({"box": [1.2e6, 1.3e6], "bare": [8e5, 8.4e5], "default": [7.6e5, 7.9e5]})
    rows += rows_of({"bare": [8e5, 8e5], "verlet0.1": [8.8e5, 8.0e5], "default": [7e5, 7e5],
                     "no_logging": [7.7e5, 7.7e5]}, group="levers")
    rows += [{"case": "bare_2k_j1", "group": "threads", "repeat": 0.0, "grain_steps_per_s": 8e5, "grains_start": 2086.0},
             {"case": "bare_2k_j2", "group": "threads", "repeat": 0.0, "grain_steps_per_s": 1.0e6, "grains_start": 2086.0},
             {"case": "bare_2k_pair0", "group": "threads", "repeat": 0.0, "grain_steps_per_s": 7e5},
             {"case": "bare_2k_pair1", "group": "threads", "repeat": 0.0, "grain_steps_per_s": 7e5}]
    rows += [{"case": "fill_overshoot1.12_damping0.3", "group": "fill", "repeat": float(s), "status": "ok", "poured": 2500.0,
              "phase_steps_pour": 18000.0, "phase_steps_settle": 5000.0, "phase_steps_after_cut": 3000.0,
              "bulk_packing_fraction": phi, "core_packing_fraction": phi + 0.02, "orifice_region_packing_fraction": 0.55}
             for s, phi in ((1, 0.57), (2, 0.58), (3, 0.575))]
    speed.summarize(str(tmp_path), rows)
    text = open(os.path.join(tmp_path, "README.md")).read()
    ratio_box = np.median([7.6e5 / 1.2e6, 7.9e5 / 1.3e6])
    assert f"| box | 1.25e+06 | {ratio_box:.3g} (" in text
    assert "| verlet0.1 | bare | 1.05 (1-1.1, 2) |" in text
    assert "| no_logging | default | 1.1 (1.1-1.1, 2) |" in text
    assert "| 2k | 2.09e+03 | 8e+05 | 1.25 (1.25-1.25, 1) | 1.75 | -j2 | - |" in text
    assert "| fill_overshoot1.12_damping0.3 | 3 | 4.5e+07, 1.25e+07, 7.5e+06 |" in text and "0.5750 ± 0.0050" in text
    assert os.path.exists(os.path.join(tmp_path, "speed.png"))


def test_scene_cases_launch_speed_scenes_with_only_the_changed_parameters(monkeypatch):
    launched = []

    class FakePopen:
        def __init__(self, cmd, **kw):
            launched.append((cmd, kw["env"]))
    monkeypatch.setattr(speed.subprocess, "Popen", FakePopen)
    proc, out = speed.scene_case("bare", {"silo_diameter": 0.03}, threads=2, cpu=1, warm=10, steps=20, wall_rows="1")
    cmd, env = launched[0]
    assert cmd[:8] == ["taskset", "-c", "1", "yade", "-n", "-j", "2", "-x"] and cmd[8] == speed.SPEED_SCENES
    assert "silo_diameter=0.03" in cmd and "scene=bare" in cmd and "wall_rows=1" in cmd and f"out={out}" in cmd
    assert not any(w.startswith("grain_diameter=") for w in cmd) and env["OMP_NUM_THREADS"] == "2"


def test_the_profile_names_each_sample_by_its_part_and_never_guesses_unexported_code():
    from analysis.drivers import speed_profile as sp
    table = [(0x100, 0x180, "yade::InteractionLoop::action()"), (0x400, 0x480, "yade::NewtonIntegrator::updateEnergy(int)")]
    assert sp.name_address(table, 0x120) == "yade::InteractionLoop::action()"       # inside an exported extent
    assert sp.name_address(table, 0x200) == "unexported code after yade::InteractionLoop::action"
    assert sp.name_address(table, 0x50) == "unexported code after the start of the library"
    assert sp.part_of("libpkg_dem.so", "yade::Ig2_Sphere_Sphere_ScGeom::go") == "sphere-sphere geometry"
    assert sp.part_of("libpkg_dem.so", "yade::Ig2_Facet_Sphere_ScGeom::go") == "facet-sphere geometry"
    assert sp.part_of("libpkg_dem.so", "yade::Law2_ScGeom_MindlinPhys_Mindlin::go") == "contact law"
    assert sp.part_of("libpkg_dem.so", "yade::ScGeom::rotate") == "contact kinematics (ScGeom)"
    assert sp.part_of("libm.so.6", "__sincos_fma") == "maths library"
    assert sp.part_of("libyade.so", "unexported code after yade::InteractionLoop::action") == \
        "unexported code after InteractionLoop::action (libyade.so)"
    assert sp.part_of("libyade.so", "0x0000000000660dc9") == "unexported code (libyade.so)"
    shares = sp.split_rows([(40.0, "libpkg_dem.so", "yade::Law2_ScGeom_MindlinPhys_Mindlin::go"),
                            (35.0, "libyade.so", "unexported code after yade::InteractionLoop::action"),
                            (25.0, "libfoo.so", "something_else")])
    assert list(shares) == ["contact law", "unexported code after InteractionLoop::action (libyade.so)", "other"]
    assert sum(shares.values()) == pytest.approx(1.0)


def test_sizes_table_quotes_costs_per_contact_and_grain_and_the_levers_within_a_repeat(tmp_path):
    def case(name, rep, rate, **kw):
        return dict({"case": name, "group": "sizes", "repeat": float(rep), "status": "ok", "grain_steps_per_s": rate,
                     "grains_start": 1000, "grains_end": 1000, "steps": 100, "wall_s": 2.0, "real_contacts": 2000,
                     "candidates": 6000, "collider_runs": 5, "engine_InteractionLoop_s": 1.2, "engine_newton_s": 0.3,
                     "rss_kb": 300000, "anon_huge_kb": 0}, **kw)
    rows = [case("size_3k_profile", 0, 4e4, profile='{"contact law": 0.5, "sphere-sphere geometry": 0.3, "other": 0.2}'),
            case("size_3k", 0, 5e4),
            case("size_3k", 1, 1e5),
            case("size_3k_huge_pages", 0, 6e4, anon_huge_kb=51200), case("size_3k_huge_pages", 1, 1e5, anon_huge_kb=51200)]
    speed.summarize(str(tmp_path), rows)
    text = open(os.path.join(tmp_path, "README.md")).read()
    # 1.2 s over 100 steps and 6000 candidates: 2000 ns per candidate, 6000 per real contact; Newton 3000 ns per grain
    assert "| 3k | 1e+03 | 7.5e+04 | 20 | 2 | 3 | 2e+03 | 6e+03 | 3e+03 | 50 | 300 |" in text
    # within-repeat ratios 1.2 and 1.0: median 1.1, whatever the pooled rates say
    assert "| huge_pages | 3k | 1.1 (1-1.2, 2) | 51.2, 0 |" in text
    assert "| size_3k_profile | 50.0 % | 30.0 % | 20.0 % | 0.0 % |" in text
    assert os.path.exists(os.path.join(tmp_path, "sizes.png"))


def test_a_container_rebuild_lever_states_its_bit_for_bit_check_and_its_cost():
    base = {"group": "sizes", "status": "ok", "rebuilds": 3, "recreate_s": 1.0, "wall_s": 10.0}
    ok = [dict(base, case="size_35k_rebuild300_copy", check_max_force_difference_N=0.0, check_contacts=77000,
               check_only_one_side=0)]
    assert speed_sizes._rebuild_note(ok, "size_35k_rebuild300_copy") == \
        "; rebuilds 10 % of the window; one step after a rebuild, 77000 contacts: every force bit for bit the same"
    bad = [dict(ok[0], check_max_force_difference_N=2e-12)]
    assert "largest force difference 2e-12 N" in speed_sizes._rebuild_note(bad, "size_35k_rebuild300_copy")
    assert speed_sizes._rebuild_note(ok, "size_35k") == ""
