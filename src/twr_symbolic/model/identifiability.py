"""Which combinations of the parameters a robot's log determines.

A log gives the state's trajectory (the encoders θ and φ, the accelerometer ψ, the gyro
ψ̇; their rates by the dynamics) and the voltages, so what it can determine is what the
state derivative ẋ(x, v, p) depends on: the lumped parameters k of the plant
(:mod:`twr_symbolic.model.lumped`), and of those only what changes ẋ. Two parameter
sets that give the same ẋ for every x and v are the same robot to any log.

The analysis is local and generic: the sensitivity ∂ẋ/∂ log k (from the symbolic ẋ in
k) at random states and inputs, stacked, has the rank of the identifiable directions;
its null space holds the ones no log can see (for the exact form one: all of k scaled
together, the equations of motion multiplied by a constant). Through k(p) the same test
says which physical parameters can be fitted once some are fixed (measured: g, the
dimensions, the masses): a parameter joins the fitted set only if it raises the rank.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from .lumped import lumped_plant
from .symbols import INPUTS, STATE

__all__ = ["DEFAULT_MEASURED", "Identifiability", "identifiability"]

#: What a builder measures rather than fits: gravity, the dimensions, the masses, the
#: gear ratio and the motor's resistance (the torque constant is fitted; only
#: K_t n / R_m enters the model).
DEFAULT_MEASURED = ("g", "m", "R", "M", "W", "D", "H", "n", "R_m", "J_roll", "J_wd")
#: The order in which parameters are tried for the fitted set: the best-determined first.
_PREFERENCE = ("K_t", "K_b", "L", "J_psi", "J_phi", "J_w", "f_w", "f_m", "J_m")
_RANK_TOLERANCE = 1e-9  # relative singular value below which a direction is unseen


@dataclass(frozen=True)
class Identifiability:
    """The outcome of :func:`identifiability`.

    Attributes
    ----------
    form
        The plant form analysed.
    lumped
        (name, definition k_i(p) as text) of each lumped parameter.
    lumped_rank
        How many independent combinations of k a log determines (len(lumped) less the
        null space).
    lumped_null
        The unseen directions in log k, one row each (e.g. all ones: k scaled together).
    fitted
        The physical parameters that can be fitted together (the rank rises with each).
    fixed
        (name, reason) of each parameter held at the guess.
    """

    form: str
    lumped: tuple[tuple[str, str], ...]
    lumped_rank: int
    lumped_null: np.ndarray
    fitted: tuple[str, ...]
    fixed: tuple[tuple[str, str], ...]

    def summary(self) -> str:
        """Lines of text: what the log determines and what is held at the guess."""
        n_k = len(self.lumped)
        lines = [
            f"identifiability ({self.form} plant): the log determines {self.lumped_rank} of "
            f"the {n_k} lumped parameters' combinations"
        ]
        for row in self.lumped_null:
            if np.allclose(row, row[0]):
                lines.append("  not determined: all lumped parameters scaled together (the "
                             "equations of motion times a constant)")  # fmt: skip
            else:
                parts = [f"{c:+.2f} log {name}" for (name, _), c in zip(self.lumped, row)
                         if abs(c) > 1e-6]  # fmt: skip
                lines.append("  not determined: " + " ".join(parts))
        lines.append(f"  fitted: {', '.join(self.fitted)}")
        for name, reason in self.fixed:
            lines.append(f"  held at the guess: {name} ({reason})")
        return "\n".join(lines)


@functools.cache
def _sensitivities(form: str):
    """(k symbols, k(p) definitions, a numeric function (x, v, k) → ∂ẋ/∂k)."""
    model = lumped_plant(form)
    jacobian = model.state_derivative.jacobian(sp.Matrix(model.symbols))
    f = sp.lambdify([*STATE, *INPUTS, *model.symbols], jacobian, "numpy")
    return model.symbols, model.definitions, f


def _stacked(f, k: np.ndarray, points: int, seed: int) -> np.ndarray:
    """∂ẋ/∂ log k at random states and inputs, stacked: (6 points, n_k)."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(points):
        z = rng.uniform(-1, 1, len(STATE) + len(INPUTS))
        rows.append(np.array(f(*z, *k), dtype=float) * k)
    return np.vstack(rows)


def _rank(matrix: np.ndarray) -> int:
    s = np.linalg.svd(matrix, compute_uv=False)
    return int(np.sum(s > _RANK_TOLERANCE * s[0])) if s.size and s[0] > 0 else 0


def identifiability(
    values: Mapping[str, float],
    *,
    form: str = "exact",
    measured: Sequence[str] = DEFAULT_MEASURED,
    points: int = 12,
    seed: int = 0,
    zero_guess: float = 1e-3,
) -> Identifiability:
    """What a log determines of the robot ``values`` (name → value, SI).

    Parameters
    ----------
    values
        A parameter set (the guess): the analysis is local, at these values.
    form
        The plant form (default ``exact``).
    measured
        Parameters held at the guess whatever the rank (measured by the builder).
    points
        Random (x, v) at which the sensitivities are evaluated.
    zero_guess
        Where a free parameter guessed 0 is analysed (as the fit starts it).
    """
    symbols, definitions, f = _sensitivities(form)
    names = sorted({s.name for d in definitions for s in d.free_symbols})
    p_symbols = {s.name: s for d in definitions for s in d.free_symbols}
    # A parameter guessed 0 (a friction left out) is analysed at a small value: the rank
    # does not depend on it, and the fit starts it there.
    at = {n: values[n] if values[n] != 0 or n in measured else zero_guess for n in names}
    subs = {p_symbols[n]: at[n] for n in names}
    k = np.array([float(d.xreplace(subs)) for d in definitions])
    if np.any(k == 0):
        zero = [s.name for s, v in zip(symbols, k) if v == 0]
        raise ValueError(f"lumped parameters {', '.join(zero)} are 0 at the guess: the analysis "
                         "is relative (in log k); give them a nonzero guess")  # fmt: skip
    sensitivity = _stacked(f, k, points, seed)  # ∂ẋ/∂ log k
    _, s, vt = np.linalg.svd(sensitivity)
    rank = int(np.sum(s > _RANK_TOLERANCE * s[0]))
    null = vt[rank:]
    null = null / np.abs(null).max(axis=1, keepdims=True)
    # d log k / d log p, for the parameters the model has, at the guess.
    dk = np.array([[float((sp.diff(d, p_symbols[n]) * p_symbols[n] / d).xreplace(subs))
                    for n in names] for d in definitions])  # fmt: skip
    fitted, fixed, current = [], [], np.zeros((sensitivity.shape[0], 0))
    order = [n for n in _PREFERENCE if n in names] + [n for n in names if n not in _PREFERENCE]
    for name in order:
        if name in measured:
            fixed.append((name, "measured"))
            continue
        column = sensitivity @ dk[:, names.index(name)]
        trial = np.column_stack([current, column])
        if _rank(trial) > current.shape[1]:
            fitted.append(name)
            current = trial
            continue
        # The fitted parameters whose change it mimics: the null vector's entries.
        unit = trial / np.linalg.norm(trial, axis=0)
        direction = np.linalg.svd(unit)[2][-1]
        partners = [fitted[i] for i in np.flatnonzero(np.abs(direction[:-1]) > 1e-6)]
        verb = "does" if len(partners) == 1 else "do"
        fixed.append((name, f"it changes the motion only as {', '.join(partners)} {verb}"))
    return Identifiability(
        form=form,
        lumped=tuple((s.name, str(d)) for s, d in zip(symbols, definitions)),
        lumped_rank=rank, lumped_null=null, fitted=tuple(fitted), fixed=tuple(fixed),
    )  # fmt: skip
