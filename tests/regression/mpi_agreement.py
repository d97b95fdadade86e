"""The MPI run mode against the measured seed spread: the precision scene under mpy.

    python tests/regression/mpi_agreement.py [--seeds 11 12] [--ranks 3] [--core 1]

Runs the precision scene (``precision.PRECISION_SCENE``: steady flow of about 1600 grains, Ds
12.5 mm, Do 6 mm, 0.5 s) for the check seeds under ``mpiexec -n RANKS ... mpi=1`` (every rank on
``--core``: correctness, not speed), computes its five numbers (``precision.stats``: Q, rho_o/rho_b,
bulk and core packing fractions, W_d/Q) and their z against the 20-seed golden spread, as the
regression tier does for the serial code, and sets each seed beside the serial run of the same
seed where the regression-power study kept one.  Writes ``results/benchmarks/mpi/agreement.csv``
and ``agreement.md``.  About 12 minutes per seed on one core.  Runs are kept in
``results/scratch/mpi_agreement`` (a rerun reuses complete ones).
"""
from __future__ import annotations

import argparse
import glob
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from precision import PRECISION_SCENE, QUANTITIES, load_golden, stats, words, z_fail, z_scores  # noqa: E402
from scenes import REPO, SCRIPTS  # noqa: E402

sys.path.insert(0, REPO)
from analysis.drivers.cases import write_csv  # noqa: E402
from analysis.drivers.study_rows import read_json  # noqa: E402
from yade_scripts.contract import SiloParams  # noqa: E402

ROOT = os.path.join(REPO, "results", "scratch", "mpi_agreement")
OUT = os.path.join(REPO, "results", "benchmarks", "mpi")
#: where the regression-power study kept the serial runs (and packings) of the check seeds
POWER = os.path.join(REPO, "results", "scratch", "regression_power")


def serial_run(seed: int) -> str | None:
    hits = sorted(glob.glob(os.path.join(POWER, "*", "runs-unchanged", f"seed{seed}")))
    return hits[-1] if hits and read_json(os.path.join(hits[-1], "meta.json")).get("status") == "complete" else None


def packing_cache(seed: int) -> str:
    """A cache that holds this seed's packing (the regression-power study's), else this script's own."""
    key = SiloParams.from_dict(dict(PRECISION_SCENE, fill_seed=seed, run_name=f"seed{seed}")).packing_key()
    for path in sorted(glob.glob(os.path.join(POWER, "*", "cache"))):
        if os.path.exists(os.path.join(path, f"packing-{key}.yade.gz")):
            return path
    return os.path.join(ROOT, "cache")


def run_mpi(seed: int, ranks: int, core: int) -> str:
    out = os.path.join(ROOT, f"runs-r{ranks}")
    folder = os.path.join(out, f"seed{seed}")
    if read_json(os.path.join(folder, "meta.json")).get("status") == "complete":
        return folder
    cmd = ["taskset", "-c", str(core), "mpiexec", "--allow-run-as-root", "--oversubscribe", "--bind-to", "none",
           "-n", str(ranks), "yade", "-n", "-j", "1", "-x", os.path.join(SCRIPTS, "silo_run.py")] + words(seed) + [
        f"results_dir={out}", f"cache_dir={packing_cache(seed)}", "mpi=1"]
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=REPO, OMPI_MCA_mpi_yield_when_idle="1")
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, f"seed{seed}.log"), "w") as log:
        rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=REPO).returncode
    if rc != 0:
        raise RuntimeError(f"MPI run of seed {seed} failed (rc {rc}): {out}/seed{seed}.log")
    return folder


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[11, 12])
    ap.add_argument("--ranks", type=int, default=3)
    ap.add_argument("--core", type=int, default=1)
    args = ap.parse_args(argv)
    golden = load_golden()
    limit = z_fail(golden["n"])
    rows = []
    os.makedirs(OUT, exist_ok=True)
    for seed in args.seeds:
        folder = run_mpi(seed, args.ranks, args.core)
        m = stats(folder)
        meta = read_json(os.path.join(folder, "meta.json"))
        row = {"seed": seed, "ranks": args.ranks, "mode": "mpi", "grains": meta["grains"],
               "wall_time_s": meta["discharge_wall_time_s"], "grain_steps_per_s": meta["grain_steps_per_s"],
               **{q: m[q] for q in QUANTITIES}}
        row.update({f"z_{q}": z for q, (_, z) in z_scores([m], golden).items()})
        rows.append(row)
        ser = serial_run(seed)
        if ser:
            s = stats(ser)
            rows.append({"seed": seed, "ranks": 1, "mode": "serial (regression-power run)",
                         "grains": read_json(os.path.join(ser, "meta.json"))["grains"],
                         **{q: s[q] for q in QUANTITIES}, **{f"z_{q}": z for q, (_, z) in z_scores([s], golden).items()}})
        write_csv(os.path.join(OUT, "agreement.csv"), rows)
    mpi_rows = [r for r in rows if r["mode"] == "mpi"]
    z_all = z_scores([{q: r[q] for q in QUANTITIES} for r in mpi_rows], golden)
    lines = ["# MPI run mode against the golden seed spread (`tests/regression/mpi_agreement.py`)", "",
             f"Precision scene (steady flow, {mpi_rows[0]['grains']} grains, 0.5 s), {args.ranks} ranks on one core, "
             f"against the golden spread of {golden['n']} serial seeds; the regression tier's limit |z| < {limit:.2f}.",
             "", "| seed | run | " + " | ".join(QUANTITIES) + " |", "|---|---|" + "---|" * len(QUANTITIES)]
    for r in rows:
        lines.append(f"| {r['seed']} | {r['mode']} | " + " | ".join(f"{r[q]:.5g} (z {r['z_' + q]:+.2f})"
                                                                     for q in QUANTITIES) + " |")
    lines.append("| all MPI seeds | mean | " + " | ".join(f"{z_all[q][0]:.5g} (z {z_all[q][1]:+.2f})" for q in QUANTITIES) + " |")
    lines += ["", "golden: " + ", ".join(f"{q} {golden['quantities'][q]['mean']:.5g} +- "
                                        f"{100 * golden['quantities'][q]['relative_sd']:.2f} % (sd)" for q in QUANTITIES),
              "", "The packing fractions are the fill's, before the MPI split: the same packings as the serial runs "
                  "of these seeds, so they test nothing of the MPI mode (they are the regression tier's quantities).",
              "", "passes the tier's check: " + ("yes" if all(abs(z) < limit for _, z in z_all.values()) else "NO")]
    with open(os.path.join(OUT, "agreement.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if all(abs(z) < limit for _, z in z_all.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
