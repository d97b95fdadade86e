"""The speed bench: ratios within one repeat, medians over repeats, the tables it writes."""
import os

import numpy as np
import pytest

from analysis.drivers import speed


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
