"""Evaluation helpers shared by the cross-backend tests."""

from __future__ import annotations

import numpy as np
import sympy as sp

from twr_symbolic import parameters


def random_inputs(
    function, rng: np.random.Generator, params: parameters.Parameters, n: int, lumped=None
):
    """n seeded random inputs per slot, as (size, n) arrays: states and references in
    ±1.5, gains c in (0.5, 30), state-feedback gains K in ±70, parameters ±50 %; a
    lumped input k is ``lumped`` (the function of ``generated.lumped_source``) of random
    parameters or gains, so that it is a k the plant or law can meet."""
    values = []
    for i in range(function.n_in()):
        name, size = function.name_in(i), function.size1_in(i)
        if name == "k":
            values.append(evaluate_many(lumped, random_inputs(lumped, rng, params, n)))
        elif name == "p":
            values.append(params.as_vector()[:, None] * rng.uniform(0.5, 1.5, (size, n)))
        elif name == "c":
            values.append(rng.uniform(0.5, 30.0, (size, n)))
        elif name == "K":
            values.append(rng.uniform(-70.0, 70.0, (size, n)))
        else:
            values.append(rng.uniform(-1.5, 1.5, (size, n)))
    return values


def evaluate_many(function, inputs) -> np.ndarray:
    """All outputs stacked, (n_outputs_total, n), through ``function.map``."""
    n = inputs[0].shape[1]
    results = function.map(n)(*inputs)
    results = results if isinstance(results, tuple) else (results,)
    return np.vstack([np.array(r) for r in results])


def evaluate_sympy(symbols, expressions, inputs) -> np.ndarray:
    """The lambdified symbolic result on the same inputs, (n_outputs_total, n)."""
    f = sp.lambdify([list(s) for s in symbols], list(expressions), "numpy", cse=True)
    n = inputs[0].shape[1]
    rows = f(*[list(column) for column in inputs])
    return np.vstack([np.broadcast_to(np.asarray(r, dtype=float), (n,)) for r in rows])


def worst_relative_error(ours: np.ndarray, reference: np.ndarray) -> float:
    """max |ours − reference| / max(|reference|, 1): relative, absolute near zero."""
    return float(np.max(np.abs(ours - reference) / np.maximum(np.abs(reference), 1.0)))
