"""Bad inputs at every entry point: exit status 2 and one line on stderr that names the value or the file
(and its line or column where known), never a traceback.

Every case is a row of ``CASES``: the command, the kind of bad input, what it is, and what its line must
name.  Each runs as a subprocess (its real exit status and stderr) on files damaged under a temporary
folder from a small committed run.  ``analyse`` over several runs skips a bad one with one warning line and
analyses the others (exit 0); when it can use none it exits 1 (the two documented non-2 rows).

``python tests/unit/test_bad_inputs.py`` runs every case and writes ``results/benchmarks/bad-inputs.md``
from the same list; ``test_the_committed_table_lists_these_cases`` checks that the committed copy is current.
"""
from __future__ import annotations

import glob
import json
import os
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Optional

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TABLE = os.path.join(REPO, "results", "benchmarks", "bad-inputs.md")
KINDS = ("wrong type", "out of range", "unknown word", "corrupt", "truncated", "missing", "unwritable")

CLI = ("-m", "analysis.cli")
STUDY = ("-m", "analysis.drivers.study")
WORDS = ("-m", "yade_scripts.command_words")
ENTRY = {CLI: "silo-analysis", STUDY: "python -m analysis.drivers.study",
         WORDS: "silo_run.py words (python -m yade_scripts.command_words)"}


def committed_run(prefix: str) -> str:
    """The committed run folder results/runs/<prefix>* (free discharge; its name may carry a suffix)."""
    found = sorted(d for d in glob.glob(os.path.join(REPO, "results", "runs", prefix + "*"))
                   if "_feed" not in os.path.basename(d) and os.path.isfile(os.path.join(d, "meta.json")))
    if not found:
        raise FileNotFoundError(f"no committed run results/runs/{prefix}*")
    return found[0]


#: the small committed runs the bad files are made from (Ds = 10 mm, 1143 grains, about 200 kB each)
SMALL = "Ds10mm_Do3.5mm_z14mm_mu0.5-0.5_e0.95_seed1"
SMALL_2 = "Ds10mm_Do4mm_z14mm_mu0.5-0.5_e0.95_seed1"


# ------------------------------------------------------------------------------ damaging a copy
def run_copy(d: str, name: str = "run", prefix: str = SMALL) -> str:
    dst = os.path.join(d, name)
    shutil.copytree(committed_run(prefix), dst)
    return dst


def _lines(path: str) -> list:
    with open(path) as fh:
        return fh.read().split("\n")


def _write(path: str, text) -> None:
    with open(path, "wb" if isinstance(text, bytes) else "w") as fh:
        fh.write(text)


def _set(path: str, line: int, column: str, value: str) -> None:
    lines = _lines(path)
    cells = lines[line - 1].split(",")
    cells[lines[0].split(",").index(column)] = value
    lines[line - 1] = ",".join(cells)
    _write(path, "\n".join(lines))


def set_cell(file: str, line: int, column: str, value: str) -> Callable:
    """A copy of the run whose ``file`` holds ``value`` at ``line`` (the header is line 1), ``column``."""
    def setup(d):
        _set(os.path.join(run_copy(d), file), line, column, value)
    return setup


def edit_lines(file: str, edit: Callable) -> Callable:
    """A copy of the run whose ``file`` is ``edit(text lines)`` joined again (``edit`` gets the lines
    without the empty string after the last line break and returns the text to write)."""
    def setup(d):
        path = os.path.join(run_copy(d), file)
        _write(path, edit(_lines(path)[:-1]))
    return setup


def edit_meta(edit: Callable) -> Callable:
    """A copy of the run whose meta.json is ``edit(meta)`` (a dict edited in place, or the text to write)."""
    def setup(d):
        path = os.path.join(run_copy(d), "meta.json")
        with open(path) as fh:
            meta = json.load(fh)
        out = edit(meta)
        _write(path, out if isinstance(out, str) else json.dumps(meta, indent=1))
    return setup


def remove(file: str) -> Callable:
    def setup(d):
        os.remove(os.path.join(run_copy(d), file))
    return setup


def a_file(name: str = "file") -> Callable:
    def setup(d):
        _write(os.path.join(d, name), "not a folder\n")
    return setup


def table(text: str) -> Callable:
    """A study table ``d/t.table``: a comment, a header and two good rows, edited by ``text`` (line 3 on)."""
    def setup(d):
        _write(os.path.join(d, "t.table"), "# two rows of the small silo\n"
               "description silo_diameter orifice_diameter fill_height stop_time\n" + text)
    return setup


GOOD_ROWS = "Do3mm 0.01 0.003 0.014 0.4\nDo4mm 0.01 0.004 0.014 0.4\n"


def several_runs(d):
    """Two good runs and one whose time series holds a word: the bad one is skipped."""
    run_copy(d, "runs/a_good", SMALL)
    run_copy(d, "runs/b_good", SMALL_2)
    _set(os.path.join(run_copy(d, "runs/c"), "timeseries.csv"), 6, "mass_inside_kg", "abc")


def no_good_run(d):
    """Two runs, both bad: a corrupt snapshot file, a time series cut short."""
    run_copy(d, "runs/a")
    with open(os.path.join(d, "runs", "a", "snapshots.npz"), "r+b") as fh:
        fh.truncate(200)
    run_copy(d, "runs/b")
    path = os.path.join(d, "runs", "b", "timeseries.csv")
    _write(path, "\n".join(_lines(path)[:10]) + "\n0.1,0.0014")


def check_analysed(d, out):
    with open(os.path.join(d, "out", "summary.json")) as fh:
        doc = json.load(fh)
    assert len(doc["runs"]) == 2 and [s["path"] for s in doc["skipped"]] == [os.path.join(d, "runs", "c")]
    assert "wrote" in out


# ------------------------------------------------------------------------------ the cases
@dataclass(frozen=True)
class Case:
    id: str
    entry: tuple          # CLI, STUDY or WORDS
    kind: str             # one of KINDS
    input: str            # what is bad, for the table
    args: tuple           # the command's arguments; {d} is the case's folder
    names: tuple          # regular expressions that its stderr must hold (the value, the file, the line)
    setup: Optional[Callable] = None
    rc: int = 2
    lines: int = 1        # lines of stderr
    check: Optional[Callable] = field(default=None, compare=False)

    @property
    def command(self) -> str:
        sub = self.args[0] if self.entry == CLI and not self.args[0].startswith("-") else ""
        return ENTRY[self.entry] + (f" {sub}" if sub and sub in ("quick", "analyse", "predict") else "")


RUN = "{d}/run"
TS = r"run/timeseries\.csv"
CASES = (
    # --- silo-analysis quick: a run folder and its files
    Case("quick-word-in-cell", CLI, "wrong type", "timeseries.csv: 'abc' in mass_inside_kg, line 6", ("quick", RUN),
         (TS + r": line 6, column 'mass_inside_kg': 'abc' is not a number",), set_cell("timeseries.csv", 6, "mass_inside_kg", "abc")),
    Case("quick-word-in-optional-table", CLI, "wrong type", "crossings.csv: 'x1' in mass_kg, line 3", ("quick", RUN),
         (r"run/crossings\.csv: line 3, column 'mass_kg': 'x1' is not a number",), set_cell("crossings.csv", 3, "mass_kg", "x1")),
    Case("quick-folder-is-a-file", CLI, "wrong type", "the runs folder is a file", ("quick", "{d}/file"),
         (r"/file: not a folder",), a_file()),
    Case("quick-meta-parameter-text", CLI, "wrong type", "meta.json: poisson_ratio = \"abc\"", ("quick", RUN),
         (r"run/meta\.json: parameters are not valid SiloParams \(poisson_ratio = 'abc' is not allowed: must be a number",),
         edit_meta(lambda m: m["parameters"].update(poisson_ratio="abc"))),
    Case("quick-meta-parameter-range", CLI, "out of range", "meta.json: restitution = 2", ("quick", RUN),
         (r"run/meta\.json: parameters are not valid SiloParams \(restitution = 2\.0 is not allowed: allowed range is \(0, 1\]",),
         edit_meta(lambda m: m["parameters"].update(restitution=2))),
    Case("quick-measured-negative", CLI, "out of range", "meta.json: measured.bulk_density_kg_per_m3 = -1", ("quick", RUN),
         (r"run/meta\.json: measured\.bulk_density_kg_per_m3 = -1 is not a positive number",),
         edit_meta(lambda m: m["measured"].update(bulk_density_kg_per_m3=-1))),
    Case("quick-schema-version", CLI, "out of range", "meta.json: schema_version = 99", ("quick", RUN),
         (r"run/meta\.json: schema_version 99 not in",), edit_meta(lambda m: m.update(schema_version=99))),
    Case("quick-time-decreases", CLI, "out of range", "timeseries.csv: lines 5 and 6 swapped", ("quick", RUN),
         (TS + r": time_s is not finite and increasing",),
         edit_lines("timeseries.csv", lambda L: "\n".join(L[:4] + [L[5], L[4]] + L[6:]) + "\n")),
    Case("quick-meta-unknown-parameter", CLI, "unknown word", "meta.json: parameter orifice_diamter", ("quick", RUN),
         (r"run/meta\.json: parameters are not valid SiloParams \(unknown parameter\(s\) \['orifice_diamter'\]",),
         edit_meta(lambda m: m["parameters"].update(orifice_diamter=6e-3))),
    Case("quick-renamed-column", CLI, "unknown word", "timeseries.csv: column mass_inside_kg named mass_kg", ("quick", RUN),
         (TS + r": missing column\(s\) \['mass_inside_kg'\]",),
         edit_lines("timeseries.csv", lambda L: "\n".join([L[0].replace("mass_inside_kg", "mass_kg")] + L[1:]) + "\n")),
    Case("quick-meta-not-json", CLI, "corrupt", "meta.json: not JSON", ("quick", RUN),
         (r"run/meta\.json: corrupt JSON",), edit_meta(lambda m: "status: complete\n")),
    Case("quick-meta-not-an-object", CLI, "corrupt", "meta.json: a JSON list", ("quick", RUN),
         (r"run/meta\.json: lacks 'status' or 'parameters'",), edit_meta(lambda m: "[]\n")),
    Case("quick-extra-field", CLI, "corrupt", "timeseries.csv: line 7 with one field more", ("quick", RUN),
         (TS + r": line 7 has \d+ fields for \d+ columns",),
         edit_lines("timeseries.csv", lambda L: "\n".join(L[:6] + [L[6] + ",0"] + L[7:]) + "\n")),
    Case("quick-blank-line", CLI, "corrupt", "timeseries.csv: an empty line 8", ("quick", RUN),
         (TS + r": line 8 is empty",), edit_lines("timeseries.csv", lambda L: "\n".join(L[:7] + [""] + L[7:]) + "\n")),
    Case("quick-not-text", CLI, "corrupt", "timeseries.csv: binary bytes", ("quick", RUN),
         (TS + r": not a readable CSV \(not UTF-8 text",), edit_lines("timeseries.csv", lambda L: b"\x89PNG\r\n\x1a\n\xff\xfe")),
    Case("quick-cut-mid-line", CLI, "truncated", "timeseries.csv: cut in the middle of line 11", ("quick", RUN),
         (TS + r": line 11 has \d+ fields for \d+ columns",),
         edit_lines("timeseries.csv", lambda L: "\n".join(L[:10] + [L[10][:len(L[10]) // 2]]))),
    Case("quick-cut-in-last-field", CLI, "truncated", "timeseries.csv: line 11 without its last character and line break",
         ("quick", RUN), (TS + r": line 11 ends without a line break",),
         edit_lines("timeseries.csv", lambda L: "\n".join(L[:10] + [L[10][:-1]]))),
    Case("quick-empty-file", CLI, "truncated", "timeseries.csv: 0 bytes", ("quick", RUN),
         (TS + r": not a readable CSV \(no header line\)",), edit_lines("timeseries.csv", lambda L: "")),
    Case("quick-one-row", CLI, "truncated", "timeseries.csv: the header and one row", ("quick", RUN),
         (TS + r": fewer than 2 rows",), edit_lines("timeseries.csv", lambda L: "\n".join(L[:2]) + "\n")),
    Case("quick-meta-cut", CLI, "truncated", "meta.json: its first 100 bytes", ("quick", RUN),
         (r"run/meta\.json: corrupt JSON",), edit_meta(lambda m: json.dumps(m, indent=1)[:100])),
    Case("quick-no-timeseries", CLI, "missing", "timeseries.csv removed", ("quick", RUN),
         (TS + r": file is missing",), remove("timeseries.csv")),
    Case("quick-no-folder", CLI, "missing", "a runs folder that is not there", ("quick", "{d}/nowhere"),
         (r"/nowhere: no such folder",)),
    # --- silo-analysis analyse: arguments and folders (a bad run is skipped: the last two rows)
    Case("analyse-no-folder", CLI, "missing", "a runs folder that is not there", ("analyse", "{d}/nowhere", "--out", "{d}/out"),
         (r"silo-analysis analyse: .*/nowhere: no such folder",)),
    Case("analyse-out-is-a-file", CLI, "unwritable", "--out names a file", ("analyse", "{d}", "--out", "{d}/file"),
         (r"--out .*/file: cannot write there \(File exists\)",), a_file()),
    Case("analyse-out-under-a-file", CLI, "unwritable", "--out inside a file", ("analyse", "{d}", "--out", "{d}/file/out"),
         (r"--out .*/file/out: cannot write there \(Not a directory\)",), a_file()),
    Case("analyse-fps-zero", CLI, "out of range", "--fps 0", ("analyse", "{d}", "--out", "{d}/out", "--fps", "0"),
         (r"argument --fps: '0' is not a positive number",)),
    Case("analyse-frames-text", CLI, "wrong type", "--frames many", ("analyse", "{d}", "--frames", "many"),
         (r"argument --frames: 'many' is not an integer",)),
    Case("analyse-unknown-option", CLI, "unknown word", "--colour", ("analyse", "{d}", "--colour"),
         (r"unrecognized arguments: --colour",)),
    Case("analyse-skips-a-bad-run", CLI, "wrong type", "three runs, one with 'abc' in its timeseries.csv (exit 0: the other two analysed)",
         ("analyse", "{d}/runs", "--out", "{d}/out", "--frames", "2"),
         (r"^warning: skipped .*/runs/c: .*/runs/c/timeseries\.csv: line 6, column 'mass_inside_kg': 'abc' is not a number$",),
         several_runs, rc=0, check=check_analysed),
    Case("analyse-no-good-run", CLI, "truncated", "two runs: snapshots.npz cut to 200 bytes, timeseries.csv cut (exit 1: nothing to analyse)",
         ("analyse", "{d}/runs", "--out", "{d}/out"),
         (r"warning: skipped .*/runs/a: .*/runs/a/snapshots\.npz: corrupt snapshot file",
          r"warning: skipped .*/runs/b: .*/runs/b/timeseries\.csv: line 11 has \d+ fields",
          r"silo-analysis analyse: no complete run under"), no_good_run, rc=1, lines=3),
    # --- silo-analysis predict and the command itself
    Case("predict-text-for-length", CLI, "wrong type", "Do=abc", ("predict", "Ds=1m", "Do=abc", "--out", "{d}/out"),
         (r"Do = 'abc' is not a number with an optional unit",)),
    Case("predict-wrong-unit", CLI, "wrong type", "Ds=3kg", ("predict", "Ds=3kg", "Do=30cm", "z0=1m", "--out", "{d}/out"),
         (r"Ds = '3kg': unit 'kg' is not a length unit",)),
    Case("predict-bare-number", CLI, "missing", "Ds=3 (no unit)", ("predict", "Ds=3", "Do=30cm", "z0=1m", "--out", "{d}/out"),
         (r"Ds=3 is refused: give a unit, e\.g\. Ds=3m or Ds=3000mm; si=1 takes bare numbers as SI",)),
    Case("predict-as-a-flag", CLI, "unknown word", "--Ds 3m", ("predict", "--Ds", "3m", "Do=30cm", "--out", "{d}/out"),
         (r"--Ds 3m is a flag: write Ds=3m",)),
    Case("predict-orifice-too-big", CLI, "out of range", "Do=2m for Ds=1m", ("predict", "Ds=1m", "Do=2m", "--out", "{d}/out"),
         (r"orifice_diameter = 2\.0 is not allowed",)),
    Case("predict-negative-height", CLI, "out of range", "z0=-1m", ("predict", "Ds=1m", "Do=10cm", "z0=-1m", "--out", "{d}/out"),
         (r"fill_height = -1\.0 is not allowed",)),
    Case("predict-unknown-input", CLI, "unknown word", "Dz=3m", ("predict", "Dz=3m", "--out", "{d}/out"),
         (r"unknown input 'Dz'",)),
    Case("predict-no-equals", CLI, "unknown word", "Ds (no =value)", ("predict", "Ds", "--out", "{d}/out"),
         (r"argument 'Ds' is not of the form name=value",)),
    Case("predict-no-orifice", CLI, "missing", "only Ds=1m", ("predict", "Ds=1m", "--out", "{d}/out"),
         (r"give at least Ds and Do",)),
    Case("predict-out-under-a-file", CLI, "unwritable", "--out inside a file", ("predict", "Ds=1m", "Do=10cm", "z0=1m", "--out", "{d}/file/out"),
         (r"--out .*/file/out: cannot write there \(Not a directory\)",), a_file()),
    Case("cli-unknown-command", CLI, "unknown word", "the command analyze", ("analyze", "{d}"),
         (r"silo-analysis: error: argument (cmd|command): invalid choice: 'analyze'",)),
    # --- the study driver: tables
    Case("study-row-short", STUDY, "truncated", "t.table: line 4 with 4 values for 5 columns", ("{d}/t.table", "--status", "--results", "{d}/runs"),
         (r"\[study\] error: .*/t\.table, line 4: 4 values for 5 columns",), table("Do3mm 0.01 0.003 0.014 0.4\nDo4mm 0.01 0.004 0.014\n")),
    Case("study-row-long", STUDY, "corrupt", "t.table: line 3 with 6 values for 5 columns", ("{d}/t.table", "--status", "--results", "{d}/runs"),
         (r"/t\.table, line 3: 6 values for 5 columns",), table("Do3mm 0.01 0.003 0.014 0.4 1\nDo4mm 0.01 0.004 0.014 0.4\n")),
    Case("study-unclosed-quote", STUDY, "corrupt", "t.table: an unclosed quote on line 4", ("{d}/t.table", "--status", "--results", "{d}/runs"),
         (r"/t\.table, line 4: No closing quotation",), table("Do3mm 0.01 0.003 0.014 0.4\n'Do4mm 0.01 0.004 0.014 0.4\n")),
    Case("study-column-twice", STUDY, "corrupt", "t.table: stop_time twice in the header", ("{d}/t.table", "--status", "--results", "{d}/runs"),
         (r"/t\.table, line 2: column\(s\) stop_time named twice",),
         lambda d: _write(os.path.join(d, "t.table"), "# x\ndescription stop_time stop_time\nA 0.4 0.5\n")),
    Case("study-unknown-column", STUDY, "unknown word", "t.table: column orifice_diamter", ("{d}/t.table", "--status", "--results", "{d}/runs"),
         (r"/t\.table, line 2 \(Do3mm\): unknown parameter\(s\) \['orifice_diamter'\]",),
         lambda d: _write(os.path.join(d, "t.table"), "description silo_diameter orifice_diamter\nDo3mm 0.01 0.003\n")),
    Case("study-value-range", STUDY, "out of range", "t.table: restitution 2 on line 4", ("{d}/t.table", "--status", "--results", "{d}/runs"),
         (r"/t\.table, line 4 \(e2\): restitution = 2\.0 is not allowed: allowed range is \(0, 1\]",),
         lambda d: _write(os.path.join(d, "t.table"), "# e\ndescription restitution\ne1 0.9\ne2 2\n")),
    Case("study-value-text", STUDY, "wrong type", "t.table: orifice_diameter 3kg on line 4", ("{d}/t.table", "--status", "--results", "{d}/runs"),
         (r"/t\.table, line 4 \(Do4mm\): orifice_diameter = '3kg' is not allowed: 'kg' is a unit of mass, and orifice_diameter is in m",),
         table("Do3mm 0.01 0.003 0.014 0.4\nDo4mm 0.01 3kg 0.014 0.4\n")),
    Case("study-no-table", STUDY, "missing", "a table file that is not there", ("{d}/nowhere.table", "--status"),
         (r"\[study\] error: '.*/nowhere\.table' is neither a study nor a table file",)),
    Case("study-unknown-row", STUDY, "unknown word", "--rows Do5mm", ("{d}/t.table", "--status", "--rows", "Do5mm", "--results", "{d}/runs"),
         (r"--rows Do5mm: not a row of .*/t\.table; its rows are Do3mm, Do4mm",), table(GOOD_ROWS)),
    Case("study-unknown-size", STUDY, "out of range", "--size huge", ("orifice", "--size", "huge", "--status"),
         (r"argument --size: invalid choice: 'huge'",)),
    Case("study-jobs-text", STUDY, "wrong type", "--jobs two", ("orifice", "--jobs", "two", "--status"),
         (r"argument --jobs: invalid int value: 'two'",)),
    # --- silo_run.py's words (read without YADE by the function silo_run.py calls)
    Case("words-text-for-number", WORDS, "wrong type", "poisson_ratio=abc", ("poisson_ratio=abc",),
         (r"^\[params\] error: poisson_ratio = 'abc' is not allowed: must be a number",)),
    Case("words-list-for-number", WORDS, "wrong type", "orifice_diameter=[1,2]", ("orifice_diameter=[1,2]",),
         (r"orifice_diameter = \[1, 2\] is not allowed: must be a number",)),
    Case("words-fraction-for-integer", WORDS, "wrong type", "wall_segments=12.5", ("wall_segments=12.5",),
         (r"wall_segments = 12\.5 is not allowed: must be an integer",)),
    Case("words-not-a-boolean", WORDS, "wrong type", "feed=maybe", ("feed=maybe",),
         (r"feed = 'maybe' is not allowed: must be a boolean",)),
    Case("words-restitution-range", WORDS, "out of range", "restitution=1.5", ("restitution=1.5",),
         (r"restitution = 1\.5 is not allowed: allowed range is \(0, 1\]",)),
    Case("words-orifice-too-big", WORDS, "out of range", "orifice_diameter=0.02 (Ds 15 mm)", ("orifice_diameter=0.02",),
         (r"orifice_diameter = 0\.02 is not allowed",)),
    Case("words-unknown-name", WORDS, "unknown word", "orifice_diamter=6e-3", ("orifice_diamter=6e-3",),
         (r"unknown parameter\(s\) \['orifice_diamter'\]",)),
    Case("words-unknown-preset", WORDS, "unknown word", "preset=nope", ("preset=nope",),
         (r"preset = 'nope' is not known",)),
    Case("words-wrong-unit", WORDS, "wrong type", "stop_time=5mm", ("stop_time=5mm",),
         (r"^\[params\] error: stop_time = '5mm' is not allowed: 'mm' is a unit of length, and stop_time is in s",)),
    Case("words-as-a-flag", WORDS, "unknown word", "--orifice_diameter 7mm", ("--orifice_diameter", "7mm"),
         (r"--orifice_diameter 7mm is a flag: write orifice_diameter=7mm",)),
    Case("words-no-equals", WORDS, "corrupt", "orifice_diameter (no =value)", ("orifice_diameter",),
         (r"argument 'orifice_diameter' is not of the form name=value",)),
)


def run_case(case: Case, root: str) -> tuple:
    """Run ``case`` in the folder root/<case id>: (the folder, exit status, stdout, stderr)."""
    d = os.path.join(root, case.id)
    os.makedirs(d)
    if case.setup:
        case.setup(d)
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=os.pathsep.join(filter(None, [REPO, os.environ.get("PYTHONPATH")])))
    proc = subprocess.run([sys.executable, *case.entry, *(a.format(d=d) for a in case.args)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300)
    return d, proc.returncode, proc.stdout, proc.stderr


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_a_bad_input_is_told_on_one_line_naming_it(case, tmp_path):
    d, rc, out, err = run_case(case, str(tmp_path))
    assert "Traceback" not in out + err, err
    assert rc == case.rc, err
    assert len(err.splitlines()) == case.lines, err
    for pattern in case.names:
        assert re.search(pattern, err, re.M), (pattern, err)
    if case.check:
        case.check(d, out)


def test_the_cases_cover_every_entry_point_and_kind():
    bad = [c for c in CASES if c.rc == 2]
    assert len(bad) >= 30 and len({c.id for c in CASES}) == len(CASES)
    assert {c.kind for c in CASES} == set(KINDS)
    for entry in ("silo-analysis quick", "silo-analysis analyse", "silo-analysis predict", ENTRY[STUDY], ENTRY[WORDS]):
        kinds = {c.kind for c in bad if c.command == entry}
        assert len(kinds) >= 3, (entry, kinds)


def test_silo_run_reads_its_words_through_the_checked_function():
    """The words of the WORDS cases are read by the function silo_run.py calls before YADE builds anything."""
    with open(os.path.join(REPO, "yade_scripts", "silo_run.py")) as fh:
        text = fh.read()
    assert "read_command_line(argv, OPTIONS, _batch_row())" in text and "params_from_words(argv, OPTIONS" in text


# ------------------------------------------------------------------------------ the committed table
def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _shown(err: str, root: str) -> str:
    """A case's stderr as the table shows it: the temporary folder as <tmp>, parameter lists elided,
    lines joined by <br>."""
    err = err.replace(root, "<tmp>").replace(REPO + os.sep, "")
    err = re.sub(r"known: \[[^\]]*\]", "known: [...]", err)
    return "<br>".join(err.strip().splitlines())


HEADER = "| # | entry point | kind | input | message (stderr) | exit |"


def _row(i: int, c: Case, message: str) -> str:
    return f"| {i} | {_cell(c.command)} | {c.kind} | {_cell(c.input)} | {_cell(message)} | {c.rc} |"


def render(results: dict, day: str, versions: str) -> str:
    """The markdown table of CASES with the message each gave (``results``: case id -> shown stderr)."""
    counts = {}
    for c in CASES:
        counts.setdefault(c.command, {}).setdefault(c.kind, 0)
        counts[c.command][c.kind] += 1
    out = ["# Bad inputs at every entry point", "",
           "Each row is a case of `tests/unit/test_bad_inputs.py` (its table `CASES`), run as a subprocess on files "
           "damaged in a temporary folder (shown as `<tmp>`) from the committed runs "
           f"`results/runs/{SMALL}*` and `{SMALL_2}*`.  The message is the whole of stderr "
           "(`<br>` between lines); every exit-2 row is one line, with no traceback.  `analyse` skips a bad run "
           "with one warning line and analyses the others (exit 0); it exits 1 when no run is left to analyse.  "
           "Written by `python tests/unit/test_bad_inputs.py`; the unit tier checks that it lists the cases of `CASES`.",
           "", f"Observed {day} ({versions}).", "",
           "| entry point | " + " | ".join(KINDS) + " | all |", "|---" * (len(KINDS) + 2) + "|"]
    for entry, by_kind in counts.items():
        out.append(f"| {_cell(entry)} | " + " | ".join(str(by_kind.get(k, "")) for k in KINDS)
                   + f" | {sum(by_kind.values())} |")
    out.append("| all | " + " | ".join(str(sum(c.kind == k for c in CASES)) for k in KINDS) + f" | {len(CASES)} |")
    out += ["", HEADER, "|---|---|---|---|---|---|"]
    out += [_row(i, c, results[c.id]) for i, c in enumerate(CASES, 1)]
    return "\n".join(out) + "\n"


def _committed_rows() -> list:
    with open(TABLE) as fh:
        lines = fh.read().splitlines()
    start = lines.index(HEADER) + 2
    return [[x.strip().replace("\\|", "|") for x in re.split(r"(?<!\\)\|", line)[1:-1]] for line in lines[start:] if line]


def test_the_committed_table_lists_these_cases():
    rows = _committed_rows()
    assert len(rows) == len(CASES), "results/benchmarks/bad-inputs.md is stale: run python tests/unit/test_bad_inputs.py"
    for i, (c, row) in enumerate(zip(CASES, rows), 1):
        number, entry, kind, what, message, rc = row
        assert [number, entry, kind, what, rc] == [str(i), c.command, c.kind, c.input, str(c.rc)], (
            "results/benchmarks/bad-inputs.md is stale: run python tests/unit/test_bad_inputs.py", row)
        assert len(message.split("<br>")) == c.lines and "Traceback" not in message, row
        for pattern in c.names:
            assert re.search(pattern, message.replace("<br>", "\n"), re.M), (pattern, row)


def main() -> int:
    """Run every case (four at a time) and write results/benchmarks/bad-inputs.md."""
    import datetime
    import tempfile

    import numpy
    import pandas
    root = os.path.realpath(tempfile.mkdtemp(prefix="bad-inputs-"))
    try:
        with ThreadPoolExecutor(4) as pool:
            done = dict(zip([c.id for c in CASES], pool.map(lambda c: run_case(c, root), CASES)))
        failed = []
        for c in CASES:
            d, rc, out, err = done[c.id]
            if rc != c.rc or "Traceback" in err or len(err.splitlines()) != c.lines or not all(
                    re.search(p, err, re.M) for p in c.names):
                failed.append(f"{c.id}: exit {rc}: {err.strip()}")
        if failed:
            print("not written: these cases do not give what CASES says:\n" + "\n".join(failed), file=sys.stderr)
            return 1
        results = {c.id: _shown(done[c.id][3], root) for c in CASES}
    finally:
        shutil.rmtree(root, ignore_errors=True)
    versions = f"Python {sys.version.split()[0]}, pandas {pandas.__version__}, numpy {numpy.__version__}"
    with open(TABLE, "w") as fh:
        fh.write(render(results, datetime.date.today().isoformat(), versions))
    print(f"wrote {TABLE}: {len(CASES)} cases")
    return 0


if __name__ == "__main__":
    sys.exit(main())
