"""Where one YADE step's time goes: a ``perf record`` of the speed bench split by function.

``speed_scenes.py profile=FILE`` records CPU-clock samples of its own process over the timed
window (this machine is a VM without hardware counters, so cycles, cache and TLB misses cannot
be counted; the split is by time only).  ``split(FILE)`` reads it with ``perf report`` and sums
the samples into the parts of a DEM step (``PARTS``, matched in their order on the shared object
and the symbol).  Debian's YADE exports the symbols of its classes' methods but not those of
functions it keeps private (inlined loop bodies, static helpers).  perf leaves some samples inside
exported functions unnamed too; those are named here from the library's dynamic symbol table when
the address lies within a symbol's extent (``nm -D -S``).  What is left is counted under
"unexported code" with the library it is in, never guessed into a part.
"""
from __future__ import annotations

import re
import shutil
import subprocess

#: (part, regular expression on "dso symbol"), first match wins
PARTS = (
    ("sphere-sphere geometry", r"Ig2_Sphere_Sphere"),
    ("facet-sphere geometry", r"Ig2_Facet_Sphere"),
    ("wall-sphere geometry", r"Ig2_Wall_Sphere"),
    ("contact law", r"Law2_|MindlinPhys|Ip2_"),
    ("contact kinematics (ScGeom)", r"ScGeom::|GenericSpheresContact"),
    ("collider", r"InsertionSortCollider|Bo1_|BoundDispatcher|Aabb"),
    ("integrator", r"NewtonIntegrator|leapfrog"),
    ("interaction loop and containers", r"InteractionLoop|Dispatcher|InteractionContainer|Interaction::|"
                                        r"BodyContainer|Body::|ForceContainer|ForceResetter|Scene::|State::"),
    ("maths library", r"^libm[.-]"),
    ("memory and C library", r"^libc[.-]|malloc|free|memcpy|memmove|memset|operator new|operator delete"),
    ("Python", r"^libpython|^python"),
    ("kernel", r"^\[kernel|^\[unknown\]"),
)
_LINE = re.compile(r"^\s*([\d.]+)%\s+(\S+)\s+\[(.)\]\s+(.*?)\s*$")
UNEXPORTED = "unexported code"


def _dso_paths(path: str) -> dict:
    """Short name -> file of every shared object of a recording (``perf buildid-list``)."""
    out = subprocess.run(["perf", "buildid-list", "-i", path], capture_output=True, text=True, check=False).stdout
    files = {}
    for line in out.splitlines():
        parts = line.split(None, 1)
        if len(parts) == 2 and parts[1].startswith("/"):
            files.setdefault(parts[1].rsplit("/", 1)[-1], parts[1])
    return files


def _symbol_table(file: str) -> list:
    """(start, end, demangled name) of the defined dynamic symbols of a shared object, sorted."""
    if not shutil.which("nm"):
        return []
    out = subprocess.run(["nm", "-D", "-S", "-C", "--defined-only", file], capture_output=True, text=True,
                         check=False).stdout
    table = []
    for line in out.splitlines():
        parts = line.split(None, 3)
        if len(parts) == 4:
            try:
                start, size = int(parts[0], 16), int(parts[1], 16)
            except ValueError:
                continue
            table.append((start, start + size, parts[3]))
    return sorted(table)


def name_address(table: list, address: int) -> str:
    """The name of the symbol whose extent holds ``address`` (as perf prints it for a shared object);
    otherwise ``unexported code after <the last exported function before it>``: where the code lies,
    not what it is (an OpenMP loop body, outlined by the compiler, lies after the function it came from)."""
    lo, hi = 0, len(table)
    while lo < hi:                      # last symbol starting at or before the address
        mid = (lo + hi) // 2
        if table[mid][0] <= address:
            lo = mid + 1
        else:
            hi = mid
    if lo and table[lo - 1][0] <= address < table[lo - 1][1]:
        return table[lo - 1][2]
    before = re.sub(r"\(.*", "", table[lo - 1][2]) if lo else "the start of the library"
    return f"{UNEXPORTED} after {before}"


def report_lines(path: str) -> list:
    """``perf report``'s flat lines (percent, dso, symbol) of a recording, or [] without perf; an
    unnamed address inside an exported symbol gets that symbol's name."""
    if not shutil.which("perf"):
        return []
    out = subprocess.run(["perf", "report", "-i", path, "--stdio", "--no-children", "--sort", "dso,symbol",
                          "--percent-limit", "0"], capture_output=True, text=True, check=False).stdout
    rows, files, tables = [], None, {}
    for line in out.splitlines():
        m = _LINE.match(line)
        if not m:
            continue
        pct, dso, sym = float(m.group(1)), m.group(2), re.split(r"\s{2,}", m.group(4))[0]
        if sym.startswith("0x") and dso.startswith("lib"):
            files = _dso_paths(path) if files is None else files
            if dso in files and dso not in tables:
                tables[dso] = _symbol_table(files[dso])
            if tables.get(dso):
                sym = name_address(tables[dso], int(sym, 16))
        rows.append((pct, dso, sym))
    merged: dict = {}
    for pct, dso, sym in rows:          # one line per function once addresses are named
        merged[(dso, sym)] = merged.get((dso, sym), 0.0) + pct
    return [(pct, dso, sym) for (dso, sym), pct in merged.items()]


def part_of(dso: str, symbol: str) -> str:
    """The part of a step a sample in ``symbol`` of ``dso`` belongs to."""
    if symbol.startswith(UNEXPORTED):   # where it lies: after which exported function
        after = symbol[len(UNEXPORTED + " after "):].split("::")
        return f"{UNEXPORTED} after {'::'.join(after[-2:])} ({dso})"
    if symbol.startswith("0x"):
        return f"{UNEXPORTED} ({dso})" if dso.startswith("lib") else "kernel"
    text = f"{dso} {symbol}"
    for part, pattern in PARTS:
        if re.search(pattern, dso) or re.search(pattern, symbol) or re.search(pattern, text):
            return part
    return "other"


def split_rows(rows) -> dict:
    """Shares (fractions of all samples) by part, from (percent, dso, symbol) rows."""
    shares: dict = {}
    for percent, dso, symbol in rows:
        part = part_of(dso, symbol)
        shares[part] = shares.get(part, 0.0) + percent / 100.0
    return dict(sorted(shares.items(), key=lambda kv: -kv[1]))


def split(path: str) -> dict:
    """Shares by part of one recording (empty without perf or samples)."""
    return split_rows(report_lines(path))


def top_symbols(path: str, n: int = 12) -> list:
    """The ``n`` functions with most samples: (percent, dso, symbol)."""
    return sorted(report_lines(path), key=lambda r: -r[0])[:n]
