"""Fixtures of the regression tier: one work folder and the baseline discharge per session."""
import os

import pytest

from scenes import discharge

from analysis.io import load_run


@pytest.fixture(scope="session")
def workdir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("silo"))


@pytest.fixture(scope="session")
def baseline(workdir):
    return load_run(discharge(os.path.join(workdir, "runs"), "baseline", fill_seed=1), snapshots=True)
