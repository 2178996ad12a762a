"""The steady-state Kalman filter at upright, with the gyro's bias, from SciPy's Riccati."""

from __future__ import annotations

from dataclasses import dataclass

import mpmath
import numpy as np
import sympy as sp
from scipy.linalg import solve_discrete_are

from ... import layout
from ...errors import DesignError
from ...model.sensors import MEASUREMENT_SYMBOLS, SensorSettings
from ...model.symbols import INPUTS
from ...parameters import Parameters
from .. import riccati
from .linear import (
    DEFAULT_MODEL_NOISE,
    DEFAULT_VOLTAGE_NOISE,
    ESTIMATOR_STATE,
    linear_noise,
    noise_densities,
    require_observable,
    rounded,
    sample_period_setting,
)

__all__ = ["KalmanFilter", "kalman_filter", "kalman_step_expression"]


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
        cross-covariance: (a, b, q, r, s) = (A_dᵀ, Cᵀ, Q, R + C N + Nᵀ Cᵀ, A_d N),
        polished in extended precision (:mod:`twr_symbolic.design.riccati`), and the
        step's matrices computed at that precision and rounded once, so that the
        generated constants are the same on every machine.

    Raises
    ------
    SettingsError
        Bad sample period, noise or form, or the IMU outside the body.
    DesignError
        The model not observable from y, or a Riccati solution that is not positive
        definite.
    """
    settings = SensorSettings() if settings is None else settings
    h = sample_period_setting(sample_period)
    q_v, q_m = noise_densities(voltage_noise_density, model_noise_density)
    m = linear_noise(params, settings, h, q_v, form, q_m)
    require_observable(m.Ad, m.C)
    r = m.R + m.C @ m.N + m.N.T @ m.C.T
    r = (r + r.T) / 2
    dual = (m.Ad.T, m.C.T, m.Q, r, m.Ad @ m.N)
    P_mp = riccati.polished_dare(*dual, solve_discrete_are(*dual[:4], s=dual[4]))
    P = riccati.as_floats(P_mp)
    if np.linalg.eigvalsh(P).min() <= 0:
        raise DesignError("the Kalman filter's Riccati solution is not positive definite")
    innovation = m.C @ P @ m.C.T + r
    K, F, H, c = _step_matrices(P_mp, m, r)
    correction = np.eye(len(m.Ad)) - K @ m.C
    # Joseph's form, with the cross-covariance: symmetric and ⪰ 0 to rounding.
    P_post = (
        correction @ P @ correction.T + K @ m.R @ K.T
        - correction @ m.N @ K.T - K @ m.N.T @ correction.T
    )  # fmt: skip
    return KalmanFilter(
        sample_period=h, Ad=m.Ad, Bd=m.Bd, C=m.C, D=m.D, y0=m.y0, Q=m.Q, R=m.R, N=m.N,
        R_sensors=m.R_sensors, P=P, P_post=(P_post + P_post.T) / 2, innovation=innovation,
        K=K, F=F, G=K, H=H, c=c,
    )  # fmt: skip


def _step_matrices(P, m, r) -> tuple[np.ndarray, ...]:
    """K (12 digits), F, H and c from the polished P, in ``mpmath`` and rounded once: the
    same doubles on every machine."""
    with mpmath.workdps(riccati.DIGITS):
        C, N, Ad, Bd, D = (mpmath.matrix(x.tolist()) for x in (m.C, m.N, m.Ad, m.Bd, m.D))
        innovation = C * P * C.T + mpmath.matrix(r.tolist())
        K = rounded(riccati.as_floats(riccati.solve(innovation.T, (P * C.T + N).T).T))
        K_mp = mpmath.matrix(K.tolist())
        correction = mpmath.eye(Ad.rows) - K_mp * C
        F, H = correction * Ad, correction * Bd - K_mp * D
        c = -K_mp * mpmath.matrix(m.y0.tolist())
    return K, riccati.as_floats(F), riccati.as_floats(H), riccati.as_floats(c).ravel()
