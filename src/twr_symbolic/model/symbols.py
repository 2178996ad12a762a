"""The SymPy symbols of the derivation, named as in ``twr_symbolic.layout``.

Parameters carry their sign as an assumption (positive, or nonnegative where zero is
allowed); the coordinates, rates, accelerations, inputs and references are real.
Everything is looked up by name, so the layout's order is the only order.
"""

from __future__ import annotations

import sympy as sp

from .. import layout
from ..parameters import NONNEGATIVE, Parameters

__all__ = [
    "INPUTS",
    "LATEX_NAMES",
    "PITCH_REFERENCE",
    "PITCH_STATE",
    "STATE",
    "SYMBOLS",
    "YAW_REFERENCE",
    "YAW_STATE",
    "substitutions",
]

#: One symbol per parameter, by name, in the layout's order.
SYMBOLS: dict[str, sp.Symbol] = {
    name: sp.Symbol(name, **({"nonnegative": True} if name in NONNEGATIVE else {"positive": True}))
    for name in layout.PARAMETERS
}


def substitutions(params: Parameters) -> dict[sp.Symbol, float]:
    """``{symbol: value}`` of a parameter set, for ``expr.subs(...)`` / ``xreplace``."""
    return {SYMBOLS[name]: value for name, value in params.as_dict().items()}


_STATE = {name: sp.Symbol(name, real=True) for name in layout.STATE}
theta, psi, phi = _STATE["theta"], _STATE["psi"], _STATE["phi"]
theta_dot, psi_dot, phi_dot = _STATE["theta_dot"], _STATE["psi_dot"], _STATE["phi_dot"]
theta_ddot, psi_ddot, phi_ddot = sp.symbols("theta_ddot psi_ddot phi_ddot", real=True)
v_l, v_r = (sp.Symbol(name, real=True) for name in layout.INPUTS)

#: The state x, the inputs v, and the pitch / yaw parts of x (see ``layout``).
STATE = sp.Matrix([_STATE[name] for name in layout.STATE])
INPUTS = sp.Matrix([v_l, v_r])
PITCH_STATE = sp.Matrix([_STATE[name] for name in layout.PITCH_STATE])
YAW_STATE = sp.Matrix([_STATE[name] for name in layout.YAW_STATE])
#: The references [y_d, ẏ_d, …, y_d⁽⁴⁾] and [φ_d, φ̇_d, φ̈_d].
PITCH_REFERENCE: tuple[sp.Symbol, ...] = tuple(
    sp.Symbol(name, real=True) for name in layout.PITCH_REFERENCE
)
YAW_REFERENCE: tuple[sp.Symbol, ...] = tuple(
    sp.Symbol(name, real=True) for name in layout.YAW_REFERENCE
)

#: ``sympy.latex(expr, symbol_names=LATEX_NAMES)`` renders the rates with dots.
LATEX_NAMES: dict[sp.Symbol, str] = {
    theta_dot: r"\dot\theta", psi_dot: r"\dot\psi", phi_dot: r"\dot\phi",
    theta_ddot: r"\ddot\theta", psi_ddot: r"\ddot\psi", phi_ddot: r"\ddot\phi",
}  # fmt: skip
