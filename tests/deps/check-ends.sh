#!/usr/bin/env bash
# The unit tier at both ends of pyproject.toml's dependency ranges (numpy, scipy, pandas, matplotlib):
#   newest  a venv with the newest versions the ranges allow (what a fresh install gets)
#   oldest  a venv with each lower bound pinned with == (the oldest versions the project supports)
# The other packages (the test extra's pytest and pytest-xdist, and what the four pull in) are the newest
# allowed in both.  Only wheels are taken for the four: a version without one for this Python fails the
# install instead of building for half an hour.
#
#   bash tests/deps/check-ends.sh [newest|oldest|both]      (default both)
#
# DEPS_CACHE: where the venvs live (default ~/.cache/silo-dem/deps); a venv is reused while pyproject.toml's
# requirements are those it was made for.  PYTHON: the interpreter of the venvs (default python3).
# PYTEST_ARGS: more arguments of pytest (e.g. "-n 2").  The project itself is not installed into the
# venvs (nothing is written in the work tree): the tests import it from the repository (PYTHONPATH).
# Exit status 0 when the unit tier passes at every end asked for.
set -euo pipefail
REPO="$(cd "$(dirname "$0")/../.." && pwd)"
CACHE="${DEPS_CACHE:-$HOME/.cache/silo-dem/deps}"
PYTHON="${PYTHON:-python3}"
ENDS="${1:-both}"
case "$ENDS" in both) ENDS="newest oldest" ;; newest|oldest) ;; *) echo "usage: $0 [newest|oldest|both]" >&2; exit 2 ;; esac
LIBS="numpy,scipy,pandas,matplotlib"

# requirements <end>: one requirement a line, from pyproject.toml (dependencies and the test extra);
# for 'oldest' the four libraries' lower bounds become == pins
requirements() {
    "$PYTHON" - "$REPO/pyproject.toml" "$1" <<'EOF'
import re, sys
text = open(sys.argv[1]).read()
def array(name):
    m = re.search(r"^" + name + r"\s*=\s*\[(.*?)\]", text, re.S | re.M)
    if not m:
        raise SystemExit(f"pyproject.toml: no {name} = [...]")
    return re.findall(r'"([^"]+)"', m.group(1))
reqs = array("dependencies") + array("test")
out = []
for r in reqs:
    m = re.match(r"(numpy|scipy|pandas|matplotlib)\s*>=\s*([0-9][0-9.]*)", r)
    if sys.argv[2] == "oldest" and m:
        r = f"{m.group(1)}=={m.group(2)}"
    out.append(r)
if sys.argv[2] == "oldest" and sum(bool(re.match(r"(numpy|scipy|pandas|matplotlib)==", r)) for r in out) != 4:
    raise SystemExit("pyproject.toml: each of numpy, scipy, pandas, matplotlib needs a lower bound (>=)")
print("\n".join(out))
EOF
}

rc=0
for end in $ENDS; do
    venv="$CACHE/$end"
    reqs="$(requirements "$end")"
    stamp="$("$PYTHON" -c 'import sys, hashlib; print(hashlib.sha256(sys.stdin.read().encode()).hexdigest()[:16])' <<<"$reqs $("$PYTHON" -V)")"
    if [ -f "$venv/.stamp" ] && [ "$(cat "$venv/.stamp")" = "$stamp" ]; then
        echo "[deps] $end: venv $venv is current"
    else
        echo "[deps] $end: making $venv"
        rm -rf "$venv"
        mkdir -p "$CACHE"
        t0=$(date +%s)
        "$PYTHON" -m venv "$venv"
        mapfile -t req <<<"$reqs"
        "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --only-binary "$LIBS" "${req[@]}"
        echo "$stamp" > "$venv/.stamp"
        echo "[deps] $end: venv made in $(( $(date +%s) - t0 )) s"
    fi
    "$venv/bin/python" -c 'import numpy, scipy, pandas, matplotlib, sys
print("[deps] " + sys.argv[1] + ": Python %s, numpy %s, scipy %s, pandas %s, matplotlib %s" % (
    sys.version.split()[0], numpy.__version__, scipy.__version__, pandas.__version__, matplotlib.__version__))' "$end"
    t0=$(date +%s)
    # shellcheck disable=SC2086
    if (cd "$REPO" && PYTHONPATH="$REPO${PYTHONPATH:+:$PYTHONPATH}" MPLBACKEND=Agg \
            "$venv/bin/python" -m pytest tests/unit -q -p no:cacheprovider ${PYTEST_ARGS:-}); then
        echo "[deps] $end: unit tier passed in $(( $(date +%s) - t0 )) s"
    else
        echo "[deps] $end: unit tier FAILED (after $(( $(date +%s) - t0 )) s)" >&2
        rc=1
    fi
done
exit $rc
