"""Shared fixtures: the shipped robot catalog and small helpers."""

import numpy as np
import pytest

from evofarm.robots import catalog


@pytest.fixture(scope="session")
def robots():
    return catalog()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def procs():
    """Processes a test started (`farm_helpers.Proc`); all killed at its end."""
    started = []
    yield started
    for p in started:
        p.kill()
