"""An estimator's start: its state from readings taken at rest, and how sure it is."""

from __future__ import annotations

import numpy as np
import sympy as sp

from ... import layout
from ...errors import SettingsError, integer_setting
from ...model import sensors
from ...model.sensors import MEASUREMENT_SYMBOLS, SensorSettings
from ...model.symbols import SYMBOLS
from ...parameters import Parameters
from .linear import sample_period_setting

__all__ = [
    "initial_covariance",
    "initial_estimate",
    "initial_estimate_expressions",
    "samples_at_rest",
]

_R, _W = SYMBOLS["R"], SYMBOLS["W"]


def samples_at_rest(samples) -> np.ndarray:
    samples = np.atleast_2d(np.asarray(samples, dtype=float))
    if samples.ndim != 2 or samples.shape[1] != len(sensors.MEASUREMENTS) or not len(samples):
        raise SettingsError(
            f"samples must be N×{len(sensors.MEASUREMENTS)} (y = {list(sensors.MEASUREMENTS)}), "
            f"got shape {samples.shape}"
        )
    if not np.all(np.isfinite(samples)):
        raise SettingsError("samples must be finite")
    return samples


def initial_estimate_expressions() -> sp.ImmutableMatrix:
    """ẑ_0(ȳ, p), 7×1: the means ȳ of samples at rest, in the measurement symbols.

    ψ = atan2(−acc_x, acc_z) (exact at rest), θ = (enc_l + enc_r)/2 + ψ,
    φ = R (enc_r − enc_l) / W, the rates 0, the bias the gyro's mean.
    """
    gyro_y, acc_x, acc_z, enc_l, enc_r = MEASUREMENT_SYMBOLS
    tilt = sensors.tilt_from_accelerometer(acc_x, acc_z)
    theta, phi = sensors.encoder_inverse(enc_l, enc_r, tilt)
    return sp.ImmutableMatrix([theta, tilt, 0, 0, phi, 0, gyro_y])


def initial_estimate(samples, params: Parameters) -> np.ndarray:
    """ẑ_0 (7) from samples of y (N×5) taken with the robot held at rest.

    A short average suffices: with the default sensors 200 samples (0.2 s at 1 kHz) leave
    the bias 1.4e-4 rad/s and the tilt 6e-4 rad of noise (the accelerometer's bias aside).
    """
    mean = samples_at_rest(samples).mean(axis=0)
    values = dict(zip(MEASUREMENT_SYMBOLS, mean))
    values.update({_R: params.R, _W: params.W})
    return np.array(initial_estimate_expressions().xreplace(values).evalf(17), dtype=float).ravel()


def initial_covariance(
    params: Parameters,
    settings: SensorSettings | None = None,
    *,
    n_samples: int = layout.INITIAL_SAMPLES,
    sample_period: float = layout.DEFAULT_SAMPLE_PERIOD,
) -> np.ndarray:
    """P_0 (7×7) of :func:`initial_estimate` over ``n_samples`` at rest.

    ψ: the accelerometer's noise averaged and its bias, over g; θ: ψ's (the two are
    correlated: θ = encoders + ψ) and the encoders'; φ: the encoders' through R / W; the
    rates: one gyro sample's noise (the robot is held still, to that accuracy); the bias:
    the gyro's noise averaged.
    """
    settings = SensorSettings() if settings is None else settings
    n = integer_setting("n_samples", n_samples, 1)
    std = settings.measurement_std(sample_period_setting(sample_period))
    tilt = (std[1] ** 2 / n + settings.accel_bias**2) / params.g**2
    encoder = std[3] ** 2
    rate = std[0] ** 2
    P0 = np.diag(
        [
            tilt + encoder / 2,
            tilt,
            rate,
            rate,
            2 * encoder * (params.R / params.W) ** 2,
            rate,
            std[0] ** 2 / n,
        ]
    )
    P0[0, 1] = P0[1, 0] = tilt
    return P0
