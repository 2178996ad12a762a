"""Equations of motion: the paper's equations, the two forms, and physics checks."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from twr_symbolic.model import linearization, mechanics, symbols
from twr_symbolic.model.mechanics import (
    STATE,
    phi_dot,
    psi,
    psi_dot,
    theta_dot,
    v_l,
    v_r,
)
from twr_symbolic.model.symbols import SYMBOLS
from twr_symbolic.parameters import NAMES

S = SYMBOLS
g, m, R, J_w, M, W = (S[k] for k in ("g", "m", "R", "J_w", "M", "W"))
L, J_psi, J_phi, J_m, n, f_w = (S[k] for k in ("L", "J_psi", "J_phi", "J_m", "n", "f_w"))
alpha, beta = mechanics.motor_constants()


def is_zero(matrix) -> bool:
    return sp.Matrix(matrix).applyfunc(lambda e: sp.simplify(sp.expand(e))).is_zero_matrix


def test_generalized_forces_are_eqs_11_to_13():
    # Eq. (13) printed with −α(u_r − u_l): the sign must be + (eq. 20, and u_r pushes
    # the right wheel forward, which turns the robot left, φ̇ > 0).
    expected = sp.Matrix(
        [
            alpha * (v_l + v_r) + 2 * beta * psi_dot - 2 * (beta + f_w) * theta_dot,
            -alpha * (v_l + v_r) - 2 * beta * psi_dot + 2 * beta * theta_dot,
            W / (2 * R) * alpha * (v_r - v_l) - W**2 / (2 * R**2) * (beta + f_w) * phi_dot,
        ]
    )
    assert is_zero(mechanics.generalized_forces() - expected)


def test_linearized_equations_are_eqs_8_to_10(linear):
    # Eqs. (8)-(10) and (18)-(20) as they should read (errata E4-E7).
    mass = sp.Matrix(
        [
            [(2 * m + M) * R**2 + 2 * J_w + 2 * n**2 * J_m, M * L * R - 2 * n**2 * J_m, 0],
            [M * L * R - 2 * n**2 * J_m, M * L**2 + J_psi + 2 * n**2 * J_m, 0],
            [0, 0, m * W**2 / 2 + J_phi + W**2 / (2 * R**2) * (J_w + n**2 * J_m)],
        ]
    )
    stiffness = sp.diag(0, -M * g * L, 0)
    damping = sp.Matrix(
        [
            [2 * (beta + f_w), -2 * beta, 0],
            [-2 * beta, 2 * beta, 0],
            [0, 0, W**2 / (2 * R**2) * (beta + f_w)],
        ]
    )
    input_gain = sp.Matrix([[alpha, alpha], [-alpha, -alpha], [-1, 1]]).multiply_elementwise(
        sp.Matrix([[1, 1], [1, 1], [W * alpha / (2 * R), W * alpha / (2 * R)]])
    )
    assert is_zero(linear.mass - mass)
    assert is_zero(linear.stiffness - stiffness)
    assert is_zero(linear.damping - damping)
    assert is_zero(linear.input_gain - input_gain)


def test_paper_and_exact_forms_have_the_same_linearization(exact, paper_form):
    lin_exact = linearization.linearize(exact)
    lin_paper = linearization.linearize(paper_form)
    assert is_zero(lin_exact.A - lin_paper.A)
    assert is_zero(lin_exact.B - lin_paper.B)


def test_exact_minus_paper_is_the_turning_body_momentum(exact, paper_form):
    # Independent of the code's algebra: the paper form loses the body's lateral
    # momentum p = M L sin ψ φ̇ being turned by the heading rate. Along the wheel
    # direction that is a force φ̇ p (R per unit θ); in the yaw equation the torque
    # −R θ̇ p (the rolling velocity crossed with p).
    p_lateral = M * L * sp.sin(psi) * phi_dot
    expected = sp.Matrix([R * phi_dot * p_lateral, 0, -R * theta_dot * p_lateral])
    difference = mechanics.form_difference(exact, paper_form)
    assert is_zero(difference - expected)
    assert difference.subs(phi_dot, 0) == sp.zeros(3, 1)
    assert difference.subs(phi_dot, 0.3) != sp.zeros(3, 1)


def test_mass_matrix_is_symmetric_positive_definite(exact, paper_params, rng):
    symbols = [S[k] for k in NAMES]
    mass = sp.lambdify([STATE, symbols], exact.mass_matrix, "numpy")
    for _ in range(200):
        state = rng.uniform(-np.pi, np.pi, 6)
        values = paper_params.as_vector() * rng.uniform(0.5, 2.0, len(NAMES))
        matrix = np.asarray(mass(state, values), dtype=float)
        assert np.array_equal(matrix, matrix.T)
        assert np.linalg.eigvalsh(matrix).min() > 0


def _numeric(expr, params):
    symbols = [S[k] for k in NAMES]
    f = sp.lambdify([STATE, mechanics.INPUTS, symbols], expr, "numpy")
    values = params.as_vector()
    return lambda x, v: np.asarray(f(x, v, values), dtype=float).ravel()


@pytest.mark.parametrize("form", mechanics.FORMS)
def test_energy_is_conserved_without_friction_and_back_emf(form, paper_params, rng):
    eom = mechanics.derive(form)
    params = paper_params.replace(f_m=0.0, f_w=0.0, K_b=0.0)
    rhs = _numeric(eom.state_derivative, params)
    energy = _numeric(sp.Matrix([eom.kinetic_energy + eom.potential_energy]), params)
    x0 = np.concatenate([rng.uniform(-1.0, 1.0, 2), rng.uniform(-8.0, 8.0, 2), [0.3, 5.0]])
    x0[1] = 1.2  # a large tilt: the pendulum swings through the bottom
    zero = np.zeros(2)
    solution = solve_ivp(
        lambda t, x: rhs(x, zero), (0.0, 2.0), x0, method="DOP853", rtol=1e-13, atol=1e-13
    )
    assert solution.success
    e = np.array([energy(x, zero)[0] for x in solution.y.T])
    assert np.ptp(e) / abs(e[0]) < 1e-8
    assert np.ptp(solution.y[1]) > 1.0, "the trajectory must really move"


def test_friction_dissipates_energy(exact, paper_params):
    rhs = _numeric(exact.state_derivative, paper_params)
    energy = _numeric(sp.Matrix([exact.kinetic_energy + exact.potential_energy]), paper_params)
    zero = np.zeros(2)
    x0 = np.array([0.0, 0.5, 2.0, -3.0, 0.0, 4.0])
    solution = solve_ivp(lambda t, x: rhs(x, zero), (0.0, 1.0), x0, rtol=1e-10, atol=1e-10)
    e = np.array([energy(x, zero)[0] for x in solution.y.T])
    assert np.all(np.diff(e) <= 1e-12)
    assert e[-1] < e[0] - 1e-3


def test_exact_form_matches_sympy_lagranges_method_with_multipliers(
    exact, paper_form, paper_params, rng
):
    # An independent formulation of the same mechanics: SymPy's LagrangesMethod with
    # the rolling constraints as nonholonomic constraint equations (Lagrange
    # multipliers), on the free Lagrangian. Conservative case: v = 0, no friction.
    from sympy.physics.mechanics import LagrangesMethod, dynamicsymbols

    free = mechanics.energies().lagrangian
    X, Y, TH, PS, PH = dynamicsymbols("X Y TH PS PH")
    t = dynamicsymbols._t
    coords = {
        mechanics.x: X,
        mechanics.y: Y,
        mechanics.theta: TH,
        psi: PS,
        mechanics.phi: PH,
    }
    rates = {
        mechanics.x_dot: X.diff(t), mechanics.y_dot: Y.diff(t), theta_dot: TH.diff(t),
        psi_dot: PS.diff(t), phi_dot: PH.diff(t),
    }  # fmt: skip
    lagrangian = free.xreplace(rates).xreplace(coords)
    rolling = [
        X.diff(t) - R * TH.diff(t) * sp.cos(PH),
        Y.diff(t) - R * TH.diff(t) * sp.sin(PH),
    ]
    method = LagrangesMethod(lagrangian, [X, Y, TH, PS, PH], nonhol_coneqs=rolling)
    method.form_lagranges_equations()
    params = paper_params.replace(f_m=0.0, f_w=0.0, K_b=0.0)
    values = symbols.substitutions(params)
    mass_full = method.mass_matrix_full.xreplace(values)
    forcing_full = method.forcing_full.xreplace(values)
    ours = _numeric(exact.state_derivative, params)
    papers = _numeric(paper_form.state_derivative, params)
    unknowns = [*(c.diff(t) for c in (X, Y, TH, PS, PH))]
    for _ in range(5):
        th, ps, ph, thd, psd, phd = rng.uniform(-2, 2, 6)
        point = {
            X: 0.1, Y: -0.2, TH: th, PS: ps, PH: ph,
            unknowns[0]: R.xreplace(values) * thd * np.cos(ph),
            unknowns[1]: R.xreplace(values) * thd * np.sin(ph),
            unknowns[2]: thd, unknowns[3]: psd, unknowns[4]: phd,
        }  # fmt: skip
        solution = mass_full.xreplace(point).LUsolve(forcing_full.xreplace(point))
        # solution = [q̇ (5), q̈ (5), λ (2)]; compare θ̈, ψ̈, φ̈.
        theirs = np.array([float(solution[k]) for k in (7, 8, 9)])
        mine = ours(np.array([th, ps, thd, psd, ph, phd]), np.zeros(2))[[2, 3, 5]]
        np.testing.assert_allclose(mine, theirs, rtol=1e-10, atol=1e-10)
        # ... which the paper form, missing the turning-momentum terms, does not meet.
        paper_says = papers(np.array([th, ps, thd, psd, ph, phd]), np.zeros(2))[[2, 3, 5]]
        assert np.abs(paper_says - theirs).max() > 1e-3


@pytest.mark.parametrize("form", mechanics.FORMS)
def test_rotors_spinning_in_space_are_the_paper_s_rotors_with_the_model_s_inertias(form):
    """A rotor in a stator fixed to the body turns at ψ̇ + n (θ̇_j − ψ̇); written here, its
    energy less the paper's ½ n² J_m (θ̇_j − ψ̇)² adds a constant mass matrix. Every form
    with the model's J_m (n − 1)/n, J_w + n J_m, J_psi + 2 (1 − n) J_m is that exactly."""
    eom = mechanics.derive(form)
    wheels = [theta_dot - W / (2 * R) * phi_dot, theta_dot + W / (2 * R) * phi_dot]
    extra = sum(
        J_m / 2 * (psi_dot + n * (w - psi_dot)) ** 2 - n**2 * J_m / 2 * (w - psi_dot) ** 2
        for w in wheels
    )
    speeds = [theta_dot, psi_dot, phi_dot]
    added = sp.hessian(extra, speeds)
    model = {J_m: J_m * (n - 1) / n, J_w: J_w + n * J_m, J_psi: J_psi + 2 * (1 - n) * J_m}
    assert is_zero(eom.mass_matrix.xreplace(model) - eom.mass_matrix - added)
    assert is_zero(eom.forcing.xreplace(model) - eom.forcing)
    assert added != sp.zeros(3, 3)  # the pitch rate does enter: [[0, nJ_m], [nJ_m, ...]]
