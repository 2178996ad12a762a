"""The CasADi engine: the closed loop over the generated functions, one CasADi call a run.

Each sample is :mod:`twr_symbolic.runtime.sample`'s: read (the true state measured, or
the generated sensors on the simulated plant with their errors), delay, estimate, act
(the laws, mixed and clipped to ±v_max), hold while RK4 integrates the generated
plant over the sample, and a fall (|ψ| > π/2 of the true state) ends the run (status
``"fell"``, its time in ``fell_at``). One sample is a CasADi graph over the generated
functions and ``mapaccum`` chains the samples, so a run is one call; the graph depends
on what shapes it, never on the noise, which is an input.

An estimator starts from its generated initialisation on the mean of
``layout.INITIAL_SAMPLES`` readings with the robot held still at x0 (rates zero), and
runs on the design robot's parameters (the manifest's) with the constants recorded for
it, or on those given: a mismatch of the plant reaches the readings, not the estimator.

Only generated functions are evaluated (:mod:`twr_symbolic.runtime.artefacts`), with
either backend. :func:`twr_symbolic.runtime.cloop.run` runs the same loop in the
plain-C runtime (``runtime/c/twr_loop.c``); both use the ``_lumped`` plants and laws,
take their orders, widths and defaults from :mod:`twr_symbolic.layout`, read the
parameters by name in the artefacts' order, and give the same trajectories. The
settings and the result are :mod:`~twr_symbolic.runtime.settings`' (re-exported here).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from .. import layout
from ..errors import SettingsError
from ..layout import (
    CONTROLLERS,
    DEFAULT_SAMPLE_PERIOD,
    DEFAULT_SUBSTEPS,
    DEFAULT_V_MAX,
    ESTIMATORS,
    MAX_DELAY,
    MAX_SAMPLES,
    PLANTS,
)
from . import artefacts, sample
from .inputs import controller_gains, estimated_inputs, estimation, run_inputs, sensor_mount
from .sample import rk4
from .settings import (
    Driver,
    Estimation,
    LoopSettings,
    Sensors,
    SensorSettings,
    Trajectory,
    generated_plant,
)

__all__ = [
    "CONTROLLERS",
    "DEFAULT_SAMPLE_PERIOD",
    "DEFAULT_SUBSTEPS",
    "DEFAULT_V_MAX",
    "ESTIMATORS",
    "MAX_DELAY",
    "MAX_SAMPLES",
    "PLANTS",
    "Driver",
    "Estimation",
    "LoopSettings",
    "SensorSettings",
    "Sensors",
    "Trajectory",
    "controller_gains",
    "estimated_inputs",
    "estimation",
    "readings",
    "rk4",
    "run",
    "run_inputs",
    "sensor_mount",
]

_N_STATE, _N_LOOP = len(layout.STATE), len(layout.LOOP_STATE)
_N_PITCH, _N_YAW = len(layout.PITCH_STATE), len(layout.YAW_STATE)
_N_YD, _N_PHID = len(layout.PITCH_REFERENCE), len(layout.YAW_REFERENCE)
_N_U, _N_Y, _N_NOISE = len(layout.INPUTS), len(layout.MEASUREMENTS), len(layout.NOISE)


@functools.cache
def _true_state_graph(
    plant, controller, h, substeps, v_max, encoder_counts, delay, n, backend, directory, driver
) -> tuple[ca.Function, ca.Function]:
    """(measure, the n-sample loop): a sample maps s = [x, X, Y, the line of the last
    ``delay`` measurements] to the next s and the voltages v."""
    control = sample.true_state_sample(controller, v_max, encoder_counts, delay, backend,
                                       directory)  # fmt: skip
    step = sample.step(plant, h, substeps, backend, directory, driver, v_max)
    s = ca.MX.sym("s", _N_LOOP + _N_STATE * delay)
    yd, phid, noise = ca.MX.sym("yd", _N_YD), ca.MX.sym("phid", _N_PHID), ca.MX.sym("noise")
    p = ca.MX.sym("p", len(artefacts.parameter_order(directory)))
    g_pitch, g_yaw = ca.MX.sym("g_pitch", _N_PITCH), ca.MX.sym("g_yaw", _N_YAW)
    v, line = control(s[:_N_STATE], noise, s[_N_LOOP:], yd, phid, p, g_pitch, g_yaw)
    following = ca.vertcat(step(s[:_N_LOOP], v, p), line)
    one = ca.Function("twr_sample", [s, yd, phid, noise, p, g_pitch, g_yaw], [following, v])
    return sample.measurement(encoder_counts, directory), one.mapaccum(n)


@functools.cache
def _estimated_graph(
    plant, controller, estimator, h, substeps, v_max, encoder_counts, delay, n, backend, directory,
    driver,
) -> tuple[ca.Function, ca.Function]:  # fmt: skip
    """(initial, the n-sample loop) of a loop with ``estimator``.

    A sample maps s = [x, X, Y, v of the sample before, the true gyro bias, the
    estimator's z, the line of the last ``delay`` readings each with the voltage held
    while it was taken] to the next s, the voltages and the record [x̂, b̂, b];
    ``initial`` gives the estimator's z_0 and the first reading.
    """
    control = sample.estimated_sample(controller, estimator, v_max, delay, backend, directory)
    step = sample.step(plant, h, substeps, backend, directory, driver, v_max)
    read = sample.reading(encoder_counts, backend, directory)
    f = sample.plant(plant, backend, directory, driver, v_max)  # the robot moves as driven
    start = sample.estimator_start(estimator, encoder_counts, backend, directory)
    n_z, n_e = control.nnz_in(0), control.nnz_in(7)
    n_p = len(artefacts.parameter_order(directory))
    width = _N_Y + _N_U
    s = ca.MX.sym("s", _N_LOOP + _N_U + 1 + n_z + width * delay)
    yd, phid = ca.MX.sym("yd", _N_YD), ca.MX.sym("phid", _N_PHID)
    noise, p, p_est = ca.MX.sym("noise", _N_NOISE), ca.MX.sym("p", n_p), ca.MX.sym("p_est", n_p)
    g_pitch, g_yaw = ca.MX.sym("g_pitch", _N_PITCH), ca.MX.sym("g_yaw", _N_YAW)
    e, mount = ca.MX.sym("e", n_e), ca.MX.sym("mount", len(layout.MOUNT))
    bias0, acc_bias = ca.MX.sym("gyro_bias"), ca.MX.sym("acc_bias", 2)
    at = _N_LOOP
    v_before, bias = s[at : at + _N_U], s[at + _N_U]
    z, line = s[at + _N_U + 1 : at + _N_U + 1 + n_z], s[at + _N_U + 1 + n_z :]
    x = s[:_N_STATE]
    y = read(x, f(x, v_before, p), p, mount, *sample.imu_errors(bias, acc_bias, noise))
    z_next, line_next, v, x_hat = control(z, line, y, v_before, yd, phid, p_est, e, g_pitch, g_yaw)
    now = step(s[:_N_LOOP], v, p)
    following = ca.vertcat(now, v, sample.walked_bias(bias, noise), z_next, line_next)
    record = ca.vertcat(x_hat, bias)
    inputs = [s, yd, phid, noise, p, g_pitch, g_yaw, p_est, e, mount, acc_bias]
    one = ca.Function("twr_sample", inputs, [following, v, record])

    x0 = ca.MX.sym("x0", _N_STATE)
    noise0, noise1 = ca.MX.sym("n0", _N_NOISE), ca.MX.sym("n1", _N_NOISE)
    z0 = start(x0, noise0, p, p_est, e, mount, bias0, acc_bias)
    released = f(x0, ca.DM.zeros(_N_U), p)
    first = read(x0, released, p, mount, *sample.imu_errors(bias0, acc_bias, noise1))
    initial = ca.Function(
        "twr_initial", [x0, noise0, noise1, p, p_est, e, mount, bias0, acc_bias], [z0, first]
    )
    return initial, one.mapaccum(n)


def run(
    x0,
    yd: np.ndarray,
    phid: np.ndarray,
    settings: LoopSettings,
    p: np.ndarray,
    gains: tuple[np.ndarray, np.ndarray],
    *,
    backend: str = "casadi",
    directory=None,
    estimation: Estimation | None = None,
) -> Trajectory:
    """Simulate n = len(yd) samples from x0 (6) with the references sampled at t_k.

    Parameters
    ----------
    x0
        Initial true state [θ, ψ, θ̇, ψ̇, φ, φ̇].
    yd, phid
        (n, 5) flat-output and (n, 3) yaw references at the samples.
    settings
        Plant, controller, timing, saturation and sensors.
    p
        The plant's parameters, by name (a mapping or ``Parameters``) or in the
        artefacts' parameter order; they may differ from the ones the controllers
        were designed for.
    gains
        (pitch, yaw): K[4], K[2] for LQR or c[4], c[2] for backstepping.
    backend
        ``"casadi"`` or ``"c"`` for the generated functions.
    estimation
        The parameters and constants of ``settings.estimator`` (default
        :func:`estimation`'s: the design robot's, as recorded).
    """
    generated_plant(settings)
    x0, yd, phid, p, (g_pitch, g_yaw) = run_inputs(x0, yd, phid, p, gains, directory)
    n = len(yd)
    settings.check_delay(n)
    if settings.estimator != "none":
        return _run_estimated(
            x0, yd, phid, settings, p, (g_pitch, g_yaw), backend, directory, estimation
        )
    sensors = settings.sensors
    noise = sensors.noise(n)
    measure, loop = _true_state_graph(
        settings.plant, settings.controller, float(settings.sample_period), settings.substeps,
        float(settings.v_max), sensors.encoder_counts, sensors.delay, n, backend, directory,
        settings.driver,
    )  # fmt: skip
    s0 = np.concatenate([x0, np.zeros(_N_LOOP - _N_STATE)])  # the axle starts at X = Y = 0
    # Before the first `delay` samples the controller sees the first measurement.
    y0 = np.array(measure(x0, noise[0], p)).ravel()
    s0 = np.concatenate([s0, np.tile(y0, sensors.delay)])
    s, v = loop(s0, yd.T, phid.T, noise[None, :], p, g_pitch, g_yaw)
    states = np.vstack([s0[:_N_LOOP], np.array(s).T[:, :_N_LOOP]])
    return _trajectory(states, np.array(v).T, yd, phid, settings)


def _trajectory(states, voltages, yd, phid, settings, estimates=None) -> Trajectory:
    """The run cut at its first fall, which may be x0 itself."""
    falls = np.flatnonzero(sample.fallen(states))
    done = int(falls[0]) if len(falls) else len(yd)
    return Trajectory.from_loop(
        states, voltages, yd, phid, done, len(falls) > 0, settings.sample_period, estimates
    )


def readings(trajectory: Trajectory, settings: LoopSettings, p, directory=None) -> np.ndarray:
    """(n, 5) the readings y_k an estimated run's estimator was given, rebuilt.

    As the loops read them: the generated sensors at x_k with the accelerations under
    v_(k−1), the run's true gyro bias and noise rows, the accelerometer's offset, the
    encoders quantized (in radians); before any delay. ``p`` is the simulated robot's.
    A run that kept its readings (a physics engine's) gives those.
    """
    if trajectory.estimate is None:
        raise SettingsError("a run without an estimator simulates no IMU: it has no readings")
    if trajectory.readings is not None:
        return trajectory.readings
    n, h, sensors = len(trajectory.v), settings.sample_period, settings.sensors
    noise = sensors.noise_rows(n, h, settings.estimator)
    read = sample.reading(sensors.estimated_counts(), "casadi", directory).map(n)
    plant = sample.plant(
        settings.plant, "casadi", directory, settings.driver, float(settings.v_max)
    ).map(n)
    x = trajectory.x[:n].T
    v_before = np.column_stack([np.zeros(_N_U), trajectory.v[: n - 1].T])
    p = np.asarray(p, dtype=float)
    xdot = plant(x, v_before, p)
    gyro, acc = sample.imu_errors(trajectory.estimate[:n, -1], sensors.imu.accel_bias,
                                  noise[1:].T)  # fmt: skip
    y = read(x, xdot, p, sensor_mount(sensors, directory), gyro[None, :], acc)
    return np.array(y).T


def _run_estimated(x0, yd, phid, settings, p, gains, backend, directory, given):
    n, sensors = len(yd), settings.sensors
    chosen, noise, mount, bias = estimated_inputs(settings, p, n, directory, given)
    initial, loop = _estimated_graph(
        settings.plant, settings.controller, settings.estimator, float(settings.sample_period),
        settings.substeps, float(settings.v_max), sensors.estimated_counts(), sensors.delay, n,
        backend, directory, settings.driver,
    )  # fmt: skip
    p_est, e = chosen.p, chosen.constants
    gyro_bias, acc_bias = bias[0], bias[1:]
    z0, first = initial(x0, noise[0], noise[1], p, p_est, e, mount, gyro_bias, acc_bias)
    line = np.concatenate([np.array(first).ravel(), np.zeros(_N_U)])  # the first pair
    s0 = np.concatenate(
        [
            x0, np.zeros(_N_LOOP - _N_STATE), np.zeros(_N_U), [gyro_bias],
            np.array(z0).ravel(), np.tile(line, sensors.delay),
        ]
    )  # fmt: skip
    s, v, record = loop(s0, yd.T, phid.T, noise[1:].T, p, *gains, p_est, e, mount, acc_bias)
    states = np.vstack([s0[:_N_LOOP], np.array(s).T[:, :_N_LOOP]])
    return _trajectory(states, np.array(v).T, yd, phid, settings, np.array(record).T)
