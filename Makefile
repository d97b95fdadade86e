# silo-dem: make run-yade | make analyse | make test | make bench | make clean
# On a fresh Debian 12 machine (as root) run-yade and test install what they need.
SHELL := /bin/bash
.ONESHELL:
.SHELLFLAGS := -eu -o pipefail -c

PYTHON ?= python3
VENV ?= .venv
VPY := $(VENV)/bin/python
THREADS ?= 1
RESULTS ?= results
YADE_ARGS ?=
STAMP_YADE := $(VENV)/.yade-ok
STAMP_PY := $(VENV)/.installed
# YADE's Python imports the package as yade_scripts.* from the repository root
export PYTHONPATH := $(CURDIR)$(if $(PYTHONPATH),:$(PYTHONPATH))

.PHONY: test-mutations all run-yade analyse analyze restore-packings export-packing costs test test-unit test-deps-ends test-installed test-regression test-long test-cluster cluster-deps regression-power bench bench-mpi bench-speed bench-accuracy bench-steady stress golden test-packings studies reference clean deps yade python-env help

help:
	@echo "make run-yade   default discharge (installs YADE and the Python env if missing)"
	@echo "make analyse    figures and fitted numbers from the runs in $(RESULTS)/"
	@echo "make test       unit tests and regression tests on short discharges"
	@echo "make bench      speed (bench-speed), time step against error on steady flow (bench-steady), stress test (stress) -> $(RESULTS)/benchmarks/"
	@echo "make study-NAME run a study of analysis/studies/__init__.py (STUDY_SIZE=mini|pilot|full|fast); make studies lists them"
	@echo "make reference  rewrite the generated tables of the docs (parameters, run-folder columns, the paper's numbers)"
	@echo "make clean      remove caches and the virtual environment"

deps: yade python-env

# --- YADE from Debian's package (idempotent: skipped when yade is on PATH) ---
yade: $(STAMP_YADE)
$(STAMP_YADE):
	if ! command -v yade >/dev/null 2>&1; then
	  if [ "$$(id -u)" != 0 ]; then echo "yade is missing; run as root or: sudo apt-get install yade" >&2; exit 1; fi
	  export DEBIAN_FRONTEND=noninteractive
	  apt-get update
	  apt-get install -y --no-install-recommends yade
	fi
	yade --version >/dev/null
	mkdir -p $(VENV) && touch $@

# --- the Python environment of analysis/ and the tests (a virtual environment) ---
python-env: $(STAMP_PY)
$(STAMP_PY): pyproject.toml
	if ! $(PYTHON) -c "import venv, ensurepip" >/dev/null 2>&1; then
	  if [ "$$(id -u)" != 0 ]; then echo "$(PYTHON) lacks venv/ensurepip; install python3-venv" >&2; exit 1; fi
	  export DEBIAN_FRONTEND=noninteractive
	  apt-get update && apt-get install -y --no-install-recommends python3-venv python3-pip
	fi
	[ -x $(VPY) ] || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $@

# --- the default discharge ---
run-yade: deps
	mkdir -p $(RESULTS)/runs
	$(VENV)/bin/silo-analysis packing-for results_dir=$(RESULTS)/runs $(YADE_ARGS)
	yade -n -j $(THREADS) -x yade_scripts/silo_run.py results_dir=$(RESULTS)/runs $(YADE_ARGS) | tee $(RESULTS)/run-yade.log
	$(VENV)/bin/silo-analysis quick $(RESULTS)/runs --latest

# --- analysis of what is in results/ (never runs a simulation) ---
analyse analyze: python-env
	$(VENV)/bin/silo-analysis analyse $(RESULTS)/runs --out $(RESULTS)/analysis
	$(VENV)/bin/silo-analysis error-model --out $(RESULTS)/benchmarks/errors

# --- tests: fast unit tier, then the YADE regression tier (YADE required) ---
# tiers (budgets on this 2-core machine in tests/README.md): unit; regression (short discharges,
# checkpoints, the precision tier); cluster (a local SLURM).  One pytest run on two workers; each
# test file stays on one worker.  The longer precision target is `make test-long`, not part of `make test`.
# The YADE tier has one xdist worker more than YADE slots (tests/README.md): a test waits for a slot, not
# for a worker, so a slot given back is taken at once instead of idling while a worker's group is elsewhere.
JOBS ?= 2
YADE_WORKERS ?= $(shell echo $$(( $${SILO_YADE_SLOTS:-$$(nproc)} + 1 )))
test: deps cluster-deps
	$(VPY) -m pytest -n $(JOBS) tests/unit
	SILO_REQUIRE_YADE=1 $(VPY) -m pytest -n $(YADE_WORKERS) --dist loadgroup -m "yade and not long" --durations=12 tests/regression

test-unit: python-env
	$(VPY) -m pytest -n $(JOBS) tests/unit

# the unit tier at both ends of the dependency ranges (newest allowed, and each lower bound pinned)
test-deps-ends: python-env
	bash tests/deps/check-ends.sh both

# pip install . (not editable) into a fresh venv without YADE, then silo-analysis run from another folder
test-installed:
	bash tests/deps/installed.sh

test-regression: deps
	SILO_REQUIRE_YADE=1 $(VPY) -m pytest -n $(YADE_WORKERS) --dist loadgroup -m "yade and not long and not cluster" --durations=12 tests/regression

# do the unit tests catch known bugs? each mutation of tests/mutations/run.py on a throw-away copy (about 15 min)
test-mutations: python-env
	$(VPY) tests/mutations/run.py

test-long: deps
	SILO_REQUIRE_YADE=1 $(VPY) -m pytest -m long --durations=3 tests/regression

test-cluster: deps cluster-deps
	SILO_REQUIRE_YADE=1 $(VPY) -m pytest -m cluster tests/regression

# SLURM (Debian's slurm-wlm) and munge for the cluster tier (idempotent: skipped when sbatch is on PATH)
cluster-deps:
	if ! command -v sbatch >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
	  if [ "$$(id -u)" != 0 ]; then echo "SLURM is missing; run as root or: sudo apt-get install slurm-wlm munge" >&2; exit 1; fi
	  export DEBIAN_FRONTEND=noninteractive
	  apt-get update
	  apt-get install -y --no-install-recommends slurm-wlm munge
	fi

# golden spreads of the precision scene (20 seeds, two at a time, about an hour); resumes
golden: deps
	cd tests/regression && JOBS=$(JOBS) ../../$(VPY) make_golden.py

# the regression tier's committed packings (a frictionless and an elastic fill of the test scene, about 4 min)
test-packings: deps
	cd tests/regression && ../../$(VPY) make_test_packings.py

# what the precision checks catch: known-size changes and a developer's edits (about an hour)
regression-power: deps
	cd tests/regression && ../../$(VPY) power.py

# speed (ratios to the bare silo and YADE's ceiling, levers, threads, fill), the time step against error on
# steady flow (bench-steady: what the accuracy thresholds come from) and the stress test of the run's own
# verdicts (stress); bench-accuracy is the free-discharge bench of results/benchmarks/README.md (on an older fill), kept for its levers
bench: bench-speed bench-steady stress

bench-mpi: deps
	$(VENV)/bin/silo-analysis mpi-bench --results $(RESULTS)/benchmarks/mpi

bench-speed: deps
	$(VENV)/bin/silo-analysis speed --results $(RESULTS)/benchmarks/speed

bench-accuracy: deps
	$(VENV)/bin/silo-analysis bench --results $(RESULTS)/benchmarks

bench-steady: deps
	$(VENV)/bin/silo-analysis steady-bench all --out $(RESULTS)/benchmarks/steady

stress: deps
	$(VENV)/bin/silo-analysis stress all --out $(RESULTS)/benchmarks/stress

# --- studies (analysis/studies/__init__.py: a table per size + what varies, fits, figures) ---
# resumable: complete rows are never rerun.  make study-orifice STUDY_SIZE=mini
STUDY_SIZE ?= pilot
# what the study rows cost and what the rows left will cost (results/studies/{README.md,costs.csv})
costs: python-env
	$(VENV)/bin/silo-analysis costs --results $(RESULTS)/runs --out $(RESULTS)/studies

studies: python-env
	@$(VPY) -c 'from analysis.studies import STUDIES; [print("make study-" + s.name, " sizes", "|".join(s.sizes), " ", s.title) for s in STUDIES]'


study-%: deps
	$(VENV)/bin/silo-analysis study $* --size $(STUDY_SIZE) --jobs $(THREADS) --results $(RESULTS)/runs
	$(VENV)/bin/silo-analysis analyse $(RESULTS)/runs --out $(RESULTS)/analysis

# --- committed packings (results/packings, yade_scripts/tools/packings.py) ---
# restore-packings: rebuild the cache entry of every committed packing the cache lacks (studies do it by themselves);
# export-packing KEY=<packing key>: commit-sized copy of a cached packing
restore-packings: deps
	shopt -s nullglob
	for f in $(RESULTS)/packings/packing-*.npz; do
	  k=$$(basename $$f .npz)
	  [ -e $(RESULTS)/cache/$$k.yade.gz ] || yade -n -j $(THREADS) -x yade_scripts/tools/packings.py restore $$f $(RESULTS)/cache
	done

export-packing: deps
	yade -n -j 1 -x yade_scripts/tools/packings.py export $(RESULTS)/cache/packing-$(KEY).yade.gz $(RESULTS)/packings

# --- the generated reference tables in README.md and yade_scripts/README.md (yade_scripts/contract/reference.py) ---
reference: python-env
	$(VPY) -m yade_scripts.contract.reference --write

clean:
	rm -rf $(VENV) $(RESULTS)/cache .pytest_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
