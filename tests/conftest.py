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
