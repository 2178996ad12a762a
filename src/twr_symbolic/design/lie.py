"""Lie-algebra tools for input-affine systems ẋ = f(x) + g(x) u (Isidori, ch. 4).

Vector fields are SymPy column matrices, scalar fields SymPy expressions, ``x`` the
column of state symbols. Nothing here simplifies by default: pass ``simplify`` where
an expression must be decided equal to zero.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import sympy as sp

__all__ = [
    "InvolutivityResult",
    "LinearizabilityResult",
    "ad",
    "controllability_matrix",
    "input_state_linearizability",
    "involutivity",
    "lie_bracket",
    "lie_derivative",
    "relative_degree",
]


def lie_derivative(h: sp.Expr, f: sp.Matrix, x: sp.Matrix, order: int = 1) -> sp.Expr:
    """L_f^k h = ∇(L_f^{k−1} h) · f."""
    result = h
    for _ in range(order):
        result = (sp.Matrix([result]).jacobian(x) * f)[0, 0]
    return result


def lie_bracket(f: sp.Matrix, g: sp.Matrix, x: sp.Matrix) -> sp.Matrix:
    """[f, g] = (∂g/∂x) f − (∂f/∂x) g."""
    return g.jacobian(x) * f - f.jacobian(x) * g


def ad(f: sp.Matrix, g: sp.Matrix, x: sp.Matrix, k: int = 1) -> sp.Matrix:
    """ad_f^k g = [f, ad_f^{k−1} g], ad_f^0 g = g."""
    result = g
    for _ in range(k):
        result = lie_bracket(f, result, x)
    return result


def relative_degree(
    h: sp.Expr,
    f: sp.Matrix,
    g: sp.Matrix,
    x: sp.Matrix,
    at: dict | None = None,
    simplify: Callable[[sp.Expr], sp.Expr] = sp.expand,
) -> int | None:
    """Relative degree r of y = h(x): L_g L_f^k h = 0 for k < r − 1, L_g L_f^{r−1} h ≠ 0.

    ``at`` (a substitution) tests the nonzero condition at one point, e.g. the
    equilibrium. Returns ``None`` if no r ≤ dim x exists.
    """
    lf_h = h
    for r in range(1, len(x) + 1):
        lg = simplify(lie_derivative(lf_h, g, x))
        if at is not None:
            lg = simplify(lg.subs(at))
        if lg != 0:
            return r
        lf_h = lie_derivative(lf_h, f, x)
    return None


def controllability_matrix(A: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    """[B, AB, …, A^{n−1}B] of a linear system (works on SymPy or numeric entries)."""
    A, B = sp.Matrix(A), sp.Matrix(B)
    blocks, column = [], B
    for _ in range(A.shape[0]):
        blocks.append(column)
        column = A * column
    return sp.Matrix.hstack(*blocks)


@dataclass(frozen=True)
class InvolutivityResult:
    """Outcome of :func:`involutivity`.

    ``failing`` lists the pairs (i, j) whose bracket [v_i, v_j] leaves the
    distribution at the test point; ``rank`` is the distribution's rank there.
    """

    involutive: bool
    rank: int
    failing: tuple[tuple[int, int], ...]


def involutivity(
    fields: Sequence[sp.Matrix], x: sp.Matrix, at: dict, tolerance: float = 1e-9
) -> InvolutivityResult:
    """Is span{v_1..v_k} involutive at the point ``at``?

    Every bracket [v_i, v_j] must lie in the span: rank [v_1..v_k, [v_i, v_j]] equals
    rank [v_1..v_k]. The brackets are formed symbolically, the ranks decided at
    ``at`` (numbers, so the rank is decided by singular values, not by
    simplification).
    """

    def numeric(columns: Sequence[sp.Matrix]) -> np.ndarray:
        return np.array(sp.Matrix.hstack(*columns).subs(at).evalf(), dtype=float)

    def rank(matrix: np.ndarray) -> int:
        s = np.linalg.svd(matrix, compute_uv=False)
        return int(np.sum(s > tolerance * max(s.max(), 1.0)))

    base = rank(numeric(fields))
    failing = tuple(
        (i, j)
        for i, j in combinations(range(len(fields)), 2)
        if rank(numeric([*fields, lie_bracket(fields[i], fields[j], x)])) > base
    )
    return InvolutivityResult(not failing, base, failing)


@dataclass(frozen=True)
class LinearizabilityResult:
    """The two conditions of static-feedback input-state linearizability.

    (i) rank [g, ad_f g, …, ad_f^{n−1} g] = n; (ii) span{g, …, ad_f^{n−2} g} is
    involutive. Both evaluated at one point.
    """

    dimension: int
    controllability_rank: int
    involutivity: InvolutivityResult

    @property
    def linearizable(self) -> bool:
        """Both conditions hold (at the test point)."""
        return self.controllability_rank == self.dimension and self.involutivity.involutive


def input_state_linearizability(
    f: sp.Matrix, g: sp.Matrix, x: sp.Matrix, at: dict
) -> LinearizabilityResult:
    """Test the conditions of input-state linearizability of ẋ = f + g u at ``at``."""
    n = len(x)
    fields = [ad(f, g, x, k) for k in range(n)]
    full = np.array(sp.Matrix.hstack(*fields).subs(at).evalf(), dtype=float)
    return LinearizabilityResult(
        dimension=n,
        controllability_rank=int(np.linalg.matrix_rank(full)),
        involutivity=involutivity(fields[: n - 1], x, at),
    )
