"""SymPy → CasADi SX, with common-subexpression elimination.

:func:`to_casadi` turns SymPy matrices into a named ``casadi.Function``: SymPy's
``cse`` (canonical order, so the result is the same on every run) finds the shared
subexpressions, each becomes one SX node, and a free symbol with no argument slot is
an error naming it. Each input's entries carry their symbols' names, so a loaded
function says what it expects (the runtime checks them against the layout).

:func:`plant_functions` and :func:`controller_functions` build the generated functions
(``docs/conventions.md`` lists them) from the symbolic results of the earlier stages.
Each control law is described once (:class:`Law`: name, state, reference, gains,
expression); its function and, for a law with gain inputs, its lumped pair are made
from that description.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import sympy as sp

from .. import layout
from ..design import flatness
from ..design.controllers import FLAT_STATE, ControllerDesign
from ..design.flatness import reference_state, tracking_law
from ..model.lumped import lump_expressions, lumped_plant
from ..model.mechanics import FORMS
from ..model.symbols import (
    INPUTS,
    PITCH_REFERENCE,
    PITCH_STATE,
    STATE,
    SYMBOLS,
    YAW_REFERENCE,
    YAW_STATE,
)

__all__ = [
    "Argument",
    "Exported",
    "FreeSymbolError",
    "Law",
    "all_functions",
    "controller_functions",
    "laws",
    "plant_functions",
    "to_casadi",
    "yaw_flat_transform",
]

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


def _convert(expr: sp.Expr, env: dict) -> ca.SX:
    if expr in env:
        return env[expr]
    if expr.is_Number or expr.is_NumberSymbol:  # π too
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
        env[symbol] = _convert(value, env)
    return [_convert(e, env) for e in reduced]


def _doc(slot: str, names) -> str:
    return f"{slot} = [{', '.join(names)}]"


_STATE_DOC = _doc("x", layout.STATE)
_INPUT_DOC = _doc("v", layout.INPUTS) + " motor voltages [V]"
_PITCH_DOC = _doc("x", layout.PITCH_STATE) + "; yd = [y_d, y_d', y_d'', y_d''', y_d'''']"
_YAW_DOC = _doc("x", layout.YAW_STATE) + "; phid = [phi_d, phi_d', phi_d'']"


class Exported(NamedTuple):
    """A generated function and its documentation (for the manifest and the C header)."""

    function: ca.Function
    doc: str


def plant_functions() -> dict[str, Exported]:
    """The plants, with the parameter vector as an input (for mismatched-plant studies).

    For each form (``exact``, ``paper`` and ``linear``: xdot = A(p) x + B(p) v, the
    linearization at the upright equilibrium, eqs. 21–22 in symbols) three functions
    of :func:`twr_symbolic.model.lumped.lumped_plant`:

    * ``twr_plant_<form>``: (x[6], v[2], p) → xdot[6];
    * ``twr_lumped_parameters_<form>``: p → k, once per parameter vector;
    * ``twr_plant_<form>_lumped``: (x[6], v[2], k) → xdot[6], the same plant with k
      given (what the C loop calls at every RK4 stage).
    """
    x, v = Argument("x", tuple(STATE)), Argument("v", tuple(INPUTS))
    order = layout.PARAMETERS  # read now: the order of p is the layout's
    params = Argument(
        "p", tuple(SYMBOLS[k] for k in order), "parameters in the order " + " ".join(order)
    )
    titles = {
        "exact": "Nonlinear plant, exact form",
        "paper": "Nonlinear plant, paper form",
        "rigid": "Nonlinear plant, rigid form (3-D multibody: body roll, wheel diametral inertia)",
        "linear": "Linear plant at the upright equilibrium, xdot = A(p) x + B(p) v",
    }
    functions = {}
    for form in (*FORMS, "linear"):
        title, model = titles[form], lumped_plant(form)
        plant = layout.plant_function(form)
        of_p, of_k = layout.lumped_names(plant)
        k = Argument("k", model.symbols, f"lumped parameters, from {of_p}")
        xdot = [Argument("xdot", tuple(model.state_derivative))]
        common = f"{_STATE_DOC}; {_INPUT_DOC}"
        rows = [
            (
                plant,
                [x, v, params],
                xdot,
                f"{title}: xdot = F(x, v, p); {common}; {params.doc}",
                tuple(zip(model.symbols, model.definitions)),
            ),
            (
                of_p,
                [params],
                [Argument("k", model.definitions)],
                f"The {len(model.symbols)} lumped parameters k(p) of {of_k} "
                f"(twr_symbolic.model.lumped); {params.doc}",
                (),
            ),
            (
                of_k,
                [x, v, k],
                xdot,
                f"{title}, in lumped parameters: xdot = F(x, v, k), k = {of_p}(p); {common}",
                (),
            ),
        ]
        for name, inputs, outputs, doc, definitions in rows:
            function = to_casadi(name, inputs, outputs, definitions=definitions)
            functions[name] = Exported(function, doc)
    return functions


@dataclass(frozen=True)
class Law:
    """A control law ``name(state, reference[, gains]) -> output``, described once.

    A law with ``gains`` (an input slot) is linear in the state and the reference,
    and gets its lumped pair too: ``twr_lumped_gains_<law>`` (gains → k, once per
    tuning) and ``<name>_lumped`` (u = k · [state, reference], 2n − 1 operations).
    """

    name: str
    state: Argument
    reference: Argument
    gains: Argument | None
    output: str
    expression: sp.Expr
    doc: str

    def function(self) -> Exported:
        """The law as a generated function."""
        inputs = [self.state, self.reference, *([self.gains] if self.gains else [])]
        outputs = [Argument(self.output, (self.expression,))]
        return Exported(to_casadi(self.name, inputs, outputs), self.doc)

    def lumped(self) -> dict[str, Exported]:
        """``twr_lumped_gains_<law>`` and ``<name>_lumped`` (none for fixed gains)."""
        if self.gains is None:
            return {}
        state, reference, gains = self.state, self.reference, self.gains
        variables = [*state.entries, *reference.entries]
        terms = sp.Poly(sp.expand(self.expression), *variables).monoms()
        if any(sum(powers) != 1 for powers in terms):
            raise AssertionError(f"{self.name}: expected a law linear in state and reference")
        [lumped], symbols, definitions = lump_expressions(
            [self.expression], variables, share_multiples=False
        )
        of_gains, of_k = layout.lumped_names(self.name)
        k = Argument("k", tuple(symbols), f"from {of_gains}")
        applied = f"u = k . [{state.name}, {reference.name}]"
        return {
            of_gains: Exported(
                to_casadi(of_gains, [gains], [Argument("k", tuple(definitions))]),
                f"The {len(symbols)} coefficients k({gains.name}) of {of_k}, {applied}",
            ),
            of_k: Exported(
                to_casadi(of_k, [state, reference, k], [Argument("u", (lumped,))]),
                f"{self.name} with its gains lumped: {applied}, k = {of_gains}({gains.name})",
            ),
        }


def laws(design: ControllerDesign) -> list[Law]:
    """The control laws of one design, in the order they are written out.

    The LQR gains of ``twr_lqr_*`` are those of ``design`` (recorded in the
    manifest); the ``twr_state_feedback_*`` laws take K as an input for other
    tunings; the backstepping gains c are inputs, their defaults recorded in the
    manifest.
    """
    x4, x2 = Argument("x", tuple(PITCH_STATE)), Argument("x", tuple(YAW_STATE))
    yd, phid = Argument("yd", PITCH_REFERENCE), Argument("phid", YAW_REFERENCE)
    pitch_ref, yaw_ref = sp.Matrix(PITCH_REFERENCE), sp.Matrix(YAW_REFERENCE)
    yaw_flat = yaw_flat_transform(design)
    K4 = Argument("K", sp.symbols("K1:5", real=True))
    K2 = Argument("K", sp.symbols("K1:3", real=True))
    c4, c2 = Argument("c", design.pitch.gains), Argument("c", design.yaw.gains)
    return [
        Law(
            "twr_lqr_pitch", x4, yd, None, "u1",
            tracking_law(design.lqr_pitch.K, design.flat, PITCH_STATE, pitch_ref),
            "u1 = v_l + v_r = u_ff - K (x - x_ref), the continuous LQR of eqs. (24)-(28) "
            "tracking the flat reference; " + _PITCH_DOC,
        ),
        Law(
            "twr_lqr_yaw", x2, phid, None, "u2",
            tracking_law(design.lqr_yaw.K, yaw_flat, YAW_STATE, yaw_ref),
            "u2 = v_r - v_l = u_ff - K (x - x_ref), the continuous LQR of the yaw "
            "subsystem; " + _YAW_DOC,
        ),
        Law(
            "twr_state_feedback_pitch", x4, yd, K4, "u1",
            tracking_law(K4.entries, design.flat, PITCH_STATE, pitch_ref),
            "u1 = u_ff - K (x - x_ref) with the gain K[4] as an input; " + _PITCH_DOC,
        ),
        Law(
            "twr_state_feedback_yaw", x2, phid, K2, "u2",
            tracking_law(K2.entries, yaw_flat, YAW_STATE, yaw_ref),
            "u2 = u_ff - K (x - x_ref) with the gain K[2] as an input; " + _YAW_DOC,
        ),
        Law(
            "twr_backstepping_pitch", x4, yd, c4, "u1", design.pitch_law(),
            "u1 = v_l + v_r, recursive backstepping on eq. (23) (eqs. 29-52, reference "
            "derivatives carried exactly) with gains c[4] > 0; " + _PITCH_DOC,
        ),
        Law(
            "twr_backstepping_yaw", x2, phid, c2, "u2", design.yaw.law,
            "u2 = v_r - v_l, recursive backstepping on eq. (22) (eqs. 53-59) with gains "
            "c[2] > 0; " + _YAW_DOC,
        ),
    ]  # fmt: skip


def controller_functions(design: ControllerDesign) -> dict[str, Exported]:
    """Flat transform and the laws of one design, then the laws' lumped pairs."""
    x4, yd = Argument("x", tuple(PITCH_STATE)), Argument("yd", PITCH_REFERENCE)
    x_ref, u_ff = reference_state(design.flat, sp.Matrix(PITCH_REFERENCE))
    transforms = [
        (
            "twr_flat_map",
            [x4],
            [Argument("z", tuple(design.flat.T * PITCH_STATE))],
            "z = T x, the chain-of-integrators coordinates of eq. (23); " + _PITCH_DOC,
        ),
        (
            "twr_flat_inverse",
            [Argument("z", FLAT_STATE)],
            [Argument("x", tuple(design.flat.T_inv * sp.Matrix(FLAT_STATE)))],
            "x = T^-1 z, the inverse of twr_flat_map; " + _PITCH_DOC,
        ),
        (
            "twr_flat_reference",
            [yd],
            [Argument("x_ref", tuple(x_ref)), Argument("u_ff", (u_ff,))],
            "x_ref = T^-1 [y_d, y_d', y_d'', y_d'''] and the feed-forward "
            "u_ff = (y_d'''' - a z_ref) / b that makes x_ref(t) a trajectory of the linear "
            "pitch subsystem; " + _PITCH_DOC,
        ),
    ]
    functions = {
        name: Exported(to_casadi(name, inputs, outputs), doc)
        for name, inputs, outputs, doc in transforms
    }
    described = laws(design)
    functions.update({law.name: law.function() for law in described})
    for law in described:
        functions.update(law.lumped())
    return functions


def yaw_flat_transform(design: ControllerDesign) -> flatness.FlatTransform:
    """The yaw subsystem of eq. (22) is already a chain: its flat output is φ itself."""
    A, B = design.linear_exact.yaw_A, design.linear_exact.yaw_B
    return flatness.flat_transform(A, B, "theta", name="yaw subsystem")


def all_functions(design: ControllerDesign) -> dict[str, Exported]:
    """Every generated function, in the order they are written out: the plants, the
    controllers, then the sensors and the estimators (:mod:`.estimation`)."""
    from .estimation import estimator_functions  # it builds on this module

    plants = plant_functions()
    exact = plants[layout.plant_function("exact")].function
    return {**plants, **controller_functions(design), **estimator_functions(exact)}
