"""The ``rigid`` form: the robot as a three-dimensional multibody system (Kane's method).

The ``paper`` and ``exact`` forms take the body's rotational energy as
½ J_ψ ψ̇² + ½ J_φ φ̇² at every tilt (eqs. 1–3), exact only when the body's roll
inertia equals its yaw inertia, and give the wheels no inertia about a diameter.
Here the same robot is built from rigid bodies with ``sympy.physics.mechanics`` and
its equations come from Kane's method, with the two rolling conditions as
nonholonomic velocity constraints. The result is M(q) q̈ = f(q, q̇, v) in the same
symbols as the other forms (``lagrangian.EquationsOfMotion``, form ``"rigid"``).

Modelling choices
    Frames. N inertial (N.z up); A the heading frame, N turned by φ about N.z (A.x
    the direction of travel, A.y from the right wheel to the left one); B the body,
    A turned by ψ about A.y (ψ > 0 tilts forward). B.x is the body's roll axis, B.y
    its pitch axis (the axle), B.z its long axis.
    Points. P the axle centre; the wheel centres P ± W/2 A.y; the body's centre of
    mass G = P + L B.z; the contact points, R below the wheel centres, as points of
    the wheels.
    Speeds. Independent: θ̇, ψ̇, φ̇. Dependent: the axle velocity in the heading frame,
    u_f A.x + u_s A.y; written in A it carries no φ, so the equations come out free
    of the heading without trigonometric rewriting.
    Rolling. No slip at either contact point. Of the six scalar conditions the
    vertical ones vanish, the sideways ones are both u_s = 0 and the forward ones are
    both u_f = R θ̇ (the wheel angles θ ∓ (W / 2R) φ already integrate their
    difference); these two go to Kane's method as velocity constraints.
    Body. Mass M at G; principal central inertias J_roll (B.x), J_psi (B.y), J_phi
    (B.z); no products of inertia (the robot is mirror-symmetric left to right, and
    a fore-aft product is taken as zero).
    Wheels. Mass m at their centres; axisymmetric: J_w about the axle, J_wd about any
    diameter. Their gyroscopic moment lies along the roll axis A.x, which no retained
    speed moves, so it does no work here.
    Rotors. ½ n² J_m (θ̇_j − ψ̇)² each, as in the other forms: a constant mass matrix.
    Loads. Gravity on G and the wheel centres; each motor's α v_j + β (ψ̇ − θ̇_j) on
    its wheel about A.y and its reaction on the body; the floor's −f_w θ̇_j.
    Not modelled. Lift-off and side slip (both wheels stay on the floor), motor
    inductance.

With J_roll = J_phi and J_wd = 0 the form is ``exact``; otherwise it adds the
Euler-Lagrange terms of ½ (J_roll − J_phi) sin²ψ φ̇² + J_wd φ̇² (``docs/conventions.md``).
"""

from __future__ import annotations

import sympy as sp
from sympy.core.function import AppliedUndef

from . import lagrangian
from .lagrangian import EquationsOfMotion, q_dot
from .symbols import SYMBOLS, phi, phi_dot, psi, psi_dot, theta, theta_dot, v_l, v_r

__all__ = ["derive_rigid"]

g, m, R, J_w, M, W, L = (SYMBOLS[k] for k in ("g", "m", "R", "J_w", "M", "W", "L"))
J_psi, J_phi, J_roll, J_wd = (SYMBOLS[k] for k in ("J_psi", "J_phi", "J_roll", "J_wd"))
J_m, n, f_w = (SYMBOLS[k] for k in ("J_m", "n", "f_w"))


def _canonical(expr: sp.Expr) -> sp.Expr:
    """expand with cos²ψ → 1 − sin²ψ: the canonical form of the other forms."""
    expr = sp.expand(sp.expand(expr).xreplace({sp.cos(psi) ** 2: 1 - sp.sin(psi) ** 2}))
    if phi in expr.free_symbols:
        raise AssertionError(f"the rigid form depends on the heading φ: {expr}")
    return expr


def derive_rigid() -> EquationsOfMotion:
    """M(q) q̈ = f(q, q̇, v) of the multibody robot (see the module's modelling choices).

    Returns
    -------
    EquationsOfMotion
        ``form="rigid"``, in the symbols of :mod:`twr_symbolic.model.mechanics` plus
        J_roll and J_wd; the kinetic energy is ½ q̇ᵀ M(q) q̇, the potential that of
        eq. (3).
    """
    from sympy.physics.mechanics import (  # ~0.1 s to import: only this form needs it
        KanesMethod,
        Point,
        ReferenceFrame,
        RigidBody,
        dynamicsymbols,
        inertia,
    )

    X, Y, TH, PS, PH = dynamicsymbols("X Y TH PS PH")
    u_th, u_ps, u_ph, u_f, u_s = dynamicsymbols("u_th u_ps u_ph u_f u_s")
    t = dynamicsymbols._t

    N = ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (PH, N.z))
    B = A.orientnew("B", "Axis", (PS, A.y))
    # The wheel angles never enter (axisymmetric wheels, inertia written in A): own
    # angle symbols keep the direction cosines small; only the rates are set.
    rate = {"l": u_th - W / (2 * R) * u_ph, "r": u_th + W / (2 * R) * u_ph}
    wheel_frames = {
        side: A.orientnew(f"W{side}", "Axis", (dynamicsymbols(f"TH_{side}"), A.y)) for side in rate
    }
    A.set_ang_vel(N, u_ph * N.z)
    B.set_ang_vel(A, u_ps * A.y)
    for side, frame in wheel_frames.items():
        frame.set_ang_vel(A, rate[side] * A.y)

    origin = Point("O")
    origin.set_vel(N, 0)
    axle = origin.locatenew("P", X * N.x + Y * N.y + R * N.z)
    axle.set_vel(N, u_f * A.x + u_s * A.y)
    centres = {"l": axle.locatenew("Cl", W / 2 * A.y), "r": axle.locatenew("Cr", -W / 2 * A.y)}
    body_centre = axle.locatenew("G", L * B.z)
    for point, frame in ((centres["l"], A), (centres["r"], A), (body_centre, B)):
        point.v2pt_theory(axle, N, frame)

    # Rolling without slipping: the contact points, as points of the wheels, stand still.
    slips = {}
    for side, centre in centres.items():
        contact = centre.locatenew(f"K{side}", -R * A.z)
        contact.v2pt_theory(centre, N, wheel_frames[side])
        slips[side] = [sp.expand(contact.vel(N).dot(e)) for e in (A.x, A.y, A.z)]
    if slips["l"] != slips["r"] or slips["l"][2] != 0:
        raise AssertionError("the two wheels' no-slip conditions are expected to coincide")
    constraints = slips["l"][:2]  # u_f − R θ̇ and u_s
    rolling = sp.solve(constraints, [u_f, u_s], dict=True)[0]

    body = RigidBody("body", body_centre, B, M, (inertia(B, J_roll, J_psi, J_phi), body_centre))
    wheel_inertia = inertia(A, J_wd, J_w, J_wd)
    wheels = [
        RigidBody(f"wheel_{side}", centres[side], wheel_frames[side], m,
                  (wheel_inertia, centres[side]))
        for side in rate
    ]  # fmt: skip
    alpha, beta = lagrangian.motor_constants()
    loads = [(body_centre, -M * g * N.z)] + [(c, -m * g * N.z) for c in centres.values()]
    for side, v in (("l", v_l), ("r", v_r)):
        torque = alpha * v + beta * (u_ps - rate[side])
        frame = wheel_frames[side]
        loads += [(frame, torque * A.y), (B, -torque * A.y), (frame, -f_w * rate[side] * A.y)]

    kane = KanesMethod(
        N,
        q_ind=[TH, PS, PH, X, Y],
        u_ind=[u_th, u_ps, u_ph],
        kd_eqs=[
            TH.diff(t) - u_th,
            PS.diff(t) - u_ps,
            PH.diff(t) - u_ph,
            X.diff(t) - (u_f * sp.cos(PH) - u_s * sp.sin(PH)),
            Y.diff(t) - (u_f * sp.sin(PH) + u_s * sp.cos(PH)),
        ],
        u_dependent=[u_f, u_s],
        velocity_constraints=constraints,
    )
    kane.kanes_equations([body, *wheels], loads)
    # KanesMethod's mass matrix of a nonholonomic system is 5×5: the three dynamic
    # rows in the derivatives of all five speeds, then the two differentiated
    # constraints C_i u̇_i + C_d u̇_d = F_c. Eliminate u̇_d.
    full_mass, full_forcing = kane.mass_matrix, kane.forcing
    M_ii, M_id = full_mass[:3, :3], full_mass[:3, 3:]
    C_i, C_d, F_c = full_mass[3:, :3], full_mass[3:, 3:], full_forcing[3:, :]
    solve_d = M_id * C_d.inv()
    mass, forcing = M_ii - solve_d * C_i, full_forcing[:3, :] - solve_d * F_c

    plain = {u_th: theta_dot, u_ps: psi_dot, u_ph: phi_dot, TH: theta, PS: psi, PH: phi}
    speeds = sp.Matrix([u_th, u_ps, u_ph])
    rotors = sp.zeros(3, 3)
    for side in rate:
        c = sp.Matrix([rate[side] - u_ps]).jacobian(speeds)
        rotors += n**2 * J_m * c.T * c
    mass = (mass + rotors).xreplace(rolling).xreplace(plain).applyfunc(_canonical)
    forcing = forcing.xreplace(rolling).xreplace(plain).applyfunc(_canonical)
    if any(e.atoms(AppliedUndef) or e.atoms(sp.Derivative) for e in (mass, forcing)):
        raise AssertionError("functions of time are left in the rigid equations")
    if mass[:2, 2] != sp.zeros(2, 1) or mass[2, :2] != sp.zeros(1, 2):
        raise AssertionError("pitch/drive and yaw accelerations are expected to decouple")
    return EquationsOfMotion(
        "rigid",
        sp.ImmutableMatrix(mass.applyfunc(sp.factor_terms)),
        sp.ImmutableMatrix(forcing.applyfunc(sp.collect_const)),
        _canonical((q_dot.T * mass * q_dot)[0, 0] / 2),
        lagrangian.energies().potential,
    )
