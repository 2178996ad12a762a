"""Constrained Gauss-Newton: min ½|r(w)|² subject to c(w) = 0, bounds on some of w.

The generalized Gauss-Newton method of multiple shooting (Bock): each iteration solves
the least-squares problem linearized at w, its constraints linearized too,

    [ JᵀJ + λD   Jcᵀ ] [Δ]   [ −Jᵀr ]
    [ Jc          0  ] [ν] = [ −c   ]

(the problem solves it: it knows its structure), then steps along Δ, halving the step
until the L1 merit function ½|r|² + μ|c|₁ is low enough: below the largest of its last
few values by Armijo's share of the predicted decrease (non-monotone, so that the
continuity's curvature does not refuse the full steps near a solution; a full step
that fails is first corrected back onto the constraints, the second-order
correction). When even
short steps fail, the Levenberg-Marquardt damping λ D (D the diagonal of JᵀJ) of the
parameters grows and the step is solved again (damping the states would not shorten
the step: they must meet the linearized continuity whatever it is). Bounded entries are
clipped into their bounds. The method needs the residuals' first derivatives only (JᵀJ
stands for the Hessian, exact for a fit that explains its data), and an iteration is a
step of a Python loop: progress is reported, a time limit kept, and an interrupt
(``KeyboardInterrupt``, or SIGTERM's exception) arrives between evaluations, with
nothing half-done to undo.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import raise_if_interrupted

__all__ = ["CONVERGED", "ITERATION_LIMIT", "STALLED", "TIME_LIMIT", "Result", "solve"]

CONVERGED = "converged"
ITERATION_LIMIT = "iteration limit reached"
TIME_LIMIT = "time limit reached"
STALLED = "stalled: no step decreases the merit function"
#: A step whose largest change of w is below this ends the iterations (w's scale:
#: logarithms of parameters, states in rad and rad/s).
STEP_TOLERANCE = 1e-8
#: Or a full step that moves no parameter by more than this (in w: 0.001 % of a value
#: fitted in logarithm) and the objective by less than this share of it: a least-squares
#: objective's change of a millionth is no change (the noise alone moves it by its
#: square root).
PARAMETER_TOLERANCE, OBJECTIVE_TOLERANCE = 1e-5, 1e-6
#: The largest continuity error a converged fit leaves [rad, rad/s].
CONSTRAINT_TOLERANCE = 1e-7
#: The shortest step the line search tries before damping the parameters' step, and the
#: shortest the merit function's tries before the filter's.
MIN_STEP, MERIT_MIN_STEP = 1 / 256, 1 / 16
#: The damping at which the parameters are held: their step is dropped.
MAX_DAMPING = 1e10


@dataclass(frozen=True)
class Result:
    """Where the iterations ended: ``w``, ``status`` (:data:`CONVERGED` or why not),
    ``iterations`` and the objective ½|r|²."""

    w: np.ndarray
    status: str
    iterations: int
    objective: float


def solve(
    evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    linearize: Callable[[np.ndarray], object],
    w0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    parameters: int = 0,
    hold: bool = False,
    max_iterations: int = 100,
    deadline: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> Result:
    """Gauss-Newton iterations from ``w0`` (see the module's description).

    Parameters
    ----------
    evaluate
        w → (r, c).
    linearize
        w → an object with ``r``, ``c``, ``gradient`` (Jᵀr), ``hessian_diagonal()`` (of
        JᵀJ) and ``solve(rhs_w, rhs_c, ridge)``, which solves the KKT system with
        JᵀJ + diag(ridge): (Δ, ν).
    w0, lower, upper
        The start and the bounds.
    parameters
        How many of w's first entries are the parameters (the damped ones).
    hold
        Hold the parameters: fit the rest of w to them.
    deadline
        A ``time.perf_counter()`` value after which the iterations stop
        (:data:`TIME_LIMIT`).
    progress
        Called with a line of text after each iteration.
    """
    w = np.clip(np.asarray(w0, dtype=float), lower, upper)
    point = linearize(w)
    search, fallback = _Merit(), _Filter(np.abs(point.c).sum())
    damping, status, iteration = 0.0, ITERATION_LIMIT, 0
    for iteration in range(1, max_iterations + 1):
        raise_if_interrupted()  # a Ctrl-C the CasADi calls of the last iteration lost
        if deadline is not None and time.perf_counter() > deadline:
            status, iteration = TIME_LIMIT, iteration - 1
            break
        f, violation = 0.5 * point.r @ point.r, np.abs(point.c).sum()
        step, alpha = None, 1.0
        while step is None and damping <= MAX_DAMPING:
            delta, multipliers, ridge = _direction(point, w, lower, upper, parameters,
                                                   damping, hold)  # fmt: skip
            search.start(f, violation, multipliers)
            slope = float(point.gradient @ delta)
            # The merit function first; where it refuses every step (a weakly determined
            # direction whose full step bends the continuity), the filter.
            for rule, shortest in ((search, MERIT_MIN_STEP), (fallback, MIN_STEP)):
                step, alpha = _line_search(evaluate, point, w, delta, ridge, lower, upper,
                                           f, violation, slope, rule, shortest)  # fmt: skip
                if step is not None:
                    break
            if step is None:
                if hold or np.abs(delta).max() < STEP_TOLERANCE:
                    break
                damping = max(1e-4, 10 * damping)
        if step is None:
            # No step left to take is convergence; no acceptable step, however damped, is not.
            tiny = np.abs(delta).max() < STEP_TOLERANCE
            converged = tiny and np.abs(point.c).max() <= CONSTRAINT_TOLERANCE
            status = CONVERGED if converged else STALLED
            break
        damping = damping / 10 if damping > 1e-4 else 0.0
        change, w_before = np.abs(step - w).max(), w
        w = step
        point = linearize(w)
        objective, continuity = 0.5 * point.r @ point.r, np.abs(point.c).max()
        if progress:
            progress(f"iteration {iteration:3d}: objective {objective:.6g}, continuity "
                     f"{continuity:.2g}, step {alpha:g}")  # fmt: skip
        moved = np.abs(step[:parameters] - w_before[:parameters]).max(initial=0.0)
        still = change < STEP_TOLERANCE or (
            alpha == 1.0 and moved < PARAMETER_TOLERANCE
            and abs(f - objective) <= OBJECTIVE_TOLERANCE * max(f, 1.0)
        )  # fmt: skip
        if still and continuity <= CONSTRAINT_TOLERANCE:
            status = CONVERGED
            break
    return Result(w, status, iteration, float(0.5 * point.r @ point.r))


def _line_search(evaluate, point, w, delta, ridge, lower, upper, f, violation, slope, rule,
                 shortest):  # fmt: skip
    """(the accepted point or None, its step length): halving from the full step, which
    is first corrected back onto the constraints if refused (the second-order correction:
    the curvature of the continuity takes a full step off them)."""
    alpha = 1.0
    while alpha >= shortest:
        trial = np.clip(w + alpha * delta, lower, upper)
        r, c = evaluate(trial)
        accepted = rule.accepts(f, violation, alpha * slope, r, c)
        if not accepted and alpha == 1.0 and np.all(np.isfinite(c)):
            correction, _ = point.solve(np.zeros_like(w), -c, ridge)
            trial = np.clip(trial + correction, lower, upper)
            r, c = evaluate(trial)
            accepted = rule.accepts(f, violation, slope, r, c)
        if accepted:
            if accepted == "constraint":
                rule.add(f, violation)
            return trial, alpha
        alpha /= 2
    return None, alpha


class _Merit:
    """The L1 merit function φ = f + μ θ (f = ½|r|², θ = |c|₁), non-monotone: a trial
    point is accepted when its φ is below the largest of the last :attr:`MEMORY` points'
    by Armijo's share of the predicted decrease. Near a solution the continuity's
    curvature makes a full step raise θ a little where it lowers f (the Maratos effect):
    a monotone φ then refuses the steps that would converge in a few iterations."""

    ARMIJO, MEMORY = 1e-4, 4

    def __init__(self):
        self.mu, self.history = 1.0, []

    def start(self, f: float, theta: float, multipliers: np.ndarray) -> None:
        """The current point, and the multipliers of its step (μ ≥ 2 max |ν|)."""
        self.mu = max(self.mu, 2 * float(np.abs(multipliers).max(initial=0.0)))
        if not self.history or self.history[-1] != (f, theta):  # once a point
            self.history = [*self.history[-(self.MEMORY - 1) :], (f, theta)]

    def accepts(self, f: float, theta: float, slope: float, r, c) -> bool:
        """Whether (r, c) is accepted for a step of directional derivative ``slope`` of f."""
        phi = 0.5 * float(r @ r) + self.mu * float(np.abs(c).sum())
        reference = max(g + self.mu * t for g, t in self.history)
        decrease = slope - self.mu * theta
        return bool(np.isfinite(phi) and phi <= reference + self.ARMIJO * decrease)


class _Filter:
    """The filter line search of Wächter and Biegler (IPOPT's), without its restoration
    phase: a trial point is accepted when it improves the objective f or the
    continuity's violation θ = |c|₁ enough over the current point and over every pair
    (θ, f) the filter holds; near the constraints, with a descent direction, it must
    decrease f by Armijo's rule instead (and is not added to the filter)."""

    GAMMA_THETA, GAMMA_F, ARMIJO, S_F, S_THETA, DELTA = 1e-5, 1e-5, 1e-4, 2.3, 1.1, 1.0

    def __init__(self, violation0: float):
        self.theta_max = 1e4 * max(1.0, violation0)
        self.theta_min = 1e-4 * max(1.0, violation0)
        self.pairs: list[tuple[float, float]] = []

    def accepts(self, f: float, theta: float, slope: float, r, c) -> str | None:
        """``"objective"`` or ``"constraint"`` (the kind of step) if accepted, else None."""
        f_t, theta_t = 0.5 * float(r @ r), float(np.abs(c).sum())
        if not (np.isfinite(f_t) and np.isfinite(theta_t)) or theta_t > self.theta_max:
            return None
        if any(theta_t >= t and f_t >= g for t, g in self.pairs):
            return None
        switching = slope < 0 and (-slope) ** self.S_F > self.DELTA * theta**self.S_THETA
        if theta <= self.theta_min and switching:
            return "objective" if f_t <= f + self.ARMIJO * slope else None
        if theta_t <= (1 - self.GAMMA_THETA) * theta or f_t <= f - self.GAMMA_F * theta:
            return "constraint"
        return None

    def add(self, f: float, theta: float) -> None:
        self.pairs.append(((1 - self.GAMMA_THETA) * theta, f - self.GAMMA_F * theta))


def _direction(point, w, lower, upper, parameters: int, damping: float, hold: bool):
    """(Δ, ν, the ridge it was solved with): the parameters at a bound that the step
    would push out are held there (an active set), all of them when ``hold``."""
    held = np.full(parameters, hold)
    while True:
        ridge = _ridge(point, damping, parameters, held)
        delta, multipliers = point.solve(-point.gradient, -point.c, ridge)
        delta[:parameters][held] = 0.0
        outward = ((w[:parameters] <= lower[:parameters]) & (delta[:parameters] < 0)) | (
            (w[:parameters] >= upper[:parameters]) & (delta[:parameters] > 0)
        )
        if not np.any(outward & ~held):
            return delta, multipliers, ridge
        held |= outward


def _ridge(point, damping: float, parameters: int, held=None) -> np.ndarray:
    """The KKT system's diagonal addition: the first ``parameters`` entries of w damped by
    ``damping`` (Levenberg-Marquardt's λ D), those ``held`` fixed, and a tiny ridge
    everywhere (the state at the log's end has no readings of its own, only continuity:
    the ridge keeps the matrix regular without moving the solution)."""
    diagonal = point.hessian_diagonal()
    ridge = np.full(diagonal.shape, 1e-12 * max(diagonal.max(), 1.0))
    own = diagonal[:parameters]
    ridge[:parameters] += damping * np.maximum(own, 1e-12)
    if held is not None:
        ridge[:parameters][held] += MAX_DAMPING * np.maximum(own[held], 1.0)
    return ridge
