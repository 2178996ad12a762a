"""The closed loop with the generated controllers against the MuJoCo plant.

The loop of :func:`twr_symbolic.runtime.loop.run`, sample for sample, with MuJoCo
between the samples instead of RK4 over a generated plant:

1. the sensors turn the true state into the measured one (encoder quantization of the
   wheel angles, seeded gyro noise on ψ̇, a delay of ``delay`` samples), with the
   runtime's own sensor model; or, with an estimator, MuJoCo's own gyro, accelerometer
   and hinge angles at the IMU site, with the simulated sensors' biases and noise, go
   through the generated estimator;
2. the generated laws give u1, u2, mixed into v_l, v_r and clipped to ±v_max (the
   runtime's controller function);
3. MuJoCo holds v for the sample period (zero-order hold) in steps of its timestep;
4. a fall, |ψ| > π/2, ends the run (as does a numerical blow-up: ``"diverged"``).

Sensors and controller are one CasADi function per sample, evaluated through a
preallocated buffer (~1 µs): nearly all the time is MuJoCo's.
"""

from __future__ import annotations

import functools
from collections import deque

import casadi as ca
import numpy as np

from .. import layout
from ..errors import SettingsError
from ..parameters import Parameters
from ..runtime import artefacts
from ..runtime import loop as runtime
from .plant import ContactLog, MujocoPlant

__all__ = ["run"]

_N_STATE, _N_LOOP = len(layout.STATE), len(layout.LOOP_STATE)
_N_PITCH, _N_YAW = len(layout.PITCH_STATE), len(layout.YAW_STATE)
_N_YD, _N_PHID = len(layout.PITCH_REFERENCE), len(layout.YAW_REFERENCE)
_PSI = layout.STATE.index("psi")


@functools.cache
def _sense_and_control(controller, v_max, encoder_counts, delay, backend, directory):
    """(measure, one sample) as CasADi functions.

    measure: (x, noise, p) → y. The sample: z = [x, noise, the last ``delay``
    measurements (oldest first), yd, phid] and k = [p, pitch gains, yaw gains] →
    [v, the measurements after this sample], as the runtime's loop graph does.
    """
    control = runtime._controller(controller, v_max, backend, directory)
    order = artefacts.parameter_order(directory)
    x, noise = ca.MX.sym("x", _N_STATE), ca.MX.sym("noise")
    history = ca.MX.sym("history", _N_STATE * delay)
    yd, phid = ca.MX.sym("yd", _N_YD), ca.MX.sym("phid", _N_PHID)
    p = ca.MX.sym("p", len(order))
    g_pitch, g_yaw = ca.MX.sym("g_pitch", _N_PITCH), ca.MX.sym("g_yaw", _N_YAW)
    y = runtime._measure(x, noise, p, order, encoder_counts)
    measure = ca.Function("twr_measure", [x, noise, p], [y])
    seen = history[:_N_STATE] if delay else y  # measured[max(k − delay, 0)]
    v = control(seen, yd, phid, g_pitch, g_yaw)
    following = ca.vertcat(history[_N_STATE:], y) if delay else ca.MX(0, 1)
    z = ca.vertcat(x, noise, history, yd, phid)
    k = ca.vertcat(p, g_pitch, g_yaw)
    sample = ca.Function("twr_sense_control", [z, k], [ca.vertcat(v, following)])
    if backend == "casadi":  # one SX graph: the fastest to evaluate
        sample = sample.expand()
    return measure, sample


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
    measure, sample = _sense_and_control(
        settings.controller, float(settings.v_max), sensors.encoder_counts, sensors.delay,
        backend, directory,
    )  # fmt: skip

    width = _N_STATE * sensors.delay
    z = np.zeros(_N_STATE + 1 + width + _N_YD + _N_PHID)
    k = np.concatenate([pv, g_pitch, g_yaw])
    out = np.zeros(2 + width)
    buffer, evaluate = sample.buffer()
    buffer.set_arg(0, memoryview(z))
    buffer.set_arg(1, memoryview(k))
    buffer.set_res(0, memoryview(out))
    y0 = np.array(measure(x0, noise[0], pv)).ravel()
    z[_N_STATE + 1 : _N_STATE + 1 + width] = np.tile(y0, sensors.delay)
    references = np.column_stack([yd, phid])
    reference_slot = slice(_N_STATE + 1 + width, len(z))
    history_slot = slice(_N_STATE + 1, _N_STATE + 1 + width)

    states = np.full((n + 1, _N_LOOP), np.nan)
    voltages = np.zeros((n, len(layout.INPUTS)))
    plant.set_state(x0)
    states[0, :_N_STATE], states[0, _N_STATE:] = x0, plant.position()
    done, fell = n, not abs(x0[_PSI]) <= layout.FALL_ANGLE
    if fell:
        done = 0
    for i in range(n if not fell else 0):
        z[:_N_STATE] = states[i, :_N_STATE]
        z[_N_STATE] = noise[i]
        z[reference_slot] = references[i]
        evaluate()
        voltages[i] = out[:2]
        z[history_slot] = out[2:]
        x = plant.step(out[:2])
        states[i + 1, :_N_STATE], states[i + 1, _N_STATE:] = x, plant.position()
        if not abs(x[_PSI]) <= layout.FALL_ANGLE:  # NaN counts as a fall
            done, fell = i + 1, True
            break
    trajectory = runtime.Trajectory.from_loop(states, voltages, yd, phid, done, fell, h)
    log = plant.contact_log().cut(done)
    return trajectory, log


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
    init, step = (
        artefacts.load(name, backend, directory)
        for name in layout.estimator_functions(settings.estimator)
    )
    control = runtime._controller(settings.controller, float(settings.v_max), backend, directory)
    counts = sensors.estimated_counts()
    errors = runtime._sensor_errors(counts)  # the generated loops' sensor errors
    p_est, e = chosen.p, chosen.constants

    # The initialisation: the mean of readings with the robot held still at x0 (the
    # generated sensors at rest: gravity only).
    held = np.where([name.endswith("_dot") for name in layout.STATE], 0.0, x0)
    at_rest = runtime._reading(counts, backend, directory)(
        held, np.zeros(_N_STATE), pv, mount, bias[0] + noise[0, 0], bias[1:] + noise[0, 1:3]
    )
    z = np.array(init(at_rest, p_est, e)).ravel()

    states = np.full((n + 1, _N_LOOP), np.nan)
    voltages = np.zeros((n, len(layout.INPUTS)))
    records = np.zeros((n, len(layout.ESTIMATE_RECORD)))
    measured = np.zeros((n, len(layout.MEASUREMENTS)))
    plant.set_state(x0)
    states[0, :_N_STATE], states[0, _N_STATE:] = x0, plant.position()
    # The last delay + 1 readings, each with the voltage held while it was taken.
    readings: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=sensors.delay + 1)
    v_before, gyro_bias = np.zeros(len(layout.INPUTS)), bias[0]
    done, fell = n, not abs(x0[_PSI]) <= layout.FALL_ANGLE
    if fell:
        done = 0
    for i in range(n if not fell else 0):
        row = noise[i + 1]
        reading = errors(plant.readings(), gyro_bias + row[0], bias[1:] + row[1:3])
        measured[i] = np.array(reading).ravel()
        readings.append((measured[i], v_before))
        seen, seen_v = readings[0]  # the reading of sample max(i − delay, 0)
        z_next, x_hat = step(z, seen, seen_v, p_est, e)
        z, x_hat = np.array(z_next).ravel(), np.array(x_hat).ravel()
        records[i, : len(x_hat)], records[i, -1] = x_hat, gyro_bias
        gyro_bias += noise[i + 1, 3]
        v = np.array(control(x_hat[:_N_STATE], yd[i], phid[i], *gains)).ravel()
        voltages[i], v_before = v, v
        x = plant.step(v)
        states[i + 1, :_N_STATE], states[i + 1, _N_STATE:] = x, plant.position()
        if not abs(x[_PSI]) <= layout.FALL_ANGLE:  # NaN counts as a fall
            done, fell = i + 1, True
            break
    trajectory = runtime.Trajectory.from_loop(states, voltages, yd, phid, done, fell, h, records,
                                              measured)  # fmt: skip
    return trajectory, plant.contact_log().cut(done)
