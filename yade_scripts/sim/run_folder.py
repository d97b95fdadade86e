"""One run's folder: fill or reuse the packing, discharge, write; resume; rerun beside a complete run (YADE's Python).

``run_from_params`` is what ``silo_run.py`` calls: it decides from the folder what to do (start,
resume from its checkpoint, refuse another run's folder, or run a complete run again beside it
and compare), runs ``DischargeRun`` (or a run mode's subclass) and writes ``meta.json`` whatever
happens: a run is marked complete only when a stop rule ended it.
"""
from __future__ import annotations

import json
import os
import shutil
import sys
import time

from ..contract import identity, schema
from ..contract.runfiles import wall_time_lost, write_meta, write_progress
from ..measure.guard import SimulationUnstable
from . import sidecar
from .checkpoint import Checkpointer, make_key
from .discharge import DischargeRun
from .loop import Interrupt
from .packing import load_or_build_packing


def _read_json(path: str) -> dict:
    try:
        with open(path) as fh:
            out = json.load(fh)
        return out if isinstance(out, dict) else {}
    except (OSError, ValueError):
        return {}


def checkpointer_for(p, out_dir: str, run_class=None) -> Checkpointer:
    """The checkpoints of ``p``'s run in ``out_dir``, keyed by its parameters and code (``run_class.CODE``: the
    run mode's own files, beside the scene's)."""
    return Checkpointer(os.path.join(out_dir, schema.CHECKPOINT_DIR),
                        make_key(p.to_dict(), (run_class or DischargeRun).CODE))


def run_from_params(p, options: dict, run_class=None, interrupt: Interrupt | None = None) -> tuple[str, dict]:
    """Fill (or reuse the cached packing), discharge and write ``<results_dir>/<p.name>``.

    A run folder that holds a checkpoint and is not complete resumes from it (``resume=0``
    discards the checkpoint instead); a complete run is run again beside it (``rerun_beside``); a
    folder of another run is refused (``identity.IdentityMismatch``).  ``run_class``
    (default ``DischargeRun``) is the discharge's class: the MPI run mode passes its own;
    ``interrupt``: the signal holder the run script's handler sets (the run checkpoints and stops).
    """
    run_class = run_class or DischargeRun
    out_dir = os.path.join(options["results_dir"], p.name)
    old_meta = identity.check_folder(out_dir, p, sidecar.engine()) or {}    # another run's folder: refused
    if old_meta.get("status") == schema.COMPLETE:
        return rerun_beside(p, options, out_dir, run_class, interrupt)
    os.makedirs(out_dir, exist_ok=True)
    ck = checkpointer_for(p, out_dir, run_class)
    cur = ck.current()
    if cur is not None and str(options.get("resume", "1")) == "0":
        ck.remove()
        cur = None
    if cur is not None:
        run_class.check_mode(cur, out_dir)   # refuses another run mode's checkpoint, naming the mode
        ck.check(cur)                    # refuses a checkpoint of another scene definition
    meta, w0, run, status = sidecar.initial_meta(p), time.time(), None, schema.FAILED
    timing = str(options.get("timing", "0")).lower() in ("1", "true", "yes")
    interrupt = interrupt or Interrupt()
    try:
        if cur is not None:
            run = _resumed(p, out_dir, ck, cur, meta, old_meta, run_class, timing)
            run.interrupt = interrupt
            reason = run.advance(checkpointer=ck)
        else:
            meta["first_stretch_threads"] = meta["threads"]
            write_meta(out_dir, meta)
            packing, cached = load_or_build_packing(p, options["cache_dir"])
            meta.update({"packing_file": os.path.relpath(packing, sidecar.REPO_ROOT), "packing_reused": cached,
                         "fill_wall_time_s": time.time() - w0})
            run = run_class(p, out_dir, packing, timing=timing)
            run.interrupt = interrupt
            meta["grains"] = run.n0
            write_meta(out_dir, meta)            # the packing and the fill's wall time survive a kill
            reason = run.run(checkpointer=ck)
        meta.update(_stop_meta(run, reason))
        status = schema.COMPLETE if reason in schema.STOP_REASONS else schema.INTERRUPTED
        if status == schema.INTERRUPTED:
            meta["error"] = f"interrupted by signal {interrupt.signum}; resume by running the same command again"
    except KeyboardInterrupt:
        status = schema.INTERRUPTED
        meta["error"] = "interrupted by a signal"
        raise
    except SimulationUnstable as exc:
        status = schema.UNSTABLE
        meta["error"] = str(exc)
        raise
    except Exception as exc:
        meta["error"] = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        meta["wall_time_s"] = time.time() - w0 + old_meta.get("wall_time_s", 0.0) * (cur is not None)
        _write_end(out_dir, run, status, meta, ck)
    return out_dir, meta


def _write_end(out_dir: str, run, status: str, meta: dict, ck) -> None:
    """The folder as the run ended, whatever ended it: every file (or ``meta.json`` alone when no run was
    built) with its status; the checkpoint goes only with a complete run."""
    if run is not None:
        run.write(status, meta)
    else:
        meta.update({"status": status, "end_time": sidecar.iso_now()})
        write_meta(out_dir, meta)
    if status == schema.COMPLETE:
        ck.remove()


def _resumed(p, out_dir: str, ck, cur: dict, meta: dict, old_meta: dict, run_class, timing: bool):
    """The run reloaded from the checkpoint ``cur``, its resume recorded in ``meta.json`` at once."""
    progress = _read_json(os.path.join(out_dir, schema.PROGRESS))
    write_progress(out_dir, time.time(), time_s=cur["discharge_time_s"], iter=cur["iter"], resumed=True)
    for k in ("start_time", "packing_file", "packing_reused", "fill_wall_time_s", "grains", "first_stretch_threads"):
        if k in old_meta:
            meta[k] = old_meta[k]
    run = run_class.resume(p, out_dir, ck, cur, timing=timing)
    lost = wall_time_lost(progress, cur["wall_clock"], old_meta.get("resumes") or [], len(run.resumes))
    # each stretch's threads and where it starts on the discharge's wall clock (the checkpoint's, which
    # the run reloaded): the cost of a row resumed across thread counts is their sum of threads x wall
    run.resumes.append({"time": sidecar.iso_now(), "checkpoint": cur["dir"], "discharge_time_s": cur["discharge_time_s"],
                        "wall_time_lost_s": lost, "commit": meta["git"].get("commit"),
                        "threads": meta["threads"], "wall_time_at_resume_s": run.wall_time})
    print(f"[resume] from {cur['dir']} (discharge t = {cur['discharge_time_s']:.4f} s, written {cur['written']}; about "
          f"{lost:.0f} s of wall time since it was lost)", flush=True)
    # the wall time of the processes before (a kill leaves only this meta to carry it on)
    write_meta(out_dir, dict(meta, resumes=run.resumes, wall_time_s=old_meta.get("wall_time_s", 0.0)))
    return run


def _stop_meta(run, reason: str) -> dict:
    """What ``meta.json`` records of a discharge that stopped (a rule or a signal)."""
    return {"stop_reason": reason, "steps": run.steps, "discharge_wall_time_s": run.wall_time,
            "python_sampling_time_s": run.python_time, "engine_times_s": run.engine_times,
            "grain_steps_per_s": run.grain_steps_per_second(), "resumes": run.resumes,
            "checkpoints": {"written": run.checkpoint_count, "wall_time_s": run.checkpoint_time,
                            "bytes": run.checkpoint_bytes}}


#: where a complete run is run again: ``<results_dir>/RERUN_DIR/<name>``, compared, then removed or kept
RERUN_DIR = ".rerun"


def rerun_beside(p, options: dict, done: str, run_class, interrupt: Interrupt | None = None) -> tuple[str, dict]:
    """Run ``p`` again beside its complete folder ``done``, never over it; compare the two.

    The run goes to ``<results_dir>/.rerun/<name>`` (resumable there like any run).  When every
    file it writes equals the complete folder's, byte for byte (``meta.json`` less
    ``identity.VOLATILE_META_KEYS``), the copy is removed and ``done`` is left as it was;
    otherwise the copy is kept and the files that differ are named."""
    scratch = os.path.join(options["results_dir"], RERUN_DIR)
    copy = os.path.join(scratch, p.name)
    if (_read_json(os.path.join(copy, schema.META)).get("status")) == schema.COMPLETE:
        shutil.rmtree(copy)            # a copy kept from an earlier rerun that differed: this rerun replaces it
    print(f"[run] {done} holds this run, complete: running it again in {scratch}, then comparing "
          "(the complete folder is never written over)", flush=True)
    again, meta = run_from_params(p, dict(options, results_dir=scratch), run_class, interrupt)
    if meta.get("status") != schema.COMPLETE:
        return again, meta
    differ = differing_files(done, again)
    if differ:
        print(f"[run] the rerun differs from {done} in {', '.join(differ)}: it is kept in {again}", flush=True)
        return again, meta
    print(f"[run] reproduced {done} byte for byte (every file; meta.json less its times, host and "
          f"provenance, its resolution indicators to {identity.RESOLUTION_RTOL:g}): the rerun is removed", flush=True)
    shutil.rmtree(again)
    os.utime(os.path.join(done, schema.META))      # the latest run is this one (its content is unchanged)
    return done, meta



def differing_files(a: str, b: str) -> list:
    """The files of run folders ``a`` and ``b`` that are not the same (``progress.json`` and the
    checkpoint folder aside; ``meta.json`` compared less its volatile keys)."""
    skip = {schema.PROGRESS, schema.CHECKPOINT_DIR, "vtk"}
    names = sorted((set(os.listdir(a)) | set(os.listdir(b))) - skip)
    out = []
    for name in names:
        fa, fb = os.path.join(a, name), os.path.join(b, name)
        if not (os.path.isfile(fa) and os.path.isfile(fb)):
            out.append(name)
        elif name == schema.META:
            if not identity.same_meta(_read_json(fa), _read_json(fb)):
                out.append(name)
        else:
            with open(fa, "rb") as x, open(fb, "rb") as y:
                if x.read() != y.read():
                    out.append(name)
    return out


def print_result(meta: dict, out_dir: str) -> None:
    """The run's own end line: what it measured and how long it took (fits come from analysis)."""
    s = meta["measured"]
    print(f"[result] {meta['status']}: {s['grains']} grains, rho_b = {s['bulk_density_kg_per_m3']:.1f} kg/m^3, "
          f"stop: {meta.get('stop_reason')}; discharge wall time {meta.get('discharge_wall_time_s', float('nan')):.0f} s "
          f"({meta.get('grain_steps_per_s', float('nan')):.2e} grain-steps/s) -> {os.path.relpath(out_dir)}",
          file=sys.stdout, flush=True)
    for why in meta.get("resolution", {}).get("flags", []):
        print(f"[result] FLAGGED (complete, but outside the accurate range): {why}", file=sys.stdout, flush=True)
