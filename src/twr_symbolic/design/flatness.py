"""Flat output and the chain-of-integrators form of the linear pitch subsystem (eq. 23).

For a controllable single-input ẋ = A x + B u (n = 4), the output y = c x with
c ∝ e_nᵀ 𝒞⁻¹ (𝒞 the controllability matrix) has relative degree n. Then
z = T x with T = [c; cA; cA²; cA³] gives

    ż_i = z_{i+1} (i < n),   ż_n = a · z + b u,   a = c Aⁿ T⁻¹,  b = c Aⁿ⁻¹ B.

The scale of c is free. The paper's −5478.98 comes from normalizing the pitch
coefficient of y to 1 (``normalization="pitch"``): y = 0.482 θ + ψ. Physically
ẏ ∝ [1, 1] M0 q̇, the linearized angular momentum about the axle, which the motor
(an internal torque) cannot change directly — hence relative degree 4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..errors import DesignError
from .lie import controllability_matrix
from .options import NORMALIZATIONS

__all__ = ["NORMALIZATIONS", "FlatTransform", "flat_transform", "reference_state", "tracking_law"]

_NORMALIZED_INDEX = {"pitch": 1, "theta": 0}


@dataclass(frozen=True)
class FlatTransform:
    """y = c x, z = T x, ż_n = a · z + b u (see the module docstring).

    The fields are SymPy matrices, exact when A and B are (rational parameter values
    give rational c, T, a, b: the same on every machine); :meth:`numeric` gives floats.
    """

    c: sp.ImmutableMatrix  # 1×n
    T: sp.ImmutableMatrix  # n×n
    T_inv: sp.ImmutableMatrix  # n×n
    a: sp.ImmutableMatrix  # 1×n
    b: sp.Expr
    normalization: str

    @property
    def order(self) -> int:
        return self.c.shape[1]

    def numeric(self) -> dict[str, np.ndarray]:
        """``c``, ``T``, ``T_inv``, ``a`` as float arrays (c and a 1-D) and ``b`` as float."""

        def arr(m: sp.Matrix) -> np.ndarray:
            return np.array(m.evalf(17), dtype=float)

        return {
            "c": arr(self.c)[0],
            "T": arr(self.T),
            "T_inv": arr(self.T_inv),
            "a": arr(self.a)[0],
            "b": float(self.b),
        }

    def chain_matrices(self) -> tuple[sp.Matrix, sp.Matrix]:
        """(A_z, B_z) of the canonical form ż = A_z z + B_z u."""
        n = self.order
        A_z = sp.zeros(n, n)
        for i in range(n - 1):
            A_z[i, i + 1] = 1
        A_z[n - 1, :] = self.a
        B_z = sp.zeros(n, 1)
        B_z[n - 1, 0] = self.b
        return A_z, B_z


def flat_transform(
    A: sp.Matrix, B: sp.Matrix, normalization: str = "pitch", name: str = "pitch subsystem"
) -> FlatTransform:
    """The flat output and canonical form of a controllable single-input system.

    Parameters
    ----------
    A, B
        (n, n) and (n, 1) SymPy matrices: exact numbers (e.g.
        :func:`twr_symbolic.model.linearization.exact`) or symbols.
    normalization
        One of :data:`NORMALIZATIONS`; ``"pitch"`` reproduces eq. (23).
    name
        Used in error messages.

    Raises
    ------
    DesignError
        If (A, B) is not controllable, or the normalizing coefficient of c is zero.
    """
    A, B = sp.Matrix(A), sp.Matrix(B)
    n = A.shape[0]
    if normalization not in NORMALIZATIONS:
        raise DesignError(
            f"unknown flat-output normalization {normalization!r} "
            f"(expected one of {', '.join(NORMALIZATIONS)})"
        )
    ctrb = controllability_matrix(A, B)
    if sp.simplify(ctrb.det()) == 0:
        rank = ctrb.rank(simplify=True)
        raise DesignError(
            f"{name} is not controllable (controllability rank {rank} < {n}); "
            "check the motor constants (K_t, R_m, n) and the masses"
        )
    c = ctrb.T.LUsolve(sp.eye(n)[:, n - 1]).T
    if normalization != "unit-gain":
        pivot = c[_NORMALIZED_INDEX[normalization]]
        if sp.simplify(pivot) == 0:
            raise DesignError(
                f"{name}: the flat output has no {normalization} component to normalize"
            )
        c = c / pivot
    c = c.applyfunc(sp.cancel)
    T = sp.Matrix.vstack(*(c * A**k for k in range(n))).applyfunc(sp.cancel)
    T_inv = T.inv().applyfunc(sp.cancel)
    a = (c * A**n * T_inv).applyfunc(sp.cancel)
    b = sp.cancel((c * A ** (n - 1) * B)[0, 0])
    return FlatTransform(
        c=sp.ImmutableMatrix(c),
        T=sp.ImmutableMatrix(T),
        T_inv=sp.ImmutableMatrix(T_inv),
        a=sp.ImmutableMatrix(a),
        b=b,
        normalization=normalization,
    )


def reference_state(flat: FlatTransform, y_ref: sp.Matrix) -> tuple[sp.Matrix, sp.Expr]:
    """x_ref = T⁻¹ [y_d, ẏ_d, …, y_d^(n−1)] and the feed-forward u_ff.

    ``y_ref`` holds y_d and its derivatives up to order n (n + 1 entries, SymPy
    symbols or numbers); u_ff = (y_d^(n) − a · z_ref) / b makes x_ref(t) a solution.
    """
    n = flat.order
    if len(y_ref) != n + 1:
        raise DesignError(f"the reference needs y_d and {n} derivatives, got {len(y_ref)}")
    z_ref = sp.Matrix(y_ref[:n])
    x_ref = flat.T_inv * z_ref
    u_ff = (y_ref[n] - (flat.a * z_ref)[0, 0]) / flat.b
    return x_ref, u_ff


def tracking_law(K, flat: FlatTransform, x: sp.Matrix, y_ref: sp.Matrix) -> sp.Expr:
    """u = u_ff − K (x − x_ref): state feedback tracking the flat reference (eqs. 24–28).

    ``K`` is 1×n: numbers (an LQR design's gain) or symbols (a gain input of the
    generated function); ``y_ref`` = [y_d, ẏ_d, …, y_d^(n)]. Returns the SymPy
    expression of u.
    """
    x_ref, u_ff = reference_state(flat, y_ref)
    return u_ff - (sp.Matrix(K).reshape(1, flat.order) * (sp.Matrix(x) - x_ref))[0, 0]
