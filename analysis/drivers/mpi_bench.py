"""Throughput of the MPI run mode (``silo_run.py mpi=1``) against the serial run, where its time goes, and a
scaling model for a cluster.

    make bench-mpi        (silo-analysis mpi-bench --results results/benchmarks/mpi)

Cases (``CASES``), each a short window of the default discharge (2812 grains, ``--stop-time`` of flow
from the plug opening, YADE's engine timing on), interleaved over ``--repeats``:

* ``serial``: one process on one core;
* ``master+1``: the master and one worker, each on its own core (``mpiexec --bind-to core``): mpy's
  master does no contact work, so this is the serial work plus what the decomposition adds;
* ``master+2``: the master and two workers on the two cores (the master yields while it waits).

Per rank, the time splits into *compute* (YADE's own engines: the contact loop, the integrator, the
force reset, the collider), *exchange* (mpy's per-step Python engines that send and wait for the
boundary grains' states), *collide* (mpy's collective collider check with its reallocation) and
*reduce* (the sample's questions and answers between master and workers); the workers report the
bytes of state they send per step.  From those and the serial cost by size
(``results/benchmarks/speed``), ``model`` predicts a step of 3e5 grains on W workers, each term
named with whether this machine could check it.

Outputs in ``--results``: ``throughput.csv`` (one row per case and repeat) and ``README.md``.
"""
from __future__ import annotations

import argparse
import json
import math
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

#: (name, ranks, cores, mpiexec binding)
CASES = (("serial", 1, "1", None), ("master+1", 2, "0,1", "core"), ("master+2", 3, "0,1", "none"))
#: mpy's per-step Python engines (yade.mpy.splitScene) and what they do
MPY_RUNNERS = {"sendRecvStatesRunner": "send/receive the states of boundary grains",
               "isendRecvForcesRunner": "forces to the master (off: ACCUMULATE_FORCES = False)",
               "waitForcesRunner": "wait for those sends", "collisionChecker": "collective collider check, reallocation"}
EXCHANGE = ("sendRecvStatesRunner", "isendRecvForcesRunner", "waitForcesRunner")
COLLIDE = ("collisionChecker",)
#: the serial cost by size, one thread, bare silo (results/benchmarks/speed/README.md, "Cost by size"):
#: (grains, grain-steps/s)
SERIAL_BY_SIZE = ((2810, 2.59e5), (11600, 2.51e5), (23400, 2.14e5))


def command(case, words: list) -> list:
    name, ranks, cores, bind = case
    yade = ["yade", "-n", "-j", "1", "-x", SILO_RUN] + words
    pin = ["taskset", "-c", cores]
    if ranks == 1:
        return pin + yade
    return pin + ["mpiexec", "--allow-run-as-root", "--oversubscribe", "--bind-to", bind, "--map-by", "core",
                  "-n", str(ranks)] + yade + ["mpi=1"]


def split_engines(eng: dict) -> dict:
    """A rank's engine times [s] as compute (YADE's engines), exchange and collide (mpy's runners)."""
    out = {"compute": 0.0, "exchange": 0.0, "collide": 0.0}
    for name, v in eng.items():
        out["exchange" if name in EXCHANGE else "collide" if name in COLLIDE else "compute"] += v
    return out


def run_case(case, stop_time: float, root: str, repeat: int) -> dict:
    name, ranks = case[0], case[1]
    p = SiloParams.from_dict({"stop_time": stop_time, "run_name": f"{name}_rep{repeat}".replace("+", "p")})
    out = os.path.join(root, "runs")
    words = to_words(p, only_changed=True) + [f"results_dir={out}", f"cache_dir={CACHE}", "timing=1"]
    w0 = time.time()
    proc = subprocess.run(command(case, words), capture_output=True, text=True, cwd=REPO,
                          env=yade_env(OMP_NUM_THREADS="1", OMPI_MCA_mpi_yield_when_idle="1"), timeout=3600)
    wall = time.time() - w0
    meta = read_json(os.path.join(out, p.name, "meta.json"))
    if proc.returncode != 0 or meta.get("status") != "complete":
        raise RuntimeError(f"{name} failed (rc {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    samples = max(1, len(open(os.path.join(out, p.name, "timeseries.csv")).read().splitlines()) - 2)
    row = {"case": name, "ranks": ranks, "repeat": repeat, "grains": meta["grains"], "steps": meta["steps"],
           "samples": samples, "discharge_wall_time_s": meta["discharge_wall_time_s"], "process_wall_time_s": wall,
           "grain_steps_per_s": meta["grain_steps_per_s"], "python_sampling_time_s": meta["python_sampling_time_s"]}
    mpi = meta.get("mpi")
    if mpi:
        for k, v in mpi["master_phase_wall_time_s"].items():
            row[f"master_{k}_s"] = v
        for r, eng in enumerate(mpi.get("engine_time_s_by_rank", [])):
            row[f"rank{r}_engines_json"] = json.dumps(eng)
            for k, v in split_engines(eng).items():
                row[f"rank{r}_{k}_s"] = v
        for r, ph in enumerate(mpi.get("phase_wall_time_s_by_rank", [])):
            row[f"rank{r}_reduce_s"] = sum(ph.get(k, 0.0) for k in ("events", "heights", "parts"))
        for w, dec in enumerate(mpi.get("decomposition_mean_by_worker", []), start=1):
            row[f"rank{w}_owned"], row[f"rank{w}_mirrors"] = dec["owned"], dec["mirrors"]
            row[f"rank{w}_state_bytes_per_step"] = dec["state_bytes_per_step"]
        row["merges"] = mpi["merges"]
    else:
        eng = meta.get("engine_times_s") or {}
        row["rank0_engines_json"] = json.dumps(eng)
        for k, v in split_engines(eng).items():
            row[f"rank0_{k}_s"] = v
    return row


def _median(rows, case, key):
    v = [r[key] for r in rows if r["case"] == case and r.get(key) not in (None, "") and not
         (isinstance(r[key], float) and math.isnan(r[key]))]
    return float(np.median(v)) if v else float("nan")


def measured(rows) -> dict:
    """The model's inputs from the cases (medians over repeats): per step [s] and per grain."""
    steps = _median(rows, "serial", "steps")
    grains = _median(rows, "serial", "grains")
    serial_step = _median(rows, "serial", "rank0_compute_s") / steps
    one = {k: _median(rows, "master+1", f"rank1_{k}_s") / _median(rows, "master+1", "steps")
           for k in ("compute", "exchange", "collide")}
    two = {k: np.nanmean([_median(rows, "master+2", f"rank{w}_{k}_s") for w in (1, 2)]) / _median(rows, "master+2", "steps")
           for k in ("compute", "exchange", "collide")}
    owned2 = np.nanmean([_median(rows, "master+2", f"rank{w}_owned") for w in (1, 2)])
    mirrors2 = np.nanmean([_median(rows, "master+2", f"rank{w}_mirrors") for w in (1, 2)])
    bytes2 = np.nanmean([_median(rows, "master+2", f"rank{w}_state_bytes_per_step") for w in (1, 2)])
    reduce_one = _median(rows, "master+1", "rank0_reduce_s") / _median(rows, "master+1", "samples")
    return {"grains": grains, "serial_compute_per_grain_step_s": serial_step / grains,
            "one_worker_per_step_s": one, "two_workers_per_step_s": two,
            "sync_per_step_s": one["exchange"],
            "collide_per_grain_step_s": one["collide"] / grains,
            "two_workers_owned": owned2, "two_workers_mirrors": mirrors2, "two_workers_state_bytes_per_step": bytes2,
            "reduce_per_sample_per_grain_s": reduce_one / grains}


def serial_cost_exponent() -> float:
    """alpha of tau(n) ~ n^alpha, the serial cost per grain-step against the scene's size (SERIAL_BY_SIZE)."""
    n = np.log([s[0] for s in SERIAL_BY_SIZE])
    tau = np.log([1.0 / s[1] for s in SERIAL_BY_SIZE])
    return float(np.polyfit(n, tau, 1)[0])


def model(m: dict, workers: int, grains: float = 3e5, head_diameters: float = 2.0, silo_diameter_d: float = 55.0,
          chunk: int = 500, imbalance: float = 1.2, latency_s: float = 2e-6, bandwidth_B_per_s: float = 5e9) -> dict:
    """One step of ``grains`` on ``workers`` slabs along z [s], term by term, and the speed-up over serial.

    The column: ``head_diameters`` silo diameters high, the silo ``silo_diameter_d`` grain diameters
    wide (3e5 grains at packing fraction 0.6 fill about 2 Ds of a 55-d silo).  Each interior slab holds
    mirrors of the grains within delta = 1.2 d of its two faces; its compute is the serial cost per
    grain-step at its own size (``serial_cost_exponent``) over its grains and mirrors, times the load
    imbalance; exchange is the measured per-step synchronisation plus the state bytes over a network
    link (latency per neighbour message, bandwidth); collide scales with the grains a worker holds; the
    sample's reduction with them too (each worker computes its part over its own grains, the master
    waits for the slowest), once per ``chunk`` steps.
    """
    alpha = serial_cost_exponent()
    tau_n = lambda n: m["serial_compute_per_grain_step_s"] * (n / m["grains"]) ** alpha     # noqa: E731
    height_d = head_diameters * silo_diameter_d
    per_d = grains / height_d                         # grains per grain diameter of height
    n_w = grains / workers
    mirrors = min(2 * 1.2 * per_d, grains - n_w) if workers > 1 else 0.0
    compute = tau_n(n_w + mirrors) * (n_w + mirrors) * imbalance
    boundary = 1.2 * per_d * 2                       # grains sent per step (both faces)
    exchange = m["sync_per_step_s"] + (2 * latency_s + boundary * 104 / bandwidth_B_per_s if workers > 1 else 0.0)
    collide = m["collide_per_grain_step_s"] * (n_w + mirrors)
    reduce = m["reduce_per_sample_per_grain_s"] * (n_w + mirrors) / chunk     # the master waits for the slowest worker
    step = compute + exchange + collide + reduce
    serial = tau_n(grains) * grains
    return {"workers": workers, "grains_per_worker": n_w, "mirrors_per_worker": mirrors, "compute_s": compute,
            "exchange_s": exchange, "collide_s": collide, "reduce_s": reduce, "step_s": step,
            "serial_step_s": serial, "speed_up": serial / step, "efficiency": serial / step / workers}


def readme(rows: list, stop_time: float) -> str:
    serial = {r["repeat"]: r["grain_steps_per_s"] for r in rows if r["case"] == "serial"}
    g = rows[0]["grains"]
    lines = ["# MPI run mode: throughput against the serial run, and a scaling model (`make bench-mpi`)", "",
             f"Default discharge (Ds 15 mm, Do 6 mm, z0 15 mm, {g} grains), {stop_time:g} s of flow from the plug "
             f"opening, {len(serial)} repeats interleaved; medians over repeats, ratios within a repeat. This machine has "
             "2 cores: `serial` runs on one, `master+1` puts the master and its worker on a core each, `master+2` the "
             "master and two workers on the two. The workers sample their own grains; no scene is merged.", "",
             "| case | grain-steps/s | / serial | wall time | steps | master: waiting in the steps | reduce (master) |",
             "|---|---|---|---|---|---|---|"]
    for name, _, _, _ in CASES:
        sel = [r for r in rows if r["case"] == name]
        if not sel:
            continue
        ratio = np.median([r["grain_steps_per_s"] / serial[r["repeat"]] for r in sel if r["repeat"] in serial])
        waits = [_median(rows, name, k) for k in ("master_steps_s", "rank0_reduce_s")]
        waits = [f"{v:.2f} s" if math.isfinite(v) else "-" for v in waits]
        lines.append(f"| {name} | {_median(rows, name, 'grain_steps_per_s'):.3g} | {ratio:.2f} | "
                     f"{_median(rows, name, 'discharge_wall_time_s'):.1f} s | {_median(rows, name, 'steps'):.0f} | "
                     f"{waits[0]} | {waits[1]} |")
    lines += ["", "The master holds the walls and no grain: its time in the steps is waiting for the workers; its "
              "reduce is a sample from its first question to the workers' last answer (their parts computed within it).", "",
              "Per rank and per step (medians; compute: YADE's engines; exchange: mpy's state sends and waits; "
              "collide: mpy's collective collider check and reallocation; reduce: the sample's questions and answers, "
              "per sample):", "",
              "| case | rank | compute [µs/step] | exchange [µs/step] | collide [µs/step] | reduce [ms/sample] | grains owned | "
              "mirrors | state sent [B/step] |",
              "|---|---|---|---|---|---|---|---|---|"]
    for name, ranks, _, _ in CASES:
        steps = _median(rows, name, "steps")
        samples = _median(rows, name, "samples")
        for k in range(ranks):
            vals = [_median(rows, name, f"rank{k}_{x}_s") / steps * 1e6 for x in ("compute", "exchange", "collide")]
            vals.append(_median(rows, name, f"rank{k}_reduce_s") / samples * 1e3)
            vals += [_median(rows, name, f"rank{k}_{x}") for x in ("owned", "mirrors", "state_bytes_per_step")]
            cells = [(f"{v:.1f}" if j == 3 else f"{v:.0f}") if math.isfinite(v) else "-" for j, v in enumerate(vals)]
            lines.append(f"| {name} | {k} | " + " | ".join(cells) + " |")
    m = measured(rows)
    alpha = serial_cost_exponent()
    lines += ["", "## A step of 3·10⁵ grains on W workers: the model", "",
              "The paper's protocol discharges about 3·10⁵ grains from z0 ≈ 10 Ds. Here: 3·10⁵ grains in a column "
              "2 Ds high of a silo 55 d wide, slabs along z, one rank per core (`analysis/drivers/mpi_bench.py`, "
              "`model`). Terms and where they come from:", "",
              f"- **compute**: the serial cost per grain-step measured here ({m['serial_compute_per_grain_step_s'] * 1e6:.2f} µs "
              f"at {m['grains']:.0f} grains), scaled to each worker's grains and mirrors as n^{alpha:.2f} (the serial "
              "cost by size, `results/benchmarks/speed`, 2.8k–23k grains), times a load imbalance of 1.2. "
              "*Checked here*: the per-grain cost of a worker against serial (below). *Not checkable on 2 cores*: "
              "the imbalance of many slabs (grains in flight near the orifice are cheap), τ beyond 23k grains.",
              f"- **exchange**: the per-step synchronisation measured with one worker "
              f"({m['sync_per_step_s'] * 1e6:.0f} µs/step: mpy's four Python runners, a barrier, an allreduce) plus the "
              "boundary grains' states (104 B each, both faces) at 2 µs latency and 5 GB/s per link. *Checked here*: "
              f"the bytes (two workers: {m['two_workers_state_bytes_per_step']:.0f} B/step for "
              f"{m['two_workers_mirrors']:.0f} mirrors). *Not checkable here*: a network between nodes; the "
              "synchronisation's growth with the number of ranks (taken as constant).",
              f"- **collide**: mpy's collective collider check and reallocation per grain held "
              f"({m['collide_per_grain_step_s'] * 1e9:.1f} ns per grain-step with one worker).",
              f"- **reduce**: the master's wait for the sample's parts, per grain a worker holds "
              f"({m['reduce_per_sample_per_grain_s'] * 1e6:.2f} µs per grain per sample with one worker), every 500 steps. "
              "*Not checkable here*: the master's own share (its ledgers and one message per worker) at many ranks.",
              "", "| workers | grains per worker | mirrors per worker | compute [ms] | exchange [ms] | collide [ms] | "
              "reduce [ms] | step [ms] | serial step [ms] | speed-up | efficiency |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for w in (1, 2, 8, 16, 32, 64):
        r = model(m, w)
        lines.append(f"| {w} | {r['grains_per_worker']:.3g} | {r['mirrors_per_worker']:.3g} | {r['compute_s'] * 1e3:.1f} | "
                     f"{r['exchange_s'] * 1e3:.2f} | {r['collide_s'] * 1e3:.2f} | {r['reduce_s'] * 1e3:.2f} | "
                     f"{r['step_s'] * 1e3:.1f} | {r['serial_step_s'] * 1e3:.1f} | {r['speed_up']:.1f} | "
                     f"{r['efficiency']:.2f} |")
    one, two = m["one_worker_per_step_s"], m["two_workers_per_step_s"]
    lines += ["", f"Measured beside it (per step, medians): one worker computes {one['compute'] * 1e3:.2f} ms for all "
              f"{m['grains']:.0f} grains against the serial {m['serial_compute_per_grain_step_s'] * m['grains'] * 1e3:.2f} ms; "
              f"each of two workers {two['compute'] * 1e3:.2f} ms for {m['two_workers_owned']:.0f} grains and "
              f"{m['two_workers_mirrors']:.0f} mirrors (on two cores shared with the master). Slabs stop paying once a "
              "slab is a few mirror layers thick (about W ≈ 20 here): beyond that, mpy's bisection decomposition.", ""]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=prog("mpi-bench"), description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", default=os.path.join(paths.BENCHMARKS, "mpi"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--stop-time", type=float, default=0.02)
    args = ap.parse_args(argv)
    if shutil.which("mpiexec") is None:
        raise SystemExit("mpiexec is missing (Debian's yade brings OpenMPI through python3-mpi4py)")
    os.makedirs(args.results, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="mpi-bench-") as root:
        for rep in range(args.repeats):
            for case in CASES:
                rows.append(run_case(case, args.stop_time, root, rep))
                print(f"[bench-mpi] repeat {rep}: {case[0]}: {rows[-1]['grain_steps_per_s']:.3g} grain-steps/s",
                      flush=True)
                write_csv(os.path.join(args.results, "throughput.csv"), rows)
    with open(os.path.join(args.results, "README.md"), "w") as fh:
        fh.write(readme(rows, args.stop_time))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
