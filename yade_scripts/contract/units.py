"""Quantities with unit suffixes (``36mm``, ``500ms``, ``70MPa``, ``800kg/m3``) read as SI numbers
(standard library only: YADE's Python reads the scene's words here too).

One table per dimension.  The number and the unit's factor are multiplied as decimals
(``decimal.Decimal``) and the product is then rounded once to a float, so ``36mm`` is 0.036
exactly as ``0.036`` is, not 0.036000000000000004: a run's identity does not depend on how a
length was written.  A unit of the wrong dimension (``30kg`` for a length) or an unknown one is
refused naming the value and the units allowed.

Two readers share the tables:

* ``parse_quantity(name, text, dimension)``: the theory's inputs (``silo-analysis predict``);
  a bare number is SI here, ``split_quantity`` tells the caller whether a unit was written;
* ``scene_value(name, value, si_unit)``: a ``SiloParams`` field whose declared unit is
  ``si_unit`` ("m", "s", "Pa", "kg/m^3", "m/s^2", "J"); a bare number stays SI (the scene's
  documented convention), a number with a unit of that dimension is converted, any other unit
  is refused naming the field and its unit.
"""
from __future__ import annotations

import decimal
import math
import re

#: unit -> factor to SI (as decimal text, so that the product is exact before the one rounding)
UNITS = {
    "length": {"m": "1", "cm": "1e-2", "mm": "1e-3", "um": "1e-6", "km": "1e3"},
    "mass": {"kg": "1", "g": "1e-3", "t": "1e3"},
    "density": {"kg/m3": "1", "kg/m^3": "1", "g/cm3": "1e3", "g/cm^3": "1e3", "t/m3": "1e3", "t/m^3": "1e3"},
    "acceleration": {"m/s2": "1", "m/s^2": "1"},
    "time": {"s": "1", "ms": "1e-3", "us": "1e-6", "min": "60", "h": "3600"},
    "pressure": {"Pa": "1", "kPa": "1e3", "MPa": "1e6", "GPa": "1e9"},
    "energy": {"J": "1", "mJ": "1e-3", "uJ": "1e-6", "nJ": "1e-9", "pJ": "1e-12"},
    "angle": {"rad": "1", "deg": repr(math.pi / 180.0)},
    "dimensionless": {},
}
#: each dimension's SI unit, as the echo writes it and as ``SiloParams`` declares it
SI_UNIT = {"length": "m", "mass": "kg", "density": "kg/m^3", "acceleration": "m/s^2", "time": "s",
           "pressure": "Pa", "energy": "J", "angle": "rad", "dimensionless": ""}
#: a declared SI unit -> its dimension ("-" is a pure number)
DIMENSION_OF = {unit: dim for dim, unit in SI_UNIT.items() if unit}
#: a second unit for the examples in a refusal ("give a unit, e.g. Ds=3m or Ds=3000mm")
EXAMPLE_UNIT = {"length": "mm", "mass": "t", "density": "t/m3", "acceleration": "m/s2", "time": "ms",
                "pressure": "kPa", "energy": "mJ", "angle": "deg"}

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


class UnitError(ValueError):
    """A quantity that cannot be read: no number, or a unit unknown or of the wrong dimension."""


def split_quantity(name: str, text) -> tuple:
    """``text`` as (number as ``decimal.Decimal``, unit text, '' when none); UnitError when it is not
    a number with an optional unit."""
    m = _NUMBER.match(str(text))
    if not m:
        raise UnitError(f"{name} = {text!r} is not a number with an optional unit (e.g. 30cm)")
    return decimal.Decimal(m.group(1)), m.group(2)


def dimension_of_unit(unit: str) -> list:
    """The dimensions whose table holds ``unit`` (empty when none does)."""
    return [d for d, t in UNITS.items() if unit in t]


def to_si(number: decimal.Decimal, unit: str, dimension: str) -> float:
    """``number`` ``unit`` in SI, scaled as decimals and rounded once to a float."""
    factor = decimal.Decimal(UNITS[dimension][unit]) if unit else decimal.Decimal(1)
    with decimal.localcontext() as ctx:
        ctx.prec = 40
        return float(number * factor)


def parse_quantity(name: str, text, dimension: str) -> float:
    """``text`` (a number, or a number and a unit of ``dimension``) as a float in SI units; a bare number
    is taken as SI.

    >>> parse_quantity("Ds", "36mm", "length")
    0.036
    """
    if dimension not in UNITS:
        raise ValueError(f"unknown dimension {dimension!r}")
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return float(text)
    number, unit = split_quantity(name, text)
    if not number.is_finite():
        raise UnitError(f"{name} = {text!r} is not finite")
    if not unit:
        return to_si(number, "", dimension)
    table = UNITS[dimension]
    if unit not in table:
        allowed = ", ".join(table) if table else "none (a pure number)"
        other = [d for d in dimension_of_unit(unit) if d != dimension]
        hint = f" ({unit!r} is a unit of {other[0]})" if other else ""
        raise UnitError(f"{name} = {text!r}: unit {unit!r} is not a {dimension} unit{hint}; allowed: {allowed}")
    value = to_si(number, unit, dimension)
    if not math.isfinite(value):
        raise UnitError(f"{name} = {text!r} is not finite")
    return value


def scene_value(name: str, value, si_unit: str):
    """A ``SiloParams`` field's value with its unit read: a text ``number[unit]`` for a field declared in
    ``si_unit`` becomes a float in SI (a bare number stays SI); anything else is returned as it was, for
    the type checks.  UnitError when the unit does not convert to ``si_unit``, naming the field and its unit.

    >>> scene_value("orifice_diameter", "7mm", "m"), scene_value("stop_time", "500ms", "s")
    (0.007, 0.5)
    """
    dimension = DIMENSION_OF.get(si_unit)
    if dimension is None or not isinstance(value, str) or not _NUMBER.match(value):
        return value
    number, unit = split_quantity(name, value)
    if unit and unit not in UNITS[dimension]:
        other = dimension_of_unit(unit)
        what = f"{unit!r} is a unit of {other[0]}" if other else f"{unit!r} is not a unit known here"
        raise UnitError(f"{name} = {value!r} is not allowed: {what}, and {name} is in {si_unit} "
                        f"(give {', '.join(UNITS[dimension])}, or a bare number in {si_unit})")
    out = to_si(number, unit, dimension)
    if not math.isfinite(out):
        raise UnitError(f"{name} = {value!r} is not allowed: not finite")
    return out


def format_si(value: float, dimension: str) -> str:
    """``value`` with its SI unit, 6 significant digits (the echo of an input)."""
    unit = SI_UNIT[dimension]
    return f"{value:.6g} {unit}".rstrip()
