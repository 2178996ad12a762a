"""Equations of motion of the two-wheeled robot, from its Lagrangian (paper §II).

Coordinates (paper Fig. 1, NXTway-GS convention)
    θ  mean wheel angle, ψ body pitch, φ yaw; θ_l,r = θ ∓ (W / 2R) φ.
    The axle centre (x, y) moves under the nonholonomic rolling constraint
    ẋ = R θ̇ cos φ, ẏ = R θ̇ sin φ.

Three forms (see ``docs/conventions.md``)
    ``paper``  the constraint substituted into the Lagrangian before the
               Euler-Lagrange equations are formed (what the paper and the
               NXTway-GS model do);
    ``exact``  Lagrange-d'Alembert: the Euler-Lagrange equations of the free
               Lagrangian in (x, y, θ, ψ, φ), projected onto the null space of
               the constraint matrix;
    ``rigid``  Kane's method on a three-dimensional multibody model, with the
               body's roll inertia and the wheels' diametral inertia that
               eqs. (1)–(3) leave out (:mod:`twr_symbolic.model.multibody`).

All are returned as M(q) q̈ = f(q, q̇, v) and as the explicit state derivative
ẋ = F(x, v) with state x = [θ, ψ, θ̇, ψ̇, φ, φ̇] and inputs v = [v_l, v_r].
"""

from __future__ import annotations

import functools
from typing import Literal

import sympy as sp

from .lagrangian import (
    Energies,
    EquationsOfMotion,
    accelerations,
    energies,
    euler_lagrange,
    generalized_forces,
    motor_constants,
    q,
    q_ddot,
    q_dot,
    state_derivative,
    time_derivative,
    x,
    x_ddot,
    x_dot,
    y,
    y_ddot,
    y_dot,
)
from .multibody import derive_rigid
from .symbols import (
    INPUTS,
    LATEX_NAMES,
    STATE,
    SYMBOLS,
    phi,
    phi_ddot,
    phi_dot,
    psi,
    psi_ddot,
    psi_dot,
    theta,
    theta_ddot,
    theta_dot,
    v_l,
    v_r,
)

__all__ = [
    "FORMS",
    "INPUTS",
    "LATEX_NAMES",
    "STATE",
    "STATE_NAMES",
    "Energies",
    "EquationsOfMotion",
    "accelerations",
    "derive",
    "energies",
    "euler_lagrange",
    "form_difference",
    "generalized_forces",
    "motor_constants",
    "phi",
    "phi_ddot",
    "phi_dot",
    "psi",
    "psi_ddot",
    "psi_dot",
    "q",
    "q_ddot",
    "q_dot",
    "state_derivative",
    "theta",
    "theta_ddot",
    "theta_dot",
    "v_l",
    "v_r",
    "x",
    "x_ddot",
    "x_dot",
    "y",
    "y_ddot",
    "y_dot",
]  # fmt: skip

Form = Literal["paper", "exact", "rigid"]
FORMS: tuple[str, ...] = ("exact", "paper", "rigid")

#: The state's names (x1..x6 of the paper), as in ``twr_symbolic.layout.STATE``.
STATE_NAMES: tuple[str, ...] = tuple(str(s) for s in STATE)
R = SYMBOLS["R"]


def _rolling_velocities() -> dict[sp.Symbol, sp.Expr]:
    """ẋ, ẏ, ẍ, ÿ of the axle centre under the rolling constraint."""
    xd = R * theta_dot * sp.cos(phi)
    yd = R * theta_dot * sp.sin(phi)
    return {
        x_dot: xd,
        y_dot: yd,
        x_ddot: time_derivative(xd, q, q_dot, q_ddot),
        y_ddot: time_derivative(yd, q, q_dot, q_ddot),
    }


def _eliminate_heading(expr: sp.Expr) -> sp.Expr:
    """Apply sin² + cos² = 1 to φ and ψ; the result must not depend on φ.

    Independence of the heading φ is the robot's rotational symmetry; a leftover φ
    would be a derivation error. (Powers above 2 do not occur here.)
    """
    pythagoras = {
        sp.sin(phi) ** 2: 1 - sp.cos(phi) ** 2,
        sp.cos(psi) ** 2: 1 - sp.sin(psi) ** 2,
    }
    reduced = sp.expand(sp.expand(expr).xreplace(pythagoras))
    if phi in reduced.free_symbols:
        raise AssertionError(f"equations of motion depend on the heading φ: {reduced}")
    return reduced


def _split(residual: sp.Matrix, kinetic: sp.Expr, potential: sp.Expr, form: str):
    residual = residual.applyfunc(sp.expand)
    mass = residual.jacobian(q_ddot).applyfunc(sp.factor_terms)
    if mass[:2, 2] != sp.zeros(2, 1) or mass[2, :2] != sp.zeros(1, 2):
        raise AssertionError("pitch/drive and yaw accelerations are expected to decouple")
    forcing = (-residual.subs({a: 0 for a in q_ddot})).applyfunc(sp.collect_const)
    return EquationsOfMotion(
        form, sp.ImmutableMatrix(mass), sp.ImmutableMatrix(forcing), kinetic, potential
    )


@functools.cache
def derive(form: Form = "exact") -> EquationsOfMotion:
    """Equations of motion of the robot in the ``paper``, ``exact`` or ``rigid`` form.

    Parameters
    ----------
    form
        ``"paper"``: the rolling constraint is substituted into the Lagrangian,
        which is then differentiated in (θ, ψ, φ).
        ``"exact"``: the free Euler-Lagrange equations in (x, y, θ, ψ, φ) are
        projected onto the null space S(q) of the constraint matrix,
        Sᵀ (d/dt ∂Z/∂Q̇ − ∂Z/∂Q − F) = 0 with Q̇ = S(q) q̇ (Lagrange-d'Alembert).
        ``"rigid"``: Kane's method on a three-dimensional multibody model with the
        body's roll inertia and the wheels' diametral inertia
        (:func:`twr_symbolic.model.multibody.derive_rigid`).

    Returns
    -------
    EquationsOfMotion
        Immutable and cached: the derivation runs once per form and process.
    """
    if form == "rigid":  # a 3-D multibody model, not eqs. (1)-(3)
        return derive_rigid()
    parts = energies()
    rolling = _rolling_velocities()
    kinetic = _eliminate_heading((parts.translational + parts.rotational).xreplace(rolling))
    potential = parts.potential
    forces = generalized_forces()
    if form == "paper":
        constrained = kinetic - potential
        lhs = euler_lagrange(constrained, q, q_dot, q_ddot)
    elif form == "exact":
        free_coords = (x, y, theta, psi, phi)
        free_velocities = (x_dot, y_dot, theta_dot, psi_dot, phi_dot)
        free_accelerations = (x_ddot, y_ddot, theta_ddot, psi_ddot, phi_ddot)
        free = euler_lagrange(parts.lagrangian, free_coords, free_velocities, free_accelerations)
        # Null space of the constraint matrix: Q̇ = S(q) q̇.
        S = sp.Matrix([rolling[x_dot], rolling[y_dot], *q_dot]).jacobian(q_dot)
        lhs = (S.T * free).xreplace(rolling).applyfunc(_eliminate_heading)
    else:
        raise ValueError(f"unknown form {form!r} (expected one of {FORMS})")
    return _split(lhs - forces, kinetic, potential, form)


def pitch_input_affine(eom: EquationsOfMotion) -> tuple[sp.Matrix, sp.Matrix]:
    """The nonlinear pitch / drive subsystem ẋ_p = f(x_p) + g(x_p) u1 at φ̇ = 0.

    x_p = [θ, ψ, θ̇, ψ̇], u1 = v_l + v_r applied symmetrically (v_l = v_r = u1 / 2).
    """
    u1 = sp.Symbol("u1", real=True)
    pitch = eom.state_derivative[:4, :].subs({phi_dot: 0, v_l: u1 / 2, v_r: u1 / 2})
    g_field = pitch.diff(u1)
    f_field = pitch.subs(u1, 0)
    return f_field, g_field


def form_difference(exact: EquationsOfMotion, paper: EquationsOfMotion) -> sp.Matrix:
    """The generalized force exact − paper that the ``paper`` form leaves out.

    Both forms share the mass matrix; the difference is f_exact − f_paper,
    quadratic in the velocities (it vanishes when φ̇ = 0, so the linearizations agree).
    """
    if (exact.mass_matrix - paper.mass_matrix).applyfunc(sp.expand) != sp.zeros(3, 3):
        raise AssertionError("the two forms are expected to share the mass matrix")
    return (exact.forcing - paper.forcing).applyfunc(lambda e: sp.factor(sp.expand(e)))
