"""Fixtures of the regression tier: one work folder and the baseline discharge per session; the
tier's time factor (``budget.py``), measured once by the controller and handed to each xdist worker."""
import os

import pytest

import budget

from scenes import discharge

from analysis.runs.io import load_run


@pytest.fixture(scope="session")
def workdir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("silo"))


@pytest.fixture(scope="session")
def precision_root(tmp_path_factory):
    """One folder for the precision runs of a session: the longer target reuses the tier's seeds."""
    return str(tmp_path_factory.mktemp("precision"))


def pytest_collection_modifyitems(config, items):
    """Keep each test file on one xdist worker (its module fixtures run once, and the longer
    precision target finds the tier's runs); the files of the baseline discharge share one so
    that it runs once and its packing serves them all (``--dist loadgroup``)."""
    for item in items:
        name = os.path.splitext(os.path.basename(str(item.fspath)))[0]
        group = "baseline" if name in ("test_discharge", "test_physics", "test_mpi") else name   # share the session fixture
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope="session")
def baseline(workdir):
    return load_run(discharge(os.path.join(workdir, "runs"), "baseline", fill_seed=1), snapshots=True)


def pytest_configure(config):
    given = getattr(config, "workerinput", {}).get("silo_time_factor")
    if given is not None:                      # an xdist worker: the controller measured it
        budget.set_factor(given)
    else:
        budget.set_factor(budget.measure_factor())


def pytest_configure_node(node):
    node.workerinput["silo_time_factor"] = budget.factor()


def pytest_report_header(config):
    return (f"YADE tier: time factor {budget.factor():.2f} (timeouts = fast-day need x factor x {budget.SAFETY:g}; "
            f"SILO_TIME_FACTOR overrides), {budget.SLOTS} YADE slots")
