"""Speed bench: the default discharge against the bare silo and YADE's own ceiling, each lever, threads, fill.

    make bench-speed      (silo-analysis speed --results results/benchmarks/speed)

Groups (``--only``, comma list; all by default):

* ``scenes``: the box ceiling (``speed_scenes.py scene=box``), the bare flowing silo
  (``scene=bare``) and the default discharge (``silo_run.py``, a short window of the
  default run with its sampling and logging), interleaved, ``--repeats`` times.
* ``levers``: one change at a time against the bare silo (side-wall facet rows, Verlet
  distance) or against the default discharge (logging groups, Approach 1, the sample
  interval), interleaved with the case they are compared with.
* ``threads``: the bare silo at about 2k, 10k and 40k grains, ``-j1`` against ``-j2``, and
  two one-thread runs side by side (their summed throughput).  Needs both cores free.
  ``--thread-sizes`` picks sizes of ``SIZES`` or ``PROFILE_SIZES`` (the paper's row: ``23k``).
* ``sizes``: the bare silo, one thread, at about 3k (the default silo), 12k, 23k (the paper's Ds = 30 mm row) and
  35k grains, all from committed packings: grain-steps/s, the cost per contact and per grain,
  where the time goes (``perf record`` over the window, ``speed_profile.split``), and two
  levers at each size interleaved with it: glibc's malloc on transparent huge pages
  (``GLIBC_TUNABLES=glibc.malloc.hugetlb=1``, with the huge-page-backed memory the run got)
  and, at 23k, the ``fast`` preset's material (Y = 7 MPa; its own packing, filled if missing).
* ``fill``: the fill's cost per phase (steps, wall time) and the packing it makes (bulk,
  core and orifice-region packing fractions) for the default fill and each fill lever,
  over several seeds.

Every case is one YADE process, run one after another (the pair of the ``threads`` group
runs two at once, on purpose).  Ratios are taken between cases of the same repeat and
quoted as medians over the repeats; absolute numbers of other invocations are never used.
Outputs in ``--results``: ``speed.csv`` (one row per case and repeat), ``README.md`` (the
tables) and ``speed.png``.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import tempfile

import numpy as np

from yade_scripts.contract.params import SiloParams
from yade_scripts.contract.words import to_words

from analysis.drivers import prog
from analysis import paths
from analysis.paths import CACHE, REPO
from . import speed_sizes
from .cases import write_csv
from .speed_sizes import PROFILE_SIZES, PROFILE_STEPS
from .speed_stats import fmt as _fmt, median as _median, median_of as _median_of, paired_ratio
from .study_rows import SILO_RUN, yade_env

SPEED_SCENES = os.path.join(REPO, "yade_scripts", "speed_scenes.py")
#: the window every silo case times: from the plug opening, 16 samples of the default run
#: (16 x 515 steps = 0.04 s of flow at dt = 0.3 t_R), so the bare silo and the default
#: discharge step through the same part of the flow
_CHUNK = max(1, int(round(SiloParams().sample_interval / SiloParams().timestep)))
WARM, STEPS = 0, 16 * _CHUNK
#: silos of the threads table (Ds, z0): about 2k (the default), 10k and 40k grains
SIZES = {"2k": {}, "10k": {"silo_diameter": 0.02, "fill_height": 0.03, "orifice_diameter": 0.006},
         "40k": {"silo_diameter": 0.03, "fill_height": 0.045, "orifice_diameter": 0.006}}
SIZE_STEPS = {"2k": (1000, 4000), "10k": (1000, 2000), "40k": (500, 1000)}
#: the reference fill of the fill levers (12 % more grains poured than needed, settle damping 0.3) and each lever on its
#: own; the defaults combine the two that leave the packing as it was (overshoot 1.05, damping 0.6)
_FILL_BASE = {"fill_overshoot": 1.12, "settle_damping": 0.3}
FILL_LEVERS = {"fill_overshoot1.12_damping0.3": dict(_FILL_BASE),
               "fill_cloud0.28": dict(_FILL_BASE, pour_cloud_fraction=0.28),
               "fill_settle_damping0.6": dict(_FILL_BASE, settle_damping=0.6),
               "fill_overshoot1.05": dict(_FILL_BASE, fill_overshoot=1.05)}
FILL_REFERENCE = "fill_overshoot1.12_damping0.3"
DISCHARGE_LEVERS = {"no_energy_log": {"log_energy": False},
                    "no_pressure_log": {"log_pressure": False},
                    "no_logging": {"log_energy": False, "log_pressure": False, "log_orifice_profile": False},
                    "approach1_on": {"contact_dissipation": True},
                    "sample_interval_x2": {"sample_interval": 5e-3}}
SCENE_LEVERS = {"wall_rows1": {"wall_rows": "1"}, "wall_rows2": {"wall_rows": "2"}, "wall_rows4": {"wall_rows": "4"},
                "verlet0.1": {"verlet": "0.1"}, "verlet0.2": {"verlet": "0.2"}, "verlet0.5": {"verlet": "0.5"},
                "verlet0.8": {"verlet": "0.8"}}


def _yade(script, words, threads, cpu=None, env=None):
    cmd = ["yade", "-n", "-j", str(threads), "-x", script] + list(words)
    if cpu is not None:
        cmd = ["taskset", "-c", str(cpu)] + cmd
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=yade_env(OMP_NUM_THREADS=str(threads), **(env or {})))


def _finish(proc, out_json, timeout=3600) -> dict:
    try:
        log, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        log, _ = proc.communicate()
    try:
        with open(out_json) as fh:
            row = json.load(fh)
    except (OSError, ValueError):
        row = {"status": "failed", "error": (log or "").strip().splitlines()[-1:] or ["no output"]}
        row["error"] = str(row["error"][0])[:300]
        return row
    row["status"] = "ok"
    return row


def scene_case(scene, params=None, threads=1, cpu=None, warm=WARM, steps=STEPS, env=None, **opts) -> subprocess.Popen:
    """Start one speed_scenes.py case (``env``: extra environment); returns (process, json path)."""
    fd, out = tempfile.mkstemp(suffix=".json", prefix="speed-")
    os.close(fd)
    os.unlink(out)
    words = to_words(SiloParams.from_dict(params or {}), only_changed=True)
    words += [f"scene={scene}", f"warm={warm}", f"steps={steps}", f"out={out}", f"cache_dir={CACHE}"]
    words += [f"{k}={v}" for k, v in opts.items()]
    return _yade(SPEED_SCENES, words, threads, cpu, env), out


def discharge_case(params, threads=1, workdir=None) -> dict:
    """The default discharge (sampling and logging as configured) over the bench's window."""
    dt = SiloParams().timestep
    base = {"stop_time": (WARM + STEPS) * dt * (1 - 1e-9), "stop_discharged_fraction": 1.0, "snapshot_times": [],
            "run_name": "speed-discharge"}
    p = SiloParams.from_dict(dict(base, **params))
    words = to_words(p, only_changed=True) + [f"results_dir={workdir}", f"cache_dir={CACHE}", "timing=1"]
    proc = _yade(SILO_RUN, words, threads)
    log, _ = proc.communicate(timeout=3600)
    try:
        with open(os.path.join(workdir, p.name, "meta.json")) as fh:
            meta = json.load(fh)
    except (OSError, ValueError):
        return {"status": "failed", "error": (log.strip().splitlines() or ["no output"])[-1][:300]}
    wall = meta.get("discharge_wall_time_s") or float("nan")
    return {"status": "ok" if meta.get("status") == "complete" else meta.get("status"), "threads": threads,
            "grain_steps_per_s": meta.get("grain_steps_per_s"), "wall_s": wall, "steps": meta.get("steps"),
            "python_share": (meta.get("python_sampling_time_s") or 0.0) / wall,
            "engine_s": meta.get("engine_times_s") or {}, "grains_start": meta.get("grains")}


class Bench:
    def __init__(self, results):
        self.results, self.rows = results, []
        self.work = tempfile.mkdtemp(prefix="speed-runs-")

    def add(self, case, group, repeat, row, **extra):
        row = dict(row, case=case, group=group, repeat=repeat, **extra)
        for k, v in (row.pop("engine_s", None) or {}).items():
            row[f"engine_{k}_s"] = v
        for name in ("phase_wall_time_s", "phase_steps"):
            for k, v in (row.pop(name, None) or {}).items():
                row[f"{name[:-2] if name.endswith('_s') else name}_{k}"] = v
        print(f"[speed] {group}/{case} #{repeat}: {row.get('status')} "
              f"{row.get('grain_steps_per_s') or float('nan'):.3e} grain-steps/s {row.get('error', '')}", flush=True)
        self.rows.append(row)
        write_csv(os.path.join(self.results, "speed.csv"), self.rows)

    def scene(self, case, group, repeat, scene, params=None, threads=1, profile=False, **kw):
        """One speed_scenes.py case; ``profile``: recorded by perf, its split kept in the row and its
        top functions in ``profiles/<case>.txt``."""
        data = None
        if profile:
            fd, data = tempfile.mkstemp(suffix=".perf", prefix="speed-")
            os.close(fd)
            kw["profile"] = data
        proc, out = scene_case(scene, params, threads, **kw)
        row = _finish(proc, out)
        if data:
            if row.get("profiled"):
                row["profile"] = json.dumps({k: round(v, 4) for k, v in speed_sizes.speed_profile.split(data).items()})
                speed_sizes.write_top(os.path.join(self.results, "profiles", f"{case}.txt"), case, data)
            os.unlink(data)
        self.add(case, group, repeat, row, threads=threads,
                 **{"params": json.dumps(params or {}), "env": json.dumps(kw.get("env") or {})})

    def discharge(self, case, group, repeat, params, threads=1):
        shutil.rmtree(self.work, ignore_errors=True)
        os.makedirs(self.work)
        self.add(case, group, repeat, discharge_case(params, threads, self.work), threads=threads,
                 params=json.dumps(params))


def read_csv(path):
    rows = []
    with open(path) as fh:
        for r in csv.DictReader(fh):
            out = {}
            for k, v in r.items():
                if v in ("", None):
                    continue
                try:
                    out[k] = float(v) if k not in ("case", "group", "status", "params", "error", "scene") else v
                except ValueError:
                    out[k] = v
            rows.append(out)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(prog=prog("speed"))
    ap.add_argument("--results", default=os.path.join(paths.BENCHMARKS, "speed"))
    ap.add_argument("--only", default="", help="comma list: scenes,levers,threads,fill")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of the scenes group")
    ap.add_argument("--lever-repeats", type=int, default=2, help="repeats of the levers and threads groups")
    ap.add_argument("--seeds", type=int, default=3, help="fill seeds of the default fill (levers get 2)")
    ap.add_argument("--fill-cases", default="", help="comma list of FILL_LEVERS to (re)run; the other fill rows stay")
    ap.add_argument("--thread-sizes", default="2k,10k,40k", help="comma list of the threads group's sizes")
    ap.add_argument("--sizes", default="", help="comma list of the sizes group's sizes to (re)run (all by default); "
                                                "the rows of the others stay")
    ap.add_argument("--summarize", action="store_true", help="only rebuild README.md and speed.png from speed.csv")
    args = ap.parse_args(argv)
    res = args.results
    os.makedirs(res, exist_ok=True)
    if args.summarize:
        summarize(res, read_csv(os.path.join(res, "speed.csv")))
        return
    groups = set(filter(None, args.only.split(","))) or {"scenes", "levers", "threads", "fill", "sizes"}
    b = Bench(res)
    old = os.path.join(res, "speed.csv")
    fill_cases = [c for c in args.fill_cases.split(",") if c] or list(FILL_LEVERS)
    thread_sizes = [s for s in args.thread_sizes.split(",") if s]
    sizes = [s for s in args.sizes.split(",") if s] or list(PROFILE_SIZES)
    if os.path.exists(old):                      # keep the rows of the groups (fill cases, thread sizes) not rerun now
        b.rows = [r for r in read_csv(old) if r.get("group") not in groups
                  or (r.get("group") == "fill" and r.get("case") not in fill_cases)
                  or (r.get("group") == "threads" and _thread_size(r) not in thread_sizes)
                  or (r.get("group") == "sizes" and speed_sizes.size_of(r) not in sizes)]
    if "fill" in groups:                         # first: it builds the default packing the others reuse
        for name, params in FILL_LEVERS.items():
            if name not in fill_cases:
                continue
            for seed in range(1, (args.seeds if name == FILL_REFERENCE else 2) + 1):
                b.scene(name, "fill", seed, "column", dict(params, fill_seed=seed), steps=0, warm=0)
    for rep in range(args.repeats if "scenes" in groups else 0):
        b.scene("box", "scenes", rep, "box", grains=2000, warm=1000)
        b.scene("bare", "scenes", rep, "bare")
        b.discharge("default", "scenes", rep, {})
    for rep in range(args.lever_repeats):
        if "levers" in groups:
            b.scene("bare", "levers", rep, "bare")
            for name, opts in SCENE_LEVERS.items():
                b.scene(name, "levers", rep, "lever", **opts)
            b.discharge("default", "levers", rep, {})
            for name, params in DISCHARGE_LEVERS.items():
                b.discharge(name, "levers", rep, params)
    if "sizes" in groups:
        speed_sizes.run_sizes(b, args.lever_repeats, sizes)
    if "threads" in groups:
        for rep in range(args.lever_repeats):
            for size in thread_sizes:
                params = SIZES[size] if size in SIZES else PROFILE_SIZES[size]
                warm, steps = SIZE_STEPS[size] if size in SIZE_STEPS else PROFILE_STEPS[size]
                for j in (1, 2):
                    b.scene(f"bare_{size}_j{j}", "threads", rep, "bare", params, threads=j, warm=warm, steps=steps,
                            checkpoint="1" if j == 1 else "0")
                pair = [scene_case("bare", params, 1, cpu=c, warm=warm, steps=steps) for c in (0, 1)]
                for k, (proc, out) in enumerate(pair):
                    b.add(f"bare_{size}_pair{k}", "threads", rep, _finish(proc, out), threads=1,
                          params=json.dumps(params))
    shutil.rmtree(b.work, ignore_errors=True)
    summarize(res, b.rows)


def summarize(res, rows):
    lines = ["# Speed bench (make bench-speed)", "",
             "One YADE process per case on this 2-core machine, run one after another; ratios are taken within one "
             "repeat (cases interleaved) and quoted as the median over repeats, with the range. "
             "grain-steps/s = grains in the scene x steps / wall time of the timed window. "
             f"Silo cases time the first {STEPS} steps after the plug opens, from the default packing "
             "(Ds 12.5 mm, Do 5 mm, z0 16 mm, about 2.1k grains).", ""]
    lines += (_scenes_lines(rows) + _levers_lines(rows) + speed_sizes.sizes_lines(rows) + _threads_lines(rows)
              + speed_sizes.preset_lines(paths.RUNS) + speed_sizes.sampler_lines(paths.RUNS) + _fill_lines(rows))
    if any(r.get("group") == "sizes" for r in rows):
        lines += ["![cost by size and where the time goes](sizes.png)", ""]
    with open(os.path.join(res, "README.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    _plot(res, rows)
    speed_sizes.plot_sizes(res, rows)


def _scenes_lines(rows) -> list:
    """The table of the scenes group: the default discharge against the bare silo and the box."""
    lines = []
    sc = [r for r in rows if r.get("group") == "scenes"]
    if sc:
        lines += ["## Default discharge against the bare silo and the box ceiling (one thread)", "",
                  "| case | median grain-steps/s | default / case (median, range, n) | real contacts | candidates | "
                  "candidates / real | Python share |", "|---|---|---|---|---|---|---|"]
        for case in ("box", "bare", "default"):
            m, lo, hi, n = paired_ratio(rows, "default", case, "scenes")
            sel = [r for r in sc if r["case"] == case]
            real, cand, py = (_median_of(sel, k) for k in ("real_contacts", "candidates", "python_share"))
            lines.append(f"| {case} | {_fmt(_median(rows, case, 'scenes'))} | {_fmt(m)} ({_fmt(lo)}-{_fmt(hi)}, {n}) | "
                         f"{_fmt(float(real))} | {_fmt(float(cand))} | {_fmt(float(cand / real) if real else float('nan'))} | "
                         f"{_fmt(float(py), 2)} |")
        lines.append("")
    return lines


def _levers_lines(rows) -> list:
    """The table of the levers group: each lever against its reference."""
    lines = []
    lv = [r for r in rows if r.get("group") == "levers"]
    if lv:
        lines += ["## Levers, one at a time (one thread)", "",
                  "Scene levers are compared with the bare silo, discharge levers with the default discharge, in the "
                  "same repeat. A ratio above 1 is faster.", "",
                  "| lever | against | case / reference (median, range, n) | candidates | collider runs |",
                  "|---|---|---|---|---|"]
        for case in list(SCENE_LEVERS) + list(DISCHARGE_LEVERS):
            ref = "bare" if case in SCENE_LEVERS else "default"
            m, lo, hi, n = paired_ratio(rows, case, ref, "levers")
            sel = [r for r in lv if r["case"] == case]
            cand = [r["candidates"] for r in sel if "candidates" in r]
            runs = [r["collider_runs"] for r in sel if "collider_runs" in r]
            lines.append(f"| {case} | {ref} | {_fmt(m)} ({_fmt(lo)}-{_fmt(hi)}, {n}) | "
                         f"{_fmt(float(np.median(cand))) if cand else '-'} | {_fmt(float(np.median(runs))) if runs else '-'} |")
        lines.append("")
    return lines


def _threads_lines(rows) -> list:
    """The table of the threads group: -j2 and two runs side by side against -j1, by size."""
    lines = []
    th = [r for r in rows if r.get("group") == "threads"]
    if th:
        lines += ["## Threads by size (bare silo)", "",
                  "`pair` is two one-thread runs at once, one per core, summed: what a study of one-thread rows gets.", "",
                  "| size | grains | -j1 grain-steps/s | -j2 / -j1 (median, range, n) | pair sum / -j1 | choice | "
                  "one checkpoint: s, MB |",
                  "|---|---|---|---|---|---|---|"]
        for size in _thread_sizes(rows):
            j1 = _median(rows, f"bare_{size}_j1", "threads")
            m, lo, hi, n = paired_ratio(rows, f"bare_{size}_j2", f"bare_{size}_j1", "threads")
            by = {}
            for r in th:
                if r["case"].startswith(f"bare_{size}_pair") and isinstance(r.get("grain_steps_per_s"), float):
                    by.setdefault(r["repeat"], []).append(r["grain_steps_per_s"])
            pair = float(np.median([sum(v) for v in by.values() if len(v) == 2])) if by else float("nan")
            grains = [r["grains_start"] for r in th if r["case"] == f"bare_{size}_j1" and "grains_start" in r]
            choice = "-j2" if np.isfinite(m) and m > 1.1 else "-j1"
            ck = [(r["checkpoint_s"], r.get("checkpoint_bytes", np.nan) / 1e6) for r in th
                  if r["case"] == f"bare_{size}_j1" and isinstance(r.get("checkpoint_s"), float)]
            ck_txt = f"{np.median([c[0] for c in ck]):.2g}, {np.median([c[1] for c in ck]):.3g}" if ck else "-"
            lines.append(f"| {size} | {_fmt(float(np.median(grains))) if grains else '-'} | {_fmt(j1)} | "
                         f"{_fmt(m)} ({_fmt(lo)}-{_fmt(hi)}, {n}) | {_fmt(pair / j1 if j1 else float('nan'))} | {choice} | "
                         f"{ck_txt} |")
        lines.append("")
    return lines


def _thread_size(row) -> str:
    """The size of a threads row from its case name (``bare_23k_j2`` -> ``23k``)."""
    return str(row.get("case", ""))[len("bare_"):].rsplit("_", 1)[0]


def _thread_sizes(rows) -> list:
    """The sizes the threads group has rows of, smallest first."""
    found = {_thread_size(r) for r in rows if r.get("group") == "threads" and str(r.get("case", "")).startswith("bare_")}
    return sorted(found, key=lambda s: float(s.rstrip("k")))


def _fill_lines(rows) -> list:
    """The table of the fill group: each fill's cost per phase and the packing it makes."""
    lines = []
    fl = [r for r in rows if r.get("group") == "fill"]
    if fl:
        lines += ["## The fill: cost per phase and the packing it makes", "",
                  "Steps are exact (deterministic); wall times are of this machine. Packing fractions: the paper's bulk "
                  "value (mass over As x free-surface height), the core (2 d from walls, base and surface) and the "
                  "region above the orifice (r < Do, z < Do).", "",
                  "| fill | seeds | grain-steps (pour, settle, after cut) | fill wall s | phi bulk | phi core | "
                  "phi orifice region |", "|---|---|---|---|---|---|---|"]
        for case in FILL_LEVERS:
            sel = [r for r in fl if r["case"] == case and r.get("status") == "ok"]
            if not sel:
                continue

            def ms(key):
                v = np.array([r[key] for r in sel if isinstance(r.get(key), float)])
                if not len(v):
                    return "-"
                return f"{v.mean():.4f} ± {v.std(ddof=1):.4f}" if len(v) > 1 else f"{v[0]:.4f}"
            gs = [np.median([r.get(f"phase_steps_{ph}", np.nan) * r.get("poured", np.nan) for r in sel])
                  for ph in ("pour", "settle", "after_cut")]
            wall = np.median([sum(r.get(f"phase_wall_time_{ph}", 0.0) for ph in ("place", "pour", "settle", "after_cut"))
                              for r in sel])
            lines.append(f"| {case} | {len(sel)} | {', '.join(_fmt(float(g), 3) for g in gs)} | {_fmt(float(wall))} | "
                         f"{ms('bulk_packing_fraction')} | {ms('core_packing_fraction')} | "
                         f"{ms('orifice_region_packing_fraction')} |")
        lines.append("")
    return lines


def _plot(res, rows):
    try:
        import matplotlib          # lazy: loaded only where a figure is drawn, not on import
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import matplotlib.ticker  # noqa: F401
    except ImportError:
        return
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    ax = axes[0]
    items = [("scenes", c, "default") for c in ("box", "bare")] + \
            [("levers", c, "bare" if c in SCENE_LEVERS else "default") for c in list(SCENE_LEVERS) + list(DISCHARGE_LEVERS)]
    labels = []
    for k, (g, c, ref) in enumerate(items):
        m, lo, hi, n = paired_ratio(rows, c, ref, g)
        if n:
            ax.bar(k, m, color="C0" if g == "scenes" else "C1", alpha=0.6)
            ax.errorbar([k], [m], yerr=[[m - lo], [hi - m]], fmt="none", ecolor="k", capsize=3)
        labels.append(f"{c} / {ref}")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels(labels, rotation=70, fontsize=7)
    ax.set_ylabel("speed ratio within a repeat (median, range)")
    ax.set_title("the ceiling and the bare silo against the default (blue);\nlevers against their reference (orange)",
                 fontsize=9)
    ax = axes[1]
    for j, mk in ((1, "o"), (2, "s")):
        xs, ys = [], []
        for size in _thread_sizes(rows):
            for r in rows:
                if r.get("case") == f"bare_{size}_j{j}" and isinstance(r.get("grain_steps_per_s"), float):
                    xs.append(r.get("grains_start", np.nan)); ys.append(r["grain_steps_per_s"])
        ax.plot(xs, ys, mk, label=f"-j{j}")
    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("grains")
    ax.set_ylabel("grain-steps / s")
    ax.set_title("threads by size (bare silo)")
    ax.legend()
    ax = axes[2]
    for k, case in enumerate(FILL_LEVERS):
        sel = [r for r in rows if r.get("group") == "fill" and r.get("case") == case and r.get("status") == "ok"]
        for key, mk, col in (("bulk_packing_fraction", "o", "C0"), ("core_packing_fraction", "s", "C1"),
                             ("orifice_region_packing_fraction", "^", "C2")):
            v = [r[key] for r in sel if isinstance(r.get(key), float)]
            ax.plot([k] * len(v), v, mk, color=col, label=key.replace("_packing_fraction", "") if k == 0 else None)
    ax.set_xticks(range(len(FILL_LEVERS)))
    ax.set_xticklabels(list(FILL_LEVERS), rotation=30, fontsize=7)
    ax.set_ylabel("packing fraction")
    ax.set_title("fill levers: the packing each makes (seeds)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(res, "speed.png"), dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
