"""The estimators' common ground: their state, the sensors linearized, the noise.

The Kalman filters' state z = [x, gyro_bias] (:data:`ESTIMATOR_STATE`); the sensor model
linearized at upright (:func:`linear_measurement`); the discrete model with its process
noise (:func:`process_noise`) and the measurement noise (:func:`linear_noise`), shared by
the steady-state Kalman filter and the EKF; the observability test every linear filter
passes first (:func:`require_observable`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import sympy as sp
from scipy.linalg import expm

from ... import layout
from ...errors import DesignError, SettingsError, number_setting
from ...model import linearization, mechanics, sensors
from ...model.mechanics import EquationsOfMotion
from ...model.sensors import SensorSettings, gyro_bias
from ...model.symbols import INPUTS, STATE, SYMBOLS
from ...parameters import Parameters

__all__ = [
    "DEFAULT_MODEL_NOISE",
    "DEFAULT_VOLTAGE_NOISE",
    "ESTIMATOR_STATE",
    "ESTIMATOR_STATE_NAMES",
    "LinearNoise",
    "linear_measurement",
    "linear_noise",
    "noise_densities",
    "process_noise",
    "require_observable",
    "rounded",
    "sample_period_setting",
]

#: z = [θ, ψ, θ̇, ψ̇, φ, φ̇, gyro_bias], the Kalman filters' state (rad, rad/s).
ESTIMATOR_STATE_NAMES: tuple[str, ...] = layout.ESTIMATE
ESTIMATOR_STATE = sp.ImmutableMatrix([*STATE, gyro_bias])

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


_EQUILIBRIUM = {s: 0 for s in (*STATE, *INPUTS, gyro_bias)}


def sample_period_setting(value) -> float:
    """A sample period h checked: in (0, 1] s."""
    return number_setting("sample_period", value, 0.0, 1.0, unit="s", low_open=True)


def _numeric(matrix, params: Parameters, settings: SensorSettings | None = None) -> np.ndarray:
    """A SymPy matrix in p (and the mount) as floats at ``params``."""
    values = {SYMBOLS[name]: value for name, value in params.as_dict().items()}
    if settings is not None:
        values.update(sensors.mount_substitutions(settings, params))
    return np.array(sp.ImmutableMatrix(matrix).xreplace(values).evalf(17), dtype=float)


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
    h = sample_period_setting(sample_period)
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


def require_observable(Ad: np.ndarray, C: np.ndarray) -> None:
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


def rounded(K: np.ndarray) -> np.ndarray:
    """K to 12 significant digits."""
    # As design.lqr does for its gains: generated code must not depend on LAPACK's last bits.
    return np.vectorize(lambda k: float(f"{k:.12g}"))(K)


@dataclass(frozen=True)
class LinearNoise:
    """The linearized model at upright and its noise covariances (:func:`linear_noise`)."""

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    y0: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    N: np.ndarray
    R_sensors: np.ndarray


def noise_densities(voltage_noise_density, model_noise_density) -> tuple[float, float]:
    """The process noise densities, checked: the voltage's (> 0) and the model's (≥ 0)."""
    q_v = number_setting(
        "voltage_noise_density", voltage_noise_density, 0.0, unit="V/sqrt(Hz)", low_open=True
    )
    q_m = number_setting("model_noise_density", model_noise_density, 0.0, unit="rad/s^2/sqrt(Hz)")
    return q_v, q_m


def linear_noise(
    params: Parameters, settings: SensorSettings, h: float, q_v: float, form: str, q_m: float
) -> LinearNoise:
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
    return LinearNoise(Ad, Bd, C, D, y0, Q, (R + R.T) / 2, Bd @ sigma_w @ D.T, R_sensors)
