"""Do the unit tests catch known bugs?  Each mutation below is applied to a throw-away copy of the
committed code (``git archive HEAD``) and the unit tier is run on it; the check passes when the
unmutated copy passes and every mutated copy fails.

    python tests/mutations/run.py [NAME ...]        (make test-mutations; about 1-3 min a mutation)

A mutation is an exact text replacement; one whose text is no longer in its file is reported as
stale (exit 2), never passed over: a refactoring that moves the code must move the mutation too.
The unit tier runs with ``-x`` (the first failure is enough) and ``-p no:cacheprovider``.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

#: name -> (file, text, replacement): bugs of the kind a refactoring or a hurried edit makes
MUTATIONS = {
    "plateau error without 1/sqrt(n)": (
        "analysis/measures/fits.py",
        "se = float(np.std(slopes, ddof=1) / math.sqrt(len(slopes)))",
        "se = float(np.std(slopes, ddof=1))"),
    "dissipated power x 0.9": (
        "analysis/measures/energy.py",
        '"dissipated_power_W": smoothed_derivative(t, ts["dissipated_cum_J"], window_s),',
        '"dissipated_power_W": 0.9 * smoothed_derivative(t, ts["dissipated_cum_J"], window_s),'),
    "time order of the time series not checked": (
        "analysis/runs/io.py",
        "if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):",
        "if not np.all(np.isfinite(t)):"),
    "a field dropped from the packing's fields": (
        "yade_scripts/contract/params.py",
        'friction_wall: float = _f(0.5, "-", PACKING,',
        'friction_wall: float = _f(0.5, "-", RUN,'),
    "clog detection off (the analysis)": (
        "analysis/report/per_run.py",
        '    if run.meta.get("stop_reason") == "clogged":\n        return True\n',
        '    return False\n'),
    "clog detection off (the discharge's stop rule)": (
        "yade_scripts/sim/loop.py",
        '("clogged", lambda run, t, frac: run.p.clog_time > 0 and',
        '("clogged", lambda run, t, frac: False and'),
}


def _copy(dest: str) -> None:
    """The committed tree in ``dest``."""
    tar = subprocess.run(["git", "archive", "--format=tar", "HEAD"], cwd=REPO, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", dest], input=tar, check=True)


def _unit_tier(tmp: str, python: str) -> int:
    env = dict(os.environ, PYTHONPATH=tmp, PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run([python, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "tests/unit"],
                          cwd=tmp, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode


def check(name: str, python: str) -> str:
    """'caught', 'MISSED' or 'stale' for one mutation ('passes' / 'fails' for the unmutated copy, name None)."""
    with tempfile.TemporaryDirectory(prefix="silo-mutation-") as tmp:
        _copy(tmp)
        if name is None:
            return "passes" if _unit_tier(tmp, python) == 0 else "fails"
        path, old, new = MUTATIONS[name]
        target = os.path.join(tmp, path)
        text = open(target).read()
        if text.count(old) != 1:
            return "stale"
        open(target, "w").write(text.replace(old, new))
        rc = _unit_tier(tmp, python)
        return "caught" if rc == 1 else ("MISSED" if rc == 0 else f"error (pytest exit {rc})")


def main(argv) -> int:
    names = argv or list(MUTATIONS)
    unknown = [n for n in names if n not in MUTATIONS]
    if unknown:
        print(f"unknown mutation(s) {unknown}; known: {list(MUTATIONS)}", file=sys.stderr)
        return 2
    python = os.path.join(REPO, ".venv", "bin", "python")
    python = python if os.path.exists(python) else sys.executable
    t0 = time.time()
    base = check(None, python)
    print(f"[mutation] the unmutated copy {base}  ({time.time() - t0:.0f} s)", flush=True)
    if base != "passes":
        return 2
    verdicts = {}
    for n in names:
        t0 = time.time()
        verdicts[n] = check(n, python)
        print(f"[mutation] {verdicts[n]:<7} {n}  ({time.time() - t0:.0f} s)", flush=True)
    if any(v == "stale" for v in verdicts.values()):
        return 2
    return 0 if all(v == "caught" for v in verdicts.values()) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
