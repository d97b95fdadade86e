"""Resumable studies with yade-batch: run the rows of a table whose run is not complete.

    python -m yade_scripts.study yade_scripts/studies/orifice-pilot.table --jobs 2

A row's run folder is ``results/runs/<SiloParams.name>`` (the name is derived from its
parameters), so a complete run is never run again and an interrupted one is rerun.
Packings are built first, one at a time, so parallel jobs never fill the same packing
twice.  yade-batch shows its status page on http://localhost:9080 while it runs.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, HERE)
from silo_params import SiloParams  # noqa: E402


def read_table(path):
    rows, header = [], None
    with open(path) as fh:
        for line in fh:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            words = shlex.split(line)
            if header is None:
                header = words
                continue
            if len(words) != len(header):
                raise SystemExit(f"{path}: row {words} has {len(words)} values for {len(header)} columns")
            rows.append(dict(zip(header, words)))
    return header, rows


def row_params(row) -> SiloParams:
    values = {}
    for k, v in row.items():
        if k == "description" or k.startswith("!"):
            continue
        if len(v) >= 2 and v[0] == v[-1] and v[0] in "'\"":
            values[k] = v[1:-1]          # a quoted string, as yade-batch wants strings
            continue
        try:
            values[k] = json.loads(v)
        except json.JSONDecodeError:
            values[k] = v
    return SiloParams.from_dict(values)


def status(results_dir, p: SiloParams) -> str:
    meta = os.path.join(results_dir, p.name, "meta.json")
    try:
        with open(meta) as fh:
            return json.load(fh).get("status", "unknown")
    except (OSError, json.JSONDecodeError):
        return "missing"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("table")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--results", default=os.path.join(REPO, "results", "runs"))
    args = ap.parse_args(argv)
    results = os.path.abspath(args.results)
    cache = os.path.join(os.path.dirname(results), "cache")
    header, rows = read_table(args.table)
    pending = []
    for row in rows:
        p = row_params(row)
        st = status(results, p)
        print(f"[study] {row.get('description', p.name)}: {p.name} is {st}")
        if st != "complete":
            pending.append((row, p))
    if not pending:
        print("[study] every run is complete; nothing to do")
        return 0
    built = set()
    for row, p in pending:          # one packing at a time, before the parallel jobs
        if p.packing_key() in built:
            continue
        built.add(p.packing_key())
        words = [f"{k}={json.dumps(v)}" for k, v in p.to_dict().items()] + [f"cache_dir={cache}", "fill_only=1"]
        subprocess.run(["yade", "-n", "-j", str(args.jobs), "-x", os.path.join(HERE, "silo_run.py")] + words, check=True)
    scratch = os.path.join(os.path.dirname(results), "scratch")
    os.makedirs(scratch, exist_ok=True)
    name = os.path.splitext(os.path.basename(args.table))[0]
    pend_path = os.path.join(scratch, f"{name}.pending.table")
    cols = [c for c in header] + ["results_dir", "cache_dir"]
    with open(pend_path, "w") as fh:
        fh.write(" ".join(cols) + "\n")
        for row, p in pending:
            # yade-batch evaluates each cell as Python: paths go in as string literals
            fh.write(" ".join([row[c] for c in header] + [repr(results), repr(cache)]) + "\n")
    log = os.path.join(scratch, f"{name}.@.log")
    cmd = ["yade-batch", "-j", str(args.jobs), "--log", log, pend_path, os.path.join(HERE, "silo_run.py")]
    print("[study] " + " ".join(cmd), flush=True)
    rc = subprocess.run(cmd, env=dict(os.environ, SILO_DEM_SCRIPTS=HERE)).returncode
    left = [p.name for _, p in pending if status(results, p) != "complete"]
    if left:
        print(f"[study] incomplete after the batch: {left} (rerun the target to resume)", file=sys.stderr)
        return 1
    return rc


if __name__ == "__main__":
    sys.exit(main())
