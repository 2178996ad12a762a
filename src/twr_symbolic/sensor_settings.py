"""The sensors' settings: noise, biases, resolution and the IMU's mount, as numbers.

What the sensor models (:mod:`twr_symbolic.model.sensors`), the estimators' design
(:mod:`twr_symbolic.design.estimators`) and the loops' simulated sensors
(:mod:`twr_symbolic.runtime.loop`) share, in a module that needs neither SymPy nor
CasADi. The defaults are those of a common MEMS IMU (InvenSense MPU-6050) and the LEGO
NXT motor's encoder, each with its source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import layout
from .errors import SettingsError, integer_setting, number_setting
from .parameters import Parameters

__all__ = ["STANDARD_GRAVITY", "SensorSettings"]

#: g₀ [m/s²], the unit "g" of accelerometer datasheets (not the robot's parameter g).
STANDARD_GRAVITY = 9.80665

_DEG = math.pi / 180


@dataclass(frozen=True)
class SensorSettings:
    """The sensors' errors and the IMU's mount, with the defaults of common parts.

    Noise densities are one-sided amplitude spectral densities, as datasheets give
    them; a sample carries the noise of the band up to the Nyquist frequency 1/(2h),
    i.e. a standard deviation of density · √(1 / 2h) (:meth:`measurement_std`).

    Attributes
    ----------
    gyro_noise_density
        Gyro rate noise [rad/s/√Hz]. Default 0.005 °/s/√Hz = 8.73e-5 rad/s/√Hz:
        "Rate Noise Spectral Density", InvenSense MPU-6000/MPU-6050 Product
        Specification PS-MPU-6000A-00 rev. 3.4, §6.1 (0.11 °/s rms per sample at 1 kHz).
    gyro_bias_random_walk
        Rate random walk of the gyro's bias [rad/s/√s], the bias state's process noise.
        Default 1e-4 rad/s/√s, an assumption (the datasheet gives no bias stability):
        a drift of 0.06 °/s in 100 s, of the order of Allan-variance measurements of
        MPU-6050-class gyros with some thermal drift.
    gyro_initial_bias
        The gyro's bias before any calibration [rad/s]: the simulated gyro reads
        ψ̇ + this at t = 0 (then its bias walks), and an estimator removes it by
        averaging readings at rest. Default 20 °/s = 0.349 rad/s: "Initial ZRO
        Tolerance", MPU-6050 datasheet §6.1, the worst part.
    accel_noise_density
        Accelerometer noise [m/s²/√Hz]. Default 400 µg/√Hz = 3.92e-3 m/s²/√Hz: "Power
        Spectral Density", MPU-6050 datasheet §6.2 (8.9 mg rms per sample at 1 kHz).
    accel_bias
        The accelerometer's residual zero-g offset on each of its x and z axes [m/s²],
        which the simulated accelerometer adds and no estimator can tell from a tilt
        (it costs about accel_bias / g of tilt). Default 1 mg = 9.81e-3 m/s² (0.06°),
        an assumption: the residual after the usual offset calibration at rest. An
        uncalibrated part is off by up to 50 mg = 0.490 m/s² (2.9°): "Zero-G Output,
        Initial Calibration Tolerance", MPU-6050 datasheet §6.2.
    encoder_counts
        Counts per revolution of each wheel relative to the body. Default 360: the LEGO
        NXT motor's built-in rotation sensor (1° resolution), the robot of the paper's
        parameters (NXTway-GS); quantization noise of standard deviation (2π/counts)/√12.
    imu_height, imu_forward
        The IMU's mount [m] on the body: along B.z above the axle, in [0, H], and along
        B.x, in [−D/2, D/2]. ``imu_height=None`` (default): at the body's centre of
        mass, L; ``imu_forward`` defaults to 0 (on the body's mid-plane).

    Raises
    ------
    SettingsError
        A negative or non-finite noise or bias, or encoder counts not in
        [1, ``layout.MAX_ENCODER_COUNTS``]; the mount is checked against a robot by
        :meth:`mount`.
    """

    gyro_noise_density: float = 0.005 * _DEG
    gyro_bias_random_walk: float = 1e-4
    gyro_initial_bias: float = 20 * _DEG
    accel_noise_density: float = 400e-6 * STANDARD_GRAVITY
    accel_bias: float = 1e-3 * STANDARD_GRAVITY
    encoder_counts: int = 360
    imu_height: float | None = None
    imu_forward: float = 0.0

    def __post_init__(self) -> None:
        for name, unit in (
            ("gyro_noise_density", "rad/s/sqrt(Hz)"),
            ("gyro_bias_random_walk", "rad/s/sqrt(s)"),
            ("gyro_initial_bias", "rad/s"),
            ("accel_noise_density", "m/s^2/sqrt(Hz)"),
            ("accel_bias", "m/s^2"),
        ):
            number_setting(name, getattr(self, name), 0.0, unit=unit)
        integer_setting("encoder_counts", self.encoder_counts, 1, layout.MAX_ENCODER_COUNTS)
        if self.imu_height is not None:
            number_setting("imu_height", self.imu_height, 0.0, unit="m")
        number_setting("imu_forward", self.imu_forward, unit="m")

    @property
    def encoder_quantum(self) -> float:
        """One encoder count [rad], 2π / encoder_counts."""
        return 2 * math.pi / self.encoder_counts

    def mount(self, params: Parameters) -> tuple[float, float]:
        """(imu_height, imu_forward) [m] on the robot ``params``, checked to lie in the body.

        Raises
        ------
        SettingsError
            If the mount is outside the body: imu_height not in [0, H] or
            |imu_forward| > D/2.
        """
        height = params.L if self.imu_height is None else self.imu_height
        if not 0.0 <= height <= params.H:
            raise SettingsError(
                f"imu_height must be in [0, H] = [0, {params.H:g}] m (on the body above "
                f"the axle) for the robot {params.label!r}, got {height!r}"
            )
        if abs(self.imu_forward) > params.D / 2:
            raise SettingsError(
                f"imu_forward must be in [-D/2, D/2] = [{-params.D / 2:g}, {params.D / 2:g}] m "
                f"(inside the body) for the robot {params.label!r}, got {self.imu_forward!r}"
            )
        return height, self.imu_forward

    def measurement_std(self, sample_period: float = layout.DEFAULT_SAMPLE_PERIOD) -> np.ndarray:
        """The standard deviation of each measurement's noise per sample, y's order.

        [gyro, acc, acc] density · √(1 / 2h); the encoders' (2π / counts) / √12.
        """
        h = number_setting("sample_period", sample_period, 0.0, unit="s", low_open=True)
        band = math.sqrt(1 / (2 * h))
        encoder = self.encoder_quantum / math.sqrt(12)
        return np.array(
            [
                self.gyro_noise_density * band,
                self.accel_noise_density * band,
                self.accel_noise_density * band,
                encoder,
                encoder,
            ]
        )

    def measurement_covariance(
        self, sample_period: float = layout.DEFAULT_SAMPLE_PERIOD
    ) -> np.ndarray:
        """R, 5×5 diagonal: the squares of :meth:`measurement_std` (independent sensors)."""
        return np.diag(self.measurement_std(sample_period) ** 2)
