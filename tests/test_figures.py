"""Every scenario's figure renders, with a unit on every axis, both motors and no
duplicate panel; figures of other options get other names."""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers import MUJOCO_INSTALL, require

from twr_symbolic import cli
from twr_symbolic.studies import figures, scenarios

UNIT = re.compile(r"\[[^\]]+\]$")  # "… [rad]", "… [m]", "t [s]"
PAPER = [*scenarios.SCENARIOS, *scenarios.IDENTIFICATION_SCENARIOS]


def _run(scenario: str):
    plant = "mujoco" if scenario in scenarios.CONTACT_SCENARIOS else "exact"
    return scenarios.simulate(scenario, "lqr", plant, estimator="kalman", duration=0.4,
                              engine="c" if plant == "exact" else "python")  # fmt: skip


def _check(fig, scenario: str) -> None:
    axes = fig.get_axes()
    labels = [ax.get_ylabel() for ax in axes]
    assert all(UNIT.search(label) for label in labels), labels
    assert len(set(labels)) == len(labels), labels  # no panel shows a signal twice
    assert any(UNIT.search(ax.get_xlabel()) for ax in axes)
    (volts,) = [ax for ax in axes if ax.get_ylabel() == "voltage [V]"]
    motors = [line.get_label() for line in volts.get_lines()]
    assert any(m.endswith("v_l") for m in motors) and any(m.endswith("v_r") for m in motors)
    if scenarios.follows(scenario) in ("sine", "forward", "excitation"):
        assert any(label.startswith("flat output y = 0.482 θ + ψ") for label in labels), labels


@pytest.mark.parametrize("scenario", PAPER)
def test_every_scenario_s_figure_has_its_units_both_motors_and_no_duplicate(scenario, tmp_path):
    result = _run(scenario)
    fig = figures.run_figure(result, scenarios.flat_coefficients())
    _check(fig, scenario)
    path = tmp_path / figures.file_name(result)
    fig.savefig(path)
    assert path.stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(scenarios.CONTACT_SCENARIOS))
def test_every_contact_scenario_s_figure_renders_too(scenario, tmp_path):
    require("mujoco", MUJOCO_INSTALL)
    result = _run(scenario)
    _check(figures.run_figure(result, scenarios.flat_coefficients()), scenario)


def test_the_flat_output_is_labelled_with_its_definition():
    assert figures.flat_output_label([0.4821, 1.0, 0.0, 0.0]) == "flat output y = 0.482 θ + ψ [rad]"
    assert figures.flat_output_label([1.0, -0.25, 0.0, 0.01]) == (
        "flat output y = θ − 0.25 ψ + 0.01 ψ̇ [rad]"
    )
    assert figures.flat_output_label([-1.0, 2.0, 0.0, 0.0]) == "flat output y = −θ + 2 ψ [rad]"
    assert figures.flat_output_label(None) == "flat output y = c·x [rad]"


def test_simulate_plots_other_options_beside_not_over(tmp_path, capsys):
    for options in ([], ["--estimator", "kalman"], ["--psi0", "0.05"], ["--seed", "1"]):
        argv = ["simulate", "--duration", "0.2", "--engine", "c", "--plot", str(tmp_path)]
        assert cli.main([*argv, *options]) == 0
    capsys.readouterr()
    names = sorted(path.name for path in tmp_path.glob("*.png"))
    assert len(names) == 4, names
    assert [n.rsplit("_", 1)[0] for n in names].count("balance_backstepping_exact_none") == 3
    assert np.all([re.fullmatch(r"balance_backstepping_exact_\w+_[0-9a-f]{8}\.png", n)
                   for n in names])  # fmt: skip
