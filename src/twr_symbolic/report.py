"""The numbers of the derivation for one parameter set, as a dict, JSON or text."""

from __future__ import annotations

import json

import numpy as np

from . import __version__
from .linearization import evaluate, linearize
from .mechanics import STATE_NAMES, derive
from .parameters import Parameters

__all__ = ["build", "to_json", "to_text"]


def _listed(array: np.ndarray) -> list:
    return np.asarray(array, dtype=float).tolist()


def build(params: Parameters, form: str = "exact") -> dict:
    """The report of SPEC §8 for ``params``: linearized pitch and yaw models.

    Parameters
    ----------
    params
        Parameter set, e.g. ``parameters.load("paper")``.
    form
        Equations of motion linearized (``"exact"`` or ``"paper"``; both give the
        same linear model).

    Returns
    -------
    dict
        ``pitch.A`` (4×4), ``pitch.B`` (4×1), ``yaw.A`` (2×2), ``yaw.B`` (2×1), with
        the parameters, state order and version.
    """
    linear = evaluate(linearize(derive(form)), params)
    return {
        "version": __version__,
        "parameters": {"source": params.source, **params.as_dict()},
        "form": form,
        "state_order": list(STATE_NAMES),
        "pitch": {
            "state": list(STATE_NAMES[:4]),
            "input": "u1 = v_l + v_r",
            "A": _listed(linear.pitch_A),
            "B": _listed(linear.pitch_B),
        },
        "yaw": {
            "state": list(STATE_NAMES[4:]),
            "input": "u2 = v_r - v_l",
            "A": _listed(linear.yaw_A),
            "B": _listed(linear.yaw_B),
        },
    }


def to_json(report: dict) -> str:
    """Deterministic JSON (sorted keys, full float precision)."""
    return json.dumps(report, indent=2, sort_keys=True)


def _matrix_lines(name: str, rows: list, state: list[str], width: int = 12) -> list[str]:
    lines = [f"  {name} ="]
    for label, row in zip(state, rows):
        lines.append(f"    {label:>9}  " + "".join(f"{v:{width}.5g}" for v in row))
    return lines


def to_text(report: dict) -> str:
    """A readable summary for the terminal."""
    params = report["parameters"]
    lines = [
        f"twr-symbolic {report['version']} — parameters: {params['source']}",
        f"linearized at the upright equilibrium ({report['form']} form)",
        "",
        "Pitch / drive subsystem (eq. 21), x = [θ, ψ, θ̇, ψ̇], u1 = v_l + v_r:",
        *_matrix_lines("A", report["pitch"]["A"], report["pitch"]["state"]),
        *_matrix_lines("B", report["pitch"]["B"], report["pitch"]["state"]),
        "",
        "Yaw subsystem (eq. 22), x = [φ, φ̇], u2 = v_r − v_l:",
        *_matrix_lines("A", report["yaw"]["A"], report["yaw"]["state"]),
        *_matrix_lines("B", report["yaw"]["B"], report["yaw"]["state"]),
    ]
    return "\n".join(lines)
