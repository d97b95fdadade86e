"""``name=value`` words and table cells into parameters (standard library only).

One parser for the command line of the YADE scripts, the rows of a study table and the
drivers that launch YADE: a value is read as JSON when it parses (numbers, booleans,
lists), a quoted cell loses its quotes, anything else stays a string.  Names that are
not ``SiloParams`` fields are run options (``results_dir``, ...), which each script
declares.
"""
from __future__ import annotations

import json

from .params import ParameterError, SiloParams


def parse_value(raw: str):
    if len(raw) >= 2 and raw[0] == raw[-1] and raw[0] in "'\"":
        return raw[1:-1]
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return raw


def split_words(words, options: dict) -> tuple[dict, dict]:
    """``name=value`` words -> (parameter values, options); ``options`` gives the defaults."""
    values, opts = {}, dict(options)
    for word in words:
        if "=" not in word:
            raise ParameterError(f"argument {word!r} is not of the form name=value")
        key, raw = word.split("=", 1)
        if key in opts:
            opts[key] = raw
        else:
            values[key] = parse_value(raw)
    return values, opts


def params_from_cells(cells: dict, ignore=("description",)) -> SiloParams:
    """A study-table row (column -> cell text) as parameters; ``!``-columns are yade-batch's."""
    values = {k: parse_value(v) for k, v in cells.items() if k not in ignore and not k.startswith("!")}
    return SiloParams.from_dict(values)


def to_words(params: SiloParams, only_changed: bool = False) -> list:
    """Parameters as ``name=value`` words that ``split_words`` reads back to the same object."""
    default = SiloParams().to_dict() if only_changed else {}
    return [f"{k}={json.dumps(v)}" for k, v in params.to_dict().items()
            if not only_changed or default.get(k) != v]
