"""The multiple-shooting output-error problem of a log, and its Gauss-Newton structure.

The log's samples are cut into intervals of ``samples`` samples. From the state at the
start of each interval the generated plant (``twr_plant_<form>``) is integrated sample
by sample (one RK4 step a sample, the logged voltages held) and the readings predicted
by the generated sensors (``twr_sensors``; the accelerometer under the voltages of the
sample before, as the log's rows were read). The unknowns ``w`` are the free physical
parameters in logarithms (relative to their starting values), the IMU's offsets, and
the state at every interval start; the residuals are the predicted readings minus the
logged ones over each sensor's noise, sample by sample (``layout.MEASUREMENTS`` order
within), and continuity joins the intervals (the end of each minus the start of the
next).

Every interval is integrated at once, sample by sample, by one CasADi function mapped
over the intervals; it also gives each sample's Jacobians (∂x⁺/∂x, ∂x⁺/∂log p, ∂y/∂x,
∂y/∂log p), which are chained along each interval (``numpy``) into the sensitivities of
the readings and of the interval's end to the interval's start state and to the
parameters. Those make the residuals' Jacobian one dense block per interval, never one
matrix, and the Gauss-Newton KKT system banded (:meth:`Linearization.solve`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy import linalg

from .. import layout
from ..runtime.sample import rk4

__all__ = ["OFFSETS", "Linearization", "Shooting"]

#: The sensor offsets a fit estimates besides the parameters, and the readings they shift.
OFFSETS: dict[str, str] = {
    "gyro_bias": "gyro_y", "acc_x_offset": "acc_x", "acc_z_offset": "acc_z",
}  # fmt: skip
_N_X, _N_U, _N_Y = len(layout.STATE), len(layout.INPUTS), len(layout.MEASUREMENTS)
_OFFSET_ROWS = [layout.MEASUREMENTS.index(reading) for reading in OFFSETS.values()]


def step_functions(plant: ca.Function, sensors: ca.Function, h: float, n_p: int, columns,
                   scales=None):  # fmt: skip
    """(one sample, one sample with its Jacobians): ``(x, p, mount, v_before, v)`` →
    ``(x⁺, y)`` and ``(x⁺, y, ∂x⁺/∂x, ∂x⁺/∂q · s, ∂y/∂x, ∂y/∂q · s)``, q the parameters
    p[columns] and s their scales: q itself (derivatives in log q) where ``scales`` is
    None or NaN, else the number given (derivatives in q / s)."""
    x, p = ca.SX.sym("x", _N_X), ca.SX.sym("p", n_p)
    mount = ca.SX.sym("mount", len(layout.MOUNT))
    v_before, v = ca.SX.sym("v_before", _N_U), ca.SX.sym("v", _N_U)
    x_next = rk4(lambda state: plant(state, v, p), x, h)
    y = sensors(x, plant(x, v_before, p), p, mount)
    q = p[list(columns)]
    given = np.full(len(columns), np.nan) if scales is None else np.asarray(scales, float)
    scale = ca.diag(ca.vertcat(*[q[i] if np.isnan(given[i]) else ca.SX(float(given[i]))
                                 for i in range(len(columns))]))  # fmt: skip
    inputs = [x, p, mount, v_before, v]
    plain = ca.Function("twr_fit_sample", inputs, [x_next, y])
    derivatives = ca.Function(
        "twr_fit_sample_jacobians", inputs,
        [x_next, y, ca.jacobian(x_next, x), ca.mtimes(ca.jacobian(x_next, q), scale),
         ca.jacobian(y, x), ca.mtimes(ca.jacobian(y, q), scale)],
    )  # fmt: skip
    return plain, derivatives


@dataclass(frozen=True)
class Linearization:
    """The problem linearized at a point: the residuals ``r`` and continuity ``c``, the
    residuals' Jacobian as one block per interval (``block``: its rows × [θ | offsets |
    the interval's start state]), the interval ends' sensitivities to the start state
    (``end_x``) and to θ (``end_theta``), and to every log-parameter (``ry_p``, ``end_p``:
    for the held ones)."""

    r: np.ndarray
    c: np.ndarray
    block: np.ndarray
    end_x: np.ndarray
    end_theta: np.ndarray
    ry_p: np.ndarray
    end_p: np.ndarray
    n_global: int

    @property
    def intervals(self) -> int:
        return self.block.shape[0]

    @property
    def n_w(self) -> int:
        return self.n_global + _N_X * (self.intervals + 1)

    @functools.cached_property
    def normal(self) -> np.ndarray:
        """(intervals, k, k): each interval's block of JᵀJ."""
        return np.einsum("mri,mrj->mij", self.block, self.block)

    @functools.cached_property
    def gradient(self) -> np.ndarray:
        """Jᵀr over w."""
        m, n_g = self.intervals, self.n_global
        per_block = np.einsum("mri,mr->mi", self.block, self.r.reshape(m, -1))
        gradient = np.zeros(self.n_w)
        gradient[:n_g] = per_block[:, :n_g].sum(axis=0)
        gradient[n_g : n_g + _N_X * m] = per_block[:, n_g:].ravel()
        return gradient

    def hessian_diagonal(self) -> np.ndarray:
        """The diagonal of JᵀJ over w."""
        m, n_g = self.intervals, self.n_global
        diagonal = np.zeros(self.n_w)
        blocks = np.einsum("mii->mi", self.normal)
        diagonal[:n_g] = blocks[:, :n_g].sum(axis=0)
        diagonal[n_g : n_g + _N_X * m] = blocks[:, n_g:].ravel()
        return diagonal

    def solve(self, rhs_w: np.ndarray, rhs_c: np.ndarray, ridge) -> tuple[np.ndarray, np.ndarray]:
        """Solve the Gauss-Newton KKT system [[JᵀJ + diag(ridge), Jcᵀ], [Jc, 0]] [Δ; ν] =
        [rhs_w; rhs_c] (one or more columns): (Δ, ν).

        Ordered [X_0, ν_0, X_1, ν_1, …, X_M] the matrix is banded (each block couples
        only with its neighbours; 11 diagonals on either side), bordered by the few
        globals (θ, offsets): a banded LU (LAPACK's, through SciPy) of the band for the
        globals' columns and the right-hand side, then the globals from their Schur
        complement."""
        m, n_g, nx = self.intervals, self.n_global, _N_X
        n_t = self.end_theta.shape[2]
        ridge = np.broadcast_to(np.asarray(ridge, dtype=float), (self.n_w,))
        single = np.ndim(rhs_w) == 1
        rhs_w = np.asarray(rhs_w, dtype=float).reshape(self.n_w, -1)
        rhs_c = np.asarray(rhs_c, dtype=float).reshape(m * nx, -1)
        n_z = nx * (2 * m + 1)
        # The band: X_j is block 2j, ν_j block 2j + 1.
        x_rows = (2 * nx * np.arange(m + 1))[:, None] + np.arange(nx)[None, :]
        nu_rows = x_rows[:-1] + nx
        band = np.zeros((4 * nx - 1, n_z))  # ab[u + i − j, j] = A[i, j], u = l = 2 nx − 1
        u = 2 * nx - 1

        def put(rows, cols, values):
            i, j = np.broadcast_arrays(rows[:, :, None], cols[:, None, :])
            band[u + i - j, j] = values

        hxx = self.normal[:, n_g:, n_g:] + np.einsum(
            "mi,ij->mij", ridge[n_g : n_g + nx * m].reshape(m, nx), np.eye(nx)
        )
        put(x_rows[:-1], x_rows[:-1], hxx)
        put(x_rows[-1:], x_rows[-1:], ridge[-nx:][None, :, None] * np.eye(nx)[None])
        put(nu_rows, x_rows[:-1], self.end_x)  # ν_j: S_j ΔX_j − ΔX_{j+1}
        put(x_rows[:-1], nu_rows, self.end_x.transpose(0, 2, 1))
        minus = np.broadcast_to(-np.eye(nx), (m, nx, nx))
        put(nu_rows, x_rows[1:], minus)
        put(x_rows[1:], nu_rows, minus)
        # The border: the globals' columns in the band's rows.
        border = np.zeros((n_z, n_g))
        border[x_rows[:-1].ravel()] = self.normal[:, n_g:, :n_g].reshape(m * nx, n_g)
        border[nu_rows.ravel(), :n_t] = self.end_theta.reshape(m * nx, n_t)
        rhs_z = np.zeros((n_z, rhs_w.shape[1]))
        rhs_z[x_rows.ravel()] = rhs_w[n_g:]
        rhs_z[nu_rows.ravel()] = rhs_c
        solved = linalg.solve_banded((u, u), band, np.hstack([border, rhs_z]),
                                     check_finite=False)  # fmt: skip
        through, z0 = solved[:, :n_g], solved[:, n_g:]
        schur = self.normal[:, :n_g, :n_g].sum(axis=0) + np.diag(ridge[:n_g]) - border.T @ through
        globals_ = np.linalg.solve(schur, rhs_w[:n_g] - border.T @ z0)
        z = z0 - through @ globals_
        delta = np.vstack([globals_, z[x_rows.ravel()]])
        multipliers = z[nu_rows.ravel()]
        if single:
            return delta[:, 0], multipliers[:, 0]
        return delta, multipliers


class Shooting:
    """The multiple-shooting problem of a log (see the module's description).

    Parameters
    ----------
    plant, sensors
        The generated plant ``(x, v, p) → ẋ`` and sensors ``(x, ẋ, p, mount) → y``.
    h, samples
        The sample period [s] and the samples per interval.
    y, v
        (used, 5) readings and (used, 2) voltages, ``used`` a multiple of ``samples``.
    std
        Each reading's noise (its weight is 1 / std).
    p_start
        Every parameter's value at ``w``'s origin (the free ones' start).
    free
        Indices into p of the fitted parameters.
    linear
        For each fitted parameter, whether w holds it as p / p_start (one that may be
        0: a friction) rather than log(p / p_start).
    mount
        The IMU's mount [m].
    """

    def __init__(self, plant, sensors, h, samples, y, v, std, p_start, free, mount,
                 linear=None):  # fmt: skip
        self.samples = samples
        self.intervals = len(y) // samples
        self.p_start = np.asarray(p_start, dtype=float)
        self.free = list(free)
        self.n_theta = len(self.free)
        self.linear = np.zeros(self.n_theta, bool) if linear is None else np.asarray(linear)
        self.n_global = self.n_theta + len(OFFSETS)
        self.n_w = self.n_global + _N_X * (self.intervals + 1)
        self.n_c = _N_X * self.intervals
        self.weight = 1 / np.asarray(std, dtype=float)
        self._model = plant, sensors, h
        self._scales = np.where(self.linear, self.p_start[self.free], np.nan)
        plain, derivatives = step_functions(plant, sensors, h, len(self.p_start), self.free,
                                            self._scales)  # fmt: skip
        self._workers = 2 if self.intervals > 1 else 1
        self._plain = plain.map(self.intervals, "thread", self._workers)
        self._derivatives = {False: derivatives.map(self.intervals, "thread", self._workers)}
        # (samples, 2, intervals): each sample's voltages and those of the sample before.
        v_before = np.vstack([np.zeros(_N_U), v[:-1]])
        self._v = v.reshape(self.intervals, samples, _N_U).transpose(1, 2, 0)
        self._v_before = v_before.reshape(self.intervals, samples, _N_U).transpose(1, 2, 0)
        self._y = np.asarray(y, dtype=float).reshape(self.intervals, samples, _N_Y)
        self._mount = np.asarray(mount, dtype=float)

    def _every_derivatives(self) -> ca.Function:
        """The sample's Jacobians in every parameter (the held ones in log), mapped: the
        intervals need them once, at the estimate; the iterations, the free ones only."""
        if True not in self._derivatives:
            scales = np.full(len(self.p_start), np.nan)
            scales[self.free] = self._scales
            _, every = step_functions(*self._model, len(self.p_start), range(len(scales)),
                                      scales)  # fmt: skip
            self._derivatives[True] = every.map(self.intervals, "thread", self._workers)
        return self._derivatives[True]

    # --- w --------------------------------------------------------------------------

    def pack(self, theta, offsets, states) -> np.ndarray:
        """w from the parameters (as w holds them), the offsets and the (intervals + 1, 6)
        states."""
        return np.concatenate([theta, offsets, np.asarray(states).ravel()])

    def parameters(self, w) -> np.ndarray:
        """Every parameter's value at ``w``."""
        p = self.p_start.copy()
        theta = w[: self.n_theta]
        p[self.free] = self.p_start[self.free] * np.where(self.linear, theta, np.exp(theta))
        return p

    def states(self, w) -> np.ndarray:
        """(intervals + 1, 6): the state at each interval start (and the log's end)."""
        return w[self.n_global :].reshape(self.intervals + 1, _N_X)

    def _error(self, w) -> np.ndarray:
        error = np.zeros(_N_Y)
        error[_OFFSET_ROWS] = w[self.n_theta : self.n_global]
        return error

    # --- evaluation -----------------------------------------------------------------

    def evaluate(self, w) -> tuple[np.ndarray, np.ndarray]:
        """(residuals, continuity) at ``w``."""
        p, x = self.parameters(w), self.states(w)[:-1].T
        predicted = np.empty((self.intervals, self.samples, _N_Y))
        for s in range(self.samples):
            x_next, y = self._plain(x, p, self._mount, self._v_before[s], self._v[s])
            predicted[:, s] = np.asarray(y).T
            x = np.asarray(x_next)
        return self._residual(predicted, w), (x.T - self.states(w)[1:]).ravel()

    def _residual(self, predicted, w) -> np.ndarray:
        return ((predicted + self._error(w) - self._y) * self.weight).ravel()

    def sensitivities(self, w, every: bool = False):
        """The residuals, the continuity and their sensitivities at ``w``: readings
        (intervals, samples, 5, ·) and interval ends (intervals, 6, ·) to the start
        state (·: 6) and to the free parameters as w holds them (``every``: to all of
        them, the held ones in log)."""
        p, x = self.parameters(w), self.states(w)[:-1].T
        m, n_p = self.intervals, len(p) if every else self.n_theta
        predicted = np.empty((m, self.samples, _N_Y))
        dy_dx = np.empty((m, self.samples, _N_Y, _N_X))
        dy_dp = np.empty((m, self.samples, _N_Y, n_p))
        s_x = np.broadcast_to(np.eye(_N_X), (m, _N_X, _N_X)).copy()
        s_p = np.zeros((m, _N_X, n_p))
        for s in range(self.samples):
            step = self._every_derivatives() if every else self._derivatives[False]
            out = step(x, p, self._mount, self._v_before[s], self._v[s])
            x_next, y, a, b, c, d = (np.asarray(item) for item in out)
            a = a.reshape(_N_X, m, _N_X).transpose(1, 0, 2)
            b = b.reshape(_N_X, m, n_p).transpose(1, 0, 2)
            c = c.reshape(_N_Y, m, _N_X).transpose(1, 0, 2)
            d = d.reshape(_N_Y, m, n_p).transpose(1, 0, 2)
            predicted[:, s] = y.T
            dy_dx[:, s] = c @ s_x
            dy_dp[:, s] = c @ s_p + d
            s_x, s_p = a @ s_x, a @ s_p + b
            x = x_next
        r = self._residual(predicted, w)
        c = (x.T - self.states(w)[1:]).ravel()
        weight = self.weight[None, None, :, None]
        return r, c, dy_dx * weight, dy_dp * weight, s_x, s_p

    def linearize(self, w, every: bool = False) -> Linearization:
        """The problem's Gauss-Newton structure at ``w`` (``every``: with the
        sensitivities to every parameter, the held ones too)."""
        r, c, ry_x, ry_p, s_x, s_p = self.sensitivities(w, every)
        free = self.free if every else slice(None)
        m, n_g = self.intervals, self.n_global
        # One block of the residuals' Jacobian per interval: [θ | offsets | its start].
        block = np.zeros((m, self.samples, _N_Y, n_g + _N_X))
        block[..., : self.n_theta] = ry_p[..., free]
        block[:, :, _OFFSET_ROWS, range(self.n_theta, n_g)] = self.weight[_OFFSET_ROWS]
        block[..., n_g:] = ry_x
        block = block.reshape(m, self.samples * _N_Y, n_g + _N_X)
        return Linearization(r, c, block, s_x, s_p[..., free], ry_p, s_p, n_g)
