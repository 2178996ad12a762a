"""Riccati solutions that do not depend on the machine: SciPy's, polished in extended precision.

SciPy's solvers (LAPACK's QZ on OpenBLAS) round differently on different processors; on
an ill-conditioned equation, such as the Kalman filter's at a 1 ms sample with a slowly
walking gyro bias, their solutions differ from one machine to another in the tenth
digit, and so would the generated constants. :func:`polished_dare` takes SciPy's
solution as the start of Hewer's Newton iteration in ``mpmath`` at 40 digits, which
converges quadratically to the exact solution of the equation given; rounded to double
precision, that is the same on every machine.
"""

from __future__ import annotations

import mpmath
import numpy as np
from scipy.linalg import solve_discrete_lyapunov

__all__ = ["DIGITS", "as_floats", "polished_dare", "solve"]

#: The working precision of the polish [decimal digits].
DIGITS = 40


def _mp(array) -> mpmath.matrix:
    return mpmath.matrix(np.atleast_2d(np.asarray(array, dtype=float)).tolist())


def as_floats(matrix: mpmath.matrix) -> np.ndarray:
    """An ``mpmath`` matrix as a float array, each entry rounded to the nearest double."""
    return np.array(matrix.tolist(), dtype=float)


def solve(a: mpmath.matrix, b: mpmath.matrix) -> mpmath.matrix:
    """X of a X = b, column by column (``mpmath.lu_solve`` takes one right-hand side)."""
    columns = [mpmath.lu_solve(a, b.column(j)) for j in range(b.cols)]
    x = mpmath.matrix(a.cols, b.cols)
    for j, column in enumerate(columns):
        for i in range(a.cols):
            x[i, j] = column[i]
    return x


def polished_dare(a, b, q, r, s, start, *, max_steps: int = 40) -> mpmath.matrix:
    """X of aᵀ X a − X − (aᵀ X b + s)(r + bᵀ X b)⁻¹(bᵀ X a + sᵀ) + q = 0, to :data:`DIGITS`.

    SciPy's convention (``scipy.linalg.solve_discrete_are(a, b, q, r, s=s)``). From the
    stabilizing solution ``start`` (SciPy's), Newton's iteration with the residual in
    extended precision: with G = (r + bᵀ X b)⁻¹ (bᵀ X a + sᵀ) and Φ = a − b G, the
    correction ΔX solves the Stein equation ΔX − Φᵀ ΔX Φ = residual(X). The correction
    is solved in double precision (SciPy), so each step gains as many digits as that
    solve keeps; the residual, and so the limit, is extended precision's alone.

    Returns
    -------
    mpmath.matrix
        The solution at :data:`DIGITS` digits (symmetric to that precision).

    Raises
    ------
    ArithmeticError
        If the iteration does not converge in ``max_steps`` (``start`` far from the
        stabilizing solution, or an equation too ill-conditioned for the corrections).
    """
    with mpmath.workdps(DIGITS):
        a, b, q, r, s, x = (_mp(m) for m in (a, b, q, r, s, start))
        x = (x + x.T) / 2
        tolerance = mpmath.mpf(10) ** (5 - DIGITS)
        for _ in range(max_steps):
            xa, xb = x * a, x * b
            gain = solve(r + b.T * xb, b.T * xa + s.T)
            residual = a.T * xa - x - (a.T * xb + s) * gain + q
            phi = as_floats(a - b * gain)
            step = _mp(solve_discrete_lyapunov(phi.T, as_floats((residual + residual.T) / 2)))
            x = x + (step + step.T) / 2
            if mpmath.mnorm(step, 1) <= tolerance * mpmath.mnorm(x, 1):
                return x
    raise ArithmeticError("the Riccati equation's Newton iteration did not converge")
