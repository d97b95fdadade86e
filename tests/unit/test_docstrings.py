"""The examples in the public API's docstrings run and give what they say (from the repository root)."""
import doctest
import os

import pytest

import analysis.measures.fits as fits
import analysis.model.predict as predict
import analysis.model.units as units
import analysis.runs.io as io
import yade_scripts.contract.units as contract_units

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DOCUMENTED = [(predict, "predict"), (predict, "PredictInputs"), (predict, "inputs_from_words"),
              (contract_units, "parse_quantity"), (contract_units, "scene_value"), (units, None),
              (io, "load_run"), (fits, "run_plateau"), (fits, "steady_flow"), (fits, "orifice_density"),
              (fits, "fit_k"), (fits, "fit_C_k")]


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("module,name", DOCUMENTED, ids=[f"{m.__name__}.{n or ''}" for m, n in DOCUMENTED])
def test_the_docstring_example_runs(module, name, monkeypatch):
    monkeypatch.chdir(REPO)
    obj = getattr(module, name) if name else module
    tests = doctest.DocTestFinder(recurse=False).find(obj, globs=vars(module).copy())
    assert tests and tests[0].examples, f"{name}: no example in its docstring"
    runner = doctest.DocTestRunner()
    for t in tests:
        runner.run(t)
    assert runner.summarize(verbose=False).failed == 0
