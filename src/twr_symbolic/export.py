"""SymPy → CasADi SX, with common-subexpression elimination (SPEC §6).

:func:`to_casadi` turns SymPy matrices into a named ``casadi.Function``: SymPy's
``cse`` (canonical order, so the result is the same on every run) finds the shared
subexpressions, each becomes one SX node, and a free symbol with no argument slot is
an error naming it. :func:`controller_functions` builds the functions of SPEC §8 from
the symbolic results of the earlier stages.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import sympy as sp

from .design import PITCH_REFERENCE, YAW_REFERENCE, ControllerDesign
from .flatness import reference_state
from .linearization import PITCH_STATE, YAW_STATE
from .lqr import tracking_law
from .mechanics import INPUTS, STATE, derive
from .parameters import NAMES, SYMBOLS

__all__ = ["Argument", "FreeSymbolError", "controller_functions", "plant_functions", "to_casadi"]

_FUNCTIONS = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.tanh: ca.tanh,
    sp.Abs: ca.fabs,
    sp.sign: ca.sign,
}


class FreeSymbolError(ValueError):
    """An expression uses a symbol that no function argument provides."""


@dataclass(frozen=True)
class Argument:
    """One input or output slot: its name, its symbols or expressions, its documentation."""

    name: str
    entries: tuple
    doc: str = ""


def _convert(expr: sp.Expr, env: dict) -> ca.SX:
    if expr in env:
        return env[expr]
    if expr.is_Number:
        return ca.SX(float(expr))
    args = [_convert(a, env) for a in expr.args]
    if isinstance(expr, sp.Add):
        result = args[0]
        for a in args[1:]:
            result = result + a
    elif isinstance(expr, sp.Mul):
        result = args[0]
        for a in args[1:]:
            result = result * a
    elif isinstance(expr, sp.Pow):
        base, exponent = args[0], expr.exp
        if exponent == sp.S.Half:
            result = ca.sqrt(base)
        elif exponent == -1:
            result = 1 / base
        elif exponent.is_Integer:
            result = ca.constpow(base, int(exponent))
        else:
            result = ca.power(base, args[1])
    elif expr.func in _FUNCTIONS:
        result = _FUNCTIONS[expr.func](*args)
    else:
        raise NotImplementedError(f"no CasADi translation for {expr.func.__name__}")
    env[expr] = result
    return result


def to_casadi(
    name: str, inputs: Sequence[Argument], outputs: Sequence[Argument], doc: str = ""
) -> ca.Function:
    """A ``casadi.Function`` ``name(inputs) -> outputs`` from SymPy expressions.

    Parameters
    ----------
    name
        Function name (``twr_<what>``).
    inputs
        Slots of symbols; each becomes one dense SX column.
    outputs
        Slots of SymPy expressions in those symbols.
    doc
        Stored in the manifest and the C header, not in CasADi.

    Raises
    ------
    FreeSymbolError
        If an output uses a symbol no input provides (the message names it).
    """
    env: dict = {}
    for slot in inputs:
        sx = ca.SX.sym(slot.name, len(slot.entries))
        for i, symbol in enumerate(slot.entries):
            env[symbol] = sx[i]
    provided = set(env)
    expressions = [sp.sympify(e) for slot in outputs for e in slot.entries]
    free = set().union(*(e.free_symbols for e in expressions)) - provided
    if free:
        names = ", ".join(sorted(str(s) for s in free))
        raise FreeSymbolError(f"{name}: no argument provides the symbol(s) {names}")
    replacements, reduced = sp.cse(expressions, order="canonical")
    for symbol, value in replacements:
        env[symbol] = _convert(value, env)
    flat = [_convert(e, env) for e in reduced]
    results, start = [], 0
    for slot in outputs:
        results.append(ca.vertcat(*flat[start : start + len(slot.entries)]))
        start += len(slot.entries)
    in_sx = [ca.vertcat(*(env[s] for s in slot.entries)) for slot in inputs]
    return ca.Function(
        name,
        in_sx,
        results,
        [slot.name for slot in inputs],
        [slot.name for slot in outputs],
    )


_STATE_DOC = "x = [theta, psi, theta_dot, psi_dot, phi, phi_dot]"
_PARAMS = Argument(
    "p", tuple(SYMBOLS[k] for k in NAMES), "parameters in the order " + " ".join(NAMES)
)


def plant_functions() -> dict[str, tuple[ca.Function, str]]:
    """``twr_plant_exact`` and ``twr_plant_paper``: (x[6], v[2], p[18]) → xdot[6]."""
    functions = {}
    for form in ("exact", "paper"):
        name = f"twr_plant_{form}"
        doc = (
            f"Nonlinear plant, {form} form: xdot = F(x, v, p); {_STATE_DOC}; "
            "v = [v_l, v_r] motor voltages [V]; " + _PARAMS.doc
        )
        functions[name] = (
            to_casadi(
                name,
                [Argument("x", tuple(STATE)), Argument("v", tuple(INPUTS)), _PARAMS],
                [Argument("xdot", tuple(derive(form).state_derivative))],
            ),
            doc,
        )
    return functions


def controller_functions(design: ControllerDesign) -> dict[str, tuple[ca.Function, str]]:
    """The flat map and the LQR / backstepping laws of SPEC §8, with their documentation."""
    x4 = Argument("x", tuple(PITCH_STATE))
    yd = Argument("yd", PITCH_REFERENCE)
    pitch_gains = Argument("c", design.pitch.gains)
    yaw_gains = Argument("c", design.yaw.gains)
    x_ref, _ = reference_state(design.flat, sp.Matrix(PITCH_REFERENCE))
    lqr_law = tracking_law(design.lqr_pitch, design.flat, PITCH_STATE, sp.Matrix(PITCH_REFERENCE))
    pitch_doc = "x = [theta, psi, theta_dot, psi_dot]; yd = [y_d, y_d', y_d'', y_d''', y_d'''']"
    return {
        "twr_flat_map": (
            to_casadi("twr_flat_map", [x4], [Argument("z", tuple(design.flat.T * PITCH_STATE))]),
            "z = T x, the chain-of-integrators coordinates of eq. (23); " + pitch_doc,
        ),
        "twr_flat_reference": (
            to_casadi("twr_flat_reference", [yd], [Argument("x_ref", tuple(x_ref))]),
            "x_ref = T^-1 [y_d, y_d', y_d'', y_d''']; " + pitch_doc,
        ),
        "twr_lqr_pitch": (
            to_casadi("twr_lqr_pitch", [x4, yd], [Argument("u1", (lqr_law,))]),
            "u1 = v_l + v_r = u_ff - K (x - x_ref), continuous LQR; " + pitch_doc,
        ),
        "twr_backstepping_pitch": (
            to_casadi(
                "twr_backstepping_pitch",
                [x4, yd, pitch_gains],
                [Argument("u1", (design.pitch_law(),))],
            ),
            "u1 = v_l + v_r, backstepping on eq. (23) with gains c[4] > 0; " + pitch_doc,
        ),
        "twr_backstepping_yaw": (
            to_casadi(
                "twr_backstepping_yaw",
                [Argument("x", tuple(YAW_STATE)), Argument("phid", YAW_REFERENCE), yaw_gains],
                [Argument("u2", (design.yaw.law,))],
            ),
            "u2 = v_r - v_l, backstepping on eq. (22) with gains c[2] > 0; "
            "x = [phi, phi_dot]; phid = [phi_d, phi_d', phi_d'']",
        ),
    }
