"""Linear quadratic regulators: continuous (eqs. 24–25) and sampled, with flat tracking.

The Riccati equations are SciPy's (``solve_continuous_are``, ``solve_discrete_are``);
the sampled design discretizes the plant exactly under a zero-order hold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from .errors import DesignError
from .flatness import FlatTransform, reference_state, require_controllable
from .lie import controllability_matrix

__all__ = [
    "DEFAULT_SAMPLE_PERIOD",
    "LQRDesign",
    "dlqr",
    "lqr",
    "tracking_law",
    "zoh_discretize",
]

#: Controller sample period of the runtime [s] (1 kHz).
DEFAULT_SAMPLE_PERIOD = 1e-3


@dataclass(frozen=True)
class LQRDesign:
    """u = −K x minimizing ∫ xᵀQx + uᵀRu (or its sum for the sampled design).

    ``P`` solves the Riccati equation; ``closed_loop_poles`` are the eigenvalues of
    A − BK (continuous) or A_d − B_d K (sampled, in the z-plane); ``sample_period``
    is ``None`` for the continuous design.
    """

    K: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    closed_loop_poles: np.ndarray
    sample_period: float | None = None


def _weights(n: int, m: int, Q, R, name: str) -> tuple[np.ndarray, np.ndarray]:
    Q = np.eye(n) if Q is None else np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.eye(m) if R is None else np.atleast_2d(np.asarray(R, dtype=float))
    if Q.shape == (1, n) and n > 1:
        Q = np.diag(Q[0])
    if Q.shape != (n, n):
        raise DesignError(
            f"{name}: LQR weight Q must be {n}×{n} (or its diagonal of {n} values), "
            f"got shape {Q.shape}"
        )
    if R.shape != (m, m):
        raise DesignError(f"{name}: LQR weight R must be {m}×{m}, got shape {R.shape}")
    for label, W in (("Q", Q), ("R", R)):
        if not np.all(np.isfinite(W)):
            raise DesignError(f"{name}: LQR weight {label} must be finite")
        if not np.allclose(W, W.T, rtol=1e-12, atol=0):
            raise DesignError(f"{name}: LQR weight {label} must be symmetric")
    if np.linalg.eigvalsh(Q).min() < -1e-12 * max(1.0, np.abs(Q).max()):
        raise DesignError(f"{name}: LQR weight Q must be positive semi-definite")
    if np.linalg.eigvalsh(R).min() <= 0:
        raise DesignError(f"{name}: LQR weight R must be positive definite")
    return Q, R


def _rounded(K: np.ndarray) -> np.ndarray:
    # 12 significant digits: the last bits of a Riccati solve depend on the LAPACK
    # build, and the generated code (and its drift check) must not.
    return np.vectorize(lambda k: float(f"{k:.12g}"))(K)


def lqr(A, B, Q=None, R=None, name: str = "system") -> LQRDesign:
    """Continuous-time LQR: AᵀP + PA − PBR⁻¹BᵀP + Q = 0 (eq. 25), K = R⁻¹BᵀP (eq. 28).

    Parameters
    ----------
    A, B
        Plant matrices, (n, n) and (n, m).
    Q, R
        Weights; default identity (eq. 26, R = 1). Q may be given by its diagonal.
    name
        Used in error messages.

    Raises
    ------
    DesignError
        Bad weights, or (A, B) not controllable.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    Q, R = _weights(A.shape[0], B.shape[1], Q, R, name)
    require_controllable(np.array(controllability_matrix(A, B), dtype=float), name)
    P = solve_continuous_are(A, B, Q, R)
    K = _rounded(np.linalg.solve(R, B.T @ P))
    return LQRDesign(K=K, P=P, Q=Q, R=R, closed_loop_poles=np.linalg.eigvals(A - B @ K))


def zoh_discretize(A, B, sample_period: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization: expm([[A, B], [0, 0]] h)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    if not (np.isfinite(sample_period) and sample_period > 0):
        raise DesignError(f"the sample period must be > 0, got {sample_period!r}")
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    phi = expm(block * sample_period)
    return phi[:n, :n], phi[:n, n:]


def dlqr(
    A, B, Q=None, R=None, sample_period: float = DEFAULT_SAMPLE_PERIOD, name: str = "system"
) -> LQRDesign:
    """Sampled LQR for the runtime: the plant under a zero-order hold, Σ xᵀQx + uᵀRu.

    The weights are those of the continuous design applied per sample (for small
    sample periods K tends to the continuous K).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    Q, R = _weights(A.shape[0], B.shape[1], Q, R, name)
    require_controllable(np.array(controllability_matrix(A, B), dtype=float), name)
    Ad, Bd = zoh_discretize(A, B, sample_period)
    # Weights scaled by h so that the sampled cost approximates the continuous one.
    Qd, Rd = Q * sample_period, R * sample_period
    P = solve_discrete_are(Ad, Bd, Qd, Rd)
    K = _rounded(np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad))
    return LQRDesign(
        K=K,
        P=P,
        Q=Q,
        R=R,
        closed_loop_poles=np.linalg.eigvals(Ad - Bd @ K),
        sample_period=sample_period,
    )


def tracking_law(design: LQRDesign, flat: FlatTransform, x: sp.Matrix, y_ref: sp.Matrix):
    """u = u_ff − K (x − x_ref): LQR tracking of the flat reference (SPEC §5).

    ``y_ref`` = [y_d, ẏ_d, …, y_d^(n)]; returns the SymPy expression of u.
    """
    x_ref, u_ff = reference_state(flat, y_ref)
    return u_ff - (sp.Matrix(design.K) * (sp.Matrix(x) - x_ref))[0, 0]
