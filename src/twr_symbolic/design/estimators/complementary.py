"""The complementary filter: the gyro's tilt pulled to the accelerometer's at low
frequency, the encoders' angles and rates."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ... import layout
from ...errors import number_setting
from ...model import sensors
from ...model.sensors import MEASUREMENT_SYMBOLS
from ...model.symbols import SYMBOLS
from ...parameters import NAMES, Parameters
from .initial import samples_at_rest
from .linear import sample_period_setting

__all__ = [
    "COMPLEMENTARY_STATE",
    "DEFAULT_CROSSOVER",
    "DEFAULT_RATE_CUTOFF",
    "ComplementaryFilter",
    "complementary_expressions",
    "complementary_filter",
]


#: The complementary filter's crossover [Hz]. The accelerometer's tilt is off by the
#: mount's acceleration / g, (R θ̈ + imu_height ψ̈) / g along B.x, which balancing makes
#: at the frequencies of the pitch dynamics: the paper robot's unstable pole is at
#: 16.4 rad/s (2.6 Hz). 0.5 Hz keeps that band to the gyro, while a gyro bias error δb
#: costs only δb / (2π · 0.5 Hz) = 0.32 s · δb of tilt.
DEFAULT_CROSSOVER = 0.5
#: The low-pass [Hz] on the encoder differences: at 1 kHz one count of 1° per sample is
#: 17 rad/s; 10 Hz takes white quantization noise down to 0.2 rad/s rms, at a lag of 16 ms.
DEFAULT_RATE_CUTOFF = 10.0

_R, _W = SYMBOLS["R"], SYMBOLS["W"]


@dataclass(frozen=True)
class ComplementaryFilter:
    """The complementary filter: its update and state estimate as SymPy expressions.

    The filter's state s = [ψ̂, b̂, e_l, e_r, ω̂_w, ω̂_φ]: the tilt [rad], the gyro's bias
    (constant, set by :meth:`initial_state`) [rad/s], the previous encoder readings [rad],
    the low-passed relative wheel rate d(θ − ψ)/dt and yaw rate [rad/s]. Per sample, with
    α = exp(−2π f_c h) and β = exp(−2π f_r h),

        ψ̂⁺ = α (ψ̂ + h (gyro_y − b̂)) + (1 − α) atan2(−acc_x, acc_z)
        ω̂_w⁺ = β ω̂_w + (1 − β) ((enc_l + enc_r) − (e_l + e_r)) / 2h
        ω̂_φ⁺ = β ω̂_φ + (1 − β) (R / W) ((enc_r − enc_l) − (e_r − e_l)) / h

    and the estimate x̂ = [(enc_l + enc_r)/2 + ψ̂⁺, ψ̂⁺, ω̂_w⁺ + gyro_y − b̂, gyro_y − b̂,
    R (enc_r − enc_l) / W, ω̂_φ⁺].

    At DC ψ̂ is the accelerometer's tilt; above f_c the integrated gyro. A rate exact
    over the sample, gyro_y − b̂ = (ψ_k − ψ_{k−1}) / h, and the true tilt from the
    accelerometer make the error decay as α^k whatever the motion; a bias error δb
    leaves α h δb / (1 − α) ≈ δb / (2π f_c).

    Attributes
    ----------
    crossover, rate_cutoff, sample_period
        f_c, f_r [Hz] and h [s].
    alpha, beta
        The coefficients above.
    state, measurements
        The symbols of s (6) and of y (:data:`twr_symbolic.model.sensors.MEASUREMENTS`).
    update
        s⁺(s, y, p), 6×1 (p: R and W).
    estimate
        x̂(s, y, p), 6×1 in :data:`twr_symbolic.layout.STATE` order, after the update.
    initial
        s_0(ȳ): from the means ȳ of samples at rest, in the symbols of
        ``measurements``: the accelerometer's tilt, the gyro's mean as bias, the
        encoders' means as the previous readings, the rates 0.
    """

    crossover: float
    rate_cutoff: float
    sample_period: float
    alpha: float
    beta: float
    state: sp.ImmutableMatrix
    measurements: sp.ImmutableMatrix
    update: sp.ImmutableMatrix
    estimate: sp.ImmutableMatrix
    initial: sp.ImmutableMatrix

    @functools.cached_property
    def _functions(self):
        p = [SYMBOLS[name] for name in NAMES]
        args = [list(self.state), list(self.measurements), p]
        both = sp.ImmutableMatrix([*self.update, *self.estimate])
        return (
            sp.lambdify(args, both, "numpy", cse=True),
            sp.lambdify([list(self.measurements), p], self.initial, "numpy"),
        )

    def initial_state(self, samples, params: Parameters) -> np.ndarray:
        """s_0 (:attr:`initial`) from samples of y (N×5) taken at rest."""
        mean = samples_at_rest(samples).mean(axis=0)
        return np.asarray(self._functions[1](mean, params.as_vector()), dtype=float).ravel()

    def step(self, s, y, params: Parameters) -> tuple[np.ndarray, np.ndarray]:
        """(s⁺, x̂) of one sample, numerically (the SymPy expressions, lambdified)."""
        out = np.asarray(self._functions[0](s, y, params.as_vector()), dtype=float).ravel()
        return out[:6], out[6:]


def complementary_filter(
    crossover: float = DEFAULT_CROSSOVER,
    sample_period: float = layout.DEFAULT_SAMPLE_PERIOD,
    rate_cutoff: float = DEFAULT_RATE_CUTOFF,
) -> ComplementaryFilter:
    """The complementary filter of ψ, with the encoders' θ, φ and their rates.

    Parameters
    ----------
    crossover
        f_c [Hz], below which the accelerometer's tilt is trusted (default
        :data:`DEFAULT_CROSSOVER`); in (0, 1 / (2h)).
    sample_period
        h [s], default ``layout.DEFAULT_SAMPLE_PERIOD``.
    rate_cutoff
        f_r [Hz] of the first-order low-pass on the encoder differences (default
        :data:`DEFAULT_RATE_CUTOFF`); in (0, 1 / (2h)).

    Returns
    -------
    ComplementaryFilter
        The update s⁺(s, y, p) and estimate x̂(s, y, p) as SymPy expressions.

    Raises
    ------
    SettingsError
        A frequency outside (0, Nyquist) or a sample period outside (0, 1] s.
    """
    h = sample_period_setting(sample_period)
    nyquist = 1 / (2 * h)
    f_c = number_setting("crossover", crossover, 0.0, nyquist, unit="Hz", low_open=True)
    f_r = number_setting("rate_cutoff", rate_cutoff, 0.0, nyquist, unit="Hz", low_open=True)
    alpha, beta = math.exp(-2 * math.pi * f_c * h), math.exp(-2 * math.pi * f_r * h)
    numbers = (sp.Float(h, 17), sp.Float(alpha, 17), sp.Float(beta, 17))
    state, update, estimate, initial = complementary_expressions(*numbers)
    return ComplementaryFilter(
        f_c, f_r, h, alpha, beta, state, MEASUREMENT_SYMBOLS, update, estimate, initial
    )


#: The complementary filter's state s = [ψ̂, b̂, e_l, e_r, ω̂_w, ω̂_φ] (:class:`ComplementaryFilter`).
COMPLEMENTARY_STATE = sp.ImmutableMatrix(
    sp.symbols("cf_psi cf_gyro_bias cf_enc_l cf_enc_r cf_wheel_rate cf_yaw_rate", real=True)
)


def complementary_expressions(h, alpha, beta):
    """(s, s⁺, x̂, s_0) of the complementary filter for h, α, β numbers or symbols.

    The equations of :class:`ComplementaryFilter`, in its state s
    (:data:`COMPLEMENTARY_STATE`), the measurement symbols and R, W: the generated filter
    takes h, α = exp(−2π f_c h) and β = exp(−2π f_r h) as inputs.
    """
    s = COMPLEMENTARY_STATE
    psi_hat, bias, prev_l, prev_r, wheel_rate, yaw_rate = s
    gyro_y, acc_x, acc_z, enc_l, enc_r = MEASUREMENT_SYMBOLS
    rate = gyro_y - bias
    tilt = alpha * (psi_hat + h * rate) + (1 - alpha) * sensors.tilt_from_accelerometer(
        acc_x, acc_z
    )
    relative = (enc_l + enc_r - prev_l - prev_r) / (2 * h)
    turning = _R / _W * (enc_r - enc_l - prev_r + prev_l) / h
    wheel_new = beta * wheel_rate + (1 - beta) * relative
    yaw_new = beta * yaw_rate + (1 - beta) * turning
    update = sp.ImmutableMatrix([tilt, bias, enc_l, enc_r, wheel_new, yaw_new])
    theta_hat, phi_hat = sensors.encoder_inverse(enc_l, enc_r, tilt)
    estimate = sp.ImmutableMatrix([theta_hat, tilt, wheel_new + rate, rate, phi_hat, yaw_new])
    initial = sp.ImmutableMatrix(
        [sensors.tilt_from_accelerometer(acc_x, acc_z), gyro_y, enc_l, enc_r, 0, 0]
    )
    return s, update, estimate, initial
