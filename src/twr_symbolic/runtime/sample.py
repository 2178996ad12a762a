"""One sample of the closed loop, written once for every engine.

Sample k at t_k = k h, with the true state x_k and the voltages v_{k−1} held over the
sample before:

1. **read**: without an estimator the controller measures the true state, its wheel
   angles quantized to the encoders' counts and white noise on ψ̇ (:func:`measurement`);
   with one, the sensors read the robot (the generated ``twr_sensors``, the
   accelerometer under v_{k−1}: :func:`reading`; or a physics engine's own sensors) with
   the IMU's errors (:func:`imu_errors`: the gyro's walking bias and noise, the
   accelerometer's offset and noise) and the encoders quantized (:func:`sensor_errors`);
2. **delay**: the measurement joins a line of the last ``delay`` ones, and the one of
   sample max(k − delay, 0) leaves it; a reading leaves with the voltage held while it
   was taken;
3. **estimate**: the generated estimator's step turns that reading and its voltage
   into x̂;
4. **act**: the pitch and yaw laws on x̂ (or on the measured state) give u1, u2, mixed
   into v_l = (u1 − u2)/2, v_r = (u1 + u2)/2, each clipped to ±v_max (:func:`controller`);
5. **hold**: v_k is held while the plant moves on by h (the generated plant in RK4
   substeps, :func:`step`; or a physics engine), through the motor driver's PWM steps,
   deadband and the supply's sag at the sample's start (:func:`driven`), and the gyro's
   bias walks (:func:`walked_bias`);
6. **fall**: |ψ| > π/2 of the true state, or a state that is not finite, ends the run
   (:func:`fallen`).

Steps 2–4 are the controller's side of a sample, one CasADi function for each way of
reading: :func:`true_state_sample` and :func:`estimated_sample`. The CasADi engine
(:mod:`twr_symbolic.runtime.loop`) chains them with the generated plant into one graph
of the whole run; the physics engine (:mod:`twr_symbolic.physics.loop`) calls them once a
sample between MuJoCo's steps. The plain-C loops follow the same order in
``runtime/c/twr_sample.c``. Every function here is built from generated artefacts only,
and cached by what shapes it (never the noise, which is an input).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from .. import layout
from ..hardware import Driver
from . import artefacts

__all__ = [
    "controller",
    "driven",
    "driver_function",
    "estimated_sample",
    "estimator_start",
    "fallen",
    "held_still",
    "imu_errors",
    "measurement",
    "plant",
    "reading",
    "rk4",
    "sensor_errors",
    "step",
    "supply_under_load",
    "true_state_sample",
    "walked_bias",
]

_N_STATE, _N_LOOP = len(layout.STATE), len(layout.LOOP_STATE)
_N_PITCH, _N_YAW = len(layout.PITCH_STATE), len(layout.YAW_STATE)
_N_YD, _N_PHID = len(layout.PITCH_REFERENCE), len(layout.YAW_REFERENCE)
_N_U, _N_Y = len(layout.INPUTS), len(layout.MEASUREMENTS)
_X = {name: i for i, name in enumerate(layout.STATE)}
_Y = {name: i for i, name in enumerate(layout.MEASUREMENTS)}
_NOISE = {name: i for i, name in enumerate(layout.NOISE)}
_ACC = [_NOISE["acc_x"], _NOISE["acc_z"]]  # the accelerometer's axes of a noise row
_PSI = _X["psi"]
_IDEAL = Driver()


# --- 1. read -----------------------------------------------------------------------------


@functools.cache
def measurement(encoder_counts: int | None, directory) -> ca.Function:
    """(x, noise, p) → the state as the controller measures it without an estimator.

    The wheel angles θ ∓ (W / 2R) φ quantized to ``encoder_counts`` a turn (``None``:
    exact) and θ, φ rebuilt from them; ``noise`` added to ψ̇ (no delay here).
    """
    order = artefacts.parameter_order(directory)
    x, noise, p = ca.MX.sym("x", _N_STATE), ca.MX.sym("noise"), ca.MX.sym("p", len(order))
    y = [x[i] for i in range(_N_STATE)]
    theta, phi, psi_dot = _X["theta"], _X["phi"], _X["psi_dot"]
    if encoder_counts is not None:
        q = 2 * np.pi / encoder_counts
        half_track = p[order.index("W")] / (2 * p[order.index("R")])
        left = ca.floor((y[theta] - half_track * y[phi]) / q + 0.5) * q
        right = ca.floor((y[theta] + half_track * y[phi]) / q + 0.5) * q
        y[theta], y[phi] = (left + right) / 2, (right - left) / (2 * half_track)
    y[psi_dot] = y[psi_dot] + noise
    return ca.Function("twr_measure", [x, noise, p], [ca.vertcat(*y)])


@functools.cache
def sensor_errors(encoder_counts: int) -> ca.Function:
    """(y, gyro_error, acc_error) → y as the simulated sensors give it: the gyro with
    ``gyro_error`` (its bias and noise), the accelerometer with ``acc_error`` on x and z,
    the encoders quantized to ``encoder_counts`` a turn (every engine's sensors)."""
    y = ca.MX.sym("y", _N_Y)
    gyro_error, acc_error = ca.MX.sym("gyro_bias"), ca.MX.sym("acc_error", 2)
    q = 2 * np.pi / encoder_counts
    entries = [y[i] for i in range(_N_Y)]
    entries[_Y["gyro_y"]] += gyro_error
    entries[_Y["acc_x"]] += acc_error[0]
    entries[_Y["acc_z"]] += acc_error[1]
    for name in ("enc_l", "enc_r"):
        entries[_Y[name]] = ca.floor(entries[_Y[name]] / q + 0.5) * q
    return ca.Function("twr_sensor_errors", [y, gyro_error, acc_error], [ca.vertcat(*entries)])


def imu_errors(gyro_bias, accel_bias, noise):
    """(gyro error, [acc_x, acc_z] error) of one sample: the gyro's bias now plus its
    white noise, the accelerometer's offsets plus theirs, from a row of the run's noise
    (``layout.NOISE``); numbers or CasADi symbols."""
    return gyro_bias + noise[_NOISE["gyro_y"]], accel_bias + noise[_ACC]


def walked_bias(gyro_bias, noise):
    """The gyro's bias after the sample whose noise row is ``noise`` (its random walk)."""
    return gyro_bias + noise[_NOISE["gyro_bias_walk"]]


@functools.cache
def reading(encoder_counts: int, backend: str, directory) -> ca.Function:
    """(x, xdot, p, mount, gyro_error, acc_error) → y: the generated sensors, with errors.

    The accelerometer reads the accelerations in xdot (the plant's, or zeros for a robot
    held still); the errors are :func:`sensor_errors`'.
    """
    sensors = artefacts.load(layout.SENSORS_FUNCTION, backend, directory)
    order = artefacts.parameter_order(directory)
    x, xdot = ca.MX.sym("x", _N_STATE), ca.MX.sym("xdot", _N_STATE)
    p, mount = ca.MX.sym("p", len(order)), ca.MX.sym("mount", len(layout.MOUNT))
    gyro_error, acc_error = ca.MX.sym("gyro_bias"), ca.MX.sym("acc_error", 2)
    y = sensor_errors(encoder_counts)(sensors(x, xdot, p, mount), gyro_error, acc_error)
    return ca.Function("twr_reading", [x, xdot, p, mount, gyro_error, acc_error], [y])


def held_still(x0):
    """x0 with its rates zero: the robot held still at its angles (an estimator's start)."""
    return x0 * ca.DM([0.0 if name.endswith("_dot") else 1.0 for name in layout.STATE])


@functools.cache
def estimator_start(estimator: str, encoder_counts: int, backend: str, directory) -> ca.Function:
    """(x0, noise_0, p, p_est, e, mount, gyro_bias, acc_bias) → z_0: the estimator's
    initialisation on the generated sensors' reading with the robot held still at x0
    (gravity alone; noise row 0, the mean of ``layout.INITIAL_SAMPLES`` readings)."""
    read = reading(encoder_counts, backend, directory)
    init = artefacts.load(layout.estimator_functions(estimator)[0], backend, directory)
    n_p = len(artefacts.parameter_order(directory))
    x0, noise0 = ca.MX.sym("x0", _N_STATE), ca.MX.sym("n0", len(layout.NOISE))
    p, p_est = ca.MX.sym("p", n_p), ca.MX.sym("p_est", n_p)
    e, mount = ca.MX.sym("e", init.nnz_in(2)), ca.MX.sym("mount", len(layout.MOUNT))
    gyro_bias, acc_bias = ca.MX.sym("gyro_bias"), ca.MX.sym("acc_bias", 2)
    still = ca.DM.zeros(_N_STATE)  # held: no acceleration
    at_rest = read(held_still(x0), still, p, mount, *imu_errors(gyro_bias, acc_bias, noise0))
    return ca.Function(
        "twr_estimator_start", [x0, noise0, p, p_est, e, mount, gyro_bias, acc_bias],
        [init(at_rest, p_est, e)],
    )  # fmt: skip


# --- 2–4. delay, estimate, act -----------------------------------------------------------


@functools.cache
def controller(name: str, v_max: float, backend: str, directory) -> ca.Function:
    """(x, yd, phid, g_pitch, g_yaw) → v = [v_l, v_r]: the laws of controller ``name``
    (lumped: k from the gains, then the law in k, as the C loop does), mixed and clipped."""
    pitch, yaw = (
        [artefacts.load(law_name, backend, directory) for law_name in layout.lumped_names(law)]
        for law in layout.LAWS[name]
    )
    x, yd, phid = ca.MX.sym("x", _N_STATE), ca.MX.sym("yd", _N_YD), ca.MX.sym("phid", _N_PHID)
    g_pitch, g_yaw = ca.MX.sym("g_pitch", _N_PITCH), ca.MX.sym("g_yaw", _N_YAW)
    u1 = pitch[1](x[:_N_PITCH], yd, pitch[0](g_pitch))
    u2 = yaw[1](x[_N_PITCH:], phid, yaw[0](g_yaw))
    v = ca.vertcat((u1 - u2) / 2, (u1 + u2) / 2)
    v = ca.fmin(ca.fmax(v, -v_max), v_max)
    return ca.Function("twr_control", [x, yd, phid, g_pitch, g_yaw], [v])


@functools.cache
def true_state_sample(
    controller_name: str, v_max: float, encoder_counts: int | None, delay: int, backend: str,
    directory,
) -> ca.Function:  # fmt: skip
    """(x, noise, line, yd, phid, p, g_pitch, g_yaw) → (v, line⁺): the controller's side
    of a sample on the measured state.

    ``line`` holds the last ``delay`` measured states, oldest first (start it with the
    first measurement repeated); the controller acts on the oldest, and this sample's
    measurement joins the line.
    """
    control = controller(controller_name, v_max, backend, directory)
    measure = measurement(encoder_counts, directory)
    n_p = len(artefacts.parameter_order(directory))
    x, noise = ca.MX.sym("x", _N_STATE), ca.MX.sym("noise")
    line = ca.MX.sym("line", _N_STATE * delay)
    yd, phid, p = ca.MX.sym("yd", _N_YD), ca.MX.sym("phid", _N_PHID), ca.MX.sym("p", n_p)
    g_pitch, g_yaw = ca.MX.sym("g_pitch", _N_PITCH), ca.MX.sym("g_yaw", _N_YAW)
    y = measure(x, noise, p)
    seen = line[:_N_STATE] if delay else y  # measured[max(k − delay, 0)]
    v = control(seen, yd, phid, g_pitch, g_yaw)
    following = ca.vertcat(line[_N_STATE:], y) if delay else ca.MX(0, 1)
    return ca.Function(
        "twr_true_state_sample", [x, noise, line, yd, phid, p, g_pitch, g_yaw], [v, following]
    )


@functools.cache
def estimated_sample(
    controller_name: str, estimator: str, v_max: float, delay: int, backend: str, directory
) -> ca.Function:
    """(z, line, y, v_before, yd, phid, p_est, e, g_pitch, g_yaw) → (z⁺, line⁺, v, x̂): the
    controller's side of a sample on an estimate.

    ``y`` is this sample's reading and ``v_before`` the voltage held while it was taken;
    ``line`` the last ``delay`` (reading, voltage) pairs, oldest first (start it with the
    first pair repeated). The estimator steps from z on the oldest pair: the estimate
    is of the state ``delay`` samples ago, as a delayed measurement is.
    """
    control = controller(controller_name, v_max, backend, directory)
    step_f = artefacts.load(layout.estimator_functions(estimator)[1], backend, directory)
    n_z, n_e, n_p = step_f.nnz_in(0), step_f.nnz_in(4), len(artefacts.parameter_order(directory))
    width = _N_Y + _N_U  # a delayed reading and its voltage
    z, line = ca.MX.sym("z", n_z), ca.MX.sym("line", width * delay)
    y, v_before = ca.MX.sym("y", _N_Y), ca.MX.sym("v_before", _N_U)
    yd, phid = ca.MX.sym("yd", _N_YD), ca.MX.sym("phid", _N_PHID)
    p_est, e = ca.MX.sym("p_est", n_p), ca.MX.sym("e", n_e)
    g_pitch, g_yaw = ca.MX.sym("g_pitch", _N_PITCH), ca.MX.sym("g_yaw", _N_YAW)
    seen, seen_v = (line[:_N_Y], line[_N_Y:width]) if delay else (y, v_before)
    z_next, x_hat = step_f(z, seen, seen_v, p_est, e)
    v = control(x_hat[:_N_STATE], yd, phid, g_pitch, g_yaw)
    following = ca.vertcat(line[width:], y, v_before) if delay else ca.MX(0, 1)
    inputs = [z, line, y, v_before, yd, phid, p_est, e, g_pitch, g_yaw]
    return ca.Function("twr_estimated_sample", inputs, [z_next, following, v, x_hat])


# --- 5. hold, 6. fall -----------------------------------------------------------------------


def driven(v, driver: Driver, v_max: float, x=None, p=None, order=None):
    """The voltages the motors get for the commanded ``v`` (numbers or CasADi) through the
    ``driver`` on a supply of ``v_max``: the duty v / v_max rounded to the nearest of its
    PWM steps, less its deadband, times the supply under load
    (:class:`~twr_symbolic.hardware.Driver`), which sags through the driver's internal
    resistance with the motors' current at the state ``x`` of the robot ``p``
    (parameters in ``order``; needed only then); ``v`` itself through an ideal driver.
    The C loops' ``twr_robot_drive`` is the same formula."""
    if driver.ideal:
        return v
    duty = v / v_max
    if driver.pwm_steps:
        duty = ca.floor(duty * driver.pwm_steps + 0.5) / driver.pwm_steps
    if driver.deadband:
        d = driver.deadband
        duty = ca.if_else(duty > d, duty - d, ca.if_else(duty < -d, duty + d, 0))
    if not driver.internal_resistance:
        return duty * v_max
    return duty * supply_under_load(duty, x, p, order, driver.internal_resistance, v_max)


def supply_under_load(duty, x, p, order, resistance: float, v_max: float):
    """V_s of :class:`~twr_symbolic.hardware.Driver`: the supply ``v_max`` less
    ``resistance`` times the current the duties draw at the state ``x`` (numbers or
    CasADi; ``p`` in ``order``)."""
    at = {name: p[order.index(name)] for name in ("K_b", "R_m", "W", "R")}
    half_track = at["W"] / (2 * at["R"])
    # The wheels' rates relative to the body, ψ̇ − θ̇_l,r, with θ̇_l,r = θ̇ ∓ half_track φ̇.
    base = x[_X["psi_dot"]] - x[_X["theta_dot"]]
    relative = [base + half_track * x[_X["phi_dot"]], base - half_track * x[_X["phi_dot"]]]
    g = resistance / at["R_m"]
    emf = duty[0] * relative[0] + duty[1] * relative[1]
    return (v_max - g * at["K_b"] * emf) / (1 + g * (duty[0] * duty[0] + duty[1] * duty[1]))


@functools.cache
def driver_function(driver: Driver, v_max: float, directory) -> ca.Function:
    """(v, x, p) → the voltages the motors get at the state x (:func:`driven`), as a
    CasADi function."""
    v, x = ca.MX.sym("v", _N_U), ca.MX.sym("x", _N_STATE)
    order = artefacts.parameter_order(directory)
    p = ca.MX.sym("p", len(order))
    return ca.Function("twr_driven", [v, x, p], [driven(v, driver, v_max, x, p, order)])


@functools.cache
def plant(
    form: str, backend: str, directory, driver: Driver = _IDEAL, v_max: float = 1.0
) -> ca.Function:
    """(x, v, p) → xdot of the generated lumped plant pair of ``form`` (k from p each call),
    the commanded v through the ``driver`` (on a supply of ``v_max``)."""
    lumped, f = (
        artefacts.load(name, backend, directory)
        for name in layout.lumped_names(layout.plant_function(form))
    )
    x, v = ca.MX.sym("x", _N_STATE), ca.MX.sym("v", _N_U)
    order = artefacts.parameter_order(directory)
    p = ca.MX.sym("p", len(order))
    applied = driven(v, driver, v_max, x, p, order)
    return ca.Function("twr_plant", [x, v, p], [f(x, applied, lumped(p))])


@functools.cache
def step(
    form: str, h: float, substeps: int, backend: str, directory, driver: Driver = _IDEAL,
    v_max: float = 1.0,
) -> ca.Function:  # fmt: skip
    """(s = [x, X, Y], v, p) → s after one sample period of RK4 substeps, v held (through
    the ``driver``, on a supply of ``v_max``), with the planar position ẋ = R θ̇ cos φ,
    ẏ = R θ̇ sin φ."""
    lumped, f = (
        artefacts.load(name, backend, directory)
        for name in layout.lumped_names(layout.plant_function(form))
    )
    order = artefacts.parameter_order(directory)
    s, v_commanded = ca.MX.sym("s", _N_LOOP), ca.MX.sym("v", _N_U)
    p = ca.MX.sym("p", len(order))
    v = driven(v_commanded, driver, v_max, s[:_N_STATE], p, order)  # held over the sample
    k = lumped(p)  # as the C loop does: the same k at every stage
    radius = p[order.index("R")]

    def rate(state):
        x = state[:_N_STATE]
        speed, heading = radius * x[_X["theta_dot"]], x[_X["phi"]]
        return ca.vertcat(f(x, v, k), speed * ca.cos(heading), speed * ca.sin(heading))

    state = s
    for _ in range(substeps):
        state = rk4(rate, state, h / substeps)
    return ca.Function("twr_step", [s, v_commanded, p], [state])


def rk4(rate, state, dt):
    """One classical Runge-Kutta step of d state/dt = rate(state) (CasADi or numbers)."""
    k1 = rate(state)
    k2 = rate(state + dt / 2 * k1)
    k3 = rate(state + dt / 2 * k2)
    k4 = rate(state + dt * k3)
    return state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def fallen(states) -> np.ndarray:
    """Whether each state (a row of ``layout.STATE`` first) has fallen: |ψ| > π/2, or not
    a number (NaN counts as a fall)."""
    return ~(np.abs(np.asarray(states)[..., _PSI]) <= layout.FALL_ANGLE)
