"""The reference tables of the documentation, generated from the code that defines them (standard library only).

Three blocks, each rendered as Markdown:

- ``parameters``: every field of ``SiloParams`` (``dataclasses.fields``: default, the ``unit``, ``role``,
  ``doc`` and ``allowed`` of its metadata) and, under the table, the rules between fields (``params.RULES``);
- ``columns``: the files of a run folder and their columns (``schema.TABLES``: each table's file, each
  column group with its switch), the keys of ``meta.json`` (``META_KEYS``) and of its ``measured``
  object (``MEASURED``);
- ``paper``: the headline numbers of the paper-size studies beside the paper's
  (``results/analysis/summary.json``, written by ``make analyse``).

Command line (from the repository root)::

    python -m yade_scripts.contract.reference parameters     # print one block (or: columns, paper)
    python -m yade_scripts.contract.reference --write        # rewrite every marked block in the docs
    python -m yade_scripts.contract.reference --check        # exit 1 when a doc is not what --write writes

In a document a block sits between ``<!-- generated: NAME -->`` and ``<!-- end generated -->``;
``make reference`` runs ``--write``, and ``tests/unit/test_reference.py`` fails when a committed copy
differs from what the generator writes now.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import sys

from . import allowed as _allowed
from . import params as _params
from . import schema as _schema
from .paths import REPO_ROOT, RESULTS_DIR

ROOT = REPO_ROOT
#: the documents that hold generated blocks (relative to the repository root)
DOCS = ("README.md", "yade_scripts/README.md")
SUMMARY = os.path.join(RESULTS_DIR, "analysis", "summary.json")

BEGIN = "<!-- generated: {name} -->"
END = "<!-- end generated -->"
_BLOCK = re.compile(r"(<!-- generated: (?P<name>[a-z]+) -->\n)(?P<body>.*?)(" + re.escape(END) + ")", re.S)

IDENTITY = {
    _params.PACKING: "packing key and run identity",
    _params.RUN: "run identity",
    _params.OUTPUT: "neither",
}


def _cell(text) -> str:
    """A Markdown table cell: pipes escaped, no line breaks."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _value(v) -> str:
    """A default as it is written on the command line (``name=value``)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (tuple, list)):
        return ",".join(_value(x) for x in v)
    if isinstance(v, str):
        return f"'{v}'"
    return str(v)


def _rule_text(rule, defaults) -> tuple:
    """(field, what is allowed) of one entry of ``params.RULES``, its words as they read for the defaults."""
    name, text = rule[0], rule[-1]
    if callable(text):
        try:
            text = text(defaults)
        except Exception as exc:  # a rule whose words need another parameter set still gets a line
            text = f"(words not available for the defaults: {type(exc).__name__})"
    return name, str(text)


def render_parameters() -> str:
    defaults = _params.SiloParams()
    lines = [
        "| name | default | unit | allowed | what it is | identity |",
        "|---|---|---|---|---|---|",
    ]
    ruled = {rule[0] for rule in getattr(_params, "RULES", ())}
    for f in dataclasses.fields(_params.SiloParams):
        md = f.metadata
        allowed = _allowed.describe(md.get("allowed"))
        if f.name in ruled:
            allowed = f"{allowed}; rules below" if allowed else "rules below"
        role = md.get("role", "")
        identity = IDENTITY.get(role, role)
        if "neutral" in md:
            identity += f" (left out at {_value(md['neutral'])})"
        default = f.default if f.default is not dataclasses.MISSING else getattr(defaults, f.name)
        lines.append("| " + " | ".join(_cell(x) for x in (
            f"`{f.name}`", _value(default), md.get("unit", ""), allowed,
            md.get("doc", ""), identity)) + " |")
    lines += ["", "Rules between fields, checked after each field's own (the numbers are those of the defaults):", ""]
    for rule in getattr(_params, "RULES", ()):
        name, text = _rule_text(rule, defaults)
        lines.append(f"- `{name}`: {text}")
    return "\n".join(lines) + "\n"


def render_columns() -> str:
    lines = [f"Schema version {_schema.SCHEMA_VERSION}. A column group is in its file exactly when its switch "
             "(a boolean parameter) is on; columns are read by name.", ""]
    for table in _schema.TABLES:
        only = f" (only with `{table.switch}=true`)" if table.switch else ""
        lines += [f"**`{table.file}`**{only}", "", "| column | group | description |", "|---|---|---|"]
        for g in table.groups:
            group = g.name + (f" (`{g.switch}`)" if g.switch else "")
            for c in g.columns:
                lines.append(f"| `{c.name}` | {_cell(group)} | {_cell(c.description)} |")
        lines.append("")
    lines += [f"**`{_schema.META}`**: the keys every run has from its start: "
              + ", ".join(f"`{k}`" for k in _schema.META_KEYS)
              + "; `status` is one of " + ", ".join(f"`{s}`" for s in _schema.STATUSES)
              + ", and a complete run's `stop_reason` one of " + ", ".join(f"`{s}`" for s in _schema.STOP_REASONS)
              + ". Under `measured`, the settled column:", "",
              "| key | what it is |", "|---|---|"]
    for key, text in _schema.MEASURED:
        lines.append(f"| `{key}` | {_cell(text)} |")
    return "\n".join(lines) + "\n"


def _pm(value, err, digits) -> str:
    return f"{value:.{digits}f}" + ("" if err is None else f" ± {err:.{digits}f}")


def _span(values, digits) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.{digits}f}" if round(lo, digits) == round(hi, digits) else f"{lo:.{digits}f}–{hi:.{digits}f}"


def render_paper(summary_path: str | None = None) -> str:
    path = summary_path or os.path.join(ROOT, SUMMARY)
    if not os.path.exists(path):
        return f"(no `{SUMMARY}`: run `make analyse`, then `make reference`)\n"
    with open(path) as fh:
        s = json.load(fh)
    paper = s["paper"]
    runs = s.get("across_runs", {})
    rows = []
    o = runs.get("orifice_series")
    if o:
        ds = 1e3 * o["silo_diameter_m"]
        dos = sorted({r["Do_m"] for r in o["orifice_rows"]})
        span = f"{1e3 * dos[0]:g}–{1e3 * dos[-1]:g} mm"
        k_p = paper["k"]
        for key, label in (("k_with_C_fixed", f"k, C = π√2/8 fixed, Do = {span}"),
                           ("k_with_C_fixed_without_smallest",
                            f"k, C fixed, without Do = {1e3 * (o.get('k_with_C_fixed_without_smallest') or {}).get('without_Do_m', dos[0]):g} mm")):
            k = o.get(key)
            if k:
                rows.append((label, f"{_pm(k['value'], k['stderr'], 3)} (χ²/dof = {k['chi2']:.1f}/{k['dof']})",
                             f"{k_p[0]:g} ± {k_p[1]:g}"))
        c, k = o.get("C_free_without_smallest"), o.get("k_free_without_smallest")
        if c and k:
            rows.append((f"C and k free, without Do = {1e3 * o.get('free_without_Do_m', dos[0]):g} mm",
                         f"C = {_pm(c['value'], c['stderr'], 3)}, k = {_pm(k['value'], k['stderr'], 2)}",
                         f"C = π√2/8 = {paper['C']:.3f} (theory), k = {k_p[0]:g}"))
        rows.append(("ρb [kg/m³]", _span([r["bulk_density_kg_per_m3"] for r in o["orifice_rows"]], 0),
                     f"{paper['bulk_density_kg_per_m3']:g}"))
        q6 = o.get("Q_at_6mm")
        if q6:
            n = q6.get("rows", 1)
            rows.append(("Q(Do = 6 mm) [g/s]", f"{_pm(1e3 * q6['value'], 1e3 * q6['stderr'], 3)}"
                         + (f" (weighted mean of {n} rows)" if n > 1 else ""), f"{1e3 * q6['paper']:g}"))
            rows.append(("v_o(Do = 6 mm) [m/s]", f"{q6['v_o_area_mean_m_per_s']:.4f} area mean, "
                         f"{q6['v_o_grain_mean_m_per_s']:.4f} grain mean", f"{q6['v_o_paper_m_per_s']:g}"))
        six = [r for r in o["orifice_rows"] if abs(r["Do_m"] - 0.006) < 1e-9]
        if six:
            rows.append(("ρo/ρb (Do = 6 mm)", f"{_span([r['rho_ratio'] for r in six], 3)} area mean, "
                         f"{_span([r['rho_ratio_grain_mean'] for r in six], 3)} grain mean of v_o",
                         f"{paper['rho_ratio']:g}"))
        rows.append(("ρo/ρb, all orifices", f"{_span([r['rho_ratio'] for r in o['orifice_rows']], 3)} (area mean), "
                     "rising with Do", ""))
        where_o = f"orifice series: Ds = {ds:g} mm, steady flow"
    f = runs.get("friction_series")
    if f and "fixed" in f.get("rules", {}):
        per_run = f["rules"]["fixed"]["per_run"]
        plateau = [per_run[run]["mu_I"] for run, r in f["rows"].items()
                   if r["mu"] >= 0.3 and run in per_run and per_run[run].get("is_fit")]
        if plateau:
            rows.append((f"μ(I), rule `fixed`, μ ≥ 0.3 (friction series, Ds = {1e3 * f['silo_diameter_m']:g} mm)",
                         _span(plateau, 3), f"{paper['mu_I']:g}"))
    rows += _paper_fills_rows(runs, paper) + _borrowed_term_rows(o or {}, paper) + _paper_heads_rows(runs, paper)
    lines = ["| quantity | this package | paper |", "|---|---|---|"]
    lines += [f"| {_cell(a)} | {_cell(b)} | {_cell(c)} |" for a, b, c in rows]
    if o:
        lines += ["", f"From `{SUMMARY}` ({where_o}; errors: one standard error, from block means).",
                  "Every number, its fit and its caveats: `results/analysis/report.md`."]
    return "\n".join(lines) + "\n"


def _paper_fills_rows(runs: dict, paper: dict) -> list:
    """The paper's silo in other grains over independent fills: Q(Do = 6 mm) and the packing term measured there."""
    rows = []
    for o in runs.get("orifice_series_other") or []:
        f = o.get("fills_at_size") or {}
        if abs(o.get("silo_diameter_m", 0) - paper["silo_diameter_m"]) > 1e-9 or not f.get("term"):
            continue
        y = f"Y = {o['young_modulus_Pa'] / 1e6:g} MPa"
        for size in f["sizes"]:
            if abs(size["Do_m"] - 0.006) < 1e-9 and size.get("Q_with_term"):
                q, r = size["Q_with_term"], size["ratio_with_term"]
                rows.append((f"Q(Do = 6 mm) [g/s], {y}, over {size['fills']} fills",
                             f"{_pm(1e3 * q['value'], 1e3 * q['stderr'], 3)} (Q/Q_Bev = {_pm(r['value'], r['stderr'], 3)})",
                             f"{1e3 * paper['Q_6mm_kg_per_s']:g}"))
        t = f["term"]
        rows.append((f"packing term of Q at Ds = {1e3 * o['silo_diameter_m']:g} mm ({y} fills)",
                     f"{100 * t['relative']:.2f} % (68 %: {100 * t['interval_68'][0]:.2f}–{100 * t['interval_68'][1]:.2f} %)",
                     ""))
    return rows


def _borrowed_term_rows(o: dict, paper: dict) -> list:
    """The paper's grains with the packing term measured over the fills of other grains at their silo, at the
    upper end of its 68 % interval (``packing_term_from_fills``): k with C fixed and Q(Do = 6 mm)."""
    b = o.get("packing_term_from_fills") or {}
    up = b.get("at_upper") or {}
    if not up:
        return []
    where = (f"with the packing term of the Y = {b['young_modulus_Pa'] / 1e6:g} MPa fills at its upper end "
             f"({100 * up['term']:.2f} %)")
    rows = []
    k = up.get("k_with_C_fixed")
    if k:
        rows.append((f"k, C fixed, {where}", f"{_pm(k['value'], k['stderr'], 3)} (χ²/dof = {k['chi2']:.1f}/{k['dof']})",
                     f"{paper['k'][0]:g} ± {paper['k'][1]:g}"))
    q = up.get("Q_at_6mm")
    if q:
        ratio = (f" (Q/Q_Bev = {_pm(q['beverloo_ratio'], q['beverloo_ratio_stderr'], 3)})"
                 if q.get("beverloo_ratio_stderr") else "")
        rows.append((f"Q(Do = 6 mm) [g/s], {where}", f"{_pm(1e3 * q['value'], 1e3 * q['stderr'], 3)}{ratio}",
                     f"{1e3 * paper['Q_6mm_kg_per_s']:g}"))
    return rows


def _paper_heads_rows(runs: dict, paper: dict) -> list:
    """mu(I), rule ``fixed``, fitted to steady Q against the head of each head series."""
    rows = []
    for o in [runs.get("head_series")] + list(runs.get("head_series_other") or []):
        m = (o or {}).get("mu_I_of_heads") or {}
        fit = ((m.get("rules") or {}).get("fixed") or {}).get("over_heads")
        if not fit or not fit.get("is_fit", True):
            continue
        heads = _span(m["heads_over_Ds"], 2)
        rows.append((f"μ(I), rule `fixed`, fitted over the heads {heads} Ds (μ = {m['mu']:g}, Ds = "
                     f"{1e3 * o['silo_diameter_m']:g} mm)",
                     f"{_pm(fit['value'], fit['stderr'], 3)} (χ²/dof = {fit['chi2']:.0f}/{fit['dof']})", f"{paper['mu_I']:g}"))
    return rows


BLOCKS = {"parameters": render_parameters, "columns": render_columns, "paper": render_paper}


def render(name: str) -> str:
    if name not in BLOCKS:
        raise KeyError(f"no generated block {name!r}: the blocks are {', '.join(BLOCKS)}")
    return BLOCKS[name]()


def rewrite(text: str) -> str:
    """``text`` with the body of every marked block replaced by what its generator writes now."""
    def sub(m):
        return m.group(1) + render(m.group("name")) + m.group(4)
    return _BLOCK.sub(sub, text)


def stale_docs(root: str = ROOT) -> list:
    """The documents whose generated blocks differ from what ``--write`` would write."""
    out = []
    for rel in DOCS:
        with open(os.path.join(root, rel), encoding="utf-8") as fh:
            text = fh.read()
        if rewrite(text) != text:
            out.append(rel)
    return out


def write_docs(root: str = ROOT) -> list:
    written = []
    for rel in DOCS:
        path = os.path.join(root, rel)
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
        new = rewrite(text)
        if new != text:
            tmp = path + ".tmp-reference"
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(new)
            os.replace(tmp, path)
            written.append(rel)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m yade_scripts.contract.reference",
                                 description="print or write the generated reference tables")
    ap.add_argument("block", nargs="?", choices=sorted(BLOCKS), help="print this block")
    ap.add_argument("--write", action="store_true", help=f"rewrite the marked blocks in {', '.join(DOCS)}")
    ap.add_argument("--check", action="store_true", help="exit 1 when a document is not what --write writes")
    args = ap.parse_args(argv)
    if args.write:
        written = write_docs()
        print("rewrote " + ", ".join(written) if written else "the generated blocks are up to date")
        return 0
    if args.check:
        stale = stale_docs()
        if stale:
            print("out of date (run `make reference`): " + ", ".join(stale), file=sys.stderr)
            return 1
        return 0
    sys.stdout.write(render(args.block or "parameters"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
