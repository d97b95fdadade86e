"""The stability guard stops unstable states with a message naming the cause and dt."""
import numpy as np
import pytest

from yade_scripts.measure.guard import SimulationUnstable, check_energy, check_overlap, check_positions

KW = dict(wall_circumradius=5e-3, grain_radius=0.5e-3, orifice_halfspan=2e-3, column_top=14e-3, grain_diameter=1e-3)
DT = "dt = 4.854e-06 s (0.30 t_R)"


def good():
    return np.array([[0.0, 0.0, 1e-3], [3e-3, 0.0, 5e-3], [0.0, 1e-3, -2e-3]])


def test_a_sound_state_passes():
    check_positions(good(), 0.1, DT, **KW)
    # a grain that left through the orifice and drifted outwards while falling is fine
    check_positions(np.vstack([good(), [3.5e-3, 0.0, -2.5e-3]]), 0.1, DT, **KW)
    check_overlap(1e-6, 0.1, DT, grain_diameter=1e-3, max_fraction=0.05)
    check_energy(1e-6, 2e-5, 0.1, DT, tolerance=1e-3)


@pytest.mark.parametrize("bad, msg", [
    ([6e-3, 0, 3e-3], "outside the silo wall"),
    ([4e-3, 0, -0.3e-3], "crossed the base outside the orifice"),
    ([0, 0, 50e-3], "flew to z = 50.0 mm"),
    ([np.nan, 0, 0], "non-finite"),
])
def test_bad_positions_stop_the_run(bad, msg):
    pos = np.vstack([good(), bad])
    with pytest.raises(SimulationUnstable, match=msg) as err:
        check_positions(pos, 0.25, DT, **KW)
    assert "t = 0.2500 s" in str(err.value) and DT in str(err.value)


def test_excess_overlap_stops_the_run():
    with pytest.raises(SimulationUnstable, match=r"overlap 0.080 d exceeds max_overlap_fraction = 0.05 .*0.30 t_R"):
        check_overlap(8e-5, 0.3, DT, grain_diameter=1e-3, max_fraction=0.05)


def test_energy_from_nowhere_stops_the_run():
    with pytest.raises(SimulationUnstable, match="energy grows without a source"):
        check_energy(-1e-6, 2e-5, 0.3, DT, tolerance=1e-3)
    check_energy(-1e-8, 2e-5, 0.3, DT, tolerance=1e-3)   # within tolerance: integration noise
    check_energy(-5e-9, 2e-6, 0.3, DT, tolerance=1e-3, stored=1e-7)      # a fluctuation of the elastic energy
    with pytest.raises(SimulationUnstable, match="energy grows without a source"):
        check_energy(-2e-8, 2e-6, 0.3, DT, tolerance=1e-3, stored=1e-7)
