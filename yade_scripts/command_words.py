"""The ``name=value`` words of ``silo_run.py``, read and checked without YADE (standard library only).

``silo_run.py`` reads its command line here before it builds anything, so a bad word ends the
run at once: exit status 2 and one line ``[params] error: ...`` on stderr that names the word
or the value.  The same reading can be run on its own, without YADE::

    python -m yade_scripts.command_words [name=value ...]     (prints the run's name, or the error)

A field with a unit ("m", "s", "Pa", "kg/m^3", "m/s^2", "J") takes its value in SI or with a unit of
that dimension (``orifice_diameter=7mm``, ``stop_time=500ms``, ``young_modulus=70MPa``;
``contract.units``, scaled as a decimal, so ``6mm`` and ``0.006`` are one run); a bare number is SI.

``check_types`` refuses a value of the wrong type for its field (text or a list for a number, a
fraction for an integer, a unit of another dimension) naming the field and the value; without it ``SiloParams``' range checks
would stop on a ``TypeError`` that names neither.  The study driver and the run reader use it too.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import warnings
from typing import Callable, Mapping, Optional

from .contract.params import ParameterError, SiloParams, _as_quantity
from .contract.units import DIMENSION_OF, EXAMPLE_UNIT
from .contract.paths import REPO_ROOT, results_path
from .contract.words import split_words



def default_options(repo_root: str = REPO_ROOT) -> dict:
    """The run options of ``silo_run.py`` (words that are not ``SiloParams`` fields) and their defaults."""
    return {"results_dir": results_path("runs", root=repo_root), "cache_dir": "", "timing": "0",
            "fill_only": "0", "resume": "1", "mpi": "0", "mpi_count_every_step": "0", "mpi_verify": "0",
            "clear_contacts": "0"}


def check_types(values: Mapping) -> None:
    """Refuse (ParameterError naming the field and the value) a value whose type its field cannot hold:
    anything but a number for a number (booleans are not numbers here), a fraction for an integer.
    Names that are not fields are left to ``SiloParams.from_dict`` (it lists the known ones)."""
    fields = {f.name: f for f in dataclasses.fields(SiloParams)}
    for name, value in values.items():
        f = fields.get(name)
        default = f.default if f is not None else dataclasses.MISSING
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            continue
        if isinstance(default, float):
            value = _as_quantity(name, value, f.metadata["unit"])      # "7mm" for a length: 0.007
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            unit = f.metadata["unit"]
            kind = ("an integer" if isinstance(default, int) else
                    f"a number (SI units: {unit}, or with a unit, e.g. {_example(unit)})" if unit in DIMENSION_OF
                    else "a number (SI units)")
            raise ParameterError(f"{name} = {value!r} is not allowed: must be {kind}")
        if isinstance(default, int) and isinstance(value, float) and not value.is_integer():
            raise ParameterError(f"{name} = {value!r} is not allowed: must be an integer")


def _example(unit: str) -> str:
    """A value with a unit for a field declared in ``unit``, for a refusal: "7mm" for "m"."""
    return {"m": "7mm", "s": "500ms", "Pa": "70MPa", "J": "1nJ"}.get(unit, f"1{EXAMPLE_UNIT.get(DIMENSION_OF[unit], unit)}")


def checked_params(values: Mapping) -> SiloParams:
    """``SiloParams.from_dict(values)`` after ``check_types``."""
    check_types(values)
    return SiloParams.from_dict(values)


def params_from_words(argv, options: dict, table_row: Optional[Callable] = None) -> tuple:
    """``name=value`` words -> (SiloParams, options); ``table_row(values, options) -> (values, options)``
    (a yade-batch row, read by YADE) overrides both.  Raises ParameterError naming the word or the value."""
    values, options = split_words(argv, options)
    if table_row is not None:
        values, options = table_row(values, options)
    params = checked_params(values)
    if not options["cache_dir"]:
        options["cache_dir"] = os.path.join(os.path.dirname(os.path.abspath(options["results_dir"])), "cache")
    return params, options


def read_command_line(argv, options: dict, table_row: Optional[Callable] = None):
    """``params_from_words`` as a command reads it: its warnings printed as ``[params] warning: ...``
    lines; (SiloParams, options), or None after one line ``[params] error: ...`` on stderr."""
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("ignore")
            warnings.simplefilter("always", UserWarning)
            got = params_from_words(argv, options, table_row)
    except ParameterError as exc:
        print(f"[params] error: {exc}", file=sys.stderr, flush=True)
        return None
    for w in caught:
        print(f"[params] warning: {w.message}", flush=True)
    return got


def main(argv=None) -> int:
    """Check ``silo_run.py``'s words: 0 and the run's name, or 2 and the error line."""
    got = read_command_line(sys.argv[1:] if argv is None else argv, default_options())
    if got is None:
        return 2
    print(f"[params] run {got[0].name}: the words are valid")
    return 0


if __name__ == "__main__":
    sys.exit(main())
