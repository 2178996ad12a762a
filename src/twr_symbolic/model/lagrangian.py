"""What every form of the equations of motion is built from (paper §II, eqs. 1–17).

The generalized coordinates q = (θ, ψ, φ) and the axle centre's (x, y); the energies of
eqs. (1)–(3) in the free coordinates, the DC motors' generalized forces of eqs.
(11)–(17), the Euler–Lagrange operator, and :class:`EquationsOfMotion`, the record
M(q) q̈ = f(q, q̇, v) every form returns (:mod:`~twr_symbolic.model.mechanics` for the
``paper`` and ``exact`` forms, :mod:`~twr_symbolic.model.multibody` for ``rigid``).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .symbols import (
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
    "Energies",
    "EquationsOfMotion",
    "accelerations",
    "energies",
    "euler_lagrange",
    "generalized_forces",
    "motor_constants",
    "q",
    "q_ddot",
    "q_dot",
    "state_derivative",
    "time_derivative",
    "wheel_angle_rates",
    "x",
    "x_ddot",
    "x_dot",
    "y",
    "y_ddot",
    "y_dot",
]

g, m, R, J_w, M, W, L = (SYMBOLS[k] for k in ("g", "m", "R", "J_w", "M", "W", "L"))
J_psi, J_phi, J_m = (SYMBOLS[k] for k in ("J_psi", "J_phi", "J_m"))
R_m, K_b, K_t, n, f_m, f_w = (SYMBOLS[k] for k in ("R_m", "K_b", "K_t", "n", "f_m", "f_w"))

q = sp.Matrix([theta, psi, phi])
q_dot = sp.Matrix([theta_dot, psi_dot, phi_dot])
q_ddot = sp.Matrix([theta_ddot, psi_ddot, phi_ddot])

# The axle centre, only needed by the exact form.
x, y = sp.symbols("x y", real=True)
x_dot, y_dot = sp.symbols("x_dot y_dot", real=True)
x_ddot, y_ddot = sp.symbols("x_ddot y_ddot", real=True)

#: θ̇_l,r = θ̇ ∓ (W / 2R) φ̇, the wheels' rates.
wheel_angle_rates = {
    "l": theta_dot - W / (2 * R) * phi_dot,
    "r": theta_dot + W / (2 * R) * phi_dot,
}


def time_derivative(expr: sp.Expr, coords, velocities, accelerations) -> sp.Expr:
    """d/dt of ``expr(coords, velocities)`` along a trajectory."""
    return sum(
        (
            sp.diff(expr, c) * v + sp.diff(expr, v) * a
            for c, v, a in zip(coords, velocities, accelerations)
        ),
        sp.S.Zero,
    )


def euler_lagrange(lagrangian: sp.Expr, coords, velocities, accelerations) -> sp.Matrix:
    """The Euler-Lagrange expressions d/dt(∂Z/∂q̇) − ∂Z/∂q, eqs. (5)–(7)."""
    return sp.Matrix(
        [
            time_derivative(sp.diff(lagrangian, v), coords, velocities, accelerations)
            - sp.diff(lagrangian, c)
            for c, v in zip(coords, velocities)
        ]
    )


@dataclass(frozen=True)
class Energies:
    """Energies of eqs. (1)–(3) in the free coordinates (x, y, θ, ψ, φ)."""

    translational: sp.Expr  # T1
    rotational: sp.Expr  # T2
    potential: sp.Expr  # U

    @property
    def lagrangian(self) -> sp.Expr:
        """Z = T1 + T2 − U, eq. (4)."""
        return self.translational + self.rotational - self.potential


def energies() -> Energies:
    """T1, T2 and U (eqs. 1–3) from the wheel and body positions.

    The axle centre is (x, y, R); the wheels sit ±W/2 across the heading; the body
    centre of mass is L from the axle along the body tilted by ψ. The motor rotors
    turn relative to the body at n (θ̇_l,r − ψ̇) and carry ½ n² J_m (θ̇_l,r − ψ̇)²
    (eq. 2 prints this term without the ½; eq. 8 shows the ½ was meant).
    """
    wheel_l = sp.Matrix([x - W / 2 * sp.sin(phi), y + W / 2 * sp.cos(phi), R])
    wheel_r = sp.Matrix([x + W / 2 * sp.sin(phi), y - W / 2 * sp.cos(phi), R])
    body = sp.Matrix(
        [
            x + L * sp.sin(psi) * sp.cos(phi),
            y + L * sp.sin(psi) * sp.sin(phi),
            R + L * sp.cos(psi),
        ]
    )
    coords, velocities = (x, y, phi, psi), (x_dot, y_dot, phi_dot, psi_dot)

    def speed_squared(point: sp.Matrix) -> sp.Expr:
        velocity = point.jacobian(coords) * sp.Matrix(velocities)
        return (velocity.T * velocity)[0, 0]

    translational = m / 2 * (
        speed_squared(wheel_l) + speed_squared(wheel_r)
    ) + M / 2 * speed_squared(body)
    rotational = (
        J_w / 2 * (wheel_angle_rates["l"] ** 2 + wheel_angle_rates["r"] ** 2)
        + J_psi / 2 * psi_dot**2
        + J_phi / 2 * phi_dot**2
        + n**2 * J_m / 2 * sum((w - psi_dot) ** 2 for w in wheel_angle_rates.values())
    )
    potential = g * (m * wheel_l[2] + m * wheel_r[2] + M * body[2])
    return Energies(translational, rotational, potential)


def motor_constants() -> tuple[sp.Expr, sp.Expr]:
    """α = n K_t / R_m and β = n K_t K_b / R_m + f_m (paper, after eq. 13)."""
    return n * K_t / R_m, n * K_t * K_b / R_m + f_m


def generalized_forces() -> sp.Matrix:
    """(F_θ, F_ψ, F_φ) of the two DC motors with the inductance neglected, eqs. (11)–(17).

    Each motor drives its wheel against the body with torque
    n K_t i_j + f_m (ψ̇ − θ̇_j), i_j = (v_j + K_b (ψ̇ − θ̇_j)) / R_m (eqs. 16–17),
    i.e. α v_j + β (ψ̇ − θ̇_j); the floor resists each wheel with −f_w θ̇_j.
    The generalized forces follow from the virtual power of these torques.
    """
    alpha, beta = motor_constants()
    forces = sp.zeros(3, 1)
    for side, v in (("l", v_l), ("r", v_r)):
        wheel_rate = wheel_angle_rates[side]
        relative_rate = wheel_rate - psi_dot  # motor shaft relative to the body
        motor_torque = alpha * v + beta * (psi_dot - wheel_rate)
        floor_torque = -f_w * wheel_rate
        forces += motor_torque * sp.Matrix([relative_rate]).jacobian(q_dot).T
        forces += floor_torque * sp.Matrix([wheel_rate]).jacobian(q_dot).T
    return forces.applyfunc(sp.expand)


@dataclass(frozen=True)
class EquationsOfMotion:
    """M(q) q̈ = forcing(q, q̇, v), and the explicit state derivative.

    Attributes
    ----------
    form
        ``"exact"``, ``"paper"`` or ``"rigid"``.
    mass_matrix
        M(q), 3×3, symmetric positive definite, in (θ, ψ, φ).
    forcing
        f(q, q̇, v), 3×1: generalized forces minus Coriolis, centripetal and gravity terms.
    kinetic_energy, potential_energy
        T and U in (q, q̇) with the rolling constraint applied.
    """

    form: str
    mass_matrix: sp.Matrix
    forcing: sp.Matrix

    kinetic_energy: sp.Expr
    potential_energy: sp.Expr

    @property
    def accelerations(self) -> sp.Matrix:
        """q̈ = M⁻¹ f (see :func:`accelerations`)."""
        return accelerations(self.mass_matrix, self.forcing)

    @property
    def state_derivative(self) -> sp.Matrix:
        """ẋ = F(x, v) for x = [θ, ψ, θ̇, ψ̇, φ, φ̇]."""
        return state_derivative(self.mass_matrix, self.forcing)

    @property
    def residual(self) -> sp.Matrix:
        """M q̈ − f, zero along every motion."""
        return self.mass_matrix * q_ddot - self.forcing


def accelerations(mass_matrix: sp.Matrix, forcing: sp.Matrix) -> sp.Matrix:
    """q̈ = M⁻¹ f by Cramer's rule on the 2×2 pitch/drive block (φ̈ decouples)."""
    Mpp = mass_matrix[:2, :2]
    det = Mpp[0, 0] * Mpp[1, 1] - Mpp[0, 1] * Mpp[1, 0]  # not expanded: M12 is shared
    pitch = Mpp.adjugate() * forcing[:2, :] / det
    return sp.Matrix([pitch[0], pitch[1], forcing[2] / mass_matrix[2, 2]])


def state_derivative(mass_matrix: sp.Matrix, forcing: sp.Matrix) -> sp.Matrix:
    """ẋ = [θ̇, ψ̇, θ̈, ψ̈, φ̇, φ̈] of M(q) q̈ = f."""
    a = accelerations(mass_matrix, forcing)
    return sp.Matrix([theta_dot, psi_dot, a[0], a[1], phi_dot, a[2]])
