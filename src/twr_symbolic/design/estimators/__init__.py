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

The modules, one filter each on a common ground:

``linear``         the Kalman filters' state, the sensors linearized, the process and
                   measurement noise, the observability test
``initial``        the start from readings at rest and its covariance
``complementary``  the complementary filter
``kalman``         the steady-state Kalman filter
``ekf``            the extended Kalman filter's model
``constants``      the constants e of the generated estimators, designed and packed in
                   the layout's order (``layout.ESTIMATOR_CONSTANTS``)
"""

from ...layout import ESTIMATOR_CONSTANTS as CONSTANTS
from ...layout import estimator_constant_slices as constant_slices
from . import complementary, constants, ekf, initial, kalman, linear
from .complementary import (
    COMPLEMENTARY_STATE,
    DEFAULT_CROSSOVER,
    DEFAULT_RATE_CUTOFF,
    ComplementaryFilter,
    complementary_expressions,
    complementary_filter,
)
from .constants import design_constants, pack_constants
from .ekf import ExtendedKalmanModel, discrete_model, extended_kalman_model
from .initial import initial_covariance, initial_estimate, initial_estimate_expressions
from .kalman import KalmanFilter, kalman_filter, kalman_step_expression
from .linear import (
    DEFAULT_MODEL_NOISE,
    DEFAULT_VOLTAGE_NOISE,
    ESTIMATOR_STATE,
    ESTIMATOR_STATE_NAMES,
    linear_measurement,
    process_noise,
    require_observable,
)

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
    "complementary",
    "complementary_expressions",
    "complementary_filter",
    "constant_slices",
    "constants",
    "design_constants",
    "discrete_model",
    "ekf",
    "extended_kalman_model",
    "initial",
    "initial_covariance",
    "initial_estimate",
    "initial_estimate_expressions",
    "kalman",
    "kalman_filter",
    "kalman_step_expression",
    "linear",
    "linear_measurement",
    "pack_constants",
    "process_noise",
    "require_observable",
]
