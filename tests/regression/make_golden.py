"""Regenerate the golden spread of the test scene's flow rate over several seeds
(runs kept in results/scratch/golden, so an interrupted regeneration resumes).

    make golden            (runs N_SEEDS fills and discharges; minutes)

Writes ``golden/flow_spread.json``: the scene, each seed's plateau Q and Q/Q_Beverloo,
their mean and sample standard deviation.  The regression test takes its tolerance band
from this file (mean +- 4 sd), so the band is measured, not guessed.
"""
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
from scenes import REPO, TEST_SCENE, TEST_WINDOW, discharge  # noqa: E402

sys.path.insert(0, REPO)
from analysis import fits, theory  # noqa: E402
from analysis.io import RunError, load_run  # noqa: E402

N_SEEDS = int(os.environ.get("N_SEEDS", "4"))


def main():
    rows = []
    tmp = os.path.join(REPO, "results", "scratch", "golden")     # kept: a rerun resumes
    for seed in range(1, N_SEEDS + 1):
        out = os.path.join(tmp, "runs", f"seed{seed}")
        try:
            run = load_run(out)
        except RunError:
            run = load_run(discharge(os.path.join(tmp, "runs"), f"seed{seed}", fill_seed=seed))
        q = fits.run_plateau(run, TEST_WINDOW)
        qb = theory.beverloo(run.silo())
        rows.append({"seed": seed, "Q_kg_per_s": q.value, "Q_stderr": q.stderr, "Q_over_Qbeverloo": q.value / qb,
                     "bulk_density": run.bulk_density, "grains": run.measured["grains"]})
        print(rows[-1], flush=True)
    ratio = np.array([r["Q_over_Qbeverloo"] for r in rows])
    doc = {"source": "tests/regression/make_golden.py (make golden)", "scene": TEST_SCENE,
           "plateau_window_discharged_fraction": list(TEST_WINDOW), "beverloo": {"C": theory.C_CIRCLE, "k": theory.K_PAPER},
           "seeds": rows, "ratio_mean": float(ratio.mean()), "ratio_sd": float(ratio.std(ddof=1)),
           "band_sd_multiple": 4.0}
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "golden", "flow_spread.json")
    with open(path, "w") as fh:
        json.dump(doc, fh, indent=1)
    print(f"wrote {path}: Q/Q_B = {doc['ratio_mean']:.3f} +- {doc['ratio_sd']:.3f} (sd over {len(rows)} seeds)")


if __name__ == "__main__":
    main()
