"""SymPy → CasADi translation agrees with SymPy's own evaluation."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from helpers import (
    OWN_REFERENCES,
    composite_inputs,
    evaluate_many,
    evaluate_sympy,
    worst_relative_error,
)

from twr_symbolic import layout, parameters
from twr_symbolic.codegen import export
from twr_symbolic.codegen.export import Argument, FreeSymbolError
from twr_symbolic.model.symbols import SYMBOLS

N_POINTS = 1000

CONTRACT_FUNCTIONS = {
    "twr_plant_exact", "twr_plant_paper", "twr_plant_rigid", "twr_flat_map", "twr_lqr_pitch",
    "twr_backstepping_pitch", "twr_backstepping_yaw",
}  # fmt: skip


@pytest.fixture(scope="module")
def functions(paper_design):
    everything = export.all_functions(paper_design)
    assert OWN_REFERENCES <= set(everything)
    return {name: f for name, f in everything.items() if name not in OWN_REFERENCES}


def test_every_spec_function_is_exported_with_its_signature(functions, symbolic_sources):
    assert CONTRACT_FUNCTIONS <= set(functions)
    pairs = {n for full in symbolic_sources for n in layout.lumped_names(full)}
    assert set(functions) == set(symbolic_sources) | (pairs & set(functions))
    assert len(pairs & set(functions)) == 2 * (4 + 4)  # the plants and the laws with gains
    shapes = {
        name: [(f.name_in(i), f.size1_in(i)) for i in range(f.n_in())]
        for name, (f, _) in functions.items()
    }
    assert shapes["twr_plant_exact"] == [("x", 6), ("v", 2), ("p", 20)]
    assert shapes["twr_flat_map"] == [("x", 4)]
    assert shapes["twr_lqr_pitch"] == [("x", 4), ("yd", 5)]
    assert shapes["twr_backstepping_pitch"] == [("x", 4), ("yd", 5), ("c", 4)]
    assert shapes["twr_backstepping_yaw"] == [("x", 2), ("phid", 3), ("c", 2)]
    assert "x = [theta, psi, theta_dot, psi_dot, phi, phi_dot]" in functions["twr_plant_exact"].doc


def test_casadi_agrees_with_sympy_lambdify(functions, symbolic_sources, rng, paper_params):
    """Each function (a lumped pair as a whole) against the independent symbolic one."""
    sources = {layout.lumped_source(name) for name in functions}
    for name, (function, _) in functions.items():
        if name in sources:
            continue  # computes k: checked through its pair
        inputs, full, full_inputs = composite_inputs(
            name, lambda n: functions[n].function, rng, paper_params, N_POINTS
        )
        reference = evaluate_sympy(*symbolic_sources[full], full_inputs)
        worst = worst_relative_error(evaluate_many(function, inputs), reference)
        assert worst < 1e-12, f"{name}: worst relative error {worst:.2e}"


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


def test_definitions_may_use_earlier_ones():
    a, k1, k2 = sp.symbols("a k1 k2")
    f = export.to_casadi(
        "twr_chained",
        [Argument("a", (a,))],
        [Argument("y", (k2 * a,))],
        definitions=[(k1, a + 1), (k2, 2 * k1)],
    )
    assert float(f(3.0)) == 2 * (3.0 + 1) * 3.0


def test_arguments_named_like_subexpressions_stay_arguments():
    d0, x0, x1, k = sp.symbols("d0 x0 x1 k")  # d0, x0: the names the CSE picks first
    heavy = sp.sin(x0 + x1) ** 2
    f = export.to_casadi(
        "twr_names",
        [Argument("a", (d0, x0, x1))],
        [Argument("y", (k * d0, heavy * x1 + heavy))],
        definitions=[(k, heavy + heavy * x0)],  # d0 is not in it: the CSE may take the name
    )
    s = np.sin(0.5) ** 2
    got = np.array(f([2.0, 0.2, 0.3])).ravel()
    np.testing.assert_allclose(got, [(s + 0.2 * s) * 2.0, 0.3 * s + s], rtol=1e-15)


def test_the_tilt_of_an_accelerometer_is_exported_in_every_quadrant():
    from twr_symbolic.design import estimators
    from twr_symbolic.model import sensors

    acc_x, acc_z = sp.symbols("acc_x acc_z", real=True)
    tilt = sensors.tilt_from_accelerometer(acc_x, acc_z)
    f = export.to_casadi("twr_tilt", [Argument("a", (acc_x, acc_z))], [Argument("t", (tilt,))])
    for psi in (0.3, 2.0, -2.5, -0.4):  # the specific force at rest, (−g sin ψ, g cos ψ)
        assert float(f([-9.81 * np.sin(psi), 9.81 * np.cos(psi)])) == pytest.approx(psi, abs=1e-15)
    # ... and the complementary filter, which uses it, exports whole.
    cf = estimators.complementary_filter()
    p = [SYMBOLS[name] for name in layout.PARAMETERS]
    step = export.to_casadi(
        "twr_cf_step",
        [
            Argument("s", tuple(cf.state)),
            Argument("y", tuple(cf.measurements)),
            Argument("p", tuple(p)),
        ],
        [Argument("s_next", tuple(cf.update)), Argument("x_hat", tuple(cf.estimate))],
    )
    params = parameters.load("paper")
    s0, y = np.array([0.05, 0.01, 0.2, 0.3, 0.0, 0.0]), np.array([0.4, -0.5, 9.7, 0.21, 0.32])
    ours = np.concatenate([np.array(r).ravel() for r in step(s0, y, params.as_vector())])
    theirs = np.concatenate(cf.step(s0, y, params))
    np.testing.assert_allclose(ours, theirs, rtol=1e-14, atol=1e-15)
