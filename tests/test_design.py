"""Lie tools, flat output (eq. 23), LQR and backstepping."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm, solve_continuous_are

from twr_symbolic import cli, parameters
from twr_symbolic.design import backstepping, flatness, lie, lqr
from twr_symbolic.design import controllers as design
from twr_symbolic.errors import DesignError
from twr_symbolic.model import linearization, mechanics, symbols

SIG4 = 5e-4


@pytest.fixture(scope="module")
def designed():
    return design.design_controllers(parameters.load("paper"))


# --- Lie tools ------------------------------------------------------------------------


def test_lie_derivative_and_bracket_closed_forms():
    x1, x2 = sp.symbols("x1 x2")
    x = sp.Matrix([x1, x2])
    f = sp.Matrix([x2, -sp.sin(x1)])  # pendulum
    g = sp.Matrix([0, 1])
    assert lie.lie_derivative(x1, f, x) == x2
    assert lie.lie_derivative(x1, f, x, 2) == -sp.sin(x1)
    assert lie.lie_bracket(f, g, x) == sp.Matrix([-1, 0])
    assert lie.ad(f, g, x, 2) == sp.Matrix([0, -sp.cos(x1)])
    assert lie.relative_degree(x1, f, g, x) == 2
    assert lie.relative_degree(x2, f, g, x) == 1
    assert lie.relative_degree(sp.S(1), f, g, x) is None


def test_involutivity_of_a_classic_non_involutive_pair():
    # {∂/∂x1, ∂/∂x2 + x1 ∂/∂x3} in R³: the bracket is ∂/∂x3, not in the span.
    x = sp.Matrix(sp.symbols("x1:4"))
    fields = [sp.Matrix([1, 0, 0]), sp.Matrix([0, 1, x[0]])]
    result = lie.involutivity(fields, x, {s: 0.3 for s in x})
    assert not result.involutive and result.failing == ((0, 1),) and result.rank == 2
    assert lie.involutivity(fields[:1], x, {s: 0 for s in x}).involutive


@pytest.fixture(scope="module")
def pitch_fields(paper_params_module):
    f, g = mechanics.pitch_input_affine(mechanics.derive("exact"))
    values = symbols.substitutions(paper_params_module)
    return f.xreplace(values), g.xreplace(values), mechanics.STATE[:4, :]


@pytest.fixture(scope="module")
def paper_params_module():
    return parameters.load("paper")


@pytest.mark.parametrize(
    ("point", "failing"),
    [
        ((0.0, 0.05, 0.0, 0.0), ((0, 2),)),  # tilted at rest: [g, ad_f² g] ∉ D
        ((0.0, 0.0, 0.0, 0.5), ((1, 2),)),  # upright, pitching: [ad_f g, ad_f² g] ∉ D
        ((0.0, 0.3, 1.0, -0.5), ((0, 1), (0, 2))),
    ],
)
def test_nonlinear_pitch_subsystem_is_not_input_state_linearizable(pitch_fields, point, failing):
    f, g, x = pitch_fields
    result = lie.input_state_linearizability(f, g, x, dict(zip(x, point)))
    assert result.controllability_rank == 4, "condition (i) holds"
    assert not result.involutivity.involutive, "condition (ii) fails"
    assert result.involutivity.failing == failing
    assert not result.linearizable


def test_the_linearized_pitch_subsystem_is_controllable_and_linearizable(pitch_fields, designed):
    f, g, x = pitch_fields
    at_rest = lie.input_state_linearizability(f, g, x, dict.fromkeys(x, 0))
    assert at_rest.linearizable  # at the equilibrium point itself both hold
    ctrb = lie.controllability_matrix(designed.linear_exact.pitch_A, designed.linear_exact.pitch_B)
    assert ctrb.rank() == 4 and ctrb.det() != 0


# --- flat output, eq. (23) ------------------------------------------------------------


def test_eq23_canonical_form(designed):
    numbers = designed.flat.numeric()
    a, b = numbers["a"], numbers["b"]
    assert a[0] == 0
    assert a[1] == pytest.approx(11695.23, rel=SIG4)
    assert a[2] == pytest.approx(269.62, rel=SIG4)
    assert a[3] == pytest.approx(-240.28, rel=SIG4)
    assert b == pytest.approx(-5478.98, rel=SIG4)
    # The a's are the characteristic polynomial of eq. (21)'s A, whatever c is.
    np.testing.assert_allclose(
        np.poly(designed.linear.pitch_A)[::-1][:4], -a, rtol=1e-12, atol=1e-9
    )


def test_flat_output_relative_degree_and_exact_chain(designed):
    flat, model = designed.flat, designed.linear_exact
    c, A, B = flat.c, model.pitch_A, model.pitch_B
    assert [(c * A**k * B)[0, 0] for k in range(3)] == [0, 0, 0]
    assert (c * A**3 * B)[0, 0] == flat.b
    A_z, B_z = flat.chain_matrices()
    assert (flat.T * A - A_z * flat.T).applyfunc(sp.cancel) == sp.zeros(4, 4)
    assert (flat.T * B - B_z).applyfunc(sp.cancel) == sp.zeros(4, 1)
    assert flat.T * flat.T_inv == sp.eye(4)


def test_flat_output_is_the_axle_angular_momentum(designed, linear):
    # y ∝ [1, 1] M0 q over (θ, ψ): an internal motor torque cannot change it directly.
    M0 = linear.mass[:2, :2].xreplace(
        {k: sp.Rational(repr(v)) for k, v in symbols.substitutions(designed.params).items()}
    )
    momentum = sp.Matrix([[1, 1]]) * M0
    assert designed.flat.c[:2] == list(momentum / momentum[1])
    assert designed.flat.c[2:] == [0, 0]


def test_normalizations_scale_the_input_gain(designed):
    model = designed.linear_exact
    unit = flatness.flat_transform(model.pitch_A, model.pitch_B, "unit-gain")
    theta = flatness.flat_transform(model.pitch_A, model.pitch_B, "theta")
    assert unit.b == 1
    assert theta.c[0] == 1
    assert unit.a == designed.flat.a == theta.a
    assert float(theta.b) / float(designed.flat.b) == pytest.approx(
        1 / float(designed.flat.c[0]), rel=1e-14
    )
    with pytest.raises(DesignError, match="normalization 'psi'"):
        flatness.flat_transform(model.pitch_A, model.pitch_B, "psi")


def test_reference_state_and_feedforward_solve_the_plant(designed):
    # x_ref(t) = T⁻¹ z_ref, u_ff from y_d⁽⁴⁾: A x_ref + B u_ff = d/dt x_ref.
    t = sp.Symbol("t")
    y_d = sp.Rational(1, 10) * sp.sin(3 * t)
    derivs = sp.Matrix([y_d.diff(t, k) for k in range(5)])
    x_ref, u_ff = flatness.reference_state(designed.flat, derivs)
    model = designed.linear_exact
    residual = (model.pitch_A * x_ref + model.pitch_B * u_ff - x_ref.diff(t)).applyfunc(sp.simplify)
    assert residual == sp.zeros(4, 1)
    with pytest.raises(DesignError, match="4 derivatives"):
        flatness.reference_state(designed.flat, derivs[:4, :])


# --- LQR ------------------------------------------------------------------------------


def test_scalar_lqr_closed_form():
    # ẋ = a x + b u: P = (a + sqrt(a² + b² q / r)) r / b², K = b P / r.
    a, b, q, r = 0.7, 2.0, 3.0, 0.5
    result = lqr.lqr([[a]], [[b]], [[q]], [[r]])
    P = (a + np.sqrt(a**2 + b**2 * q / r)) * r / b**2
    assert result.P[0, 0] == pytest.approx(P, rel=1e-12)
    assert result.K[0, 0] == pytest.approx(b * P / r, rel=1e-12)
    # The integrator with Q = R = 1: S = sqrt(Q R) = 1.
    assert lqr.lqr([[0.0]], [[1.0]]).P[0, 0] == pytest.approx(1.0, rel=1e-12)


def test_pitch_lqr_riccati_residual_and_stability(designed):
    A, B = designed.linear.pitch_A, designed.linear.pitch_B
    d = designed.lqr_pitch
    residual = A.T @ d.P + d.P @ A - d.P @ B @ B.T @ d.P + np.eye(4)
    assert np.abs(residual).max() < 1e-8 * np.abs(d.P).max() * np.abs(A).max()
    assert np.all(np.linalg.eigvals(A - B @ d.K).real < 0)
    # K is rounded to 12 significant digits (deterministic generated code).
    np.testing.assert_allclose(d.K, B.T @ d.P, rtol=2e-12)
    # The first entry of K is −sqrt(Q11 / R) for the free wheel angle θ.
    assert d.K[0, 0] == pytest.approx(-1.0, rel=1e-9)


def test_sampled_lqr_is_stable_and_approaches_the_continuous_one(designed):
    A, B = designed.linear.pitch_A, designed.linear.pitch_B
    assert np.all(np.abs(designed.dlqr_pitch.closed_loop_poles) < 1)
    fine = lqr.dlqr(A, B, sample_period=1e-5)
    np.testing.assert_allclose(fine.K, designed.lqr_pitch.K, rtol=2e-3)
    Ad, _ = lqr.zoh_discretize(A, B, 1e-3)
    np.testing.assert_allclose(Ad, expm(A * 1e-3), rtol=1e-12)


def test_lqr_matches_an_independent_riccati_solution(designed):
    A, B = designed.linear.yaw_A, designed.linear.yaw_B
    P = solve_continuous_are(A, B, np.diag([2.0, 1.0]), np.array([[0.5]]))
    result = lqr.lqr(A, B, [[2.0, 1.0]], 0.5)
    np.testing.assert_allclose(result.K, B.T @ P / 0.5, rtol=2e-12)


# --- backstepping ---------------------------------------------------------------------


def test_certificate_pitch_chain_with_symbolic_gains(designed):
    """Both checks: in the error coordinates, and V̇ expanded in the original ones."""
    assert designed.pitch.certificate_residual() == 0
    assert designed.pitch.certificate_residual("expanded", sp.expand) == 0
    assert designed.pitch.gains == backstepping.gain_symbols(4)


def test_certificate_yaw(designed):
    assert designed.yaw.certificate_residual() == 0
    assert designed.yaw.certificate_residual("expanded", sp.expand) == 0


def _long_chain(n: int) -> backstepping.StrictFeedbackSystem:
    """ẋ_i = x_i² sin x_1 + (1 + x_1²) x_{i+1}, ẋ_n = x_1 sin x_n + (1 + x_1²) u."""
    x, u = sp.symbols(f"x1:{n + 1}", real=True), sp.Symbol("u", real=True)
    drift = [x[i] ** 2 * sp.sin(x[0]) for i in range(n - 1)] + [x[0] * sp.sin(x[n - 1])]
    return backstepping.StrictFeedbackSystem(x, tuple(drift), (1 + x[0] ** 2,) * n, u)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_certificate_of_a_long_nonlinear_chain(n):
    """The error-coordinate check is exact on a nonlinear chain (n = 3: also expanded)."""
    result = backstepping.design(_long_chain(n))
    assert result.certificate_residual() == 0
    assert result.error_rates() == (0,) * n
    if n <= 2:
        assert result.certificate_residual("expanded") == 0


def test_a_wrong_law_fails_the_certificate():
    """The check can fail: a law with an extra term leaves it in ė_n."""
    result = backstepping.design(_long_chain(3))
    x1 = result.system.states[0]
    broken = dataclasses.replace(result, law=result.law + x1)
    rates = broken.error_rates()  # a nonzero entry is one shown nonzero at a point
    assert rates[:2] == (0, 0) and rates[2] != 0
    assert broken.certificate_residual() != 0


def test_certificate_on_a_symbolic_chain_with_drift():
    z = sp.symbols("z1:5")
    a = sp.symbols("a1:5")
    b, u = sp.symbols("b u", nonzero=True)
    drift = sum(ai * zi for ai, zi in zip(a, z))
    result = backstepping.design(backstepping.chain_with_drift(z, drift, b, u))
    assert result.certificate_residual() == 0


@pytest.mark.parametrize(
    ("f", "g"),
    [
        (("x1**2", "0"), ("1", "1")),  # the example
        (("sin(x1)", "x1*x2"), ("1 + x1**2", "exp(x1)")),
    ],
)
def test_certificate_nonlinear_strict_feedback(f, g):
    x1, x2, u = sp.symbols("x1 x2 u")
    system = backstepping.StrictFeedbackSystem(
        (x1, x2), tuple(sp.sympify(e) for e in f), tuple(sp.sympify(e) for e in g), u
    )
    result = backstepping.design(system)
    assert result.certificate_residual() == 0
    # The tracking error really obeys ė = A_e e in closed loop.
    for i, e in enumerate(result.errors):
        rate = result.time_derivative(e)
        target = (result.error_matrix() * sp.Matrix(result.errors))[i]
        assert sp.simplify(rate - target) == 0


def test_reference_derivatives_reach_order_n(designed):
    # u1 depends on y_d⁽⁴⁾ (the paper's eqs. 39-52 stop at z̈_d).
    law = designed.pitch.law
    for k, r in enumerate(design.PITCH_REFERENCE):
        assert law.diff(r) != 0, f"y_d^({k}) missing"
    assert designed.pitch.virtual_controls[2].diff(design.PITCH_REFERENCE[3]) != 0
    assert designed.pitch.virtual_controls[2].diff(design.PITCH_REFERENCE[4]) == 0
    # Coefficient of y_d⁽⁴⁾ is exactly 1/b: u = (y_d⁽⁴⁾ − …) / b.
    assert law.diff(design.PITCH_REFERENCE[4]) == 1 / designed.flat.b


def test_strict_feedback_validation():
    x1, x2, u = sp.symbols("x1 x2 u")
    with pytest.raises(DesignError, match="later states"):
        backstepping.StrictFeedbackSystem((x1, x2), (x2, 0), (1, 1), u)
    with pytest.raises(DesignError, match="g_1 is zero"):
        backstepping.StrictFeedbackSystem((x1, x2), (0, 0), (0, 1), u)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.01, 100.0), min_size=4, max_size=4))
def test_backstepping_error_dynamics_hurwitz_and_equal_to_the_closed_loop(designed, gains):
    A_e = np.array(
        designed.pitch.error_matrix().xreplace(designed.pitch.substitute_gains(gains)),
        dtype=float,
    )
    assert np.linalg.eigvals(A_e).real.max() < 0
    K = np.array((designed.pitch.equivalent_gain(gains) * designed.flat.T).evalf(17), dtype=float)
    closed = designed.linear.pitch_A - designed.linear.pitch_B @ K
    # Same spectrum: compare the characteristic polynomials (robust to ordering).
    np.testing.assert_allclose(np.poly(closed), np.poly(A_e), rtol=1e-7)


def test_default_gains_respect_the_voltage_limit_from_a_tilt(designed):
    # Linear plant, ψ0 = 0.1 rad, y_d = 0: |v_l| = |v_r| = |u1| / 2 ≤ 8 V.
    K = designed.pitch_equivalent_gain()
    closed = designed.linear.pitch_A - designed.linear.pitch_B @ K
    h = 1e-4
    step = expm(closed * h)
    x = np.array([0.0, 0.1, 0.0, 0.0])
    peak, last_outside = 0.0, 0.0
    for k in range(40000):
        peak = max(peak, abs((K @ x)[0]) / 2)
        if abs(x[1]) > 0.002:
            last_outside = k * h
        x = step @ x
    assert peak < 8.0
    assert peak == pytest.approx(4.52, abs=0.01)  # the value the design docstring states
    assert 0.6 < last_outside < 0.8  # "about 0.7 s"


def test_yaw_default_gains_settle_in_about_0_3_s(designed):
    K = designed.yaw_equivalent_gain()
    closed = designed.linear.yaw_A - designed.linear.yaw_B @ K
    times = np.linspace(0, 1, 10001)
    step, x, phi = expm(closed * (times[1] - times[0])), np.array([1.0, 0.0]), []
    for _ in times:
        phi.append(x[0])
        x = step @ x
    phi = np.array(phi)
    settling = times[np.nonzero(np.abs(phi) > 0.02)[0][-1]]
    assert 0.27 < settling < 0.31  # the design docstring: 0.29 s
    assert abs(K[0, 0]) / 2 < 3.8  # |v_l,r| at the step


# --- bad input ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"pitch_gains": (1, 1, 0, 1)}, "c_3 must be a finite number > 0"),
        ({"pitch_gains": (1, 1, -2, 1)}, "c_3 must be a finite number > 0"),
        ({"pitch_gains": (1, 1, 1)}, "needs 4 gains"),
        ({"yaw_gains": (1, float("nan"))}, "yaw backstepping gain c_2"),
        ({"Q": [[1, 1, -1, 1]]}, "Q must be positive semi-definite"),
        ({"Q": np.ones((3, 3))}, "Q must be 4×4"),
        ({"R": 0.0}, "R must be positive definite"),
        ({"normalization": "psi"}, "normalization 'psi'"),
        ({"sample_period": 0.0}, "sample period must be > 0"),
    ],
)
def test_bad_design_input(kwargs, message):
    with pytest.raises(DesignError, match=message):
        design.design_controllers(parameters.load("paper"), **kwargs)


def test_uncontrollable_parameter_set_is_reported(tmp_path, capsys):
    path = tmp_path / "no_motor.toml"
    path.write_text("[parameters]\nK_t = 0\n")
    with pytest.raises(DesignError, match="pitch subsystem is not controllable"):
        design.design_controllers(parameters.load(path))
    assert cli.main(["report", "--params", str(path)]) == 2
    assert "not controllable" in capsys.readouterr().err


def test_cli_rejects_bad_gains(capsys):
    assert cli.main(["report", "--pitch-gains", "1,2,-3,4"]) == 2
    assert "c_3" in capsys.readouterr().err


def test_report_has_the_design_keys(capsys, designed):
    import json

    assert cli.main(["report", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["flat"]["c"]) == 4 and np.shape(out["flat"]["T"]) == (4, 4)
    assert len(out["flat"]["a"]) == 4 and out["flat"]["b"] == pytest.approx(-5478.98, rel=SIG4)
    assert np.shape(out["lqr"]["K"]) == (1, 4)
    assert out["backstepping"]["gains"] == list(design.DEFAULT_PITCH_GAINS)
    np.testing.assert_allclose(
        out["backstepping"]["K_equivalent"], designed.pitch_equivalent_gain(), rtol=1e-15
    )
    assert np.shape(out["backstepping"]["yaw"]["K_equivalent"]) == (1, 2)
    assert np.shape(out["lqr"]["yaw"]["K"]) == (1, 2)
    assert out["lqr"]["sampled"]["sample_period"] == lqr.DEFAULT_SAMPLE_PERIOD


def test_linear_model_is_reachable_through_linearization(designed):
    # The exact (rational) and float linear models agree.
    np.testing.assert_allclose(
        np.array(designed.linear_exact.pitch_A, dtype=float),
        designed.linear.pitch_A,
        rtol=1e-14,
    )
    assert isinstance(designed.linear_exact, linearization.LinearModel)
