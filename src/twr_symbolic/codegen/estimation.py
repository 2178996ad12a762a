"""The generated sensors and estimators.

* ``twr_sensors(x, xdot, p, mount) -> y``: the IMU and encoder readings of
  :mod:`twr_symbolic.model.sensors` without bias or noise, the accelerations taken from
  ``xdot``, so that a loop gets them from whichever plant it integrates.
* For each estimator of ``layout.ESTIMATORS`` the pair ``twr_<name>_init(y, p, e) -> z``
  (from the mean y of readings at rest) and ``twr_<name>_step(z, y, v, p, e) -> (z,
  x_hat)`` (one sample: its readings y, the voltages v applied over the sample before),
  e the estimator's constants (``layout.ESTIMATOR_CONSTANTS``, recorded
  in the manifest for the design robot and the default sensors).

The complementary filter and the Kalman filter's step and initialisation come from
their SymPy expressions; the EKF is composed in CasADi from the generated ``exact``
plant and ``twr_sensors``, its Jacobians by CasADi's algorithmic differentiation. Its
state z = [ẑ (7), P's lower triangle column by column (28)]: P is symmetric, so only
that half is computed (the step's operations almost halved against the full matrix).
"""

from __future__ import annotations

import casadi as ca
import sympy as sp

from .. import layout
from ..design import estimators
from ..model import mechanics, sensors
from ..model.symbols import INPUTS, STATE, SYMBOLS
from .sx import Argument, Exported, named_column, to_casadi

__all__ = ["estimator_functions", "sensor_function"]

_N_Z = len(estimators.ESTIMATOR_STATE)  # [x, gyro_bias]
_N_Y = len(layout.MEASUREMENTS)

# The accelerations are entries 2, 3 and 5 of xdot = [θ̇, ψ̇, θ̈, ψ̈, φ̇, φ̈].
_XDOT = tuple(
    mechanics.q_ddot[["theta_dot", "psi_dot", "phi_dot"].index(name)]
    if name.endswith("_dot")
    else sp.Symbol(f"xdot_{name}", real=True)
    for name in layout.STATE
)


_STEP = "(z, y_k, v_(k-1)) -> (z_next, x_hat = [x, gyro_bias] estimated)"


def _params() -> Argument:
    order = layout.PARAMETERS
    return Argument("p", tuple(SYMBOLS[k] for k in order), "parameters, " + " ".join(order))


def _constants(estimator: str) -> tuple[Argument, dict]:
    """The slot e of ``estimator`` and its constants as SymPy matrices of its symbols."""
    slices = layout.estimator_constant_slices(estimator)
    size = max(part.stop for part, _ in slices.values())
    entries = sp.symbols(f"e_{estimator}_0:{size}", real=True)
    named = {}
    for name, (part, shape) in slices.items():
        values = entries[part]
        if len(shape) == 2:
            named[name] = sp.Matrix(shape[1], shape[0], values).T  # column-major
        elif shape:
            named[name] = sp.Matrix(values)
        else:
            named[name] = values[0]
    return Argument("e", tuple(entries), _constants_doc(estimator)), named


def _constants_doc(estimator: str) -> str:
    shapes = layout.ESTIMATOR_CONSTANTS[estimator]
    named = ", ".join(f"{n}{list(s) if s else ''}" for n, s in shapes)
    return f"e = [{named}] (matrices column-major)"


def sensor_function() -> Exported:
    """``twr_sensors(x, xdot, p, mount) -> y``: the clean readings of ``layout.MEASUREMENTS``."""
    y = sensors.measurement().xreplace({sensors.gyro_bias: 0})
    inputs = [
        Argument("x", tuple(STATE)),
        Argument("xdot", _XDOT),
        _params(),
        Argument("mount", sensors.MOUNT),
    ]
    doc = (
        "y = [" + ", ".join(layout.MEASUREMENTS) + "]: the IMU's pitch rate [rad/s] and "
        "specific force along the body's x and z [m/s^2] at the mount [imu_height, "
        "imu_forward] [m], and the encoders (wheels relative to the body) [rad], without "
        "bias or noise; the accelerations from xdot = F(x, v, p) of any plant"
    )
    return Exported(to_casadi(layout.SENSORS_FUNCTION, inputs, [Argument("y", tuple(y))]), doc)


def _measured() -> Argument:
    return Argument("y", tuple(sensors.MEASUREMENT_SYMBOLS))


def _sympy_pair(estimator: str, z, z_next, x_hat, initial, what: str) -> dict[str, Exported]:
    init, step = layout.estimator_functions(estimator)
    e, _ = _constants(estimator)
    y, v, p = _measured(), Argument("v", tuple(INPUTS)), _params()
    zs = Argument("z", tuple(z))
    return {
        init: Exported(
            to_casadi(init, [y, p, e], [Argument("z", tuple(initial))]),
            f"z0 of the {what} from the mean y of readings at rest; {e.doc}",
        ),
        step: Exported(
            to_casadi(
                step,
                [zs, y, v, p, e],
                [Argument("z_next", tuple(z_next)), Argument("x_hat", tuple(x_hat))],
            ),
            f"One sample of the {what}: {_STEP}; {e.doc}",
        ),
    }


def _complementary() -> dict[str, Exported]:
    _, c = _constants("complementary")
    h = c["h"]
    alpha = sp.exp(-2 * sp.pi * c["crossover"] * h)
    beta = sp.exp(-2 * sp.pi * c["rate_cutoff"] * h)
    s, update, estimate, initial = estimators.complementary_expressions(h, alpha, beta)
    estimate = sp.Matrix([*estimate, update[1]])  # and the gyro bias it holds
    what = "complementary filter, z = [" + ", ".join(map(str, s)) + "]"
    return _sympy_pair("complementary", s, update, estimate, initial, what)


def _kalman() -> dict[str, Exported]:
    _, c = _constants("kalman")
    z = sp.Matrix(estimators.ESTIMATOR_STATE)
    z_next = estimators.kalman_step_expression(c["F"], c["G"], c["H"], c["c"])
    what = "steady-state Kalman filter, z = [" + ", ".join(estimators.ESTIMATOR_STATE_NAMES) + "]"
    initial = estimators.initial_estimate_expressions()
    return _sympy_pair("kalman", z, z_next, z_next, initial, what)


_LOWER = ca.Sparsity.lower(_N_Z)


def _symmetric(lower: ca.SX) -> ca.SX:
    """The symmetric matrix whose lower triangle, column by column, is ``lower``."""
    half = ca.SX(_LOWER, lower)
    return half + half.T - ca.diag(ca.diag(half))


def _lower(matrix: ca.SX) -> ca.SX:
    """A symmetric matrix's lower triangle, column by column (what is computed of it)."""
    return ca.vertcat(*(matrix[i, j] for j in range(_N_Z) for i in range(j, _N_Z)))


def _solve_positive_definite(S: ca.SX, B: ca.SX) -> ca.SX:
    """S⁻¹ B for a symmetric positive definite S: S scaled to a unit diagonal, then
    CasADi's L D Lᵀ factorization and solve (half the operations of its general solve)."""
    d = 1 / ca.sqrt(ca.diag(S))
    D, LT, permutation = ca.ldl((d @ d.T) * S)
    return ca.diag(d) @ ca.ldl_solve(ca.diag(d) @ B, D, LT, permutation)


def _ekf(plant: ca.Function, sensor: ca.Function, kalman_init: ca.Function) -> dict[str, Exported]:
    """The EKF of :func:`twr_symbolic.design.estimators.extended_kalman_model` in CasADi."""
    init_name, step_name = layout.estimator_functions("ekf")
    slices = layout.estimator_constant_slices("ekf")
    size = max(part.stop for part, _ in slices.values())
    z = ca.SX.sym("z", _N_Z + _LOWER.nnz())
    y, v, p = (
        named_column(names) for names in (layout.MEASUREMENTS, layout.INPUTS, layout.PARAMETERS)
    )
    e = ca.SX.sym("e", size)

    def constant(name):
        part, shape = slices[name]
        return (
            ca.reshape(e[part.start : part.stop], *shape)
            if len(shape) == 2
            else e[part.start : part.stop]
        )

    h, mount = constant("h"), constant("mount")
    Q, R, N = constant("Q"), constant("R"), constant("N")
    n_x = len(STATE)

    def transition(zz):  # one RK4 step of the exact plant, v held; the bias carried over
        x = zz[:n_x]
        k1 = plant(x, v, p)
        k2 = plant(x + h / 2 * k1, v, p)
        k3 = plant(x + h / 2 * k2, v, p)
        k4 = plant(x + h * k3, v, p)
        return ca.vertcat(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), zz[n_x])

    def measurement(zz):
        x = zz[:n_x]
        return sensor(x, plant(x, v, p), p, mount) + ca.vertcat(zz[n_x], ca.SX.zeros(_N_Y - 1))

    estimate, P = z[:_N_Z], _symmetric(z[_N_Z:])
    predicted = transition(estimate)
    A = ca.jacobian(predicted, estimate)
    P_pred = _symmetric(_lower(A @ P @ A.T + Q))
    # The measurement and its Jacobian at the prediction.
    h_pred, C_pred = ca.substitute(
        [measurement(estimate), ca.jacobian(measurement(estimate), estimate)],
        [estimate],
        [predicted],
    )
    B = P_pred @ C_pred.T + N
    S = C_pred @ B + R + N.T @ C_pred.T
    gain = _solve_positive_definite(S, B.T).T
    corrected = predicted + gain @ (y - h_pred)
    # Joseph's form L P⁻ Lᵀ + K R Kᵀ − L N Kᵀ − K Nᵀ Lᵀ (L = I − K C) expanded, which
    # for any K is P⁻ − K Bᵀ − B Kᵀ + K S Kᵀ: first order in an error of K vanishes.
    P_new = P_pred - gain @ B.T - B @ gain.T + (gain @ S) @ gain.T
    z_next = ca.vertcat(corrected, _lower(P_new))
    e_doc = _constants_doc("ekf")
    step = ca.Function(
        step_name,
        [z, y, v, p, e],
        [z_next, corrected],
        ["z", "y", "v", "p", "e"],
        ["z_next", "x_hat"],
    )
    init = ca.Function(
        init_name,
        [y, p, e],
        [
            ca.vertcat(
                kalman_init(y, p, ca.SX.zeros(kalman_init.nnz_in(2))),
                _lower(constant("P0")),
            )
        ],
        ["y", "p", "e"],
        ["z"],
    )
    what = (
        "extended Kalman filter on the exact form (RK4 over h), z = [z_hat[7], P[28]: "
        "its covariance's lower triangle, column by column]"
    )
    return {
        init_name: Exported(init, f"z0 of the {what}: the Kalman filter's z0 and P0; {e_doc}"),
        step_name: Exported(
            step,
            f"One sample of the {what}: {_STEP}, Joseph-form update (expanded) "
            f"with the process-measurement cross-covariance N; {e_doc}",
        ),
    }


def estimator_functions(plant_exact: ca.Function) -> dict[str, Exported]:
    """``twr_sensors`` and every estimator's pair, in the order they are written out."""
    sensor = sensor_function()
    functions = {layout.SENSORS_FUNCTION: sensor, **_complementary(), **_kalman()}
    kalman_init = functions[layout.estimator_functions("kalman")[0]].function
    functions.update(_ekf(plant_exact, sensor.function, kalman_init))
    expected = [
        name
        for est in layout.ESTIMATORS
        if est != "none"
        for name in layout.estimator_functions(est)
    ]
    assert sorted(functions) == sorted([layout.SENSORS_FUNCTION, *expected])
    return functions
