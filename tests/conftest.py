import os
import shutil
import sys

import pytest

# the repository root, so that ``analysis`` and ``yade_scripts.contract`` import as packages
# (also without the editable install); tests import them by their package paths
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if REPO not in sys.path:
    sys.path.insert(0, REPO)


def pytest_collection_modifyitems(config, items):
    """The YADE tier needs YADE: where it is required (make test, CI) a missing YADE is an error."""
    if shutil.which("yade"):
        return
    required = os.environ.get("SILO_REQUIRE_YADE") == "1" or os.environ.get("CI") == "true"
    yade_items = [it for it in items if "yade" in it.keywords]
    if not yade_items:
        return
    if required:
        raise pytest.UsageError("YADE is required for the regression tier (SILO_REQUIRE_YADE/CI set) but "
                                "`yade` is not on PATH: run `make test`, which installs Debian's yade package")
    skip = pytest.mark.skip(reason="yade not installed (run `make test` to install it)")
    for it in yade_items:
        it.add_marker(skip)


@pytest.fixture(autouse=True)
def _close_figures():
    """Every figure a test made is closed after it: pyplot keeps them open, and past 20 in one process its
    RuntimeWarning (an error for warnings raised from ``analysis``) fails whichever test opens the next one."""
    yield
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")
