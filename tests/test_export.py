"""SymPy → CasADi translation agrees with SymPy's own evaluation (SPEC §6, §9)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from twr_symbolic import design, export, parameters
from twr_symbolic.export import Argument, FreeSymbolError

N_POINTS = 1000


@pytest.fixture(scope="module")
def functions():
    d = design.design_controllers(parameters.load("paper"))
    return {**export.plant_functions(), **export.controller_functions(d)}, d


def _random_inputs(function, rng, params):
    """Seeded random inputs: states within ±1.5, gains in (0.5, 30), parameters ±50 %."""
    values = []
    for i in range(function.n_in()):
        name, size = function.name_in(i), function.size1_in(i)
        if name == "p":
            values.append(params.as_vector() * rng.uniform(0.5, 1.5, size))
        elif name == "c":
            values.append(rng.uniform(0.5, 30.0, size))
        else:
            values.append(rng.uniform(-1.5, 1.5, size))
    return values


def test_every_spec_function_is_exported(functions):
    names = set(functions[0])
    assert {
        "twr_plant_exact", "twr_plant_paper", "twr_flat_map", "twr_lqr_pitch",
        "twr_backstepping_pitch", "twr_backstepping_yaw",
    } <= names  # fmt: skip
    f = functions[0]["twr_plant_exact"][0]
    assert [f.name_in(i) for i in range(3)] == ["x", "v", "p"]
    assert [f.size1_in(i) for i in range(3)] == [6, 2, 18]


def test_casadi_agrees_with_sympy_lambdify(functions, rng):
    table, d = functions
    params = parameters.load("paper")
    sources = _sympy_sources(d)
    for name, (function, _) in table.items():
        symbols, expressions = sources[name]
        reference = sp.lambdify(symbols, expressions, "numpy")
        worst = 0.0
        for _ in range(N_POINTS):
            args = _random_inputs(function, rng, params)
            ours = np.concatenate([np.ravel(np.array(r)) for r in function.call(args)])
            theirs = np.ravel(np.array(reference(*args), dtype=float))
            scale = np.maximum(np.abs(theirs), 1e-300)
            worst = max(worst, float(np.max(np.abs(ours - theirs) / np.maximum(scale, 1.0))))
        assert worst < 1e-12, f"{name}: worst relative error {worst:.2e}"


def _sympy_sources(d):
    """The symbolic results, straight from the design stages (not via export)."""
    from twr_symbolic import flatness, lqr, mechanics
    from twr_symbolic.linearization import PITCH_STATE, YAW_STATE

    p = [parameters.SYMBOLS[k] for k in parameters.NAMES]
    y = sp.Matrix(design.PITCH_REFERENCE)
    x_ref, _ = flatness.reference_state(d.flat, y)
    return {
        "twr_plant_exact": (
            [mechanics.STATE, mechanics.INPUTS, p],
            mechanics.derive("exact").state_derivative,
        ),
        "twr_plant_paper": (
            [mechanics.STATE, mechanics.INPUTS, p],
            mechanics.derive("paper").state_derivative,
        ),
        "twr_flat_map": ([PITCH_STATE], d.flat.T * PITCH_STATE),
        "twr_flat_reference": ([y], x_ref),
        "twr_lqr_pitch": (
            [PITCH_STATE, y],
            [lqr.tracking_law(d.lqr_pitch, d.flat, PITCH_STATE, y)],
        ),
        "twr_backstepping_pitch": ([PITCH_STATE, y, list(d.pitch.gains)], [d.pitch_law()]),
        "twr_backstepping_yaw": (
            [YAW_STATE, list(design.YAW_REFERENCE), list(d.yaw.gains)],
            [d.yaw.law],
        ),
    }


def test_free_symbol_without_a_slot_is_named():
    a, b, k = sp.symbols("a b k")
    with pytest.raises(FreeSymbolError, match="twr_bad: no argument provides the symbol\\(s\\) k"):
        export.to_casadi("twr_bad", [Argument("x", (a, b))], [Argument("y", (a * k + b,))])


def test_cse_shares_subexpressions(capfd):
    x = sp.Symbol("x")
    heavy = sp.sin(x) ** 2 + sp.cos(x)
    shared = export.to_casadi(
        "twr_shared", [Argument("x", (x,))], [Argument("y", (heavy, heavy * x))]
    )
    shared.disp(True)
    algorithm = capfd.readouterr().out
    # The second output reuses `heavy`: one sin, one cos, one multiplication by x.
    assert algorithm.count("sin(") == 1 and algorithm.count("cos(") == 1
    assert algorithm.count("*") == 1
    assert float(shared(0.3)[1]) == pytest.approx(0.3 * (np.sin(0.3) ** 2 + np.cos(0.3)), rel=1e-15)
