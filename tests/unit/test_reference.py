"""The generated reference tables in the docs are what ``yade_scripts.contract.reference`` writes now.

A parameter, a column or a summary number that changed without ``make reference`` fails here, naming
the document and the first line that differs.
"""
import difflib
import os

from yade_scripts.contract import params, reference, schema

ROOT = reference.ROOT


def _read(rel):
    with open(os.path.join(ROOT, rel), encoding="utf-8") as fh:
        return fh.read()


def test_every_doc_holds_its_blocks():
    names = set()
    for rel in reference.DOCS:
        names |= {m.group("name") for m in reference._BLOCK.finditer(_read(rel))}
    assert names == set(reference.BLOCKS), f"generated blocks found: {sorted(names)}"


def test_committed_copy_is_what_the_generator_writes():
    stale = []
    for rel in reference.DOCS:
        text = _read(rel)
        new = reference.rewrite(text)
        if new != text:
            diff = difflib.unified_diff(text.splitlines(), new.splitlines(), "committed", "generated", n=0, lineterm="")
            stale.append(f"{rel}:\n" + "\n".join(list(diff)[:12]))
    assert not stale, "run `make reference` and commit the docs:\n" + "\n".join(stale)


def test_parameter_table_has_every_field_once():
    text = reference.render_parameters()
    for f in params.SiloParams.__dataclass_fields__.values():
        assert text.count(f"| `{f.name}` |") == 1, f.name
    assert len(text.split("\n- ")) - 1 == len(params.RULES)


def test_column_reference_has_every_column_and_key():
    text = reference.render_columns()
    for table in schema.TABLES:
        assert f"**`{table.file}`**" in text
        for name in table.columns():
            assert f"| `{name}` |" in text, (table.file, name)
    for key in schema.META_KEYS:
        assert f"`{key}`" in text
    for key in schema.MEASURED_KEYS:
        assert f"| `{key}` |" in text


def test_rewrite_replaces_only_the_marked_body():
    text = "before\n<!-- generated: columns -->\nold\n<!-- end generated -->\nafter\n"
    new = reference.rewrite(text)
    assert new.startswith("before\n<!-- generated: columns -->\n") and new.endswith("<!-- end generated -->\nafter\n")
    assert "old" not in new and "timeseries.csv" in new
    assert reference.rewrite(new) == new


def test_command_line_prints_a_block(capsys):
    assert reference.main(["columns"]) == 0
    assert "crossings.csv" in capsys.readouterr().out
