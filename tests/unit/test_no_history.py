"""The project's text describes the package, not how it was made.

Every git-tracked text file (binaries, the data files under ``results/runs`` and this file left out)
is searched for development-history references: ``session`` followed by a number (``session 12``,
``sessions 3-5``) and tracker numbers that read as issue references (``#14``, ``(#12)``,
``issue 14``).  The failure lists each hit as ``file:line: text``.  Say what the package does and
what is measured now instead (a date or a commit only where a figure needs one).
"""
import os
import re
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SELF = os.path.relpath(os.path.abspath(__file__), ROOT)

PATTERNS = (
    ("session number", re.compile(r"\bsessions?[ \t]*[-#]?[ \t]*\d", re.I)),
    # '#' and one to four digits, not part of a word, an HTML entity, a colour or a URL fragment
    ("tracker number", re.compile(r"(?<![\w&/#])#\d{1,4}(?![\w-])")),
    ("issue number", re.compile(r"\b(?:issues?|tickets?|pull requests?|PR)[ \t]*#?\d+", re.I)),
)


def _tracked_files():
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [p for p in out.decode().split("\0") if p]


def _skipped(path):
    return path == SELF or path.startswith("results/runs/")


def _text(path):
    try:
        with open(os.path.join(ROOT, path), "rb") as fh:
            data = fh.read()
    except OSError:          # tracked but deleted in the working tree
        return None
    if b"\0" in data[:8192]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def history_hits(files=None):
    hits = []
    for path in files if files is not None else _tracked_files():
        if _skipped(path):
            continue
        text = _text(path)
        if text is None:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            for what, pat in PATTERNS:
                if pat.search(line):
                    hits.append(f"{path}:{n}: [{what}] {line.strip()[:160]}")
                    break
    return hits


def test_patterns_catch_history_and_spare_the_rest():
    bad = ["measured in session 12", "Sessions 3-5 ran it", "### Which head (#12)", "see #14.", "(issue 10, item 9)",
           "after issue #16"]
    good = ["scope='session'", "a session of its own", "colour #1f77b4", "`#SBATCH --array=0-5`", "x[#]", "&#1234;",
            "https://example.org/page#3a", "$# arguments", "# 14 rows"]
    for line in bad:
        assert any(p.search(line) for _, p in PATTERNS), line
    for line in good:
        assert not any(p.search(line) for _, p in PATTERNS), line


def test_no_development_history_in_tracked_text():
    hits = history_hits()
    if hits:
        pytest.fail(f"{len(hits)} development-history references in the project's text (write what the package "
                    "does and what is measured now; a date or commit only where a figure needs it):\n  "
                    + "\n  ".join(hits), pytrace=False)
