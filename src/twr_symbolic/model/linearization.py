"""Linearization at the upright equilibrium and the pitch / yaw split (eqs. 8–10, 18–22).

At x = 0, v = 0 the accelerations vanish, so δ(M(q) q̈) = M(0) δq̈ and

    A = [[0, I], [M(0)⁻¹ ∂f/∂q, M(0)⁻¹ ∂f/∂q̇]],   B = [[0], [M(0)⁻¹ ∂f/∂v]]

without differentiating M⁻¹. With u1 = v_l + v_r and u2 = v_r − v_l
(v_l = (u1 − u2)/2, v_r = (u1 + u2)/2) the system splits exactly into the pitch /
drive subsystem x_p = [θ, ψ, θ̇, ψ̇] driven by u1 and the yaw subsystem
x_y = [φ, φ̇] driven by u2.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..parameters import NAMES, Parameters
from .mechanics import EquationsOfMotion, q, q_dot
from .symbols import INPUTS, PITCH_STATE, STATE, SYMBOLS, YAW_STATE

__all__ = [
    "INPUT_MAP",
    "PITCH_STATE",
    "YAW_STATE",
    "LinearModel",
    "NumericLinearModel",
    "evaluate",
    "linearize",
    "u1",
    "u2",
]

u1, u2 = sp.symbols("u1 u2", real=True)

#: v = INPUT_MAP · [u1, u2] with u1 = v_l + v_r, u2 = v_r − v_l.
INPUT_MAP = sp.Matrix([[1, -1], [1, 1]]) / 2

_EQUILIBRIUM = {s: 0 for s in (*STATE, *INPUTS)}
_STATE_PERMUTATION = (0, 1, 3, 4, 2, 5)  # [q, q̇] order → [θ, ψ, θ̇, ψ̇, φ, φ̇]


@dataclass(frozen=True)
class LinearModel:
    """ẋ = A x + B v at the upright equilibrium, and its pitch / yaw subsystems.

    Attributes
    ----------
    A, B
        6×6 and 6×2 in x = [θ, ψ, θ̇, ψ̇, φ, φ̇], v = [v_l, v_r].
    mass, damping, stiffness, input_gain
        The second-order form M0 q̈ + D q̇ + K q = G v of eqs. (8)–(10), (18)–(20).
    pitch_A, pitch_B
        4×4, 4×1 in [θ, ψ, θ̇, ψ̇] with input u1 = v_l + v_r (eq. 21).
    yaw_A, yaw_B
        2×2, 2×1 in [φ, φ̇] with input u2 = v_r − v_l (eq. 22).
    """

    mass: sp.Matrix
    damping: sp.Matrix
    stiffness: sp.Matrix
    input_gain: sp.Matrix
    A: sp.Matrix
    B: sp.Matrix
    pitch_A: sp.Matrix
    pitch_B: sp.Matrix
    yaw_A: sp.Matrix
    yaw_B: sp.Matrix


@dataclass(frozen=True)
class NumericLinearModel:
    """:class:`LinearModel` evaluated at a parameter set (float arrays)."""

    A: np.ndarray
    B: np.ndarray
    pitch_A: np.ndarray
    pitch_B: np.ndarray
    yaw_A: np.ndarray
    yaw_B: np.ndarray


def _at_equilibrium(matrix: sp.Matrix) -> sp.Matrix:
    return matrix.subs(_EQUILIBRIUM).applyfunc(sp.factor_terms)


@functools.cache
def linearize(eom: EquationsOfMotion) -> LinearModel:
    """Linearize M(q) q̈ = f(q, q̇, v) at the upright equilibrium x = 0, v = 0.

    The result is immutable and cached per equations of motion.

    Raises
    ------
    AssertionError
        If the linear model does not split into pitch and yaw subsystems, or the
        equilibrium is not one (f(0, 0, 0) ≠ 0).
    """
    if _at_equilibrium(eom.forcing) != sp.zeros(3, 1):
        raise AssertionError("x = 0, v = 0 is not an equilibrium")
    mass = _at_equilibrium(eom.mass_matrix)
    stiffness = -_at_equilibrium(eom.forcing.jacobian(q))
    damping = -_at_equilibrium(eom.forcing.jacobian(q_dot))
    input_gain = _at_equilibrium(eom.forcing.jacobian(INPUTS))

    inverse_mass = _block_inverse(mass)
    acceleration_rows = (-inverse_mass * stiffness.row_join(damping)).applyfunc(sp.factor)
    order = list(_STATE_PERMUTATION)
    A = sp.zeros(3, 3).row_join(sp.eye(3)).col_join(acceleration_rows)
    A = A.extract(order, order)
    B = sp.zeros(3, 2).col_join((inverse_mass * input_gain).applyfunc(sp.factor))
    B = B.extract(order, [0, 1])

    B_u = (B * INPUT_MAP).applyfunc(sp.factor)
    pitch, yaw = [0, 1, 2, 3], [4, 5]
    if A.extract(pitch, yaw) != sp.zeros(4, 2) or A.extract(yaw, pitch) != sp.zeros(2, 4):
        raise AssertionError("the linear model does not split into pitch and yaw")
    if B_u.extract(pitch, [1]) != sp.zeros(4, 1) or B_u.extract(yaw, [0]) != sp.zeros(2, 1):
        raise AssertionError("u1 must drive only pitch and u2 only yaw")
    parts = {
        "mass": mass,
        "damping": damping,
        "stiffness": stiffness,
        "input_gain": input_gain,
        "A": A,
        "B": B,
        "pitch_A": A.extract(pitch, pitch),
        "pitch_B": B_u.extract(pitch, [0]),
        "yaw_A": A.extract(yaw, yaw),
        "yaw_B": B_u.extract(yaw, [1]),
    }
    return LinearModel(**{k: sp.ImmutableMatrix(v) for k, v in parts.items()})


def _block_inverse(mass: sp.Matrix) -> sp.Matrix:
    """Inverse of the block-diagonal M(0) = diag(2×2 pitch block, yaw entry)."""
    pitch_block = mass[:2, :2]
    inverse = sp.zeros(3, 3)
    inverse[:2, :2] = pitch_block.adjugate() / pitch_block.det()
    inverse[2, 2] = 1 / mass[2, 2]
    return inverse


def exact(model: LinearModel, params: Parameters) -> LinearModel:
    """The linear model with the parameter values substituted as exact rationals.

    Each value enters as the rational of its shortest decimal repr (9.81 → 981/100),
    so later exact stages (flat output, backstepping) give the same numbers on every
    machine.
    """
    values = {SYMBOLS[k]: sp.Rational(repr(v)) for k, v in params.as_dict().items()}
    return LinearModel(
        **{
            name: sp.ImmutableMatrix(getattr(model, name).xreplace(values))
            for name in LinearModel.__dataclass_fields__
        }
    )


_NUMERIC = ("A", "B", "pitch_A", "pitch_B", "yaw_A", "yaw_B")


def evaluate(model: LinearModel, params: Parameters) -> NumericLinearModel:
    """Substitute a parameter set into the symbolic linear model."""
    values = params.as_vector()
    return NumericLinearModel(
        **{name: np.array(f(*values), dtype=float) for name, f in _numeric(model).items()}
    )


@functools.lru_cache(maxsize=8)
def _numeric(model: LinearModel) -> dict:
    """The matrices of :class:`NumericLinearModel` as functions of the parameters in the
    order of ``NAMES``, made once a model (a study designs for many robots)."""
    symbols = [SYMBOLS[name] for name in NAMES]
    return {name: sp.lambdify(symbols, getattr(model, name), "numpy") for name in _NUMERIC}
