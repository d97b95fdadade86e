"""Quantities with optional unit suffixes (``Ds=30cm``, ``rho_b=800kg/m3``) read as SI numbers.

One table per dimension; a unit of the wrong dimension (``Ds=30kg``) or an unknown one is
refused with the value and the units allowed, so a typo shows at once.  ``format_si`` writes
the value back with its SI unit for the echo of the inputs.
"""
from __future__ import annotations

import math
import re

UNITS = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "km": 1e3},
    "mass": {"kg": 1.0, "g": 1e-3, "t": 1e3},
    "density": {"kg/m3": 1.0, "kg/m^3": 1.0, "g/cm3": 1e3, "g/cm^3": 1e3, "t/m3": 1e3, "t/m^3": 1e3},
    "acceleration": {"m/s2": 1.0, "m/s^2": 1.0},
    "time": {"s": 1.0, "min": 60.0, "h": 3600.0},
    "dimensionless": {},
}
SI_UNIT = {"length": "m", "mass": "kg", "density": "kg/m^3", "acceleration": "m/s^2", "time": "s",
           "dimensionless": ""}

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


class UnitError(ValueError):
    """A quantity that cannot be read: no number, or a unit unknown or of the wrong dimension."""


def parse_quantity(name: str, text, dimension: str) -> float:
    """``text`` (a number, or a number and a unit of ``dimension``) as a float in SI units."""
    if dimension not in UNITS:
        raise ValueError(f"unknown dimension {dimension!r}")
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return float(text)
    m = _NUMBER.match(str(text))
    if not m:
        raise UnitError(f"{name} = {text!r} is not a number with an optional unit (e.g. 30cm)")
    value, unit = float(m.group(1)), m.group(2)
    if not math.isfinite(value):
        raise UnitError(f"{name} = {text!r} is not finite")
    if not unit:
        return value
    table = UNITS[dimension]
    if unit not in table:
        allowed = ", ".join(table) if table else "none (a pure number)"
        other = [d for d, t in UNITS.items() if unit in t]
        hint = f" ({unit!r} is a unit of {other[0]})" if other else ""
        raise UnitError(f"{name} = {text!r}: unit {unit!r} is not a {dimension} unit{hint}; allowed: {allowed}")
    return value * table[unit]


def format_si(value: float, dimension: str) -> str:
    unit = SI_UNIT[dimension]
    return f"{value:.6g} {unit}".rstrip()
