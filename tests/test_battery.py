"""The fault battery (``tests/battery.py``), property-based: every case ends accepted and
valid, or refused with one message; none is a traceback, a hang or silently wrong."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
from battery import (
    Tally,
    check_artefact,
    check_cache,
    check_parameter_file,
    check_robustness,
    check_simulate,
    check_target,
    random_parameter_file,
    random_robustness_options,
    random_simulate_options,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

# Hypothesis drives the battery's generators through a Random it controls (and shrinks).
RANDOMS = st.randoms(use_true_random=False)


def battery(examples: int) -> settings:
    return settings(
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow],
        database=None,
    )


def _clean(tally: Tally) -> None:
    assert tally.bad() == 0, tally.failures


@pytest.mark.slow
@battery(40)
@given(RANDOMS)
def test_parameter_files(rng):
    tally = Tally()
    with tempfile.TemporaryDirectory() as folder:
        check_parameter_file(random_parameter_file(rng), tally, Path(folder))
    _clean(tally)


@pytest.mark.slow
@battery(25)
@given(RANDOMS)
def test_simulate_options_on_both_engines(rng):
    tally = Tally()
    check_simulate(random_simulate_options(rng), tally)
    _clean(tally)


@battery(25)
@given(RANDOMS)
def test_robustness_options(rng):
    tally = Tally()
    check_robustness(random_robustness_options(rng), tally)
    _clean(tally)


@battery(25)
@given(RANDOMS)
def test_regeneration_targets(rng):
    tally = Tally()
    check_target(rng, tally)
    _clean(tally)


@battery(30)
@given(RANDOMS)
def test_tampered_artefacts(rng):
    tally = Tally()
    with tempfile.TemporaryDirectory() as folder:
        check_artefact(rng, tally, Path(folder) / "generated")
    _clean(tally)


@pytest.mark.slow
@battery(6)
@given(RANDOMS)
def test_planted_cache_entries(rng):
    tally = Tally()
    with tempfile.TemporaryDirectory() as folder:
        check_cache(rng, tally, Path(folder))
    _clean(tally)
