"""``name=value`` words and table cells into parameters (standard library only).

One parser for the command line of the YADE scripts, the rows of a study table and the
drivers that launch YADE: a value is read as JSON when it parses (numbers, booleans,
lists), a quoted cell loses its quotes, anything else stays a string.  Names that are
not ``SiloParams`` fields are run options (``results_dir``, ...), which each script
declares.  A quantity's unit (``7mm``) stays in the text here: ``SiloParams.from_dict`` reads it
against the field's declared unit (``contract.units``).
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


def flag_hint(words, i: int) -> str:
    """For a ``name=value`` word written as a flag (``--Ds 3m``, ``--Ds=3m``, ``-Ds``) at ``words[i]``: the
    refusal, ``--Ds 3m is a flag: write Ds=3m``; '' for any other word."""
    word = str(words[i])
    if word in ("-h", "--help") or not word.startswith("-") or word.lstrip("-")[:1] in ("", "=") or word.lstrip("-")[0].isdigit():
        return ""
    name = word.lstrip("-")
    if "=" in name:
        return f"{word} is a flag: write {name} (name=value words take no dashes)"
    value = words[i + 1] if i + 1 < len(words) and "=" not in str(words[i + 1]) \
        and not str(words[i + 1]).startswith("-") else ""
    written = f"{word} {value}".strip()
    return f"{written} is a flag: write {name}={value or 'VALUE'} (name=value words take no dashes)"


def split_words(words, options: dict) -> tuple[dict, dict]:
    """``name=value`` words -> (parameter values, options); ``options`` gives the defaults.  A word
    written as a flag (``--orifice_diameter 7mm``) is refused with the word to write instead."""
    values, opts = {}, dict(options)
    words = list(words)
    for i, word in enumerate(words):
        hint = flag_hint(words, i)
        if hint:
            raise ParameterError(hint)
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
