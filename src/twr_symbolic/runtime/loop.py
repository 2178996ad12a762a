"""The closed loop: generated controllers at a sample period, the generated plant between.

Each sample k at t_k = k h:

1. without an estimator (``estimator="none"``) the controller reads the true state,
   with the encoder quantization of the two wheel angles and gyro noise on ψ̇ if asked
   for; with one, the generated sensors read the IMU and the encoders
   (``twr_sensors``: the accelerometer from the plant's own accelerations under the
   voltage held over the sample before), with the biases and noise of
   ``Sensors.imu`` and the encoders quantized, and the generated estimator's step
   turns them and that voltage into the estimate x̂ the controller reads; either way
   the readings reach the controller ``delay`` samples late;
2. the pitch and yaw controllers give u1, u2; v_l = (u1 − u2)/2, v_r = (u1 + u2)/2,
   each clipped to ±``v_max``;
3. v is held (zero-order hold) while RK4 integrates the plant over [t_k, t_k + h]
   in ``substeps`` steps, with the planar position ẋ = R θ̇ cos φ, ẏ = R θ̇ sin φ;
4. a fall, |ψ| > π/2 of the true state, ends the run (status ``"fell"``, its time in
   ``fell_at``).

An estimator starts from its generated initialisation on the mean of
``layout.INITIAL_SAMPLES`` readings with the robot held still at x0 (rates zero), and
runs on the design robot's parameters (the manifest's) with the constants recorded for
it, or on those given: a mismatch of the plant reaches the readings, not the estimator.

Only generated functions are evaluated (:mod:`twr_symbolic.runtime.artefacts`), with
either backend: one sample (sensors, controller, RK4 step) is a CasADi graph over them
and ``mapaccum`` chains the samples, so a run is one CasADi call.
:func:`twr_symbolic.runtime.cloop.run` runs the same loop in the plain-C runtime
(``runtime/c/twr_loop.c``); both use the ``_lumped`` plants and laws, take their
orders, widths and defaults from :mod:`twr_symbolic.layout`, read the parameters by
name in the artefacts' order, and give the same trajectories.

Defaults: h = 1 ms (1 kHz, a usual IMU rate; the fastest closed-loop poles are at
about 20 rad/s, so the hold's h/2 delay is negligible) and 2 RK4 substeps (the
fastest open-loop pole of the plant is −241 s⁻¹: λ·h/2 = 0.12, well inside RK4's
accuracy region).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import layout
from ..errors import SettingsError, integer_setting, number_setting
from ..layout import (
    CONTROLLERS,
    DEFAULT_SAMPLE_PERIOD,
    DEFAULT_SUBSTEPS,
    DEFAULT_V_MAX,
    ESTIMATORS,
    FALL_ANGLE,
    MAX_DELAY,
    MAX_ENCODER_COUNTS,
    MAX_SAMPLES,
    PHYSICS_PLANTS,
    PLANTS,
)
from ..sensor_settings import SensorSettings
from . import artefacts

__all__ = [
    "CONTROLLERS",
    "DEFAULT_SAMPLE_PERIOD",
    "DEFAULT_SUBSTEPS",
    "DEFAULT_V_MAX",
    "ESTIMATORS",
    "MAX_DELAY",
    "MAX_SAMPLES",
    "PLANTS",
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
_X = {name: i for i, name in enumerate(layout.STATE)}  # index of each state by name
_N_Y, _N_NOISE = len(layout.MEASUREMENTS), len(layout.NOISE)
_Y = {name: i for i, name in enumerate(layout.MEASUREMENTS)}


@dataclass(frozen=True)
class Sensors:
    """What the controller sees instead of the true state.

    encoder_counts
        Counts per wheel revolution (1 … ``MAX_ENCODER_COUNTS``). Without an estimator,
        θ and φ are rebuilt from the quantized wheel angles θ ∓ (W / 2R) φ (``None``:
        exact); with one, the encoders' resolution (``None``: ``imu.encoder_counts``).
    gyro_noise
        Without an estimator: the standard deviation of white noise on ψ̇ [rad/s],
        drawn from ``seed``. With one the noise is ``imu``'s (this must be 0).
    delay
        Samples between measuring and acting, 0 … ``MAX_DELAY`` − 1.
    seed
        Of every noise drawn for a run.
    imu
        The simulated sensors an estimator reads: their noise densities, the gyro bias's
        random walk, the biases they carry (gyro ``gyro_initial_bias`` at t = 0,
        accelerometer ``accel_bias`` on x and z), the encoders' resolution and the
        IMU's mount (checked to lie in the design robot's body: :func:`sensor_mount`).
    """

    encoder_counts: int | None = None
    gyro_noise: float = 0.0
    delay: int = 0
    seed: int = 0
    imu: SensorSettings = field(default_factory=SensorSettings)

    def __post_init__(self):
        if self.encoder_counts is not None:
            integer_setting("encoder_counts", self.encoder_counts, 1, MAX_ENCODER_COUNTS)
        number_setting("gyro_noise", self.gyro_noise, 0.0, 1e3, unit="rad/s")
        integer_setting("delay", self.delay, 0, MAX_DELAY - 1)
        integer_setting("seed", self.seed, 0, 2**64 - 1)
        if not isinstance(self.imu, SensorSettings):
            raise SettingsError(f"imu must be a SensorSettings, got {self.imu!r}")

    def noise(self, n: int) -> np.ndarray:
        """The gyro noise on ψ̇ of each sample without an estimator (seeded; zeros without)."""
        if self.gyro_noise == 0:
            return np.zeros(n)
        return np.random.default_rng(self.seed).normal(0.0, self.gyro_noise, n)

    def noise_rows(self, n: int, sample_period: float, estimator: str) -> np.ndarray:
        """(n + 1, ``len(layout.NOISE)``): the noise of a run, as both loops read it.

        Row 0 is the initialisation's (the mean of ``layout.INITIAL_SAMPLES`` readings
        at rest), row k + 1 sample k's: white noise of the gyro and the accelerometer
        (their densities over the band up to 1/(2h)) and the gyro bias's random-walk
        step. Without an estimator, only the gyro column, from :meth:`noise`.
        """
        rows = np.zeros((n + 1, _N_NOISE))
        if estimator == "none":
            rows[1:, 0] = self.noise(n)
            return rows
        if self.gyro_noise:
            raise SettingsError(
                "gyro_noise is the noise on the true ψ̇ without an estimator; an estimator "
                "reads the sensors of Sensors.imu (set gyro_noise_density there)"
            )
        imu, h = self.imu, sample_period
        gyro, acc = imu.measurement_std(h)[:2]
        std = np.array([gyro, acc, acc, imu.gyro_bias_random_walk * np.sqrt(h)])
        draws = np.random.default_rng(self.seed).standard_normal((n + 1, _N_NOISE))
        rows[1:] = draws[1:] * std
        rows[0, :3] = draws[0, :3] * std[:3] / np.sqrt(layout.INITIAL_SAMPLES)
        return rows

    def estimated_counts(self) -> int:
        """The encoders' resolution with an estimator."""
        return self.imu.encoder_counts if self.encoder_counts is None else self.encoder_counts


@dataclass(frozen=True)
class LoopSettings:
    """The plant, the controller and the loop's timing and limits.

    ``plant`` is a generated form (:data:`PLANTS`) or a physics engine's model
    (:data:`PHYSICS_PLANTS`, which :func:`twr_symbolic.physics.run` runs).
    """

    plant: str = "exact"
    controller: str = "backstepping"
    sample_period: float = DEFAULT_SAMPLE_PERIOD
    substeps: int = DEFAULT_SUBSTEPS
    v_max: float = DEFAULT_V_MAX
    sensors: Sensors = field(default_factory=Sensors)
    estimator: str = "none"

    def __post_init__(self):
        if self.plant not in (*PLANTS, *PHYSICS_PLANTS):
            raise SettingsError(
                f"unknown plant {self.plant!r} "
                f"(expected one of {', '.join((*PLANTS, *PHYSICS_PLANTS))})"
            )
        if self.controller not in CONTROLLERS:
            raise SettingsError(
                f"unknown controller {self.controller!r} (expected one of {', '.join(CONTROLLERS)})"
            )
        number_setting("sample_period", self.sample_period, 0.0, 1.0, unit="s", low_open=True)
        integer_setting("substeps", self.substeps, 1, 1000)
        number_setting("v_max", self.v_max, 0.0, unit="V", low_open=True)
        if not isinstance(self.sensors, Sensors):
            raise SettingsError(f"sensors must be a Sensors, got {self.sensors!r}")
        if self.estimator not in ESTIMATORS:
            raise SettingsError(
                f"unknown estimator {self.estimator!r} (expected one of {', '.join(ESTIMATORS)})"
            )
        if self.estimator != "none" and self.sensors.gyro_noise:
            self.sensors.noise_rows(0, self.sample_period, self.estimator)  # its message

    def samples(self, duration: float, max_samples: int = MAX_SAMPLES) -> int:
        """The number of samples of a run of ``duration`` seconds, checked.

        At most ``max_samples`` (default ``MAX_SAMPLES``, 10 min at 1 kHz: the run's
        arrays take ~150 bytes a sample); a caller may raise the bound explicitly.
        """
        duration = number_setting("duration", duration, 0.0, unit="s", low_open=True)
        n = round(duration / self.sample_period)
        if n < 1:
            raise SettingsError(
                f"duration must be at least one sample period ({self.sample_period:g} s), "
                f"got {duration!r} s"
            )
        if n > max_samples:
            raise SettingsError(
                f"duration must be at most {max_samples * self.sample_period:g} s "
                f"({max_samples} samples of {self.sample_period:g} s), got {duration!r} s; "
                "a longer run needs its bound raised explicitly (simulate --max-duration)"
            )
        self.check_delay(n)
        return n

    def check_delay(self, n: int) -> None:
        """The sensor delay must be shorter than the run (both loops check it)."""
        if self.sensors.delay >= n:
            raise SettingsError(
                f"delay ({self.sensors.delay} samples) must be below the run's {n} samples"
            )


@dataclass
class Trajectory:
    """One closed-loop run; arrays are cut at a fall.

    t (n+1,), x (n+1, 6) true state, position (n+1, 2) planar [x, y] [m],
    v (n, 2) applied voltages [v_l, v_r], yd (n, 5) and phid (n, 3) the references
    at the samples; status ``"ok"``, ``"fell"`` (|ψ| > π/2, also from the start) or
    ``"diverged"`` (the state stopped being finite); fell_at the time it ended.
    With an estimator, estimate (n, 8): at each sample the estimate x̂ the controller
    read and the estimated gyro bias, then the true bias (``layout.ESTIMATE_RECORD``);
    else ``None``. readings (n, 5): the readings the estimator was given, where the loop
    keeps them (a physics engine's sensors; the generated loops' are rebuilt by
    :func:`readings`).
    """

    t: np.ndarray
    x: np.ndarray
    position: np.ndarray
    v: np.ndarray
    yd: np.ndarray
    phid: np.ndarray
    status: str
    fell_at: float | None
    estimate: np.ndarray | None = None
    readings: np.ndarray | None = None

    @classmethod
    def from_loop(cls, states, voltages, yd, phid, done: int, fell: bool, h: float,
                  estimates=None, readings=None):  # fmt: skip
        """Cut the loop's buffers ((n+1, 8) states [x, X, Y], (n, 2) v) at ``done`` samples."""
        x = states[: done + 1, :_N_STATE]
        status = "ok" if not fell else "fell" if np.all(np.isfinite(x[-1])) else "diverged"
        return cls(
            t=np.arange(done + 1) * h,
            x=x,
            position=states[: done + 1, _N_STATE:],
            v=voltages[:done],
            yd=yd[:done],
            phid=phid[:done],
            status=status,
            fell_at=done * h if fell else None,
            estimate=None if estimates is None else estimates[:done],
            readings=None if readings is None else readings[:done],
        )


def generated_plant(settings: LoopSettings) -> None:
    """Refuse a physics engine's plant: the generated loops integrate generated plants."""
    if settings.plant in PHYSICS_PLANTS:
        raise SettingsError(
            f"the {settings.plant} plant is a physics engine's, not generated: run it with "
            "twr_symbolic.physics.run (or studies.scenarios.simulate)"
        )


@dataclass(frozen=True)
class Estimation:
    """What an estimator runs with: the design robot's parameters and its constants.

    p
        The parameters the estimator assumes (in the artefacts' order), by default the
        robot the artefacts were designed for.
    constants
        Its constants e (``twr_symbolic.design.estimators.design_constants``), by
        default those the manifest records for that robot and the default sensors.
    """

    p: np.ndarray
    constants: np.ndarray


def estimation(settings: LoopSettings, directory=None, *, p=None, constants=None) -> Estimation:
    """The :class:`Estimation` of ``settings.estimator``: the recorded one, or ``p`` and
    ``constants`` given (checked). The Kalman filters' constants hold for the sample
    period they were designed for (their first constant): another one is an error; the
    complementary filter's sample period is the loop's."""
    info = artefacts._recorded(directory)
    order = artefacts.parameter_order(directory)
    if p is None:
        p = artefacts.parameter_vector(artefacts.robot(directory), directory)
    elif hasattr(p, "as_dict") or isinstance(p, Mapping):
        p = artefacts.parameter_vector(p, directory)
    p = _array("estimator p", p, (len(order),))
    if settings.estimator == "none":
        return Estimation(p, np.zeros(0))
    step = layout.estimator_functions(settings.estimator)[1]
    recorded_e = info.get("default_inputs", {}).get(step, {}).get("e")
    if recorded_e is None:
        raise SettingsError(f"{artefacts.artefacts(directory)} holds no {step}; regenerate")
    e = np.array(recorded_e if constants is None else constants, dtype=float)
    e = _array(f"{settings.estimator} constants", e, (len(recorded_e),))
    if settings.estimator == "complementary":  # its h is the loop's
        e = e.copy()
        e[0] = settings.sample_period
    elif not np.isclose(e[0], settings.sample_period, rtol=1e-12, atol=0):
        raise SettingsError(
            f"the {settings.estimator} estimator was designed for a sample period of "
            f"{e[0]:g} s, not the loop's {settings.sample_period:g} s: design its "
            "constants for this one (twr_symbolic.design.estimators.design_constants)"
        )
    return Estimation(p, e)


def sensor_mount(sensors: Sensors, directory=None) -> np.ndarray:
    """The simulated IMU's [imu_height, imu_forward], placed on the design robot.

    The IMU sits where it was mounted, ``imu_height`` (default the design's centre of
    mass height L) above the axle, whatever the simulated plant's L: checked to lie in
    the design robot's body.
    """
    return np.array(sensors.imu.mount(artefacts.robot(directory)))


def controller_gains(controller: str, directory=None) -> tuple[np.ndarray, np.ndarray]:
    """The recorded defaults: LQR K (pitch 4, yaw 2) or backstepping c (4, 2)."""
    defaults = artefacts._recorded(directory)["default_inputs"]
    slot = layout.GAIN_SLOT[controller]
    return tuple(np.array(defaults[law][slot], dtype=float) for law in layout.LAWS[controller])


@functools.cache
def _controller(controller: str, v_max: float, backend: str, directory) -> ca.Function:
    """(x_meas, yd, phid, g_pitch, g_yaw) → v = [v_l, v_r], mixed and clipped."""
    # As the C loop does: the laws with their gains lumped.
    pitch, yaw = (
        [artefacts.load(name, backend, directory) for name in layout.lumped_names(law)]
        for law in layout.LAWS[controller]
    )
    x, yd, phid = ca.MX.sym("x", _N_STATE), ca.MX.sym("yd", _N_YD), ca.MX.sym("phid", _N_PHID)
    g_pitch, g_yaw = ca.MX.sym("g_pitch", _N_PITCH), ca.MX.sym("g_yaw", _N_YAW)
    u1 = pitch[1](x[:_N_PITCH], yd, pitch[0](g_pitch))
    u2 = yaw[1](x[_N_PITCH:], phid, yaw[0](g_yaw))
    v = ca.vertcat((u1 - u2) / 2, (u1 + u2) / 2)
    v = ca.fmin(ca.fmax(v, -v_max), v_max)
    return ca.Function("twr_control", [x, yd, phid, g_pitch, g_yaw], [v])


@functools.cache
def _step(plant: str, h: float, substeps: int, backend: str, directory) -> ca.Function:
    """(s = [x, X, Y], v, p) → s after one sample period of RK4 substeps."""
    lumped, f = (
        artefacts.load(name, backend, directory)
        for name in layout.lumped_names(layout.plant_function(plant))
    )
    order = artefacts.parameter_order(directory)
    s, v = ca.MX.sym("s", _N_LOOP), ca.MX.sym("v", len(layout.INPUTS))
    p = ca.MX.sym("p", len(order))
    k = lumped(p)  # as the C loop does: the same k at every stage
    radius = p[order.index("R")]

    def rate(state):
        x = state[:_N_STATE]
        speed, heading = radius * x[_X["theta_dot"]], x[_X["phi"]]
        return ca.vertcat(f(x, v, k), speed * ca.cos(heading), speed * ca.sin(heading))

    state = s
    for _ in range(substeps):
        state = rk4(rate, state, h / substeps)
    return ca.Function("twr_step", [s, v, p], [state])


def rk4(rate, state, dt):
    """One classical Runge-Kutta step of d state/dt = rate(state) (CasADi or numbers)."""
    k1 = rate(state)
    k2 = rate(state + dt / 2 * k1)
    k3 = rate(state + dt / 2 * k2)
    k4 = rate(state + dt * k3)
    return state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _measure(x, noise, p, order: tuple[str, ...], encoder_counts: int | None):
    """The measured state (CasADi): quantized wheel angles, gyro noise on ψ̇ (no delay)."""
    y = [x[i] for i in range(_N_STATE)]
    theta, phi, psi_dot = _X["theta"], _X["phi"], _X["psi_dot"]
    if encoder_counts is not None:
        q = 2 * np.pi / encoder_counts
        half_track = p[order.index("W")] / (2 * p[order.index("R")])
        left = ca.floor((y[theta] - half_track * y[phi]) / q + 0.5) * q
        right = ca.floor((y[theta] + half_track * y[phi]) / q + 0.5) * q
        y[theta], y[phi] = (left + right) / 2, (right - left) / (2 * half_track)
    y[psi_dot] = y[psi_dot] + noise
    return ca.vertcat(*y)


def _loop(settings: LoopSettings, n: int, backend: str, directory) -> tuple[ca.Function, ...]:
    """(measure, the n-sample loop) of ``settings`` as CasADi functions.

    One sample maps s = [x, X, Y, the last ``delay`` measurements (oldest first)] to
    the next s and the voltages v; ``mapaccum`` chains n of them, so the whole run is
    one call (a Python loop over the samples costs ~100 µs each). The graph does not
    depend on the noise's level or seed (the noise is an input).
    """
    sensors = settings.sensors
    return _loop_graph(
        settings.plant, settings.controller, float(settings.sample_period), settings.substeps,
        float(settings.v_max), sensors.encoder_counts, sensors.delay, n, backend, directory,
    )  # fmt: skip


@functools.cache
def _loop_graph(
    plant, controller, h, substeps, v_max, encoder_counts, delay, n, backend, directory
) -> tuple[ca.Function, ...]:
    control = _controller(controller, v_max, backend, directory)
    step = _step(plant, h, substeps, backend, directory)
    order = artefacts.parameter_order(directory)
    s = ca.MX.sym("s", _N_LOOP + _N_STATE * delay)
    yd, phid, noise = ca.MX.sym("yd", _N_YD), ca.MX.sym("phid", _N_PHID), ca.MX.sym("noise")
    p = ca.MX.sym("p", len(order))
    g_pitch, g_yaw = ca.MX.sym("g_pitch", _N_PITCH), ca.MX.sym("g_yaw", _N_YAW)
    x = ca.MX.sym("x", _N_STATE)
    measured = _measure(x, noise, p, order, encoder_counts)
    measure = ca.Function("twr_measure", [x, noise, p], [measured])
    y = measure(s[:_N_STATE], noise, p)
    history = s[_N_LOOP:]
    seen = history[:_N_STATE] if delay else y  # measured[max(k − delay, 0)]
    v = control(seen, yd, phid, g_pitch, g_yaw)
    now = step(s[:_N_LOOP], v, p)
    following = ca.vertcat(now, history[_N_STATE:], y) if delay else now
    sample = ca.Function("twr_sample", [s, yd, phid, noise, p, g_pitch, g_yaw], [following, v])
    return measure, sample.mapaccum(n)


@functools.cache
def _sensor_errors(encoder_counts: int) -> ca.Function:
    """(y, gyro_bias, acc_error) → y as the simulated sensors give it: the gyro with its
    bias (and noise) ``gyro_bias``, the accelerometer with ``acc_error`` on x and z, the
    encoders quantized to ``encoder_counts`` a turn (every loop's sensors, MuJoCo's too)."""
    y = ca.MX.sym("y", _N_Y)
    gyro_bias, acc_error = ca.MX.sym("gyro_bias"), ca.MX.sym("acc_error", 2)
    q = 2 * np.pi / encoder_counts
    entries = [y[i] for i in range(_N_Y)]
    entries[_Y["gyro_y"]] += gyro_bias
    entries[_Y["acc_x"]] += acc_error[0]
    entries[_Y["acc_z"]] += acc_error[1]
    for name in ("enc_l", "enc_r"):
        entries[_Y[name]] = ca.floor(entries[_Y[name]] / q + 0.5) * q
    return ca.Function("twr_sensor_errors", [y, gyro_bias, acc_error], [ca.vertcat(*entries)])


@functools.cache
def _reading(encoder_counts: int, backend: str, directory) -> ca.Function:
    """(x, xdot, p, mount, gyro_bias, acc_error) → y: the generated sensors, with errors.

    The accelerometer reads the accelerations in xdot (the plant's, or zeros for a robot
    held still); the errors are :func:`_sensor_errors`'.
    """
    sensors = artefacts.load(layout.SENSORS_FUNCTION, backend, directory)
    order = artefacts.parameter_order(directory)
    x, xdot = ca.MX.sym("x", _N_STATE), ca.MX.sym("xdot", _N_STATE)
    p, mount = ca.MX.sym("p", len(order)), ca.MX.sym("mount", len(layout.MOUNT))
    gyro_bias, acc_error = ca.MX.sym("gyro_bias"), ca.MX.sym("acc_error", 2)
    y = _sensor_errors(encoder_counts)(sensors(x, xdot, p, mount), gyro_bias, acc_error)
    return ca.Function("twr_reading", [x, xdot, p, mount, gyro_bias, acc_error], [y])


@functools.cache
def _plant(plant: str, backend: str, directory) -> ca.Function:
    """(x, v, p) → xdot of the lumped plant pair (k from p each call)."""
    lumped, f = (
        artefacts.load(name, backend, directory)
        for name in layout.lumped_names(layout.plant_function(plant))
    )
    x, v = ca.MX.sym("x", _N_STATE), ca.MX.sym("v", len(layout.INPUTS))
    p = ca.MX.sym("p", len(artefacts.parameter_order(directory)))
    return ca.Function("twr_plant", [x, v, p], [f(x, v, lumped(p))])


@functools.cache
def _estimated_graph(
    plant, controller, estimator, h, substeps, v_max, encoder_counts, delay, n, backend, directory
) -> tuple[ca.Function, ...]:
    """(initial, the n-sample loop) of a loop with ``estimator``.

    A sample maps s = [x, X, Y, v of the sample before, the true gyro bias, the
    estimator's z, the last ``delay`` readings each with the voltage held while it was
    taken (oldest first)] to the next s, the voltages and the record [x̂, b̂, b];
    ``initial`` gives the estimator's z_0 and the first reading. A delayed reading goes
    to the estimator with its own voltage: the estimate is of the state ``delay``
    samples ago, as the true-state loop's measurement is.
    """
    control = _controller(controller, v_max, backend, directory)
    step = _step(plant, h, substeps, backend, directory)
    read, f = _reading(encoder_counts, backend, directory), _plant(plant, backend, directory)
    init_f, step_f = (
        artefacts.load(name, backend, directory) for name in layout.estimator_functions(estimator)
    )
    n_z, n_e, n_p = step_f.nnz_in(0), step_f.nnz_in(4), len(artefacts.parameter_order(directory))
    n_u = len(layout.INPUTS)
    width = _N_Y + n_u  # a delayed reading and its voltage
    s = ca.MX.sym("s", _N_LOOP + n_u + 1 + n_z + width * delay)
    yd, phid = ca.MX.sym("yd", _N_YD), ca.MX.sym("phid", _N_PHID)
    noise, p, p_est = ca.MX.sym("noise", _N_NOISE), ca.MX.sym("p", n_p), ca.MX.sym("p_est", n_p)
    g_pitch, g_yaw = ca.MX.sym("g_pitch", _N_PITCH), ca.MX.sym("g_yaw", _N_YAW)
    e, mount = ca.MX.sym("e", n_e), ca.MX.sym("mount", len(layout.MOUNT))
    bias0, acc_bias = ca.MX.sym("gyro_bias"), ca.MX.sym("acc_bias", 2)
    at = _N_LOOP
    v_before, bias = s[at : at + n_u], s[at + n_u]
    z, history = s[at + n_u + 1 : at + n_u + 1 + n_z], s[at + n_u + 1 + n_z :]
    x = s[:_N_STATE]
    y = read(x, f(x, v_before, p), p, mount, bias + noise[0], acc_bias + noise[1:3])
    seen, seen_v = (history[:_N_Y], history[_N_Y:width]) if delay else (y, v_before)
    z_next, x_hat = step_f(z, seen, seen_v, p_est, e)
    v = control(x_hat[:_N_STATE], yd, phid, g_pitch, g_yaw)
    now = step(s[:_N_LOOP], v, p)
    carried = [now, v, bias + noise[3], z_next]
    if delay:
        following = ca.vertcat(*carried, history[width:], y, v_before)
    else:
        following = ca.vertcat(*carried)
    record = ca.vertcat(x_hat, bias)
    inputs = [s, yd, phid, noise, p, g_pitch, g_yaw, p_est, e, mount, acc_bias]
    sample = ca.Function("twr_sample", inputs, [following, v, record])

    x0, noise0, noise1 = (
        ca.MX.sym("x0", _N_STATE),
        ca.MX.sym("n0", _N_NOISE),
        ca.MX.sym("n1", _N_NOISE),
    )
    held = x0 * ca.DM([0.0 if name.endswith("_dot") else 1.0 for name in layout.STATE])
    still = ca.DM.zeros(_N_STATE)  # held: no acceleration
    at_rest = read(held, still, p, mount, bias0 + noise0[0], acc_bias + noise0[1:3])
    z0 = init_f(at_rest, p_est, e)
    released = f(x0, ca.DM.zeros(n_u), p)
    first = read(x0, released, p, mount, bias0 + noise1[0], acc_bias + noise1[1:3])
    initial = ca.Function(
        "twr_initial", [x0, noise0, noise1, p, p_est, e, mount, bias0, acc_bias], [z0, first]
    )
    return initial, sample.mapaccum(n)


def _array(name: str, value, shape: tuple, shown: str | None = None) -> np.ndarray:
    try:
        array = np.ascontiguousarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SettingsError(f"{name} must be an array of numbers, got {value!r}") from None
    if array.shape != shape:
        raise SettingsError(f"{name} must have shape {shown or shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise SettingsError(f"{name} must be finite, got {array.tolist()!r}"[:200])
    return array


def run_inputs(x0, yd, phid, p, gains, directory=None):
    """The arrays of one run, checked as both loops read them (C reads whole rows).

    ``p`` is given by name (a mapping, or :class:`twr_symbolic.parameters.Parameters`)
    or as a vector in the artefacts' :func:`~twr_symbolic.runtime.artefacts.parameter_order`.
    Returns (x0, yd (n, ·), phid (n, ·), p, (pitch gains, yaw gains)), contiguous
    floats; a :class:`SettingsError` names an array that is not finite or not of its
    shape, or a run longer than ``MAX_SAMPLES``.
    """
    if hasattr(p, "as_dict") or isinstance(p, Mapping):
        p = artefacts.parameter_vector(p, directory)
    yd = np.atleast_2d(np.asarray(yd, dtype=float))
    n = len(yd)
    if n < 1:
        raise SettingsError("a run has at least one sample")
    pitch, yaw = gains
    return (
        _array("x0", x0, (_N_STATE,)),
        _array("yd", yd, (n, _N_YD), f"(n, {_N_YD})"),
        _array("phid", np.atleast_2d(phid), (n, _N_PHID), f"(n, {_N_PHID}) with n = {n} as yd"),
        _array("p", p, (len(artefacts.parameter_order(directory)),)),
        (_array("pitch gains", pitch, (_N_PITCH,)), _array("yaw gains", yaw, (_N_YAW,))),
    )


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
    noise = settings.sensors.noise(n)
    measure, loop = _loop(settings, n, backend, directory)
    s0 = np.concatenate([x0, np.zeros(_N_LOOP - _N_STATE)])  # the axle starts at X = Y = 0
    # Before the first `delay` samples the controller sees the first measurement.
    y0 = np.array(measure(x0, noise[0], p)).ravel()
    s0 = np.concatenate([s0, np.tile(y0, settings.sensors.delay)])
    s, v = loop(s0, yd.T, phid.T, noise[None, :], p, g_pitch, g_yaw)
    states = np.vstack([s0[:_N_LOOP], np.array(s).T[:, :_N_LOOP]])
    return _trajectory(states, np.array(v).T, yd, phid, settings)


def _trajectory(states, voltages, yd, phid, settings, estimates=None) -> Trajectory:
    """The run cut at its first fall (NaN counts as one), which may be x0 itself."""
    n = len(yd)
    falls = np.flatnonzero(~(np.abs(states[:, _X["psi"]]) <= FALL_ANGLE))
    done = int(falls[0]) if len(falls) else n
    return Trajectory.from_loop(
        states, voltages, yd, phid, done, len(falls) > 0, settings.sample_period, estimates
    )


def estimated_inputs(settings: LoopSettings, p, n: int, directory=None, given=None):
    """(estimation, noise rows (n + 1, 4), mount, sensor bias (3)) of an estimated run;
    the estimation ``given``, else the recorded one."""
    chosen = given if isinstance(given, Estimation) else estimation(settings, directory)
    sensors = settings.sensors
    noise = sensors.noise_rows(n, settings.sample_period, settings.estimator)
    mount = sensor_mount(sensors, directory)
    imu = sensors.imu
    bias = np.array([imu.gyro_initial_bias, imu.accel_bias, imu.accel_bias])
    return chosen, noise, mount, bias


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
    read = _reading(sensors.estimated_counts(), "casadi", directory).map(n)
    plant = _plant(settings.plant, "casadi", directory).map(n)
    x = trajectory.x[:n].T
    v_before = np.column_stack([np.zeros(len(layout.INPUTS)), trajectory.v[: n - 1].T])
    p = np.asarray(p, dtype=float)
    xdot = plant(x, v_before, p)
    acc = sensors.imu.accel_bias + noise[1:, 1:3].T
    gyro = trajectory.estimate[:n, -1] + noise[1:, 0]
    y = read(x, xdot, p, sensor_mount(sensors, directory), gyro[None, :], acc)
    return np.array(y).T


def _run_estimated(x0, yd, phid, settings, p, gains, backend, directory, given):
    n, sensors = len(yd), settings.sensors
    chosen, noise, mount, bias = estimated_inputs(settings, p, n, directory, given)
    initial, loop = _estimated_graph(
        settings.plant, settings.controller, settings.estimator, float(settings.sample_period),
        settings.substeps, float(settings.v_max), sensors.estimated_counts(), sensors.delay, n,
        backend, directory,
    )  # fmt: skip
    p_est, e = chosen.p, chosen.constants
    z0, first = initial(x0, noise[0], noise[1], p, p_est, e, mount, bias[0], bias[1:])
    s0 = np.concatenate(
        [
            x0, np.zeros(_N_LOOP - _N_STATE), np.zeros(len(layout.INPUTS)), bias[:1],
            np.array(z0).ravel(),
            np.tile(np.concatenate([np.array(first).ravel(), np.zeros(len(layout.INPUTS))]),
                    sensors.delay),
        ]
    )  # fmt: skip
    s, v, record = loop(s0, yd.T, phid.T, noise[1:].T, p, *gains, p_est, e, mount, bias[1:])
    states = np.vstack([s0[:_N_LOOP], np.array(s).T[:, :_N_LOOP]])
    return _trajectory(states, np.array(v).T, yd, phid, settings, np.array(record).T)
