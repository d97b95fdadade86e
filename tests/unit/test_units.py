"""One units parser for both sides (``yade_scripts.contract.units``): exact decimals, the scene's words."""
import pytest

from yade_scripts.command_words import default_options, params_from_words
from yade_scripts.contract import units
from yade_scripts.contract.params import ParameterError, SiloParams
from yade_scripts.contract.words import params_from_cells, split_words

from analysis.model import units as analysis_units


@pytest.mark.parametrize("text,dim,si", [("36mm", "length", 0.036), ("0.1mm", "length", 1e-4), ("7mm", "length", 0.007),
                                         ("500ms", "time", 0.5), ("70MPa", "pressure", 70e6), ("1nJ", "energy", 1e-9),
                                         ("2.5g/cm3", "density", 2500.0), ("3", "length", 3.0)])
def test_decimals_are_scaled_exactly(text, dim, si):
    assert units.parse_quantity("x", text, dim) == si          # equal, not approximately equal


def test_the_analysis_side_uses_the_same_parser():
    assert analysis_units.parse_quantity is units.parse_quantity and analysis_units.UnitError is units.UnitError


@pytest.mark.parametrize("word,field,si", [("orifice_diameter=7mm", "orifice_diameter", 0.007),
                                           ("stop_time=500ms", "stop_time", 0.5),
                                           ("young_modulus=70MPa", "young_modulus", 70e6),
                                           ("grain_density=2.5g/cm3", "grain_density", 2500.0),
                                           ("gravity=9.81m/s2", "gravity", 9.81),
                                           ("settle_kinetic_energy=0.1nJ", "settle_kinetic_energy", 1e-10),
                                           ("snapshot_times=0,500ms,1s", "snapshot_times", (0.0, 0.5, 1.0))])
def test_scene_words_take_units_of_their_field(word, field, si):
    p, _ = params_from_words([word], default_options())
    assert getattr(p, field) == si


def test_the_identity_does_not_depend_on_how_a_length_is_written():
    a, _ = params_from_words(["orifice_diameter=6mm"], default_options())
    b, _ = params_from_words(["orifice_diameter=0.006"], default_options())
    c = SiloParams.from_dict({"orifice_diameter": "0.6cm"})
    assert a == b == c == SiloParams() and a.identity() == b.identity() == c.identity() == SiloParams().identity()
    row = params_from_cells({"description": "x", "silo_diameter": "36mm", "orifice_diameter": "0.006"})
    assert row == SiloParams.from_dict({"silo_diameter": 0.036}) and row.silo_diameter == 0.036


@pytest.mark.parametrize("word,says", [("orifice_diameter=7kg", r"'kg' is a unit of mass, and orifice_diameter is in m"),
                                       ("stop_time=5mm", r"'mm' is a unit of length, and stop_time is in s"),
                                       ("young_modulus=7furlong", r"'furlong' is not a unit known here"),
                                       ("orifice_diameter=abc", r"must be a number \(SI units: m, or with a unit"),
                                       ("poisson_ratio=0.3mm", r"poisson_ratio = '0.3mm' is not allowed: must be a number")])
def test_a_unit_of_the_wrong_dimension_is_refused_naming_the_field(word, says):
    with pytest.raises(ParameterError, match=says):
        params_from_words([word], default_options())


def test_a_bare_number_stays_SI_for_the_scene():
    p, _ = params_from_words(["orifice_diameter=0.007", "stop_time=2"], default_options())
    assert p.orifice_diameter == 0.007 and p.stop_time == 2.0


@pytest.mark.parametrize("words,says", [(["--orifice_diameter", "7mm"], "write orifice_diameter=7mm"),
                                        (["--orifice_diameter=7mm"], "write orifice_diameter=7mm")])
def test_a_word_written_as_a_flag_is_told_how_to_write_it(words, says):
    with pytest.raises(ParameterError, match=says):
        split_words(words, {})
