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


def test_paper_table_carries_the_borrowed_packing_term_at_its_upper_end(tmp_path):
    """The paper's grains with the term of other grains' fills: k and Q(6 mm) at the term's upper end, from the
    summary's ``packing_term_from_fills`` (absent without it)."""
    import json
    k = {"value": 1.6431, "stderr": 0.0272, "chi2": 22.3, "dof": 5}
    q = {"value": 3.2163e-3, "stderr": 5.77e-5, "beverloo_ratio": 1.0482, "beverloo_ratio_stderr": 0.0188}
    series = {"silo_diameter_m": 0.03, "orifice_rows": [{"Do_m": 0.006, "bulk_density_kg_per_m3": 1472.0,
                                                          "rho_ratio": 0.58, "rho_ratio_grain_mean": 0.54}],
              "packing_term_from_fills": {"young_modulus_Pa": 7e6, "at_upper": {"term": 0.0147, "k_with_C_fixed": k,
                                                                                "Q_at_6mm": q}}}
    summary = {"paper": {"k": [1.72, 0.02], "C": 0.555, "bulk_density_kg_per_m3": 1475, "Q_6mm_kg_per_s": 3.12e-3,
                         "rho_ratio": 0.55, "mu_I": 0.2, "silo_diameter_m": 0.03},
               "across_runs": {"orifice_series": series}}
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(summary))
    text = reference.render_paper(str(path))
    assert "| k, C fixed, with the packing term of the Y = 7 MPa fills at its upper end (1.47 %) | 1.643 ± 0.027" in text
    assert "3.216 ± 0.058 (Q/Q_Bev = 1.048 ± 0.019) | 3.12 |" in text
    del series["packing_term_from_fills"]
    path.write_text(json.dumps(summary))
    assert "upper end" not in reference.render_paper(str(path))
