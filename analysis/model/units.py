"""Quantities with optional unit suffixes (``Ds=30cm``, ``rho_b=800kg/m3``) read as SI numbers.

The parser is ``yade_scripts.contract.units`` (standard library only), the one the scene's
words (``orifice_diameter=7mm``) are read with too; this module re-exports it for the
analysis side.  One table per dimension; a unit of the wrong dimension (``Ds=30kg``) or an
unknown one is refused with the value and the units allowed, so a typo shows at once; the
number is scaled as a decimal (``36mm`` is 0.036).  ``format_si`` writes the value back with
its SI unit for the echo of the inputs.

>>> parse_quantity("Ds", "30cm", "length")
0.3
"""
from __future__ import annotations

from yade_scripts.contract.units import (DIMENSION_OF, EXAMPLE_UNIT, SI_UNIT, UNITS, UnitError, dimension_of_unit,
                                         format_si, parse_quantity, scene_value, split_quantity, to_si)

__all__ = ["DIMENSION_OF", "EXAMPLE_UNIT", "SI_UNIT", "UNITS", "UnitError", "dimension_of_unit", "format_si",
           "parse_quantity", "scene_value", "split_quantity", "to_si"]
