"""SymPy → CasADi SX, with common-subexpression elimination.

:func:`to_casadi` turns SymPy matrices into a named ``casadi.Function``: SymPy's
``cse`` (canonical order, so the result is the same on every run) finds the shared
subexpressions, each becomes one SX node, and a free symbol with no argument slot is
an error naming it. Each input's entries carry their symbols' names, so a loaded
function says what it expects (the runtime checks them against the layout).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import sympy as sp

__all__ = ["Argument", "Exported", "FreeSymbolError", "convert", "named_column", "to_casadi"]

_FUNCTIONS = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.tanh: ca.tanh,
    sp.Abs: ca.fabs,
    sp.sign: ca.sign,
    sp.atan2: ca.atan2,  # the accelerometer's tilt
}


class FreeSymbolError(ValueError):
    """An expression uses a symbol that no function argument provides."""


@dataclass(frozen=True)
class Argument:
    """One input or output slot: its name, its symbols or expressions, its documentation."""

    name: str
    entries: tuple
    doc: str = ""


def named_column(names) -> ca.SX:
    """A column of SX symbols named as the layout names its entries (the loader checks)."""
    return ca.vertcat(*(ca.SX.sym(name) for name in names))


def convert(expr: sp.Expr, env: dict) -> ca.SX:
    """The SX node of ``expr``, its subexpressions looked up in and added to ``env``
    (SymPy expression → SX; the arguments' symbols must be there)."""
    if expr in env:
        return env[expr]
    if expr.is_Number or expr.is_NumberSymbol:  # π too
        return ca.SX(float(expr))
    args = [convert(a, env) for a in expr.args]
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
    name: str,
    inputs: Sequence[Argument],
    outputs: Sequence[Argument],
    doc: str = "",
    *,
    definitions: Sequence[tuple[sp.Symbol, sp.Expr]] = (),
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
    definitions
        Intermediate symbols (such as lumped parameters) the outputs use, each
        defined in the inputs and the earlier definitions; computed first.

    Raises
    ------
    FreeSymbolError
        If an output uses a symbol no input provides (the message names it).
    """
    env: dict = {}
    in_sx = []
    for slot in inputs:
        entries = [ca.SX.sym(str(symbol)) for symbol in slot.entries]
        in_sx.append(ca.vertcat(*entries))
        env.update(zip(slot.entries, entries))
    provided = set(env)
    earlier: dict = {}  # each definition in the inputs alone, for one CSE over all
    for symbol, value in definitions:
        _check_provided(name, [value], provided)
        provided.add(symbol)
        earlier[symbol] = sp.sympify(value).xreplace(earlier)
    expressions = [sp.sympify(e) for slot in outputs for e in slot.entries]
    _check_provided(name, expressions, provided)
    if definitions:
        env.update(zip(earlier, _cse(list(earlier.values()), env, "d", provided)))
    flat = _cse(expressions, env, "x", provided)
    results, start = [], 0
    for slot in outputs:
        results.append(ca.vertcat(*flat[start : start + len(slot.entries)]))
        start += len(slot.entries)
    return ca.Function(
        name,
        in_sx,
        results,
        [slot.name for slot in inputs],
        [slot.name for slot in outputs],
    )


def _check_provided(name: str, expressions, provided: set) -> None:
    free = set().union(*(sp.sympify(e).free_symbols for e in expressions)) - provided
    if free:
        names = ", ".join(sorted(str(s) for s in free))
        raise FreeSymbolError(f"{name}: no argument provides the symbol(s) {names}")


def _cse(expressions: list, env: dict, prefix: str, taken: set) -> list:
    """CasADi nodes of ``expressions``, their shared subexpressions computed once.

    ``prefix`` names the subexpressions apart from those of another call, and none
    is named like a symbol in ``taken`` (the arguments).
    """
    names = sp.numbered_symbols(prefix, exclude={sp.Symbol(str(s)) for s in taken})
    replacements, reduced = sp.cse(expressions, symbols=names, order="canonical")
    for symbol, value in replacements:
        env[symbol] = convert(value, env)
    return [convert(e, env) for e in reduced]


class Exported(NamedTuple):
    """A generated function and its documentation (for the manifest and the C header)."""

    function: ca.Function
    doc: str
