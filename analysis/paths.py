"""Where the repository and its results are (one definition for the drivers)."""
import os

#: the repository root (the folder above ``analysis/``)
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: the committed results: run folders, packings, studies, benchmarks
RESULTS = os.path.join(REPO, "results")
RUNS = os.path.join(RESULTS, "runs")
PACKINGS = os.path.join(RESULTS, "packings")
