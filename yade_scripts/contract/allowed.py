"""The values a parameter may take, as data (standard library only).

Each field of ``SiloParams`` declares its ``allowed`` values in the table of fields
(``params._f(..., allowed=...)``): one ``Allowed`` or a tuple of them, checked in order.  An
``Allowed`` is a test and the words that say what passes, so that one declaration gives the
check, its error message (``<name> = <value> is not allowed: <text>``) and the reference
table's "allowed" column.  Rules between fields (an orifice smaller than the silo, a time step
within the stable limit) are the ``RULES`` of ``params.py``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable


@dataclass(frozen=True)
class Allowed:
    test: Callable[[Any], bool]
    text: str          # what is allowed, as the error message says it
    short: str = ""    # the same for the reference table ("" = ``text``)

    def holds(self, value: Any) -> bool:
        try:
            return bool(self.test(value))
        except (TypeError, ValueError):
            return False


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _integer(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


POSITIVE = Allowed(lambda v: _number(v) and v > 0, "must be a positive finite number (SI units)", "> 0")
NON_NEGATIVE_INT = Allowed(lambda v: _integer(v) and v >= 0, "must be an integer >= 0", "integer >= 0")


def interval(lo: float, hi: float, closed: str = "[)", text: str = "", short: str = "") -> Allowed:
    """lo..hi with the brackets of ``closed`` ("[)", "(]", "[]", "()"); ``text`` follows "allowed range is ..."."""
    left, right = closed

    def test(v):
        return (_number(v) and (v >= lo if left == "[" else v > lo) and (v <= hi if right == "]" else v < hi))
    rng = f"{left}{lo:g}, {hi:g}{right}"
    return Allowed(test, f"allowed range is {rng}{text}", short or rng)


def at_least(lo: float, text: str, short: str = "") -> Allowed:
    return Allowed(lambda v: _number(v) and v >= lo, text, short or f">= {lo:g}")


def one_of(values: tuple, text: str) -> Allowed:
    return Allowed(lambda v: v in values, text, " or ".join(repr(x) for x in values))


def check(name: str, value: Any, allowed) -> str | None:
    """The error message for ``value`` of field ``name``, or None when it is allowed."""
    if allowed is None:
        return None
    for a in (allowed if isinstance(allowed, tuple) else (allowed,)):
        if not a.holds(value):
            return f"{name} = {value!r} is not allowed: {a.text}"
    return None


def describe(allowed) -> str:
    """The reference table's words for ``allowed`` ("" when anything goes)."""
    if allowed is None:
        return ""
    return "; ".join(a.short or a.text for a in (allowed if isinstance(allowed, tuple) else (allowed,)))
