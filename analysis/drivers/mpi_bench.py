"""Throughput of the MPI run mode (``silo_run.py mpi=1``) against the serial run, and where its time goes.

    make bench-mpi        (silo-analysis mpi-bench --results results/benchmarks/mpi)

Cases: the serial run (1 process) and the MPI run with 2, 3 and 4 ranks (a master and 1-3
workers), each a short window of the default discharge (2812 grains, ``--stop-time`` of flow from
the plug opening, YADE's engine timing on), interleaved over ``--repeats``.  Every process of every
case runs on the one core given by ``--core`` (``taskset``): here the ranks share it, so the
throughput measures what the decomposition costs in total work, not a speed-up; the phases and
engine times say which part would divide among real cores and which would not.

Outputs in ``--results``: ``throughput.csv`` (one row per case and repeat: grain-steps/s, the
master's phases, each rank's engine times) and ``README.md`` (medians over the repeats, ratios to
the serial case of the same repeat).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import tempfile
import time

import numpy as np

from yade_scripts.contract.params import SiloParams
from yade_scripts.contract.words import to_words

from analysis.drivers import prog
from analysis import paths
from analysis.paths import CACHE, REPO
from .cases import write_csv
from .study_rows import SILO_RUN, read_json, yade_env

RANKS = (1, 2, 3, 4)
#: mpy's per-step Python engines (yade.mpy.splitScene) and what they do
MPY_RUNNERS = {"sendRecvStatesRunner": "send/receive the states of boundary grains",
               "isendRecvForcesRunner": "forces to the master (off: ACCUMULATE_FORCES = False)",
               "waitForcesRunner": "wait for those sends", "collisionChecker": "collective collider check, reallocation"}


def command(ranks: int, words: list, core: int) -> list:
    yade = ["yade", "-n", "-j", "1", "-x", SILO_RUN] + words
    pin = ["taskset", "-c", str(core)]
    if ranks == 1:
        return pin + yade
    return pin + ["mpiexec", "--allow-run-as-root", "--oversubscribe", "--bind-to", "none", "-n", str(ranks)] + yade + ["mpi=1"]


def run_case(ranks: int, stop_time: float, core: int, root: str, repeat: int) -> dict:
    p = SiloParams.from_dict({"stop_time": stop_time, "run_name": f"r{ranks}_rep{repeat}"})
    out = os.path.join(root, "runs")
    words = to_words(p, only_changed=True) + [f"results_dir={out}", f"cache_dir={CACHE}", "timing=1"]
    w0 = time.time()
    proc = subprocess.run(command(ranks, words, core), capture_output=True, text=True, cwd=REPO,
                          env=yade_env(OMP_NUM_THREADS="1", OMPI_MCA_mpi_yield_when_idle="1"), timeout=3600)
    wall = time.time() - w0
    meta = read_json(os.path.join(out, p.name, "meta.json"))
    if proc.returncode != 0 or meta.get("status") != "complete":
        raise RuntimeError(f"{ranks} rank(s) failed (rc {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    row = {"ranks": ranks, "repeat": repeat, "grains": meta["grains"], "steps": meta["steps"],
           "discharge_wall_time_s": meta["discharge_wall_time_s"], "process_wall_time_s": wall,
           "grain_steps_per_s": meta["grain_steps_per_s"], "python_sampling_time_s": meta["python_sampling_time_s"]}
    mpi = meta.get("mpi")
    if mpi:
        for k, v in mpi["master_phase_wall_time_s"].items():
            row[f"master_{k}_s"] = v
        for r, eng in enumerate(mpi.get("engine_time_s_by_rank", [])):
            row[f"rank{r}_engines_json"] = json.dumps(eng)
    else:
        row["rank0_engines_json"] = json.dumps(meta.get("engine_times_s") or {})
    return row


def _median(rows, ranks, key):
    v = [r[key] for r in rows if r["ranks"] == ranks and r.get(key) not in (None, "")]
    return float(np.median(v)) if v else float("nan")


def readme(rows: list, stop_time: float, core: int) -> str:
    serial = {r["repeat"]: r["grain_steps_per_s"] for r in rows if r["ranks"] == 1}
    lines = ["# MPI run mode: throughput against the serial run (`make bench-mpi`)", "",
             f"Default discharge (Ds 15 mm, Do 6 mm, z0 15 mm, {rows[0]['grains']} grains), {stop_time:g} s of flow from "
             f"the plug opening, every process of a case on core {core} (`taskset`): the ranks share one core, so "
             "these numbers are the total work of the decomposition, not a speed-up. Medians over "
             f"{len(serial)} repeats; ratios within a repeat.", "",
             "| processes | grain-steps/s | / serial | master: steps | force reduce | merge | sample (serial code) |",
             "|---|---|---|---|---|---|---|"]
    for n in RANKS:
        sel = [r for r in rows if r["ranks"] == n]
        if not sel:
            continue
        ratio = np.median([r["grain_steps_per_s"] / serial[r["repeat"]] for r in sel if r["repeat"] in serial])
        wall = _median(rows, n, "discharge_wall_time_s")
        if n == 1:
            lines.append(f"| 1 (serial) | {_median(rows, 1, 'grain_steps_per_s'):.3g} | 1 | "
                         f"{wall - _median(rows, 1, 'python_sampling_time_s'):.1f} s | - | - | "
                         f"{_median(rows, 1, 'python_sampling_time_s'):.1f} s |")
        else:
            lines.append(f"| {n} (master + {n - 1}) | {_median(rows, n, 'grain_steps_per_s'):.3g} | {ratio:.2f} | "
                         f"{_median(rows, n, 'master_steps_s'):.1f} s | {_median(rows, n, 'master_force_reduce_s'):.2f} s | "
                         f"{_median(rows, n, 'master_merge_s'):.1f} s | {_median(rows, n, 'python_sampling_time_s'):.1f} s |")
    lines += ["", "Engine time per rank (the last repeat; YADE's `execTime`, seconds; mpy's Python engines by label):", ""]
    last = max(r["repeat"] for r in rows)
    for r in rows:
        if r["repeat"] != last:
            continue
        for k in range(r["ranks"]):
            eng = json.loads(r.get(f"rank{k}_engines_json") or "{}")
            if not eng:
                continue
            total = sum(eng.values())
            mpy = sum(v for name, v in eng.items() if name in MPY_RUNNERS)
            top = ", ".join(f"{name} {v:.1f}" for name, v in sorted(eng.items(), key=lambda kv: -kv[1])[:5])
            lines.append(f"- {r['ranks']} processes, rank {k}: total {total:.1f} s, mpy's runners {mpy:.1f} s "
                         f"({100 * mpy / max(total, 1e-9):.0f} %); largest: {top}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=prog("mpi-bench"), description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", default=os.path.join(paths.BENCHMARKS, "mpi"))
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--stop-time", type=float, default=0.02)
    ap.add_argument("--core", type=int, default=1)
    args = ap.parse_args(argv)
    if shutil.which("mpiexec") is None:
        raise SystemExit("mpiexec is missing (Debian's yade brings OpenMPI through python3-mpi4py)")
    os.makedirs(args.results, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="mpi-bench-") as root:
        for rep in range(args.repeats):
            for n in RANKS:
                rows.append(run_case(n, args.stop_time, args.core, root, rep))
                print(f"[bench-mpi] repeat {rep}: {n} process(es): {rows[-1]['grain_steps_per_s']:.3g} grain-steps/s",
                      flush=True)
                write_csv(os.path.join(args.results, "throughput.csv"), rows)
    with open(os.path.join(args.results, "README.md"), "w") as fh:
        fh.write(readme(rows, args.stop_time, args.core))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
