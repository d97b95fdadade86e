"""Checkpoints of a long run: YADE's scene plus the run's own state, written atomically (YADE's Python).

Layout of a checkpoint folder (``<run>/checkpoint/`` for a discharge, ``<cache>/packing-<key>.partial/``
for a fill)::

    current.json            which snapshot is valid, its key, step, simulated and wall time
    step-<iter>/scene.yade.gz   O.save: bodies, interactions with their shear history, engines
    step-<iter>/state.pkl       the run's own state (records so far, ledgers, counters, phase, RNG)

A snapshot is written into a temporary folder, flushed, renamed, and only then named by
``current.json`` (itself replaced atomically), so a kill at any moment leaves the previous
snapshot usable.  Older snapshots are removed after the switch.

Determinism: a scene reloaded by ``O.load`` is not bit-identical to the scene in memory
(velocities differ by about 1e-19 m/s after a few steps).  ``Checkpointer.save`` therefore
reloads what it wrote, so an uninterrupted run and a run resumed from any of its checkpoints
carry on from the same bytes: same seed, one thread => the same results.

The key of a checkpoint holds the run's parameters, the schema version and a digest of every
file of the scene and run code (``CODE``, and a run mode's own: the MPI mode's ``yade_scripts/parallel``),
not the repository commit: a study spans commits that do not touch the scene.  A checkpoint with another key is refused, naming what differs.
"""
from __future__ import annotations

import glob
import hashlib
import json
import os
import pickle
import shutil
import time

from yade.wrapper import Omega

from ..contract import schema
from ..contract.paths import REPO_ROOT
from ..contract.runfiles import atomic_write_text

O = Omega()
#: the code whose text decides what a resumed run computes
CODE = ("yade_scripts/sim/*.py", "yade_scripts/measure/*.py", "yade_scripts/contract/*.py")
STATE_VERSION = 1


class CheckpointMismatch(RuntimeError):
    """A checkpoint written by another scene definition (the message names the differences)."""


def code_digests(extra: tuple = ()) -> dict:
    """{file: sha256[:16]} of the files of ``CODE`` and of the patterns ``extra`` (a run mode's own code)."""
    out = {}
    for pattern in CODE + tuple(extra):
        for path in sorted(glob.glob(os.path.join(REPO_ROOT, pattern))):
            with open(path, "rb") as fh:
                out[os.path.relpath(path, REPO_ROOT)] = hashlib.sha256(fh.read()).hexdigest()[:16]
    return out


def make_key(params: dict, extra_code: tuple = ()) -> dict:
    """The key of a run's checkpoints: its parameters, the versions and the digests of ``CODE`` and ``extra_code``."""
    return {"schema_version": schema.SCHEMA_VERSION, "state_version": STATE_VERSION, "parameters": params,
            "code": code_digests(extra_code)}


def key_differences(saved: dict, wanted: dict) -> list:
    """Human-readable differences between two keys (empty when they agree)."""
    out = []
    for k in ("schema_version", "state_version"):
        if saved.get(k) != wanted.get(k):
            out.append(f"{k}: checkpoint {saved.get(k)!r}, this code {wanted.get(k)!r}")
    sp, wp = saved.get("parameters", {}), wanted.get("parameters", {})
    for k in sorted(set(sp) | set(wp)):
        if sp.get(k) != wp.get(k):
            out.append(f"parameter {k}: checkpoint {sp.get(k)!r}, this run {wp.get(k)!r}")
    sc, wc = saved.get("code", {}), wanted.get("code", {})
    for k in sorted(set(sc) | set(wc)):
        if sc.get(k) != wc.get(k):
            what = "missing in this code" if k not in wc else ("new in this code" if k not in sc else "changed")
            out.append(f"code {k}: {what}")
    return out


class Checkpointer:
    """Save and find the snapshots of one run in ``folder``."""

    def __init__(self, folder: str, key: dict):
        self.folder, self.key = folder, key

    # ------------------------------------------------------------------ reading
    def current(self) -> dict | None:
        """The pointer of the valid snapshot, or None when there is none."""
        try:
            with open(os.path.join(self.folder, "current.json")) as fh:
                cur = json.load(fh)
        except (OSError, ValueError):
            return None
        snap = os.path.join(self.folder, cur.get("dir", ""))
        if not (os.path.isfile(os.path.join(snap, "scene.yade.gz")) and os.path.isfile(os.path.join(snap, "state.pkl"))):
            return None
        return cur

    def check(self, cur: dict) -> None:
        diff = key_differences(cur.get("key", {}), self.key)
        if diff:
            raise CheckpointMismatch(f"the checkpoint in {self.folder} was written by another scene definition "
                                     f"and is refused: " + "; ".join(diff) +
                                     ". Remove that folder (or pass resume=0) to start the run afresh.")

    def load(self, cur: dict):
        """Load the snapshot's scene into O and return its state."""
        snap = os.path.join(self.folder, cur["dir"])
        O.load(os.path.join(snap, "scene.yade.gz"))
        with open(os.path.join(snap, "state.pkl"), "rb") as fh:
            return pickle.load(fh)

    # ------------------------------------------------------------------ writing
    def save(self, state, info: dict | None = None, reload: bool = True):
        """Write the scene and ``state``; with ``reload`` (the default) continue from what was written.

        Returns the state as read back (the caller goes on with it) and the pointer written.
        """
        os.makedirs(self.folder, exist_ok=True)
        name = f"step-{O.iter:012d}"
        tmp = os.path.join(self.folder, f".{name}.tmp-{os.getpid()}")
        shutil.rmtree(tmp, ignore_errors=True)
        os.makedirs(tmp)
        O.save(os.path.join(tmp, "scene.yade.gz"))
        with open(os.path.join(tmp, "state.pkl"), "wb") as fh:
            pickle.dump(state, fh, protocol=pickle.HIGHEST_PROTOCOL)
            fh.flush()
            os.fsync(fh.fileno())
        final = os.path.join(self.folder, name)
        shutil.rmtree(final, ignore_errors=True)
        os.replace(tmp, final)
        cur = {"dir": name, "iter": O.iter, "time_s": O.time, "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
               "wall_clock": time.time(), "key": self.key, **(info or {})}
        atomic_write_text(os.path.join(self.folder, "current.json"), json.dumps(cur, indent=1, default=float))
        for old in os.listdir(self.folder):              # earlier snapshots and stale temporaries
            if old != name and (old.startswith("step-") or old.startswith(".step-")):
                shutil.rmtree(os.path.join(self.folder, old), ignore_errors=True)
        if reload:
            state = self.load(cur)
        return state, cur

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)

    def size_bytes(self) -> int:
        total = 0
        for root, _, files in os.walk(self.folder):
            total += sum(os.path.getsize(os.path.join(root, f)) for f in files)
        return total
