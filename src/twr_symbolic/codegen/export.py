"""The generated functions, from the symbolic results of the earlier stages.

:func:`plant_functions` and :func:`controller_functions` build the generated functions
(``docs/conventions.md`` lists them) from the symbolic results of the earlier stages.
Each control law is described once (:class:`Law`: name, state, reference, gains,
expression); its function and, for a law with gain inputs, its lumped pair are made
from that description.
"""

from __future__ import annotations

from dataclasses import dataclass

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
from .drive import drive_function
from .estimation import estimator_functions
from .sx import Argument, Exported, FreeSymbolError, to_casadi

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


def _doc(slot: str, names) -> str:
    return f"{slot} = [{', '.join(names)}]"


_STATE_DOC = _doc("x", layout.STATE)
_INPUT_DOC = _doc("v", layout.INPUTS) + " motor voltages [V]"
_PITCH_DOC = _doc("x", layout.PITCH_STATE) + "; yd = [y_d, y_d', y_d'', y_d''', y_d'''']"
_YAW_DOC = _doc("x", layout.YAW_STATE) + "; phid = [phi_d, phi_d', phi_d'']"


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
    controllers, the sensors and the estimators (:mod:`.estimation`), then the driving
    commands (:mod:`.drive`)."""
    plants = plant_functions()
    exact = plants[layout.plant_function("exact")].function
    return {
        **plants,
        **controller_functions(design),
        **estimator_functions(exact),
        layout.DRIVE_FUNCTION: drive_function(),
    }
