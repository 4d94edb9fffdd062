"""Shared pytest configuration: ``--runslow`` enables tests marked ``slow``."""

import pytest

import ompl_belief  # noqa: F401  (imports OMPL through the shim before any test module does)


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run slow tests")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip_slow = pytest.mark.skip(reason="slow: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip_slow)
