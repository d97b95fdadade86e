#!/usr/bin/env bash
# The package as a user gets it: `pip install .` (not editable) into a fresh venv without YADE, then the
# command line run from another folder, where no checkout is beside it:
#   silo-analysis --help, --version, predict Ds=30mm Do=6mm z0=60mm, study orifice --status (the study
#   tables are package data), analyse <repo>/results/runs --out <tmp> (the committed runs).
#
#   bash tests/deps/installed.sh            (make test-installed)
#
# The project is copied (its tracked and untracked, not ignored, files) and installed from the copy, so
# nothing is written in the work tree.  pip reaches only the configured index and its wheel cache; build
# dependencies are the venv's own (--no-build-isolation).  INSTALLED_VENV: the venv (default
# ~/.cache/silo-dem/installed), made anew each run.  PYTHON: its interpreter (default python3).
# Exit status 0 when every command gives what it should; 3 when pip cannot install (offline, say).
set -euo pipefail
REPO="$(cd "$(dirname "$0")/../.." && pwd)"
PYTHON="${PYTHON:-python3}"
VENV="${INSTALLED_VENV:-$HOME/.cache/silo-dem/installed}"
WORK="$(mktemp -d /tmp/silo-installed.XXXXXX)"
trap 'rm -rf "$WORK"' EXIT

say() { echo "[installed] $*"; }
fail() { echo "[installed] FAILED: $*" >&2; exit 1; }

say "copying the project to $WORK/src"
mkdir -p "$WORK/src"
(cd "$REPO" && git ls-files -co --exclude-standard -z | grep -zv '^results/' | tar --null -T - -cf -) | tar -C "$WORK/src" -xf -
rm -rf "$VENV"
"$PYTHON" -m venv "$VENV"
t0=$(date +%s)
if ! { "$VENV/bin/python" -m pip install -q "setuptools>=61" wheel \
        && "$VENV/bin/python" -m pip install -q --no-build-isolation "$WORK/src"; } >"$WORK/pip.log" 2>&1; then
    grep -v "^ *$" "$WORK/pip.log" | tail -15 >&2
    say "pip could not install the package here (no index or wheel cache reachable?)"
    exit 3
fi
say "pip install (non-editable): $(( $(date +%s) - t0 )) s"
cd "$WORK" && mkdir -p elsewhere && cd elsewhere
export MPLBACKEND=Agg
CMD="$VENV/bin/silo-analysis"

where="$("$VENV/bin/python" -c 'import analysis, yade_scripts; print(analysis.__file__, yade_scripts.__file__)')"
case "$where" in "$REPO"*) fail "analysis is imported from the checkout: $where" ;; esac
say "imported from $where"

out="$("$CMD" --help)" || fail "--help"
echo "$out" | head -1
echo "$out" | grep -q "Limits: monodisperse spheres" || fail "--help does not state the limits"
echo "$out" | grep -q "steady-bench" || fail "--help does not list the drivers"

want="$(sed -n 's/^version = "\(.*\)"/\1/p' "$REPO/pyproject.toml")"
out="$("$CMD" --version)" || fail "--version"
echo "$out"
[ "$out" = "silo-analysis (silo-dem) $want" ] || fail "--version says '$out', pyproject.toml $want"

out="$("$CMD" predict Ds=30mm Do=6mm z0=60mm --out "$WORK/predict")" || fail "predict"
echo "$out" | sed -n '2p;/^Beverloo Q/p'
echo "$out" | grep -q "rho_b = 1475 kg/m^3" || fail "predict does not echo its default rho_b"
[ -s "$WORK/predict/prediction.json" ] || fail "predict wrote no prediction.json"
if "$CMD" predict Ds=3 Do=0.3 z0=10 --out "$WORK/predict" 2>"$WORK/err"; then fail "predict took Ds=3 without a unit"; fi
grep -q "Ds=3 is refused: give a unit" "$WORK/err" || fail "predict Ds=3: $(cat "$WORK/err")"

out="$("$CMD" study orifice --status)" || fail "study orifice --status"
echo "$out" | tail -1
echo "$out" | tail -1 | grep -q "site-packages/yade_scripts/studies/orifice-pilot.table: 0 of 3 rows complete" \
    || fail "study --status does not read the installed table into ./results"
"$CMD" study --help | head -1 | grep -q "^usage: silo-analysis study" || fail "study's usage line"

t0=$(date +%s)
out="$("$CMD" analyse "$REPO/results/runs" --out "$WORK/analysis" 2>/dev/null)" || fail "analyse"
echo "$out" | tail -1
[ -s "$WORK/analysis/summary.json" ] || fail "analyse wrote no summary.json"
say "analyse: $(( $(date +%s) - t0 )) s"
say "every command gave what it should"
