"""Shared fixtures: a seeded random generator and the derived models."""

from __future__ import annotations

import numpy as np
import pytest

from twr_symbolic import linearization, mechanics, parameters


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def exact() -> mechanics.EquationsOfMotion:
    return mechanics.derive("exact")


@pytest.fixture(scope="session")
def paper_form() -> mechanics.EquationsOfMotion:
    return mechanics.derive("paper")


@pytest.fixture(scope="session")
def linear(exact) -> linearization.LinearModel:
    return linearization.linearize(exact)


@pytest.fixture(scope="session")
def paper_params() -> parameters.Parameters:
    return parameters.load("paper")
