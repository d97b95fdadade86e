"""The precision scene of the regression tier: steady flow, measured against golden seed spreads.

A steady flow (feed) of about 1600 grains, Ds = 12.5 mm, Do = 6 mm, constant head 12.5 mm,
0.5 s: about 1100 exits per run.  Each run gives five numbers (``stats``): the steady Q,
rho_o/rho_b, the bulk and core packing fractions of the fill, W_d/Q over the steady window.
``make golden`` runs GOLDEN_SEEDS and writes their mean and sample standard deviation per
number (``golden/precision.json``); a check runs n fresh seeds (never the golden ones) and
compares their mean with the golden mean:

    z = (mean_n - mean_golden) / (sd sqrt(1/n + 1/n_golden)),   fail when |z| > z_fail(n_golden)

where z_fail is Student's t quantile for n_golden - 1 degrees of freedom (the golden sd is an
estimate from 20 seeds) at a family-wise false-alarm rate of 1 % over the five quantities
(3.58 for 20 seeds; 4.02 for the 12 of the first golden file).
The regression tier runs n = 2 seeds (one per core), the longer target n = 5 (the tier's two,
reused when both run in one session, and three more).  With the
measured sd (golden file) these detect a change of the sizes stated in ``detectable``.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
import time
import warnings

import numpy as np

import budget
from scenes import REPO, yade_executable

sys.path.insert(0, REPO)
from analysis.measures import fits  # noqa: E402
from analysis.runs.io import load_run  # noqa: E402
from yade_scripts.contract import SiloParams, schema  # noqa: E402
from yade_scripts.contract.words import to_words  # noqa: E402
from yade_scripts.measure.steady import steady_flow_rate  # noqa: E402

PRECISION_SCENE = {
    "silo_diameter": 12.5e-3, "orifice_diameter": 6.0e-3, "fill_height": 12.5e-3,
    "feed": True, "stop_time": 0.5, "stop_discharged_fraction": 1.0,
    "sample_interval": 2.5e-3, "profile_window": [0.02, 1.0], "snapshot_times": [],
    "slice_interval": 0.0, "log_pressure": False,
}
GOLDEN_SEEDS = tuple(range(1, 11)) + tuple(range(31, 41))   # make golden: 20 seeds, none of the checks' (11-15; 16 kept unused)
TIER_SEEDS = (11, 12)                      # the regression tier (one per core)
LONG_SEEDS = TIER_SEEDS + (13, 14, 15)  # the longer target: the tier's two runs and three more (CI budget)
assert not set(GOLDEN_SEEDS) & set(LONG_SEEDS), "a check must never reuse a golden seed"
QUANTITIES = ("Q_kg_per_s", "rho_ratio", "bulk_packing_fraction", "core_packing_fraction", "Wd_over_Q_J_per_kg")
FAMILY_ALPHA = 0.01                        # unchanged code fails one of the five checks with 1 % probability
GOLDEN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "golden", "precision.json")


def schema_digest(schema_module=None) -> str:
    """Digest of the output schema the golden numbers were measured with: its version, the measured keys, and
    the file, switch and column names of each table and column group the precision scene writes (what the
    schema says, not the text of schema.py).  A group that scene does not write (its switch off there, as the
    surcharge's lid columns) cannot change what the golden measured, so it is left out."""
    sch = schema_module or schema
    with warnings.catch_warnings():       # the scene's silo is narrow on purpose (SiloParams warns)
        warnings.simplefilter("ignore", UserWarning)
        p = SiloParams.from_dict(dict(PRECISION_SCENE, fill_seed=GOLDEN_SEEDS[0]))
    content = {"version": sch.SCHEMA_VERSION, "measured": list(sch.MEASURED_KEYS),
               "tables": [[t.file, t.switch, [[g.name, g.switch, [c.name for c in g.columns]]
                                              for g in t.groups if t.group_on(g.name, p)]]
                          for t in sch.TABLES if t.present(p)]}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]


def words(seed: int, **changes) -> list[str]:
    p = SiloParams.from_dict(dict(PRECISION_SCENE, fill_seed=seed, run_name=f"seed{seed}", **changes))
    return to_words(p)          # every field: a default changed since must not change the scene


def run_seeds(root: str, seeds, tag: str = "", jobs: int = 2, timeout: float = 1800.0, repo: str | None = None,
              **changes) -> list[str]:
    """Run the scene for ``seeds`` (``jobs`` at a time, one thread each); return the run folders.

    A folder that already holds a complete run of this scene is kept (a rerun resumes where it
    stopped).  ``repo``: a copy of the repository whose ``yade_scripts`` to run (a patched source).
    """
    repo = repo or REPO
    exe = yade_executable()
    if exe is None:
        raise RuntimeError("yade is not installed (make test installs Debian's yade package)")
    out_root = os.path.join(root, "runs" + (f"-{tag}" if tag else ""))
    os.makedirs(out_root, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=repo)
    env.pop("PARAM_TABLE", None)
    todo, folders = [], []
    for s in seeds:
        folder = os.path.join(out_root, f"seed{s}")
        folders.append(folder)
        want = SiloParams.from_dict(dict(PRECISION_SCENE, fill_seed=s, run_name=f"seed{s}", **changes))
        try:
            done = load_run(folder).params == want        # complete, and of this scene
        except Exception:
            done = False
        if not done:
            todo.append(s)
    procs = []
    cores = sorted(os.sched_getaffinity(0)) or [0]       # the cores this process may use (taskset, a cpuset)
    jobs = max(1, min(jobs, budget.SLOTS, len(cores)))    # one slot held covers a second seed: never more seeds than slots
    try:
        for s in todo:
            while len([q for q in procs if q[1].poll() is None]) >= jobs:     # at most ``jobs`` seeds at once
                time.sleep(1.0)
            for q in procs:
                if q[1].poll() is not None:
                    budget.release(q[1])                   # a finished seed gives its YADE slot back at once
            busy = {q[3] for q in procs if q[1].poll() is None}
            core = next((c for c in cores if c not in busy), cores[0])
            cmd = ["taskset", "-c", str(core), exe, "-n", "-j", "1", "-x",
                   os.path.join(repo, "yade_scripts", "silo_run.py")] + words(s, **changes) + [
                   f"results_dir={out_root}", f"cache_dir={os.path.join(root, 'cache')}"]
            log = open(os.path.join(root, f"seed{s}{'-' + tag if tag else ''}.log"), "w")
            # each seed waits for a YADE slot of its own: never more YADE processes than slots, and no slot
            # held idle while the other is still in use elsewhere
            procs.append((s, budget.popen(cmd, 1, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=repo), log, core))
        for s, p, log, _ in procs:
            rc = p.wait(timeout=budget.timeout(timeout))
            budget.release(p)
            log.close()
            if rc != 0:
                with open(log.name) as fh:
                    raise RuntimeError(f"seed {s} ({tag or 'unchanged'}) failed, rc {rc}:\n{fh.read()[-3000:]}")
    except BaseException:
        for _, q, _, _ in procs:              # a safety net fired or a seed failed: end every seed before its slot goes
            if q.poll() is None:
                q.kill()
                q.wait()
        raise
    finally:
        for _, q, _, _ in procs:
            budget.release(q)
    return folders


def wd_over_q(run, start: int) -> float:
    """W_d/Q over the steady window: slope of the dissipated energy against the mass that left [J/kg]."""
    ts = run.timeseries.iloc[start:]
    return float(np.polyfit(ts["discharged_mass_kg"], ts["dissipated_all_cum_J"], 1)[0])


def stats(folder: str) -> dict:
    run = load_run(folder)
    ts = run.timeseries
    est = steady_flow_rate(ts["time_s"].to_numpy(), ts["discharged_mass_kg"].to_numpy())
    return {"seed": run.params.fill_seed, "Q_kg_per_s": est.mean, "Q_stderr_in_run": est.stderr,
            "rho_ratio": fits.orifice_density(run).ratio,
            "bulk_packing_fraction": run.measured["bulk_packing_fraction"],
            "core_packing_fraction": run.measured["core_packing_fraction"],
            "Wd_over_Q_J_per_kg": wd_over_q(run, est.start), "exits": int(run.crossings["direction"].sum()),
            "grains": run.measured["grains"], "wall_time_s": run.meta.get("wall_time_s"),
            "code_commit": (run.meta.get("git") or {}).get("commit", "unknown")[:7]}


def load_golden(path: str = GOLDEN) -> dict:
    """The golden spreads; refused when they were measured on another scene or schema."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path} is missing: run `make golden`")
    with open(path) as fh:
        doc = json.load(fh)
    if doc.get("scene") != json.loads(json.dumps(PRECISION_SCENE)):
        raise ValueError(f"{path} was measured on another scene ({doc.get('scene')}): run `make golden`")
    if doc.get("schema_digest") != schema_digest():
        raise ValueError(f"{path} was measured with another output schema (digest {doc.get('schema_digest')} "
                         f"!= {schema_digest()}): run `make golden`")
    return doc


def z_scores(rows: list[dict], golden: dict) -> dict:
    """Per quantity: (mean of the rows, z against the golden mean with the golden sd)."""
    n, ng = len(rows), golden["n"]
    out = {}
    for q in QUANTITIES:
        g = golden["quantities"][q]
        m = float(np.mean([r[q] for r in rows]))
        out[q] = (m, (m - g["mean"]) / (g["sd"] * math.sqrt(1.0 / n + 1.0 / ng)))
    return out


def check(root: str, seeds, golden: dict) -> dict:
    """Run ``seeds`` in ``root`` (reusing complete runs) -> quantity -> failure message or None."""
    zs = z_scores([stats(f) for f in run_seeds(root, seeds, jobs=2)], golden)
    limit, out = z_fail(golden["n"]), {}
    for q, (mean, z) in zs.items():
        g = golden["quantities"][q]
        out[q] = None if abs(z) < limit else (
            f"{q} = {mean:.5g} (mean of seeds {tuple(seeds)}) against golden {g['mean']:.5g} +- {g['sd']:.2g} "
            f"(sd of {golden['n']} seeds): z = {z:+.2f}, beyond {limit:.2f}; a change of "
            f"{100 * (mean / g['mean'] - 1):+.1f} %")
    return out


def z_fail(n_golden: int) -> float:
    """The failing |z|: Student's t with n_golden - 1 degrees of freedom (the golden sd is itself an
    estimate) at a family-wise false-alarm rate FAMILY_ALPHA over the QUANTITIES (Bonferroni)."""
    from scipy.stats import t
    return float(t.ppf(1.0 - FAMILY_ALPHA / (2 * len(QUANTITIES)), n_golden - 1))


def power(change_rel: float, sd_rel: float, n: int, ng: int) -> float:
    """Probability that a relative change ``change_rel`` of one quantity fails its check (noncentral t)."""
    from scipy.stats import nct
    c = z_fail(ng)
    delta = abs(change_rel) / (sd_rel * math.sqrt(1.0 / n + 1.0 / ng))
    if delta >= 13.0:            # the power is 1 - 1e-6 there (and scipy's nct may turn NaN)
        return 1.0
    upper, lower = float(nct.sf(c, ng - 1, delta)), float(nct.cdf(-c, ng - 1, delta))
    return upper + (lower if math.isfinite(lower) else 0.0)    # the far tail (< 1e-17) may come out NaN


def detectable(sd_rel: float, n: int, ng: int, probability: float = 0.95) -> float:
    """Smallest relative change that fails the check with ``probability``."""
    from scipy.optimize import brentq
    return float(brentq(lambda x: power(x, sd_rel, n, ng) - probability, 1e-9,
                        12.9 * sd_rel * math.sqrt(1.0 / n + 1.0 / ng)))
