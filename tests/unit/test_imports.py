"""Every module of the analysis package imports.

A renamed helper that another module still imports by its old name breaks only the module that
imports it; when that module is used by a regression test alone (the SLURM driver), the unit tier
would not notice. This walks the package and imports each module, so the fast tier does.
"""
import importlib
import pkgutil

import pytest

import analysis

MODULES = sorted(m.name for m in pkgutil.walk_packages(analysis.__path__, prefix="analysis."))


def test_the_package_has_its_modules():
    # the walk must see the subpackages, else the test below would pass on nothing
    assert "analysis.drivers.slurm" in MODULES
    assert "analysis.drivers.study" in MODULES
    assert len(MODULES) >= 20


@pytest.mark.parametrize("name", MODULES)
def test_module_imports(name):
    importlib.import_module(name)
