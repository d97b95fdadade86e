"""The parameter object refuses bad input with a message naming the value and the range."""
import math
import warnings

import pytest

from silo_params import ParameterError, SiloParams, damping_ratio_from_restitution, rayleigh_time


@pytest.mark.parametrize("changes, message", [
    ({"orifice_diameter": 12.5e-3}, r"orifice_diameter = 0.0125 is not allowed: orifice \(0.0125 m\) must be smaller than the silo diameter"),
    ({"orifice_diameter": 1.5e-3}, r"orifice_diameter = 0.0015 is not allowed: must be at least 2 grain diameters"),
    ({"orifice_diameter": 9e-3, "orifice_shape": "square"}, r"orifice \(diagonal 0.0127279 m\) must be smaller"),
    ({"timestep_fraction": 1.5}, r"timestep_fraction = 1.5 is not allowed: dt = 2.427e-05 s exceeds the stable limit, the Rayleigh time t_R = 1.618e-05 s"),
    ({"restitution": 0.0}, r"restitution = 0.0 is not allowed: allowed range is \(0, 1\]"),
    ({"restitution": 1.2}, r"restitution = 1.2 is not allowed"),
    ({"friction_grain": -0.1}, r"friction_grain = -0.1 is not allowed: friction coefficients must be >= 0"),
    ({"friction_wall": -1.0}, r"friction_wall = -1.0 is not allowed"),
    ({"silo_diameter": 0.0}, r"silo_diameter = 0.0 is not allowed: must be a positive finite number"),
    ({"grain_diameter": -1e-3}, r"grain_diameter = -0.001 is not allowed"),
    ({"fill_height": float("nan")}, r"fill_height = nan is not allowed"),
    ({"orifice_shape": "hexagon"}, r"orifice_shape = 'hexagon' is not allowed"),
    ({"wall_segments": 50}, r"wall_segments = 50 is not allowed: must be a multiple of 8"),
    ({"profile_window": (0.8, 0.2)}, r"profile_window = \(0.8, 0.2\) is not allowed"),
])
def test_bad_parameters_are_refused(changes, message):
    with pytest.raises(ParameterError, match=message):
        SiloParams(**changes)


def test_narrow_silo_warns():
    with pytest.warns(UserWarning, match="below 2.5 orifice diameters"):
        SiloParams(silo_diameter=10e-3, orifice_diameter=5e-3)


def test_defaults_are_the_papers_material_and_obey_nedderman_ratio():
    p = SiloParams()
    assert (p.grain_diameter, p.grain_density, p.young_modulus, p.poisson_ratio, p.restitution) == (1e-3, 2500, 70e6, 0.25, 0.95)
    assert p.silo_diameter >= 2.5 * p.orifice_diameter


def test_rayleigh_time_and_damping_ratio_of_the_theory_notes():
    assert rayleigh_time(0.5e-3, 2500, 70e6, 0.25) == pytest.approx(1.618e-5, rel=1e-3)
    assert damping_ratio_from_restitution(0.95) == pytest.approx(0.014903, abs=1e-6)
    assert damping_ratio_from_restitution(1.0) == 0.0


def test_packing_key_ignores_orifice_duration_and_logging_but_not_material():
    p = SiloParams()
    same = [p.replace(orifice_diameter=4e-3), p.replace(stop_time=1.0), p.replace(log_energy=False),
            p.replace(timestep_fraction=0.1), p.replace(wall_band_height=5e-3), p.replace(verlet_fraction=0.1)]
    for q in same:
        assert q.packing_key() == p.packing_key()
    for q in [p.replace(fill_seed=2), p.replace(friction_grain=0.1), p.replace(fill_height=30e-3), p.replace(restitution=0.9)]:
        assert q.packing_key() != p.packing_key()


def test_from_dict_round_trip_and_typos():
    p = SiloParams(orifice_diameter=4e-3)
    assert SiloParams.from_dict(p.to_dict()) == p
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) \['orifice_diamter'\]"):
        SiloParams.from_dict({"orifice_diamter": 4e-3})
    assert SiloParams.from_dict({"log_energy": "false"}).log_energy is False
