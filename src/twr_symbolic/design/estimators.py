"""State estimators from the sensor model: complementary, Kalman and extended Kalman filters.

Each reads the measurements y = [gyro_y, acc_x, acc_z, enc_l, enc_r] of
:mod:`twr_symbolic.model.sensors` (rad/s, m/s², m/s², rad, rad) once per sample period h
and estimates the state x = [θ, ψ, θ̇, ψ̇, φ, φ̇]; the two Kalman filters also the gyro's
bias, in the estimator state z = [θ, ψ, θ̇, ψ̇, φ, φ̇, gyro_bias] (:data:`ESTIMATOR_STATE`).

Timing (every filter): y_k is sampled at t_k, just before the new voltage v_k is applied,
so the voltage acting at the sample, and over the sample before it, is v_{k−1}. A step
takes (ẑ_{k−1}, y_k, v_{k−1}) to ẑ_k.

``complementary_filter``
    ψ̂ from the gyro integrated, blended with the accelerometer's tilt atan2(−acc_x,
    acc_z) at a crossover frequency; θ, φ from the encoders, the rates from their
    differences (low-passed) and the gyro. SymPy expressions of the update.
``kalman_filter``
    The steady-state discrete Kalman filter on the ``exact`` form's linearization at
    upright, augmented with the gyro's bias as a random walk; its gain from SciPy's
    discrete Riccati solver. Matrices of the step, and its SymPy expression.
``extended_kalman_model``
    The nonlinear discrete-time model (an RK4 or Euler step of the ``exact`` form) and
    measurement function, in SymPy, for the Jacobians of an EKF built in CasADi; and
    its noise covariances.
``initial_estimate``
    ẑ_0 from samples taken at rest: the accelerometer's tilt, the gyro's mean as bias.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp
from scipy.linalg import expm, solve_discrete_are

from .. import layout
from ..errors import DesignError, SettingsError, integer_setting, number_setting
from ..model import linearization, mechanics, sensors
from ..model.mechanics import EquationsOfMotion
from ..model.sensors import MEASUREMENT_SYMBOLS, SensorSettings, gyro_bias
from ..model.symbols import INPUTS, STATE, SYMBOLS
from ..parameters import NAMES, Parameters

__all__ = [
    "COMPLEMENTARY_STATE",
    "CONSTANTS",
    "DEFAULT_CROSSOVER",
    "DEFAULT_MODEL_NOISE",
    "DEFAULT_RATE_CUTOFF",
    "DEFAULT_VOLTAGE_NOISE",
    "ESTIMATOR_STATE",
    "ESTIMATOR_STATE_NAMES",
    "ComplementaryFilter",
    "ExtendedKalmanModel",
    "KalmanFilter",
    "complementary_expressions",
    "complementary_filter",
    "constant_slices",
    "design_constants",
    "discrete_model",
    "extended_kalman_model",
    "initial_covariance",
    "initial_estimate",
    "initial_estimate_expressions",
    "kalman_filter",
    "kalman_step_expression",
    "linear_measurement",
    "pack_constants",
    "process_noise",
]

#: z = [θ, ψ, θ̇, ψ̇, φ, φ̇, gyro_bias], the Kalman filters' state (rad, rad/s).
ESTIMATOR_STATE_NAMES: tuple[str, ...] = layout.ESTIMATE
ESTIMATOR_STATE = sp.ImmutableMatrix([*STATE, gyro_bias])

#: The complementary filter's crossover [Hz]. The accelerometer's tilt is off by the
#: mount's acceleration / g, (R θ̈ + imu_height ψ̈) / g along B.x, which balancing makes
#: at the frequencies of the pitch dynamics: the paper robot's unstable pole is at
#: 16.4 rad/s (2.6 Hz). 0.5 Hz keeps that band to the gyro, while a gyro bias error δb
#: costs only δb / (2π · 0.5 Hz) = 0.32 s · δb of tilt.
DEFAULT_CROSSOVER = 0.5
#: The low-pass [Hz] on the encoder differences: at 1 kHz one count of 1° per sample is
#: 17 rad/s; 10 Hz takes white quantization noise down to 0.2 rad/s rms, at a lag of 16 ms.
DEFAULT_RATE_CUTOFF = 10.0
#: The Kalman filters' process noise: white noise on each motor voltage [V/√Hz], the
#: stand-in for what the model leaves out (PWM and battery ripple, friction, the floor);
#: a tuning value, not a measured one. 0.05 V/√Hz is 1.6 V rms held over a 1 ms sample.
#: The tilt's error hardly depends on it (the accelerometer sees the disturbance it
#: makes); the wheel and yaw rates' errors grow with it.
DEFAULT_VOLTAGE_NOISE = 0.05
#: The Kalman filters' distrust of their model: white noise on the wheel and pitch rates'
#: derivatives [rad/s²/√Hz], apart from the readings (the accelerometer feels the voltage
#: disturbance above, so a filter that believes its model reads a wrong model's
#: accelerations as tilt). A tuning value, 0 by default: on the paper robot the model
#: trusted gives a tilt error of 0.02° and a quiet balance; raising it buys robustness to
#: a wrong model at the price of a noisier wheel rate, which the high-gain backstepping
#: turns into chatter (derivation/09_estimation.py measures both).
DEFAULT_MODEL_NOISE = 0.0

_R, _W = SYMBOLS["R"], SYMBOLS["W"]
_EQUILIBRIUM = {s: 0 for s in (*STATE, *INPUTS, gyro_bias)}


def _sample_period(value) -> float:
    return number_setting("sample_period", value, 0.0, 1.0, unit="s", low_open=True)


def _numeric(matrix, params: Parameters, settings: SensorSettings | None = None) -> np.ndarray:
    """A SymPy matrix in p (and the mount) as floats at ``params``."""
    values = {SYMBOLS[name]: value for name, value in params.as_dict().items()}
    if settings is not None:
        values.update(sensors.mount_substitutions(settings, params))
    return np.array(sp.ImmutableMatrix(matrix).xreplace(values).evalf(17), dtype=float)


# --- the complementary filter ------------------------------------------------------------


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
        mean = _samples(samples).mean(axis=0)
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
    h = _sample_period(sample_period)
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


# --- the linear model of the sensors and the noise ---------------------------------------


@functools.cache
def linear_measurement(
    eom: EquationsOfMotion,
) -> tuple[sp.ImmutableMatrix, sp.ImmutableMatrix, sp.ImmutableMatrix]:
    """y ≈ C z + D v + y_0 at upright: the sensor model linearized, q̈ = M⁻¹ f substituted.

    Returns
    -------
    C, D, y0
        5×7, 5×2 and 5×1 SymPy matrices in p and the mount (z: :data:`ESTIMATOR_STATE`);
        y0 = [0, 0, g, 0, 0], the upright robot's specific force.
    """
    h = sensors.measurement(eom)
    at = lambda m: m.xreplace(_EQUILIBRIUM).applyfunc(sp.factor_terms)  # noqa: E731
    return (
        sp.ImmutableMatrix(at(h.jacobian(ESTIMATOR_STATE))),
        sp.ImmutableMatrix(at(h.jacobian(INPUTS))),
        sp.ImmutableMatrix(at(h)),
    )


def process_noise(
    A,
    B,
    settings: SensorSettings,
    sample_period: float,
    voltage_noise_density: float,
    model_noise_density: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The augmented discrete model (A_d, B_d, Q, Σ_w) of z = [x, gyro_bias] over h.

    ẋ = A x + B (v + w), ḃ = w_b. The voltage disturbance w on each motor is held over
    each sample like the command (zero-order hold), of covariance
    Σ_w = (voltage_noise_density² / h) I: the same integrated disturbance as white noise
    of intensity voltage_noise_density² [V²/Hz] for any h. The bias walks by
    settings.gyro_bias_random_walk² h per sample. The model's error adds
    model_noise_density² h to θ̇ and ψ̇ per sample, uncorrelated with the readings. So
    z_k = A_d z_{k−1} + B_d (v + w) + (0, 0, w_θ̇, w_ψ̇, 0, 0, w_b) and
    Q = B_d Σ_w B_dᵀ + diag(0, 0, σ_m² h, σ_m² h, 0, 0, σ_b² h).
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    h = _sample_period(sample_period)
    n, m = B.shape
    block = np.zeros((n + 1 + m, n + 1 + m))
    block[:n, :n], block[:n, n + 1 :] = A, B
    phi = expm(block * h)
    Ad, Bd = phi[: n + 1, : n + 1], phi[: n + 1, n + 1 :]
    sigma_w = np.eye(m) * voltage_noise_density**2 / h
    Q = Bd @ sigma_w @ Bd.T
    Q[n, n] += settings.gyro_bias_random_walk**2 * h
    for rate in ("theta_dot", "psi_dot"):
        i = layout.STATE.index(rate)
        Q[i, i] += model_noise_density**2 * h
    return Ad, Bd, (Q + Q.T) / 2, sigma_w


def _require_observable(Ad: np.ndarray, C: np.ndarray) -> None:
    """PBH test: [A_d − λI; C] has full column rank at every eigenvalue λ (a DesignError)."""
    n = len(Ad)
    for value in np.linalg.eigvals(Ad):
        stacked = np.vstack([Ad - value * np.eye(n), C])
        norms = np.linalg.norm(stacked, axis=0)  # scaled: the states' units differ
        singular = np.linalg.svd(stacked / np.where(norms > 0, norms, 1), compute_uv=False)
        if np.any(norms == 0) or singular[-1] < 1e-9 * singular[0]:
            raise DesignError(
                f"the estimator's model is not observable from y = {list(sensors.MEASUREMENTS)} "
                f"(the mode of eigenvalue {value:.4g} is not seen); check the sensor "
                "settings and the parameters"
            )


def _rounded(K: np.ndarray) -> np.ndarray:
    # As design.lqr does for its gains: generated code must not depend on LAPACK's last bits.
    return np.vectorize(lambda k: float(f"{k:.12g}"))(K)


# --- the steady-state Kalman filter -------------------------------------------------------


@dataclass(frozen=True)
class KalmanFilter:
    """The steady-state discrete Kalman filter of z = [x, gyro_bias] at upright.

    Model, per sample h (the module's timing), with w the voltage disturbance held over
    the sample (:func:`process_noise`) and e the sensors' noise:

        z_k = A_d z_{k−1} + B_d (v_{k−1} + w_{k−1}) + (0, w_b),
        y_k = C z_k + D (v_{k−1} + w_{k−1}) + y0 + e_k.

    The accelerometer feels the disturbance the moment it acts, so the measurement
    noise D w + e has covariance R = R_sensors + D Σ_w Dᵀ and is correlated with the
    prediction error: N = B_d Σ_w Dᵀ. The step (predict, then correct with the steady
    gain K):

        ẑ_k = F ẑ_{k−1} + G y_k + H v_{k−1} + c,
        F = (I − K C) A_d,  G = K,  H = (I − K C) B_d − K D,  c = −K y0.

    Attributes
    ----------
    sample_period
        h [s].
    Ad, Bd, C, D, y0
        7×7, 7×2, 5×7, 5×2, 5: the discrete model and the linearized sensors.
    Q, R, N, R_sensors
        The covariances of the process noise (7×7), of the measurement noise (5×5), of
        the two (7×5), and the sensors' part of R (5×5, diagonal).
    P, P_post
        The steady-state error covariance of the prediction (the Riccati solution) and
        after the correction, P_post = P − K S Kᵀ.
    innovation
        S = C P Cᵀ + R + C N + Nᵀ Cᵀ, the covariance of y_k − C ẑ⁻ − D v − y0.
    K
        7×5, K = (P Cᵀ + N) S⁻¹ (12 significant digits).
    F, G, H, c
        The step's matrices, from the rounded K.
    """

    sample_period: float
    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    y0: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    N: np.ndarray
    R_sensors: np.ndarray
    P: np.ndarray
    P_post: np.ndarray
    innovation: np.ndarray
    K: np.ndarray
    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    c: np.ndarray

    @property
    def std(self) -> np.ndarray:
        """The steady-state error standard deviation of each entry of ẑ (after the correction)."""
        return np.sqrt(np.diag(self.P_post))

    def step(self, z, y, v) -> np.ndarray:
        """ẑ_k from ẑ_{k−1}, y_k and v_{k−1} (floats)."""
        z, y, v = (np.asarray(a, dtype=float) for a in (z, y, v))
        return self.F @ z + self.G @ y + self.H @ v + self.c

    def expression(self) -> sp.ImmutableMatrix:
        """ẑ_k as SymPy (:func:`kalman_step_expression`) with its numbers as 17-digit floats."""

        def m(a):
            rows = np.atleast_2d(a).tolist()
            return sp.ImmutableMatrix(rows).applyfunc(lambda e: sp.Float(e, 17))

        return kalman_step_expression(m(self.F), m(self.G), m(self.H), m(self.c.reshape(-1, 1)))


def kalman_step_expression(F, G, H, c) -> sp.ImmutableMatrix:
    """ẑ_k = F ẑ_{k−1} + G y_k + H v_{k−1} + c, 7×1 in :data:`ESTIMATOR_STATE`, the
    measurement symbols and ``model.symbols.INPUTS``; F, G, H, c numbers or symbols."""
    z, y, v = sp.Matrix(ESTIMATOR_STATE), sp.Matrix(MEASUREMENT_SYMBOLS), sp.Matrix(INPUTS)
    return sp.ImmutableMatrix(sp.Matrix(F) * z + sp.Matrix(G) * y + sp.Matrix(H) * v + sp.Matrix(c))


@dataclass(frozen=True)
class _LinearNoise:
    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    y0: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    N: np.ndarray
    R_sensors: np.ndarray


def _noise_densities(voltage_noise_density, model_noise_density) -> tuple[float, float]:
    q_v = number_setting(
        "voltage_noise_density", voltage_noise_density, 0.0, unit="V/sqrt(Hz)", low_open=True
    )
    q_m = number_setting("model_noise_density", model_noise_density, 0.0, unit="rad/s^2/sqrt(Hz)")
    return q_v, q_m


def _linear_noise(
    params: Parameters, settings: SensorSettings, h: float, q_v: float, form: str, q_m: float
) -> _LinearNoise:
    """The linearized model and its noise covariances (shared by the KF and the EKF)."""
    if form not in mechanics.FORMS:
        raise SettingsError(f"form must be one of {mechanics.FORMS}, got {form!r}")
    eom = mechanics.derive(form)
    linear = linearization.evaluate(linearization.linearize(eom), params)
    C_sym, D_sym, y0_sym = linear_measurement(eom)
    C, D = _numeric(C_sym, params, settings), _numeric(D_sym, params, settings)
    y0 = _numeric(y0_sym, params, settings).ravel()
    Ad, Bd, Q, sigma_w = process_noise(linear.A, linear.B, settings, h, q_v, q_m)
    R_sensors = settings.measurement_covariance(h)
    if np.any(np.diag(R_sensors) <= 0):
        raise SettingsError("every measurement needs a noise > 0 for the Kalman filter")
    R = R_sensors + D @ sigma_w @ D.T
    return _LinearNoise(Ad, Bd, C, D, y0, Q, (R + R.T) / 2, Bd @ sigma_w @ D.T, R_sensors)


def kalman_filter(
    params: Parameters,
    settings: SensorSettings | None = None,
    *,
    sample_period: float = layout.DEFAULT_SAMPLE_PERIOD,
    voltage_noise_density: float = DEFAULT_VOLTAGE_NOISE,
    model_noise_density: float = DEFAULT_MODEL_NOISE,
    form: str = "exact",
) -> KalmanFilter:
    """The steady-state Kalman filter on the linearization at upright.

    Parameters
    ----------
    params
        The robot.
    settings
        The sensors (default :class:`~twr_symbolic.model.sensors.SensorSettings`): their
        noise, the bias's random walk, and the IMU's mount.
    sample_period
        h [s].
    voltage_noise_density
        The process noise on each motor voltage [V/√Hz] (default
        :data:`DEFAULT_VOLTAGE_NOISE`); > 0.
    model_noise_density
        The model's error on the wheel and pitch accelerations [rad/s²/√Hz] (default
        :data:`DEFAULT_MODEL_NOISE`); ≥ 0.
    form
        The equations of motion linearized (``"exact"``, as the controllers are designed).

    Returns
    -------
    KalmanFilter
        P from ``scipy.linalg.solve_discrete_are`` on the dual problem, with the
        cross-covariance: (a, b, q, r, s) = (A_dᵀ, Cᵀ, Q, R + C N + Nᵀ Cᵀ, A_d N).

    Raises
    ------
    SettingsError
        Bad sample period, noise or form, or the IMU outside the body.
    DesignError
        The model not observable from y, or a Riccati solution that is not positive
        definite.
    """
    settings = SensorSettings() if settings is None else settings
    h = _sample_period(sample_period)
    q_v, q_m = _noise_densities(voltage_noise_density, model_noise_density)
    m = _linear_noise(params, settings, h, q_v, form, q_m)
    _require_observable(m.Ad, m.C)
    r = m.R + m.C @ m.N + m.N.T @ m.C.T
    P = solve_discrete_are(m.Ad.T, m.C.T, m.Q, (r + r.T) / 2, s=m.Ad @ m.N)
    P = (P + P.T) / 2
    if np.linalg.eigvalsh(P).min() <= 0:
        raise DesignError("the Kalman filter's Riccati solution is not positive definite")
    innovation = m.C @ P @ m.C.T + r
    K = _rounded(np.linalg.solve(innovation, (P @ m.C.T + m.N).T).T)
    correction = np.eye(len(m.Ad)) - K @ m.C
    # Joseph's form, with the cross-covariance: symmetric and ⪰ 0 to rounding.
    P_post = (
        correction @ P @ correction.T + K @ m.R @ K.T
        - correction @ m.N @ K.T - K @ m.N.T @ correction.T
    )  # fmt: skip
    return KalmanFilter(
        sample_period=h, Ad=m.Ad, Bd=m.Bd, C=m.C, D=m.D, y0=m.y0, Q=m.Q, R=m.R, N=m.N,
        R_sensors=m.R_sensors, P=P, P_post=(P_post + P_post.T) / 2, innovation=innovation,
        K=K, F=correction @ m.Ad, G=K, H=correction @ m.Bd - K @ m.D, c=-K @ m.y0,
    )  # fmt: skip


# --- the initialisation -------------------------------------------------------------------


def _samples(samples) -> np.ndarray:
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
    mean = _samples(samples).mean(axis=0)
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
    std = settings.measurement_std(_sample_period(sample_period))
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


# --- the extended Kalman filter -----------------------------------------------------------


@dataclass(frozen=True)
class ExtendedKalmanModel:
    """The EKF's nonlinear model in SymPy, and its noise covariances (floats).

    Attributes
    ----------
    sample_period, method, substeps
        h [s]; ``"rk4"`` or ``"euler"``, and the integration steps per sample.
    definitions
        ((symbol, expression), …): the integrator's stages in order, each in z, v, p and
        the earlier stages (``codegen.export.to_casadi(..., definitions=...)`` takes them).
    transition
        z_k = f_d(z_{k−1}, v_{k−1}, p), 7×1 in z (:data:`ESTIMATOR_STATE`), v, p and the
        stage symbols; the bias is carried over (its random walk is in Q).
    measurement
        y_k = h(z_k, v_{k−1}, p, mount), 5×1 (:func:`twr_symbolic.model.sensors.measurement`
        with the ``exact`` accelerations), in z, v, p and :data:`sensors.MOUNT`.
    mount
        {imu_height: value, imu_forward: value} [m] of the settings on the robot.
    Q, R, N, P0
        The noise covariances of :class:`KalmanFilter`, taken at upright: process
        (7×7), measurement (5×5, the sensors' and the disturbance's D Σ_w Dᵀ), their
        cross-covariance (7×5); and the initial covariance (7×7,
        :func:`initial_covariance`).
    """

    sample_period: float
    method: str
    substeps: int
    definitions: tuple[tuple[sp.Symbol, sp.Expr], ...]
    transition: sp.ImmutableMatrix
    measurement: sp.ImmutableMatrix
    mount: dict
    Q: np.ndarray
    R: np.ndarray
    N: np.ndarray
    P0: np.ndarray

    def transition_expanded(self) -> sp.ImmutableMatrix:
        """f_d with the stages substituted: in z, v and p alone."""
        return _expand(self.transition, self.definitions)


def _expand(expr, definitions: Sequence[tuple[sp.Symbol, sp.Expr]]):
    values: dict = {}
    for symbol, value in definitions:
        values[symbol] = sp.sympify(value).xreplace(values)
    return sp.ImmutableMatrix(expr).xreplace(values)


def discrete_model(
    eom: EquationsOfMotion,
    sample_period: float = layout.DEFAULT_SAMPLE_PERIOD,
    method: str = "rk4",
    substeps: int = 1,
) -> tuple[tuple[tuple[sp.Symbol, sp.Expr], ...], sp.ImmutableMatrix]:
    """(stages, x_k): ``substeps`` RK4 or Euler steps of ẋ = F(x, v) over h, v held.

    The stages are named k{step}_{stage}_{i} (RK4) or k{step}_{i} (Euler), the state
    between RK4 substeps x{step}_{i}; x_k is 6×1 in the state, v, p and the stages. The
    zero-order hold keeps v constant over h.

    Raises
    ------
    SettingsError
        An unknown method, substeps not in [1, 64] or a bad sample period.
    """
    h = _sample_period(sample_period)
    n = integer_setting("substeps", substeps, 1, 64)
    if method not in ("rk4", "euler"):
        raise SettingsError(f"method must be 'rk4' or 'euler', got {method!r}")
    F = eom.state_derivative
    dt = sp.Float(h / n, 17)
    definitions: list[tuple[sp.Symbol, sp.Expr]] = []
    x = sp.Matrix(STATE)

    def stage(name: str, at: sp.Matrix) -> sp.Matrix:
        names = sp.symbols(f"{name}_0:{len(STATE)}", real=True)
        values = F.xreplace(dict(zip(STATE, at)))
        definitions.extend(zip(names, values))
        return sp.Matrix(names)

    for j in range(n):
        if method == "euler":
            x = x + dt * stage(f"k{j}", x)
            continue
        k1 = stage(f"k{j}_1", x)
        k2 = stage(f"k{j}_2", x + dt / 2 * k1)
        k3 = stage(f"k{j}_3", x + dt / 2 * k2)
        k4 = stage(f"k{j}_4", x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if j < n - 1:  # the next step starts from a named state: stages stay small
            names = sp.symbols(f"x{j + 1}_0:{len(STATE)}", real=True)
            definitions.extend(zip(names, x))
            x = sp.Matrix(names)
    return tuple(definitions), sp.ImmutableMatrix(x)


def extended_kalman_model(
    params: Parameters,
    settings: SensorSettings | None = None,
    *,
    sample_period: float = layout.DEFAULT_SAMPLE_PERIOD,
    method: str = "rk4",
    substeps: int = 1,
    voltage_noise_density: float = DEFAULT_VOLTAGE_NOISE,
    model_noise_density: float = DEFAULT_MODEL_NOISE,
    n_samples: int = layout.INITIAL_SAMPLES,
) -> ExtendedKalmanModel:
    """The EKF on the ``exact`` form: discrete model, measurement function, covariances.

    Parameters
    ----------
    params
        The robot (for the covariances and the mount; the expressions keep p symbolic).
    settings
        The sensors (default :class:`~twr_symbolic.model.sensors.SensorSettings`).
    sample_period, method, substeps
        The integrator of :func:`discrete_model`.
    voltage_noise_density, model_noise_density
        The process noise [V/√Hz] and the model's [rad/s²/√Hz], as for
        :func:`kalman_filter`.
    n_samples
        Of the initialisation at rest, for P0.

    Returns
    -------
    ExtendedKalmanModel
        An EKF step from (ẑ, P) with v = v_{k−1} and y = y_k is then:
        ẑ⁻ = f_d(ẑ, v), P⁻ = A P Aᵀ + Q with A = ∂f_d/∂z at (ẑ, v);
        C = ∂h/∂z at (ẑ⁻, v), S = C P⁻ Cᵀ + R + C N + Nᵀ Cᵀ, K = (P⁻ Cᵀ + N) S⁻¹;
        ẑ = ẑ⁻ + K (y − h(ẑ⁻, v)) and, in Joseph's form with L = I − K C (the short
        form P⁻ − K S Kᵀ loses its sign to rounding here: the accelerometer nearly
        measures the disturbance, so P is close to singular),
        P = L P⁻ Lᵀ + K R Kᵀ − L N Kᵀ − K Nᵀ Lᵀ.
    """
    settings = SensorSettings() if settings is None else settings
    h = _sample_period(sample_period)
    q_v, q_m = _noise_densities(voltage_noise_density, model_noise_density)
    eom = mechanics.derive("exact")
    definitions, x_next = discrete_model(eom, h, method, substeps)
    noise = _linear_noise(params, settings, h, q_v, "exact", q_m)
    return ExtendedKalmanModel(
        sample_period=h,
        method=method,
        substeps=substeps,
        definitions=definitions,
        transition=sp.ImmutableMatrix([*x_next, gyro_bias]),
        measurement=sensors.measurement(eom),
        mount=sensors.mount_substitutions(settings, params),
        Q=noise.Q,
        R=noise.R,
        N=noise.N,
        P0=initial_covariance(params, settings, n_samples=n_samples, sample_period=h),
    )


# --- the constants of the generated estimators ---------------------------------------------

#: The constants e of each generated estimator, in the order of the vector: (name, shape),
#: matrices column-major (as CasADi stores them). The complementary filter: h [s] and the
#: two frequencies [Hz]; the Kalman filter: the h it was designed for and its step's
#: matrices; the EKF: h, the IMU's mount [m], the noise covariances and the initial
#: covariance.
CONSTANTS: dict[str, tuple[tuple[str, tuple[int, ...]], ...]] = {
    "complementary": (("h", ()), ("crossover", ()), ("rate_cutoff", ())),
    "kalman": (("h", ()), ("F", (7, 7)), ("G", (7, 5)), ("H", (7, 2)), ("c", (7,))),
    "ekf": (("h", ()), ("mount", (2,)), ("Q", (7, 7)), ("R", (5, 5)), ("N", (7, 5)),
            ("P0", (7, 7))),
}  # fmt: skip


def constant_slices(estimator: str) -> dict[str, tuple[slice, tuple[int, ...]]]:
    """Where each constant of ``estimator`` lies in e: name → (slice, shape)."""
    slices, start = {}, 0
    for name, shape in CONSTANTS[estimator]:
        size = math.prod(shape)
        slices[name] = (slice(start, start + size), shape)
        start += size
    return slices


def pack_constants(estimator: str, values: dict) -> np.ndarray:
    """e of ``estimator`` from its constants by name (:data:`CONSTANTS`), column-major."""
    parts = []
    for name, shape in CONSTANTS[estimator]:
        value = np.asarray(values[name], dtype=float)
        if value.shape != shape:
            raise ValueError(f"{estimator} constant {name}: shape {value.shape}, not {shape}")
        parts.append(value.ravel(order="F"))
    return np.concatenate(parts)


def design_constants(
    estimator: str,
    params: Parameters,
    settings: SensorSettings | None = None,
    *,
    sample_period: float = layout.DEFAULT_SAMPLE_PERIOD,
    crossover: float = DEFAULT_CROSSOVER,
    rate_cutoff: float = DEFAULT_RATE_CUTOFF,
    voltage_noise_density: float = DEFAULT_VOLTAGE_NOISE,
    model_noise_density: float = DEFAULT_MODEL_NOISE,
) -> np.ndarray:
    """e of a generated estimator designed for the robot ``params`` and the sensors.

    What regeneration records for each estimator (manifest ``default_inputs``, with the
    default sensors); call it to design for other sensors or tunings, and give the result
    to the loops.
    """
    settings = SensorSettings() if settings is None else settings
    h = _sample_period(sample_period)
    if estimator == "complementary":
        cf = complementary_filter(crossover, h, rate_cutoff)
        values = {"h": h, "crossover": cf.crossover, "rate_cutoff": cf.rate_cutoff}
    elif estimator == "kalman":
        kf = kalman_filter(
            params, settings, sample_period=h, voltage_noise_density=voltage_noise_density,
            model_noise_density=model_noise_density,
        )  # fmt: skip
        values = {"h": h, "F": kf.F, "G": kf.G, "H": kf.H, "c": kf.c}
    elif estimator == "ekf":
        q_v, q_m = _noise_densities(voltage_noise_density, model_noise_density)
        noise = _linear_noise(params, settings, h, q_v, "exact", q_m)
        values = {
            "h": h, "mount": settings.mount(params), "Q": noise.Q, "R": noise.R, "N": noise.N,
            "P0": initial_covariance(
                params, settings, n_samples=layout.INITIAL_SAMPLES, sample_period=h
            ),
        }  # fmt: skip
    else:
        raise SettingsError(
            f"unknown estimator {estimator!r} (expected one of {', '.join(CONSTANTS)})"
        )
    return pack_constants(estimator, values)
