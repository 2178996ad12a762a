"""The closed loop with the generated controllers against the MuJoCo plant.

The sample of :mod:`twr_symbolic.runtime.sample`, with MuJoCo between the samples
instead of RK4 over a generated plant:

1. read: the true state measured (the runtime's measurement: encoder quantization of
   the wheel angles, seeded gyro noise on ψ̇); or, with an estimator, MuJoCo's own gyro,
   accelerometer and hinge angles at the IMU site, with the simulated sensors' biases,
   noise and quantization (the runtime's sensor errors);
2.–4. the controller's side of the sample (``sample.true_state_sample`` or
   ``sample.estimated_sample``): the delay line, the generated estimator, the generated
   laws mixed into v_l, v_r and clipped to ±v_max;
5. MuJoCo holds v for the sample period (zero-order hold) in steps of its timestep,
   through the motor driver (``sample.driven``: its PWM steps, deadband and sag);
6. a fall, |ψ| > π/2, ends the run (as does a numerical blow-up: ``"diverged"``).

The controller's side (with an estimator, the sensors' errors and the gyro bias's walk
too) is one CasADi function per sample, evaluated through a preallocated buffer: nearly
all the time is MuJoCo's.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from .. import layout
from ..errors import SettingsError
from ..parameters import Parameters
from ..runtime import artefacts, sample
from ..runtime import loop as runtime
from .plant import ContactLog, MujocoPlant

__all__ = ["run"]

_N_STATE, _N_LOOP = len(layout.STATE), len(layout.LOOP_STATE)
_N_PITCH, _N_YAW = len(layout.PITCH_STATE), len(layout.YAW_STATE)
_N_YD, _N_PHID = len(layout.PITCH_REFERENCE), len(layout.YAW_REFERENCE)
_N_U = len(layout.INPUTS)


def _drive(settings: runtime.LoopSettings, pv, directory):
    """(commanded voltages, state) → those the motor driver applies (the runtime's
    formula, on the simulated robot's parameters ``pv``)."""
    if settings.driver.ideal:
        return lambda v, x: v
    function = sample.driver_function(settings.driver, float(settings.v_max), directory)
    return lambda v, x: np.array(function(v, x, pv)).ravel()


@functools.cache
def _true_state_sample(controller, v_max, encoder_counts, delay, backend, directory):
    """The controller's side of a sample on the measured state, for a preallocated
    buffer: z = [x, noise, the line of the last ``delay`` measurements, yd, phid] and
    k = [p, pitch gains, yaw gains] → [v, the line after this sample]."""
    control = sample.true_state_sample(controller, v_max, encoder_counts, delay, backend,
                                       directory)  # fmt: skip
    x, noise = ca.MX.sym("x", _N_STATE), ca.MX.sym("noise")
    line = ca.MX.sym("line", _N_STATE * delay)
    yd, phid = ca.MX.sym("yd", _N_YD), ca.MX.sym("phid", _N_PHID)
    p = ca.MX.sym("p", len(artefacts.parameter_order(directory)))
    g_pitch, g_yaw = ca.MX.sym("g_pitch", _N_PITCH), ca.MX.sym("g_yaw", _N_YAW)
    v, following = control(x, noise, line, yd, phid, p, g_pitch, g_yaw)
    z, k = ca.vertcat(x, noise, line, yd, phid), ca.vertcat(p, g_pitch, g_yaw)
    one = ca.Function("twr_sense_control", [z, k], [ca.vertcat(v, following)])
    return one.expand() if backend == "casadi" else one  # one SX graph: the fastest


def run(
    x0,
    yd: np.ndarray,
    phid: np.ndarray,
    settings: runtime.LoopSettings,
    p: Parameters,
    gains: tuple[np.ndarray, np.ndarray],
    *,
    directory=None,
    backend: str = "casadi",
    estimation: runtime.Estimation | None = None,
    **options,
) -> tuple[runtime.Trajectory, ContactLog]:
    """Simulate n = len(yd) samples of the generated controllers against MuJoCo.

    Parameters
    ----------
    x0
        Initial true state [θ, ψ, θ̇, ψ̇, φ, φ̇]; the axle starts at X = Y = 0.
    yd, phid
        (n, 5) flat-output and (n, 3) yaw references at the samples.
    settings
        Controller, sample period, v_max and sensors, as for
        :func:`twr_symbolic.runtime.loop.run`; ``settings.plant`` and
        ``settings.substeps`` are not used (MuJoCo steps at its own timestep, a
        divisor of the sample period).
    p
        The robot simulated (:class:`~twr_symbolic.parameters.Parameters`): the MJCF
        model is built from it, and the sensors use its R and W. It may differ from
        the robot the controllers were designed for.
    gains
        (pitch, yaw): K[4], K[2] for LQR or c[4], c[2] for backstepping.
    directory
        The generated folder of the controllers (default: the one found).
    backend
        ``"casadi"`` or ``"c"`` for the generated laws.
    estimation
        With ``settings.estimator``: its parameters and constants (default: as recorded).
    **options
        The MJCF options (:func:`twr_symbolic.physics.mjcf.mjcf`): ``slope``,
        ``step_height``, ``step_at``, ``friction``, ``timestep``, ``body_contact``;
        ``v_max`` is ``settings.v_max``.

    Returns
    -------
    (Trajectory, ContactLog)
        The run as the runtime returns it (cut at a fall), and what the tyres did in
        each of its samples (``studies.scenarios.simulate`` names the robots).
    """
    if not isinstance(p, Parameters):
        raise SettingsError(
            f"p must be the simulated robot's Parameters (parameters.load), got {type(p).__name__}"
        )
    if not isinstance(settings, runtime.LoopSettings):
        raise SettingsError(f"settings must be a LoopSettings, got {settings!r}")
    if "v_max" in options and options.pop("v_max") != settings.v_max:
        raise SettingsError("give the voltage limit once, as settings.v_max")
    x0, yd, phid, pv, (g_pitch, g_yaw) = runtime.run_inputs(x0, yd, phid, p, gains, directory)
    n, h = len(yd), settings.sample_period
    settings.check_delay(n)
    if settings.estimator != "none":
        return _run_estimated(
            x0, yd, phid, settings, p, pv, (g_pitch, g_yaw), directory, backend, estimation,
            options,
        )  # fmt: skip
    sensors = settings.sensors
    noise = sensors.noise(n)
    plant = MujocoPlant(p, sample_period=h, v_max=settings.v_max, **options)
    drive = _drive(settings, pv, directory)
    measure = sample.measurement(sensors.encoder_counts, directory)
    one = _true_state_sample(
        settings.controller, float(settings.v_max), sensors.encoder_counts, sensors.delay,
        backend, directory,
    )  # fmt: skip

    width = _N_STATE * sensors.delay
    z = np.zeros(_N_STATE + 1 + width + _N_YD + _N_PHID)
    k = np.concatenate([pv, g_pitch, g_yaw])
    out = np.zeros(_N_U + width)
    buffer, evaluate = one.buffer()
    buffer.set_arg(0, memoryview(z))
    buffer.set_arg(1, memoryview(k))
    buffer.set_res(0, memoryview(out))
    y0 = np.array(measure(x0, noise[0], pv)).ravel()
    z[_N_STATE + 1 : _N_STATE + 1 + width] = np.tile(y0, sensors.delay)
    references = np.column_stack([yd, phid])
    reference_slot = slice(_N_STATE + 1 + width, len(z))
    history_slot = slice(_N_STATE + 1, _N_STATE + 1 + width)

    states = np.full((n + 1, _N_LOOP), np.nan)
    voltages = np.zeros((n, _N_U))
    plant.set_state(x0)
    states[0, :_N_STATE], states[0, _N_STATE:] = x0, plant.position()
    done, fell = (0, True) if sample.fallen(x0) else (n, False)
    for i in range(0 if fell else n):
        z[:_N_STATE] = states[i, :_N_STATE]
        z[_N_STATE] = noise[i]
        z[reference_slot] = references[i]
        evaluate()
        voltages[i] = out[:_N_U]
        z[history_slot] = out[_N_U:]
        x = plant.step(drive(voltages[i], states[i, :_N_STATE]))
        states[i + 1, :_N_STATE], states[i + 1, _N_STATE:] = x, plant.position()
        if sample.fallen(x):
            done, fell = i + 1, True
            break
    trajectory = runtime.Trajectory.from_loop(states, voltages, yd, phid, done, fell, h)
    log = plant.contact_log().cut(done)
    return trajectory, log


@functools.cache
def _estimated_sample(controller, estimator, v_max, delay, counts, backend, directory):
    """The sensors' errors and the controller's side of a sample on an estimate, for a
    preallocated buffer: z = [the estimator's z, the line of (reading, voltage) pairs,
    the engine's reading, the voltage held while it was taken, yd, phid, the sample's
    noise row, the gyro's bias] and k = [p_est, e, pitch gains, yaw gains, the
    accelerometer's offsets] → [z⁺, the line after this sample, v, x̂, the reading with
    its errors, the bias after the sample]: one call a sample."""
    control = sample.estimated_sample(controller, estimator, v_max, delay, backend, directory)
    errors = sample.sensor_errors(counts)  # the generated loops' sensor errors
    sizes = [control.nnz_in(i) for i in range(control.n_in())]
    n_noise, n_acc = len(layout.NOISE), 2
    z = ca.MX.sym("z", sum(sizes[:6]) + n_noise + 1)
    k = ca.MX.sym("k", sum(sizes[6:]) + n_acc)
    z_parts = ca.vertsplit(z, np.cumsum([0, *sizes[:6], n_noise, 1]).tolist())
    k_parts = ca.vertsplit(k, np.cumsum([0, *sizes[6:], n_acc]).tolist())
    (*ahead, raw, held, yd, phid, row, bias), (*given, acc_bias) = z_parts, k_parts
    reading = errors(raw, *sample.imu_errors(bias, acc_bias, row))
    out = control(*ahead, reading, held, yd, phid, *given)
    one = ca.Function(
        "twr_estimate_control", [z, k],
        [ca.vertcat(*out, reading, sample.walked_bias(bias, row))],
    )  # fmt: skip
    return one.expand() if backend == "casadi" else one


def _run_estimated(x0, yd, phid, settings, p, pv, gains, directory, backend, given, options):
    """The loop on an estimate: MuJoCo's own gyro, accelerometer and hinge angles (at the
    IMU site the settings mount, under the voltages held), with the simulated sensors'
    biases, noise and quantization, into the generated estimator; one sample at a time."""
    n, h, sensors = len(yd), settings.sample_period, settings.sensors
    chosen, noise, mount, bias = runtime.estimated_inputs(settings, pv, n, directory, given)
    plant = MujocoPlant(
        p, sample_period=h, v_max=settings.v_max, imu_height=float(mount[0]),
        imu_forward=float(mount[1]), **options,
    )  # fmt: skip
    drive = _drive(settings, pv, directory)
    counts, delay = sensors.estimated_counts(), sensors.delay
    p_est, e = chosen.p, chosen.constants
    gyro_bias, acc_bias = bias[0], bias[1:]
    # The initialisation: the mean of readings with the robot held still at x0 (the
    # generated sensors at rest: gravity only).
    start = sample.estimator_start(settings.estimator, counts, backend, directory)
    z_0 = np.array(start(x0, noise[0], pv, p_est, e, mount, gyro_bias, acc_bias)).ravel()
    one = _estimated_sample(
        settings.controller, settings.estimator, float(settings.v_max), delay, counts, backend,
        directory,
    )  # fmt: skip
    n_z, width = len(z_0), (len(layout.MEASUREMENTS) + len(layout.INPUTS)) * delay
    z = np.zeros(one.nnz_in(0))
    z[:n_z] = z_0
    k = np.concatenate([p_est, e, *gains, acc_bias])
    out = np.zeros(one.nnz_out(0))
    buffer, evaluate = one.buffer()
    buffer.set_arg(0, memoryview(z))
    buffer.set_arg(1, memoryview(k))
    buffer.set_res(0, memoryview(out))
    n_y, n_u = len(layout.MEASUREMENTS), len(layout.INPUTS)
    line_slot = slice(n_z, n_z + width)
    reading_slot = slice(n_z + width, n_z + width + n_y)
    voltage_slot = slice(reading_slot.stop, reading_slot.stop + n_u)
    reference_slot = slice(voltage_slot.stop, voltage_slot.stop + _N_YD + _N_PHID)
    noise_slot = slice(reference_slot.stop, reference_slot.stop + len(layout.NOISE))
    v_out = slice(n_z + width, n_z + width + n_u)
    x_hat_out = slice(v_out.stop, v_out.stop + len(layout.ESTIMATE))
    reading_out = slice(x_hat_out.stop, x_hat_out.stop + n_y)

    states = np.full((n + 1, _N_LOOP), np.nan)
    voltages = np.zeros((n, n_u))
    records = np.zeros((n, len(layout.ESTIMATE_RECORD)))
    measured = np.zeros((n, n_y))
    references = np.column_stack([yd, phid])
    plant.set_state(x0)
    states[0, :_N_STATE], states[0, _N_STATE:] = x0, plant.position()
    done, fell = (0, True) if sample.fallen(x0) else (n, False)
    for i in range(0 if fell else n):
        z[reading_slot] = plant.readings()
        z[noise_slot], z[-1] = noise[i + 1], gyro_bias
        if i == 0 and delay:  # until then the estimator sees the first reading
            z[line_slot] = np.tile(_first_pair(one, z, k, reading_out, n_u), delay)
        z[reference_slot] = references[i]
        evaluate()
        z[:n_z], z[line_slot] = out[:n_z], out[n_z : n_z + width]
        voltages[i] = z[voltage_slot] = out[v_out]
        measured[i] = out[reading_out]
        records[i, : len(layout.ESTIMATE)], records[i, -1] = out[x_hat_out], gyro_bias
        gyro_bias = out[-1]
        x = plant.step(drive(voltages[i], states[i, :_N_STATE]))
        states[i + 1, :_N_STATE], states[i + 1, _N_STATE:] = x, plant.position()
        if sample.fallen(x):
            done, fell = i + 1, True
            break
    trajectory = runtime.Trajectory.from_loop(states, voltages, yd, phid, done, fell, h, records,
                                              measured)  # fmt: skip
    return trajectory, plant.contact_log().cut(done)


def _first_pair(one, z, k, reading_out, n_u) -> np.ndarray:
    """The first (reading with its errors, voltage held) pair: what the line holds
    before the first ``delay`` samples (the sample's function evaluated once for it)."""
    reading = np.array(one(z, k)).ravel()[reading_out]
    return np.concatenate([reading, np.zeros(n_u)])
