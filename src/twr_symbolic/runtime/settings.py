"""What a closed-loop run is: its settings, its sensors, its result.

:class:`LoopSettings` (the plant, the controller, the timing and limits, the estimator)
with its :class:`Sensors` (what the controller sees instead of the true state), the
:class:`Estimation` an estimator runs with, and the :class:`Trajectory` a run gives.
Every engine takes and returns these: the CasADi loop (:mod:`~twr_symbolic.runtime.loop`),
the C loop (:mod:`~twr_symbolic.runtime.cloop`) and the physics engine's
(:mod:`twr_symbolic.physics.loop`). Every value is checked when a record is made.

Defaults: h = 1 ms (1 kHz, a usual IMU rate; the fastest closed-loop poles are at
about 20 rad/s, so the hold's h/2 delay is negligible) and 2 RK4 substeps (the
fastest open-loop pole of the plant is −241 s⁻¹: λ·h/2 = 0.12, well inside RK4's
accuracy region).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import layout
from ..errors import SettingsError, integer_setting, number_setting
from ..hardware import Driver
from ..layout import (
    CONTROLLERS,
    DEFAULT_SAMPLE_PERIOD,
    DEFAULT_SUBSTEPS,
    DEFAULT_V_MAX,
    ESTIMATORS,
    MAX_DELAY,
    MAX_ENCODER_COUNTS,
    MAX_SAMPLES,
    PHYSICS_PLANTS,
    PLANTS,
)
from ..sensor_settings import SensorSettings

__all__ = [
    "Driver",
    "Estimation",
    "LoopSettings",
    "SensorSettings",
    "Sensors",
    "Trajectory",
    "generated_plant",
]

_N_STATE, _N_NOISE = len(layout.STATE), len(layout.NOISE)
_GYRO_NOISE = layout.NOISE.index("gyro_y")
_IMU_NOISE = [layout.NOISE.index(name) for name in layout.IMU]  # white noise of each IMU axis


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
            rows[1:, _GYRO_NOISE] = self.noise(n)
            return rows
        if self.gyro_noise:
            raise SettingsError(
                "gyro_noise is the noise on the true ψ̇ without an estimator; an estimator "
                "reads the sensors of Sensors.imu (set gyro_noise_density there)"
            )
        imu, h = self.imu, sample_period
        measured = dict(zip(layout.MEASUREMENTS, imu.measurement_std(h)))
        walk = imu.gyro_bias_random_walk * np.sqrt(h)
        std = np.array(
            [walk if name == "gyro_bias_walk" else measured[name] for name in layout.NOISE]
        )
        draws = np.random.default_rng(self.seed).standard_normal((n + 1, _N_NOISE))
        rows[1:] = draws[1:] * std
        at_rest = _IMU_NOISE  # the mean of INITIAL_SAMPLES readings: no bias walk yet
        rows[0, at_rest] = draws[0, at_rest] * std[at_rest] / np.sqrt(layout.INITIAL_SAMPLES)
        return rows

    def estimated_counts(self) -> int:
        """The encoders' resolution with an estimator."""
        return self.imu.encoder_counts if self.encoder_counts is None else self.encoder_counts


@dataclass(frozen=True)
class LoopSettings:
    """The plant, the controller and the loop's timing and limits.

    ``plant`` is a generated form (:data:`PLANTS`) or a physics engine's model
    (:data:`PHYSICS_PLANTS`, which :func:`twr_symbolic.physics.run` runs). The voltages
    the controller commands (clipped to ±``v_max``, the supply) reach the plant through
    the motor ``driver`` (:class:`~twr_symbolic.hardware.Driver`: its PWM steps and
    deadband; ideal by default); the estimator is given the commanded ones, as on a robot.
    """

    plant: str = "exact"
    controller: str = "backstepping"
    sample_period: float = DEFAULT_SAMPLE_PERIOD
    substeps: int = DEFAULT_SUBSTEPS
    v_max: float = DEFAULT_V_MAX
    sensors: Sensors = field(default_factory=Sensors)
    estimator: str = "none"
    driver: Driver = field(default_factory=Driver)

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
        if not isinstance(self.driver, Driver):
            raise SettingsError(f"driver must be a Driver, got {self.driver!r}")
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
