"""Studies on a SLURM cluster: the same tables, one array task per row.

    silo-analysis slurm submit orifice --size full --partition compute --account proj42
    silo-analysis slurm submit orifice --size full --dry-run     (writes the scripts, sends nothing)
    silo-analysis slurm status orifice --size full

``submit`` skips complete rows, writes ``<scratch>/slurm/<table>/`` (the row list, a fill
script and a row script the user can read and edit), and sends them with ``sbatch``: one
fill array task per packing the pending rows need and that is not cached yet, then the rows
as one array (``--array=0-N``) that depends on the fills (``--dependency=afterok``).  Each
task runs ``yade_scripts/silo_run.py`` with its row's parameters into the same
``results/runs/<row>`` folder a local run uses.  A row that SLURM stops at its time limit
gets SIGTERM first (``--signal=B:TERM@<grace>``; the script ``exec``s YADE, so YADE gets it)
and checkpoints; it ends as *interrupted*, which the task reports as success (a slot that
ends mid-row is the normal case), and submitting again resumes it from its checkpoint.

``status`` joins SLURM's view (``squeue``) with the run folders: each row pending, running,
complete, interrupted (resubmit to resume) or failed.

Time limit per task: ``--time`` (minutes), or the cost model: grains x steps / throughput,
with the one-thread throughput 2.6e5 grain-steps/s the speed bench measured at 35k grains
(the slowest size), times ``--safety`` (default 1.5), plus the fill when the row's packing is
not cached; a row that still runs out of time resumes in the next submission.
Threads per task: the table's ``!THREADS`` column when it has one, else ``--threads``
(default 1: the speed work found two one-thread jobs 1.5-1.7x the throughput of one -j2 job).

``--mpi-ranks N`` runs each row on YADE's MPI decomposition (``mpi=1``: a master and N-1 workers, one
core each) with ``mpiexec -n $SLURM_NTASKS``; the limit's warning is ``--signal=B:USR1@<grace>``
and the script forwards it to ``mpiexec`` (which forwards it to every rank; a SIGTERM to ``mpiexec``
would kill them), so the row stops at its next scheduled checkpoint (``checkpoint_interval``: give
the grace at least the wall time of one interval and one checkpoint) and a resubmission on the same
N resumes it.  Its time limit is the cost model's over N-1 workers at an efficiency of 0.5
(``results/benchmarks/mpi/README.md``, the model).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import subprocess
import sys

from yade_scripts.contract import schema
from yade_scripts.contract.params import SiloParams
from yade_scripts.contract.words import to_words

from analysis.drivers import prog
from analysis import paths
from analysis.paths import REPO
from .study_rows import ROW_ENV, SILO_RUN, packing_file, progress, read_json, read_table, resolve_table, row_params, status

#: one-thread throughput [grain-steps/s] of the bare silo at 35k grains (results/benchmarks/speed)
THROUGHPUT_ONE_THREAD = 2.6e5
PACKING_FRACTION = 0.6


def _packing_cached(p: SiloParams, cache: str) -> bool:
    """Whether the cache holds ``p``'s packing scene (``packing-<key>.yade.gz``)."""
    return os.path.exists(packing_file(p, cache, ".yade.gz"))


def estimated_grains(p: SiloParams) -> float:
    return PACKING_FRACTION * p.silo_area * p.fill_height / (math.pi / 6.0 * p.grain_diameter ** 3)


def time_limit_minutes(p: SiloParams, cached: bool, safety: float = 1.5, threads: int = 1) -> int:
    """The cost model's wall time of one row [min] (at least 5)."""
    n = estimated_grains(p)
    discharge = n * p.stop_time / p.timestep
    fill = 0.0 if cached else n * 0.3 / (p.settle_timestep_fraction * p.rayleigh_time)   # ~0.3 s simulated to fill
    seconds = (discharge + fill) / (THROUGHPUT_ONE_THREAD * max(1.0, 0.7 * threads)) * safety
    return max(5, int(math.ceil(seconds / 60.0)))


def _hhmm(minutes: int) -> str:
    return f"{minutes // 60:d}:{minutes % 60:02d}:00"


def _header(name: str, minutes: int, threads: int, args, log_dir: str, array: str, env=None,
            ranks: int = 1) -> list[str]:
    lines = ["#!/bin/bash", f"#SBATCH --job-name={name}", f"#SBATCH --array={array}",
             f"#SBATCH --ntasks={ranks}", f"#SBATCH --cpus-per-task={threads}", f"#SBATCH --time={_hhmm(minutes)}",
             f"#SBATCH --signal=B:{'USR1' if ranks > 1 else 'TERM'}@{args.grace}",
             f"#SBATCH --output={os.path.join(log_dir, name + '_%A_%a.out')}"]
    if args.mem:
        lines.append(f"#SBATCH --mem={args.mem}")
    lines += [f"#SBATCH --partition={args.partition}" if args.partition else "##SBATCH --partition=<partition>",
              f"#SBATCH --account={args.account}" if args.account else "##SBATCH --account=<account>"]
    lines += ["set -euo pipefail"]
    lines += list(args.module or []) or ["# module load yade    # (site-specific: the lines of --module go here)"]
    lines += [f"cd {shlex.quote(REPO)}", f"export PYTHONPATH={shlex.quote(REPO)}${{PYTHONPATH:+:$PYTHONPATH}}",
              f"export OMP_NUM_THREADS={threads}"] + [f"export {k}={v}" for k, v in (env or {}).items()]
    return lines


def write_scripts(rows, results: str, cache: str, out_dir: str, args) -> dict:
    """The row list and the two batch scripts (fills, rows); returns what was written and planned."""
    os.makedirs(out_dir, exist_ok=True)
    log_dir = os.path.join(out_dir, "logs")
    os.makedirs(log_dir, exist_ok=True)
    tag = os.path.basename(out_dir)
    fills, seen = [], set()
    for row, p, _ in rows:
        key = p.packing_key()
        if key not in seen and not _packing_cached(p, cache):
            seen.add(key)
            fills.append(p)
    threads = max(t for _, _, t in rows)
    minutes = max(time_limit_minutes(p, _packing_cached(p, cache) or p.packing_key() in seen, args.safety, t)
                  if args.time is None else args.time for _, p, t in rows)
    row_list = os.path.join(out_dir, "rows.txt")
    with open(row_list, "w") as fh:            # line k: the words of array task k
        for _, p, _ in rows:
            fh.write(" ".join(shlex.quote(w) for w in to_words(p) + [f"results_dir={results}", f"cache_dir={cache}"])
                     + "\n")
    fill_list = os.path.join(out_dir, "fills.txt")
    with open(fill_list, "w") as fh:
        for p in fills:
            fh.write(" ".join(shlex.quote(w) for w in to_words(p) + [f"cache_dir={cache}", "fill_only=1"]) + "\n")
    ranks = getattr(args, "mpi_ranks", 0) or 0

    def body(launch: str, trap: str) -> list:
        return ['WORDS=$(sed -n "$((SLURM_ARRAY_TASK_ID + 1))p" {list})',
                'echo "[slurm] task $SLURM_ARRAY_TASK_ID on $(hostname): $WORDS"',
                "set +e",
                f'eval "{launch}" &',
                "pid=$!",
                trap,
                "wait $pid; rc=$?",
                "if [ $rc -gt 128 ]; then wait $pid; rc=$?; fi  # woken by the trap: wait for YADE to finish",
                "if [ $rc -eq 4 ]; then",
                '  echo "[slurm] interrupted at a checkpoint: submit again to resume"; exit 0',
                "fi",
                "exit $rc"]
    serial = body(f"yade -n -j {{threads}} -x {shlex.quote(SILO_RUN)} $WORDS",
                  "trap 'kill -TERM $pid' TERM                  # the time limit's SIGTERM: YADE checkpoints")
    # the rows on yade.mpy: SIGUSR1 to mpiexec, which forwards it to every rank (SIGTERM to it kills them)
    mpi = body(f"mpiexec -n $SLURM_NTASKS yade -n -j 1 -x {shlex.quote(SILO_RUN)} $WORDS mpi=1",
               "trap 'kill -USR1 $pid' USR1 TERM     # the limit's warning, or scancel: every rank checkpoints")
    if ranks > 1 and args.time is None:
        minutes = max(5, int(math.ceil(minutes * 2 / (ranks - 1))))       # N-1 workers at an efficiency of 0.5
    scripts = {}
    if fills:
        fill_minutes = args.time if args.time is not None else max(time_limit_minutes(p, False, args.safety, threads)
                                                                   for p in fills)
        lines = _header(f"{tag}-fill", fill_minutes, threads, args, log_dir, f"0-{len(fills) - 1}")
        lines += [b.format(list=shlex.quote(fill_list), threads=threads) for b in serial]
        scripts["fill"] = os.path.join(out_dir, "fill.sbatch")
        with open(scripts["fill"], "w") as fh:
            fh.write("\n".join(lines) + "\n")
    if ranks > 1:
        lines = _header(f"{tag}-rows", minutes, 1, args, log_dir, f"0-{len(rows) - 1}",
                        dict(ROW_ENV, OMPI_MCA_mpi_yield_when_idle="1"), ranks=ranks)
        lines += [b.format(list=shlex.quote(row_list), threads=1) for b in mpi]
    else:
        lines = _header(f"{tag}-rows", minutes, threads, args, log_dir, f"0-{len(rows) - 1}", ROW_ENV)
        lines += [b.format(list=shlex.quote(row_list), threads=threads) for b in serial]
    scripts["rows"] = os.path.join(out_dir, "rows.sbatch")
    with open(scripts["rows"], "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return {"scripts": scripts, "rows": [p.name for _, p, _ in rows], "fills": [p.packing_key() for p in fills],
            "time_minutes": minutes, "threads": threads}


def _sbatch(script: str, dependency: str | None = None) -> str:
    cmd = ["sbatch", "--parsable"] + ([f"--dependency=afterok:{dependency}"] if dependency else []) + [script]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"sbatch failed ({' '.join(cmd)}): {proc.stderr.strip()}")
    return proc.stdout.strip().split(";")[0]


def _queue() -> dict:
    """Job id (``<array>_<task>``) -> state, from squeue; {} when SLURM is not reachable."""
    try:
        proc = subprocess.run(["squeue", "-h", "-r", "-o", "%i %T"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return {}
    out = {}
    for line in proc.stdout.splitlines():
        parts = line.split()
        if len(parts) == 2:
            out[parts[0]] = parts[1]
    return out


def _state_dir(table: str, results: str) -> str:
    name = os.path.splitext(os.path.basename(table))[0]
    return os.path.join(paths.scratch_beside(results), "slurm", name)


def _rows(table: str, default_threads: int):
    header, rows = read_table(table)
    out = []
    for row in rows:
        threads = int(row.get("!THREADS", row.get("!OMP_NUM_THREADS", default_threads)))
        out.append((row, row_params(row), threads))
    names = [p.name for _, p, _ in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SystemExit(f"{table}: rows {dup} share the run folder (their parameters name them alike): "
                         "give each a run_name column")
    return out


def submit(args) -> int:
    table = resolve_table(args.study, args.size)
    results = os.path.abspath(args.results)
    cache = paths.cache_beside(results)
    state_dir = _state_dir(table, results)
    rows = _rows(table, args.threads)
    queue = _queue() if not args.dry_run else {}
    submitted = read_json(os.path.join(state_dir, "submitted.json"))
    active = {n for n, jid in submitted.get("tasks", {}).items() if queue.get(jid) in ("PENDING", "RUNNING")}
    pending = []
    for row, p, t in rows:
        st = status(results, p)
        if st == schema.COMPLETE:
            print(f"[slurm] {p.name}: complete, not submitted")
        elif p.name in active:
            print(f"[slurm] {p.name}: already queued or running ({submitted['tasks'][p.name]}), not submitted")
        else:
            pending.append((row, p, t))
    if not pending:
        print("[slurm] nothing to submit")
        return 0
    plan = write_scripts(pending, results, cache, state_dir, args)
    for k, path in plan["scripts"].items():
        print(f"[slurm] {k} script: {path}")
    print(f"[slurm] {len(pending)} row(s), {len(plan['fills'])} fill(s), time limit {plan['time_minutes']} min, "
          f"{plan['threads']} thread(s) per task")
    if args.dry_run:
        print(open(plan["scripts"]["rows"]).read())
        return 0
    fill_id = _sbatch(plan["scripts"]["fill"]) if "fill" in plan["scripts"] else None
    rows_id = _sbatch(plan["scripts"]["rows"], dependency=fill_id)
    tasks = dict(submitted.get("tasks", {}))
    tasks.update({p.name: f"{rows_id}_{k}" for k, (_, p, _) in enumerate(pending)})
    doc = {"table": table, "results": results, "fill_job": fill_id, "rows_job": rows_id, "tasks": tasks}
    tmp = os.path.join(state_dir, "submitted.json.tmp")
    with open(tmp, "w") as fh:
        json.dump(doc, fh, indent=1)
    os.replace(tmp, os.path.join(state_dir, "submitted.json"))
    print(f"[slurm] submitted: fills {fill_id or '(none needed)'}, rows {rows_id} (array of {len(pending)})")
    return 0


def row_states(table: str, results: str) -> dict:
    """Row name -> pending | running | complete | interrupted | failed | not submitted."""
    submitted = read_json(os.path.join(_state_dir(table, results), "submitted.json")).get("tasks", {})
    queue = _queue()
    out = {}
    for _, p, _ in _rows(table, 1):
        st = status(results, p)
        jid = submitted.get(p.name)
        q = queue.get(jid) if jid else None
        if st == schema.COMPLETE:
            out[p.name] = "complete"
        elif q in ("PENDING", "CONFIGURING"):
            out[p.name] = "pending"
        elif q in ("RUNNING", "COMPLETING"):
            out[p.name] = "running"
        elif st == schema.INTERRUPTED:
            out[p.name] = "interrupted"
        elif jid:
            out[p.name] = "failed" if st in ("running", "missing", "unknown", "unstable", "failed") else st
        else:
            out[p.name] = "not submitted"
    return out


def status_cmd(args) -> int:
    table = resolve_table(args.study, args.size)
    results = os.path.abspath(args.results)
    states = row_states(table, results)
    submitted = read_json(os.path.join(_state_dir(table, results), "submitted.json")).get("tasks", {})
    for _, p, _ in _rows(table, 1):
        more = progress(results, p) if states[p.name] not in ("complete",) else ""
        print(f"[slurm] {p.name}: {states[p.name]}" + (f" (job {submitted[p.name]})" if p.name in submitted else "")
              + (f"; {more}" if more else ""))
    counts = {s: list(states.values()).count(s) for s in sorted(set(states.values()))}
    print("[slurm] " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=prog("slurm"), description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("submit", "status"):
        a = sub.add_parser(name)
        a.add_argument("study", help="a study of analysis/studies/__init__.py or a table file")
        a.add_argument("--size", default="pilot")
        a.add_argument("--results", default=paths.RUNS)
        if name == "submit":
            a.add_argument("--dry-run", action="store_true", help="write the scripts and print them; send nothing")
            a.add_argument("--partition")
            a.add_argument("--account")
            a.add_argument("--module", action="append", help="a line run before YADE (e.g. 'module load yade'); repeatable")
            a.add_argument("--threads", type=int, default=1, help="threads per task when the table has no !THREADS")
            a.add_argument("--time", type=int, help="time limit per task [min] (default: the cost model)")
            a.add_argument("--safety", type=float, default=1.5, help="factor on the cost model's time")
            a.add_argument("--grace", type=int, default=120, help="seconds of SIGTERM warning before the limit")
            a.add_argument("--mem", help="memory per task (e.g. 4G)")
            a.add_argument("--mpi-ranks", type=int, default=0,
                           help="run each row on yade.mpy with this many ranks (a master and N-1 workers, one core "
                                "each; the fills stay serial); the time limit's warning is SIGUSR1, which mpiexec "
                                "forwards, and each rank checkpoints at its next scheduled checkpoint")
    args = ap.parse_args(argv)
    return submit(args) if args.cmd == "submit" else status_cmd(args)


if __name__ == "__main__":
    sys.exit(main())
