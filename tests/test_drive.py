"""Driving commands: a speed and a yaw rate into references the robot follows."""

from __future__ import annotations

import numpy as np
import pytest

from twr_symbolic import generated, layout, runtime
from twr_symbolic.errors import SettingsError
from twr_symbolic.runtime import cloop

H = layout.DEFAULT_SAMPLE_PERIOD


def _commands(n: int, speed: float, yaw_rate: float) -> np.ndarray:
    """A speed ramp to ``speed`` over the first 2 s, then held; a constant yaw rate."""
    t = np.arange(n) * H
    return np.column_stack([speed * np.clip(t / 2.0, 0, 1), np.full(n, yaw_rate)])


@pytest.mark.parametrize("controller", runtime.CONTROLLERS)
def test_the_robot_reaches_the_commanded_speed_and_yaw_rate(controller):
    """On the exact plant: after 12 s the wheels roll at speed / R and the heading turns
    at the yaw rate, each within 2 % (means over the last second)."""
    n, speed, yaw_rate = 12_000, 0.3, 0.5
    yd, phid = runtime.drive.references(_commands(n, speed, yaw_rate))
    robot = generated.robot()
    settings = runtime.LoopSettings(plant="exact", controller=controller)
    run = cloop.run(np.zeros(6), yd, phid, settings, robot, runtime.controller_gains(controller))
    assert run.status == "ok"
    last = slice(-1000, None)
    theta_dot = run.x[: len(run.v)][last, layout.STATE.index("theta_dot")].mean()
    phi_dot = run.x[: len(run.v)][last, layout.STATE.index("phi_dot")].mean()
    assert theta_dot * robot.R == pytest.approx(speed, rel=0.02)
    assert phi_dot == pytest.approx(yaw_rate, rel=0.02)


def test_the_references_respect_the_limits_and_are_each_others_derivatives():
    n = 6000
    commands = np.zeros((n, 2))
    commands[100:, 0], commands[100:, 1] = 1.0, 2.0  # steps: the limits shape them
    drive = runtime.drive.settings(acceleration=0.4, yaw_acceleration=1.5)
    yd, phid = runtime.drive.references(commands, drive)
    k = drive[layout.DRIVE_SETTINGS.index("flat_per_metre")]
    assert np.abs(yd[:, 2]).max() <= 0.4 * k * (1 + 1e-9)  # the acceleration bound
    assert np.abs(phid[:, 2]).max() <= 1.5 * (1 + 1e-9)
    for reference in (yd, phid):  # each column the integral of the one after it
        for j in range(reference.shape[1] - 1):
            rate = reference[:, j + 1]
            integral = np.concatenate([[0.0], np.cumsum((rate[1:] + rate[:-1]) / 2 * H)])
            scale = np.abs(reference[:, j]).max()
            # within 0.1 % of its range: the trapezoid rule errs where the limits begin or end
            np.testing.assert_allclose(reference[:, j], integral, atol=1e-3 * scale)
    assert yd[-1, 1] == pytest.approx(k * 1.0, rel=1e-6) and phid[-1, 1] == pytest.approx(2.0)


def test_the_c_and_casadi_references_agree():
    commands = _commands(3000, 0.4, -0.7)
    casadi, c = (runtime.drive.references(commands, backend=b) for b in generated.BACKENDS)
    for ours, theirs in zip(c, casadi):
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)


def test_bad_commands_and_limits_are_refused():
    with pytest.raises(SettingsError, match=r"commands must be \(n, 2\)"):
        runtime.drive.references(np.zeros((5, 3)))
    with pytest.raises(SettingsError, match="must be finite"):
        runtime.drive.references(np.full((5, 2), np.nan))
    with pytest.raises(SettingsError, match="unknown driving limit 'jerk'"):
        runtime.drive.settings(jerk=1.0)
    with pytest.raises(SettingsError, match="acceleration must be finite and > 0"):
        runtime.drive.settings(acceleration=-1.0)
