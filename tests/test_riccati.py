"""The Kalman filter's Riccati solution, polished in extended precision: the same on every
machine.

SciPy's solution of an ill-conditioned Riccati equation carries rounding errors that
depend on the processor's BLAS kernels; another machine's solution is modelled here by
SciPy's with a perturbation of that size, and the generated constants must not move.
"""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
from scipy import linalg

from twr_symbolic import parameters
from twr_symbolic.design import riccati
from twr_symbolic.design.estimators import constants, kalman


@pytest.fixture(scope="module")
def dual():
    """The Kalman filter's dual equation for the paper robot, as kalman_filter poses it."""
    m = kalman.linear_noise(
        parameters.load("paper"), kalman.SensorSettings(), 1e-3, kalman.DEFAULT_VOLTAGE_NOISE,
        "exact", 0.0,
    )  # fmt: skip
    r = m.R + m.C @ m.N + m.N.T @ m.C.T
    return m.Ad.T, m.C.T, m.Q, (r + r.T) / 2, m.Ad @ m.N


def _residual(dual, x, digits=60) -> float:
    """‖aᵀXa − X − (aᵀXb + s)(r + bᵀXb)⁻¹(bᵀXa + sᵀ) + q‖₁ / ‖X‖₁ at ``digits`` digits,
    written out here with the inverse (not the module's column solve)."""
    with mpmath.workdps(digits):
        a, b, q, r, s = (mpmath.matrix(np.atleast_2d(m).tolist()) for m in dual)
        x = x if isinstance(x, mpmath.matrix) else mpmath.matrix(x.tolist())
        res = (
            a.T * x * a - x - (a.T * x * b + s) * (r + b.T * x * b) ** -1 * (b.T * x * a + s.T) + q
        )
        return float(mpmath.mnorm(res, 1) / mpmath.mnorm(x, 1))


def _another_machine(x, rng, size=1e-9):
    """``x`` with a symmetric relative error of ``size``: another processor's rounding."""
    e = rng.standard_normal(x.shape)
    return x * (1 + size * (e + e.T) / 2)


def test_the_polished_solution_solves_the_equation_to_extended_precision(dual):
    start = linalg.solve_discrete_are(*dual[:4], s=dual[4])
    assert _residual(dual, riccati.polished_dare(*dual, start)) < 1e-30


def test_the_polish_does_not_depend_on_its_start(dual, rng):
    start = linalg.solve_discrete_are(*dual[:4], s=dual[4])
    mine = riccati.as_floats(riccati.polished_dare(*dual, start))
    theirs = riccati.as_floats(riccati.polished_dare(*dual, _another_machine(start, rng)))
    np.testing.assert_array_equal(mine, theirs)
    assert np.max(np.abs(mine - start) / np.abs(start).max()) > 1e-13  # the polish moved it


def test_the_kalman_constants_are_the_same_from_another_machines_riccati(monkeypatch, rng):
    p = parameters.load("paper")
    mine = constants.design_constants("kalman", p)
    solve = kalman.solve_discrete_are
    monkeypatch.setattr(
        kalman, "solve_discrete_are", lambda *a, **k: _another_machine(solve(*a, **k), rng)
    )
    np.testing.assert_array_equal(constants.design_constants("kalman", p), mine)


def test_a_start_far_from_the_solution_is_refused(dual):
    with pytest.raises(ArithmeticError, match="did not converge"):
        riccati.polished_dare(*dual, -np.eye(7), max_steps=3)
