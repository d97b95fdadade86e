"""The run's sidecar: provenance and the first ``meta.json`` of a run (YADE's Python)."""
from __future__ import annotations

import platform
import socket
import subprocess
import sys
import time

import numpy as np
import yade
from yade.wrapper import Omega

from ..contract import identity, schema
from ..contract.paths import REPO_ROOT

O = Omega()


def git_state() -> dict:
    def run(*args):
        return subprocess.run(["git", "-C", REPO_ROOT, *args], capture_output=True, text=True, timeout=10)
    try:
        head = run("rev-parse", "HEAD")
        # the code's state: outputs under results/ (a run's own files among them) do not count
        dirty = run("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)results")
        if head.returncode != 0:
            return {"commit": None, "dirty": None}
        return {"commit": head.stdout.strip(), "dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def iso_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def engine() -> str:
    """The engine a run's identity is checked against: YADE's version."""
    return f"YADE {yade.config.version}"


def initial_meta(p) -> dict:
    """Every key of ``schema.META_KEYS`` and the provenance, with status ``running``."""
    return {"schema_version": schema.SCHEMA_VERSION, "status": schema.RUNNING, "run_name": p.name,
            "identity": identity.meta_entry(p, engine()), "parameters": p.to_dict(),
            "derived": {"rayleigh_time_s": p.rayleigh_time, "timestep_s": p.timestep,
                        "damping_ratio": p.damping_ratio, "grain_mass_kg": p.grain_mass,
                        "silo_area_m2": p.silo_area, "orifice_area_m2": p.orifice_area,
                        "packing_key": p.packing_key()},
            "yade": {"version": yade.config.version, "revision": yade.config.revision,
                     "features": list(yade.config.features)},
            "python": sys.version.split()[0], "numpy": np.__version__,
            "git": git_state(), "threads": O.numThreads,
            "host": socket.gethostname(), "platform": platform.platform(),
            "seed": p.fill_seed, "start_time": iso_now(), "command": sys.argv}
