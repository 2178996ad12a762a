"""The extended Kalman filter's model: an RK4 step of the ``exact`` form, the sensors, the
noise (its step is built in CasADi, :mod:`twr_symbolic.codegen.estimation`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ... import layout
from ...errors import SettingsError, integer_setting
from ...model import mechanics, sensors
from ...model.mechanics import EquationsOfMotion
from ...model.sensors import SensorSettings, gyro_bias
from ...model.symbols import STATE
from ...parameters import Parameters
from .initial import initial_covariance
from .linear import (
    DEFAULT_MODEL_NOISE,
    DEFAULT_VOLTAGE_NOISE,
    linear_noise,
    noise_densities,
    sample_period_setting,
)

__all__ = ["ExtendedKalmanModel", "discrete_model", "extended_kalman_model"]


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
    h = sample_period_setting(sample_period)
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
        P = L P⁻ Lᵀ + K R Kᵀ − L N Kᵀ − K Nᵀ Lᵀ, which the generated step computes
        expanded, P⁻ − K Bᵀ − B Kᵀ + K S Kᵀ with B = P⁻ Cᵀ + N (equal for any K).
    """
    settings = SensorSettings() if settings is None else settings
    h = sample_period_setting(sample_period)
    q_v, q_m = noise_densities(voltage_noise_density, model_noise_density)
    eom = mechanics.derive("exact")
    definitions, x_next = discrete_model(eom, h, method, substeps)
    noise = linear_noise(params, settings, h, q_v, "exact", q_m)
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
