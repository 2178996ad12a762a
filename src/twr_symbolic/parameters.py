"""Physical parameters of the robot: presets, TOML files, validation (numbers only).

A parameter set is a frozen :class:`Parameters` of floats in SI units; the order of
:data:`NAMES` is that of every parameter vector (``twr_symbolic.layout``). The
derivation's SymPy symbols of the same names are in ``twr_symbolic.model.symbols``;
this module needs no SymPy, so the runtime can read a parameter file too.

Presets
-----------------
``table-i``
    The paper's Table I exactly as printed (g = 9.8, f_w = 0.0012,
    J_phi = M (W² + D²) / 2).
``paper`` (default)
    The values the paper's numbers (21)–(23) were actually computed with:
    Table I except g = 9.81, f_w = 0 and J_phi = M (W² + D²) / 12 (see
    ``docs/errata.md``).
``box``
    ``paper``'s dimensions and masses as a real body: a homogeneous W × D × H box
    (its own pitch, roll and yaw inertias about its centre) on thin solid-disc
    wheels (J_wd = m R² / 4).

The body's roll inertia J_roll and a wheel's diametral inertia J_wd enter the
``rigid`` model form and the MuJoCo model (``twr_symbolic.physics``), not eqs. (1)–(3);
they default to J_phi and 0, with which ``rigid`` equals ``exact``, so the paper's
presets keep their numbers.

A user file is TOML::

    preset = "paper"          # optional, default "paper"
    [parameters]
    M = 0.8                   # any subset of NAMES
    H = 0.2

The derived parameters (J_w, L, J_psi, J_phi, J_roll, J_wd) are recomputed from the final
primary values unless the file gives them.

The model takes K_t and J_m on the motor's side of the gearbox and K_b on the wheel's
(the paper's convention; with n = 1 the sides are the same). A motor's data sheet gives
both constants at the motor: say so, and the file's K_b is multiplied by n::

    [motor]
    constants = "motor"       # or "wheel" (at the output shaft), default "paper"
    rotor_spin = "absolute"   # default "relative", the paper's convention

The paper's rotor energy ½ n² J_m (θ̇_j − ψ̇)² counts only the rotor's spin relative to
the body; a rotor in a stator fixed to the body turns at ψ̇ + n (θ̇_j − ψ̇) in space.
``rotor_spin = "absolute"`` models that: the same equations with the model's
J_m (n − 1)/n, J_w + n J_m and J_psi + 2 (1 − n) J_m (:func:`absolute_rotor_spin`;
an exact identity for every form, see ``docs/errata.md``).

The other tables of a robot file (its sample period, supply and sensors) are
:mod:`twr_symbolic.hardware`'s.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import numbers
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import layout
from .errors import InputError

__all__ = [
    "DEFAULT_MOTOR_SIDE",
    "DEFAULT_PRESET",
    "DEFAULT_ROTOR_SPIN",
    "DERIVED",
    "DESCRIPTIONS",
    "DESIGN_TABLE",
    "FIT_TABLE",
    "HARDWARE_TABLES",
    "MOTOR_SIDES",
    "NAMES",
    "NONNEGATIVE",
    "PLAUSIBLE",
    "PRESETS",
    "ROTOR_SPINS",
    "TUNING_TABLE",
    "UNITS",
    "ParameterError",
    "Parameters",
    "absolute_rotor_spin",
    "check_consistent",
    "digest",
    "from_mapping",
    "inertia_warnings",
    "load",
    "model_motor_constants",
    "motor_side",
    "origins",
    "read",
    "rotor_spin",
]

#: Parameter names, in the order of :meth:`Parameters.as_vector`.
NAMES: tuple[str, ...] = layout.PARAMETERS

DESCRIPTIONS: dict[str, str] = {
    "g": "gravity acceleration",
    "m": "mass of one wheel",
    "R": "wheel radius",
    "J_w": "wheel inertia about its axle",
    "M": "body mass",
    "W": "wheel track (the distance between the wheels; the presets' inertia rules take "
    "the body as wide)",
    "D": "body depth",
    "H": "body height",
    "L": "distance from the wheel axle to the body centre of mass",
    "J_psi": "body pitch inertia",
    "J_phi": "body yaw inertia",
    "J_m": "motor rotor inertia",
    "R_m": "motor armature resistance",
    "K_b": "motor back-EMF constant",
    "K_t": "motor torque constant",
    "n": "gear ratio",
    "f_m": "viscous friction between body and motor",
    "f_w": "viscous friction between wheel and floor",
    "J_roll": "body roll inertia (about its forward axis through the centre of mass)",
    "J_wd": "wheel inertia about a diameter",
}

UNITS: dict[str, str] = {
    "g": "m/s^2", "m": "kg", "R": "m", "J_w": "kg m^2", "M": "kg", "W": "m",
    "D": "m", "H": "m", "L": "m", "J_psi": "kg m^2", "J_phi": "kg m^2",
    "J_m": "kg m^2", "R_m": "ohm", "K_b": "V s/rad", "K_t": "N m/A", "n": "1",
    "f_m": "N m s/rad", "f_w": "N m s/rad", "J_roll": "kg m^2", "J_wd": "kg m^2",
}  # fmt: skip

#: Parameters that may be zero: the motor constants (K_t = 0 is a legal file but an
#: uncontrollable robot, which the design stage reports), frictions, rotor inertia and
#: the wheels' diametral inertia.
NONNEGATIVE = frozenset({"J_m", "K_b", "K_t", "f_m", "f_w", "J_wd"})

#: The magnitudes a balancing robot can have, (low, high) in SI units: from a robot
#: the size of a matchbox to one that carries a person, and beyond by a margin.
#: A value outside is refused (a zero is allowed where ``NONNEGATIVE`` allows it):
#: such numbers are typing or unit errors, and magnitudes like 1e-300 make the exact
#: rational arithmetic of the design take minutes.
PLAUSIBLE: dict[str, tuple[float, float]] = {
    "g": (0.1, 100.0), "m": (1e-4, 1e3), "R": (1e-3, 10.0), "J_w": (1e-12, 1e5),
    "M": (1e-3, 1e4), "W": (1e-3, 10.0), "D": (1e-4, 10.0), "H": (1e-3, 10.0),
    "L": (1e-4, 10.0), "J_psi": (1e-12, 1e6), "J_phi": (1e-12, 1e6), "J_m": (1e-15, 1.0),
    "R_m": (1e-4, 1e4), "K_b": (1e-6, 1e2), "K_t": (1e-6, 1e2), "n": (1e-2, 1e4),
    "f_m": (1e-12, 1e3), "f_w": (1e-12, 1e3), "J_roll": (1e-12, 1e6), "J_wd": (1e-12, 1e5),
}  # fmt: skip

_Rule = Callable[[Mapping[str, float]], float]


def _j_phi_over(k: int) -> _Rule:
    return lambda p: p["M"] * (p["W"] ** 2 + p["D"] ** 2) / k


# Derived parameters in dependency order (L before J_psi, J_phi before J_roll).
_COMMON_RULES: dict[str, _Rule] = {
    "J_w": lambda p: p["m"] * p["R"] ** 2 / 2,
    "L": lambda p: p["H"] / 2,
    "J_psi": lambda p: p["M"] * p["L"] ** 2 / 3,
}
# The paper's simplification: roll inertia equal to yaw inertia, wheels without
# diametral inertia (so the rigid form is the exact one).
_PAPER_BODY: dict[str, _Rule] = {"J_roll": lambda p: p["J_phi"], "J_wd": lambda p: 0.0}
# A homogeneous W × D × H box about its centre (at L above the axle) on disc wheels.
_BOX_RULES: dict[str, _Rule] = {
    "J_w": lambda p: p["m"] * p["R"] ** 2 / 2,
    "L": lambda p: p["H"] / 2,
    "J_psi": lambda p: p["M"] * (p["D"] ** 2 + p["H"] ** 2) / 12,
    "J_phi": lambda p: p["M"] * (p["W"] ** 2 + p["D"] ** 2) / 12,
    "J_roll": lambda p: p["M"] * (p["W"] ** 2 + p["H"] ** 2) / 12,
    "J_wd": lambda p: p["m"] * p["R"] ** 2 / 4,
}

#: Names computed from the others unless given.
DERIVED: tuple[str, ...] = ("J_w", "L", "J_psi", "J_phi", "J_roll", "J_wd")

_TABLE_I_PRIMARY: dict[str, float] = {
    "g": 9.8, "m": 0.03, "R": 0.04, "M": 0.6, "W": 0.14, "D": 0.04, "H": 0.144,
    "J_m": 1e-5, "R_m": 6.69, "K_b": 0.468, "K_t": 0.317, "n": 1.0,
    "f_m": 0.0022, "f_w": 0.0012,
}  # fmt: skip


@dataclass(frozen=True)
class _Preset:
    primary: Mapping[str, float]
    rules: Mapping[str, _Rule]
    description: str


PRESETS: dict[str, _Preset] = {
    "table-i": _Preset(
        primary=_TABLE_I_PRIMARY,
        rules={**_COMMON_RULES, "J_phi": _j_phi_over(2), **_PAPER_BODY},
        description="the paper's Table I exactly as printed",
    ),
    "paper": _Preset(
        primary={**_TABLE_I_PRIMARY, "g": 9.81, "f_w": 0.0},
        rules={**_COMMON_RULES, "J_phi": _j_phi_over(12), **_PAPER_BODY},
        description=(
            "the values eqs. (21)-(23) were computed with: Table I with g = 9.81, "
            "f_w = 0, J_phi = M (W^2 + D^2) / 12"
        ),
    ),
    "box": _Preset(
        primary={**_TABLE_I_PRIMARY, "g": 9.81, "f_w": 0.0},
        rules=_BOX_RULES,
        description=(
            "paper's dimensions as a homogeneous W x D x H box (its own pitch, roll and "
            "yaw inertias) on thin solid-disc wheels (J_wd = m R^2 / 4)"
        ),
    ),
}
DEFAULT_PRESET = "paper"


class ParameterError(InputError):
    """A parameter set, file or preset name that cannot be used; the message names it."""


@dataclass(frozen=True)
class Parameters:
    """Numerical parameter values of the robot (SI units), see ``DESCRIPTIONS``.

    Build one with :func:`load` or :func:`from_mapping`; the constructor validates.
    """

    g: float
    m: float
    R: float
    J_w: float
    M: float
    W: float
    D: float
    H: float
    L: float
    J_psi: float
    J_phi: float
    J_m: float
    R_m: float
    K_b: float
    K_t: float
    n: float
    f_m: float
    f_w: float
    J_roll: float
    J_wd: float
    source: str = "custom"

    def __post_init__(self) -> None:
        for name in NAMES:
            _check_value(name, getattr(self, name), self.source)

    def as_vector(self) -> np.ndarray:
        """Values as a float array in the order of :data:`NAMES`."""
        return np.array([getattr(self, name) for name in NAMES], dtype=float)

    def as_dict(self) -> dict[str, float]:
        """Values by name, in the order of :data:`NAMES`."""
        return {name: float(getattr(self, name)) for name in NAMES}

    @property
    def label(self) -> str:
        """How outputs name this set: the preset's name, or the file's name."""
        match = re.fullmatch(r"preset '(.+)'", self.source)
        return match.group(1) if match else Path(self.source).name

    def digest(self) -> str:
        """The hash of the values (:func:`digest`): what outputs cite for this robot."""
        return digest(self.as_dict())

    def replace(self, **changes: float) -> Parameters:
        """A copy with some values changed (derived ones are *not* recomputed)."""
        for name in changes:
            if name not in NAMES:
                raise ParameterError(f"unknown parameter {name!r}")
        checked = {k: _check_value(k, v, self.source) for k, v in changes.items()}
        return Parameters(**(self.as_dict() | checked), source=self.source)


def _check_value(name: str, value: object, where: str) -> float:
    """``value`` as a float, or a :class:`ParameterError` naming ``name`` and the rule.

    A number is a Python or NumPy real (``int``, ``float``, ``numpy.float32``, …);
    booleans and strings are refused, also when they would convert.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ParameterError(
            f"{where}: parameter {name!r} must be a number, got {value!r} ({type(value).__name__})"
        )
    what = f"{where}: parameter {name!r} ({DESCRIPTIONS[name]})"
    try:
        value = float(value)
    except OverflowError:  # an integer beyond the float range
        digits = int(value.bit_length() * math.log10(2)) + 1
        raise ParameterError(f"{what} must be finite, got an integer of ~{digits} digits") from None
    if not math.isfinite(value):
        raise ParameterError(f"{what} must be finite, got {value!r}")
    if name in NONNEGATIVE:
        if value < 0:
            raise ParameterError(f"{what} must be >= 0, got {value!r}")
        if value == 0:
            return 0.0
    elif value <= 0:
        raise ParameterError(f"{what} must be > 0, got {value!r}")
    low, high = PLAUSIBLE[name]
    if not low <= value <= high:
        zero = "0 or " if name in NONNEGATIVE else ""
        raise ParameterError(
            f"{what} = {value!r} {UNITS[name]} is outside the plausible range "
            f"{zero}[{low:g}, {high:g}] {UNITS[name]} (a unit or typing error?)"
        )
    return value


def from_mapping(
    values: Mapping[str, object], preset: str = DEFAULT_PRESET, source: str | None = None
) -> Parameters:
    """Parameters from a preset overridden by ``values`` (any subset of :data:`NAMES`).

    Derived parameters (:data:`DERIVED`) are computed from the final primary values
    unless ``values`` gives them.

    Raises
    ------
    ParameterError
        Unknown preset, unknown name, non-numeric, non-finite or wrongly signed value.
    """
    where = source or f"preset {preset!r}"
    if preset not in PRESETS:
        raise ParameterError(
            f"{where}: unknown preset {preset!r} (known: {', '.join(sorted(PRESETS))})"
        )
    for name in values:
        if name not in NAMES:
            raise ParameterError(f"{where}: unknown parameter {name!r} (known: {', '.join(NAMES)})")
    given = {name: _check_value(name, v, where) for name, v in values.items()}
    base = PRESETS[preset]
    resolved: dict[str, float] = {**base.primary, **given}
    for name, rule in base.rules.items():
        if name not in given:  # plausible inputs give plausible values (and no overflow)
            resolved[name] = rule(resolved)
    return Parameters(**{name: resolved[name] for name in NAMES}, source=where)


#: The robot file's tables besides ``[parameters]``: the robot's electronics and timing,
#: which :mod:`twr_symbolic.hardware` reads (this module ignores them).
HARDWARE_TABLES: tuple[str, ...] = ("timing", "supply", "driver", "sensors")
#: The table ``identify`` writes its statistics to (estimates, intervals, the log it
#: fitted); a robot file's reader ignores it.
FIT_TABLE = "fit"
#: The table of the design options a robot file may carry (the gains and weights
#: ``regenerate`` bakes in as defaults; ``tune`` writes it), which regeneration reads.
DESIGN_TABLE = "design"
#: The table ``tune`` writes its statistics to; a robot file's reader ignores it.
TUNING_TABLE = "tuning"

#: On which side of the gearbox a file's motor constants K_t, K_b, J_m are given
#: (``[motor] constants``), and what that means for the model's values.
MOTOR_SIDES: dict[str, str] = {
    "paper": "K_t and J_m at the motor, K_b at the wheel (the model's own convention: "
    "torque n K_t i, back-EMF K_b (θ̇ − ψ̇), rotor energy ½ n² J_m (θ̇ − ψ̇)²)",
    "motor": "K_t, K_b and J_m at the motor, as a motor's data sheet gives them: the "
    "model's K_b is n K_b",
    "wheel": "K_t, K_b and J_m at the gearbox's output shaft, as a gear motor's data sheet "
    "gives them: the model's K_t is K_t / n and J_m is J_m / n²",
}
DEFAULT_MOTOR_SIDE = "paper"


def model_motor_constants(given: Mapping[str, float], n: float, side: str) -> dict[str, float]:
    """The model's K_t, K_b, J_m (those of them ``given``) from constants given on ``side``
    (:data:`MOTOR_SIDES`) of a gearbox of ratio n."""
    scale = {
        "paper": {},
        "motor": {"K_b": n},
        "wheel": {"K_t": 1 / n, "J_m": 1 / n**2},
    }[side]
    return {name: value * scale.get(name, 1.0) for name, value in given.items()}


#: How a file's rotors spin (``[motor] rotor_spin``), and what that means for the model.
ROTOR_SPINS: dict[str, str] = {
    "relative": "relative to the body only, the paper's convention: ½ n² J_m (θ̇ − ψ̇)²",
    "absolute": "in space, ψ̇ + n (θ̇ − ψ̇), the stator turning with the body: the model's "
    "J_m is J_m (n − 1)/n, J_w is J_w + n J_m and J_psi is J_psi + 2 (1 − n) J_m",
}
DEFAULT_ROTOR_SPIN = "relative"


def absolute_rotor_spin(params: Parameters, where: str | None = None) -> Parameters:
    """The model's parameters of a robot whose rotors' spin ``params`` gives in space.

    A rotor of inertia J_m behind a gearbox of ratio n turns at ψ̇ + n (θ̇_j − ψ̇); its
    energy ½ J_m (n θ̇_j + (1 − n) ψ̇)² exceeds the paper's ½ n² J_m (θ̇_j − ψ̇)² by
    ½ J_m (2 n θ̇_j ψ̇ + (1 − 2n) ψ̇²), constant coefficients of the velocities. So the
    equations of every form are the paper's with J_m (n − 1)/n, J_w + n J_m and
    J_psi + 2 (1 − n) J_m (two motors): the same mass matrix, no other term changes.

    Raises
    ------
    ParameterError
        A gear ratio below 1 (the model's J_m would be negative), or a model value
        outside its plausible range.
    """
    where = where or params.label
    if params.n < 1:
        raise ParameterError(
            f"{where}: [motor] rotor_spin = 'absolute' needs a gear ratio n >= 1 (the "
            f"model's rotor inertia J_m (n - 1)/n would be negative), got n = {params.n!r}"
        )
    n, J_m = params.n, params.J_m
    model = {"J_m": J_m * (n - 1) / n, "J_w": params.J_w + n * J_m,
             "J_psi": params.J_psi + 2 * (1 - n) * J_m}  # fmt: skip
    checked = {name: _check_value(name, value, f"{where} (absolute rotor spin)")
               for name, value in model.items()}  # fmt: skip
    return dataclasses.replace(params, **checked)


def check_consistent(params: Parameters, where: str) -> None:
    """Refuse a robot whose centre of mass lies above its body (L > H: the body spans
    the height H from the axle up).

    Raises
    ------
    ParameterError
        One message naming both values.
    """
    if params.L > params.H:
        raise ParameterError(
            f"{where}: the centre of mass lies above the body: L = {params.L:g} m above the "
            f"axle, but the body is H = {params.H:g} m high"
        )


def inertia_warnings(params: Parameters) -> list[str]:
    """What no body of the robot's mass and size could have, one sentence each (empty
    for a consistent robot; the paper's Table I has one: its J_phi, see the errata).

    The bounds: a body of mass M within the track W, depth D and height H (from the axle
    up) has about its centre of mass at L at most M (d_a² + d_b²) about an axis, with
    d_a, d_b its largest distances to the faces across that axis (all its mass at the
    farthest edge); a wheel at most m R² about its axle or a diameter (all on the rim;
    a disc has m R² / 2 and m R² / 4); and each principal inertia of a rigid body is at
    most the sum of the other two.
    """
    p, found = params, []
    up, across, deep = max(p.L, p.H - p.L), p.W / 2, p.D / 2
    bounds = {
        "J_psi": (p.M * (up**2 + deep**2), "M (max(L, H − L)² + (D/2)²)"),
        "J_phi": (p.M * (across**2 + deep**2), "M ((W/2)² + (D/2)²)"),
        "J_roll": (p.M * (up**2 + across**2), "M (max(L, H − L)² + (W/2)²)"),
        "J_w": (p.m * p.R**2, "m R²"),
        "J_wd": (p.m * p.R**2, "m R²"),
    }
    for name, (bound, formula) in bounds.items():
        if getattr(p, name) > bound * (1 + 1e-9):
            found.append(
                f"{name} = {getattr(p, name):.4g} {UNITS[name]} is more than a body of its "
                f"mass and size can have: at most {formula} = {bound:.4g} {UNITS[name]}"
            )
    body = {"J_roll": p.J_roll, "J_psi": p.J_psi, "J_phi": p.J_phi}
    for name, value in body.items():
        others = [other for other in body if other != name]
        if value > sum(body[o] for o in others) * (1 + 1e-9):
            found.append(
                f"{name} = {value:.4g} kg m^2 exceeds {' + '.join(others)} = "
                f"{sum(body[o] for o in others):.4g} kg m^2: no rigid body's principal "
                "inertias (each is at most the sum of the other two)"
            )
    return found


def origins(spec: str | Path = DEFAULT_PRESET) -> dict[str, str]:
    """Where each value of a robot file came from: ``"file"`` (its ``[parameters]``),
    ``"preset"`` (the preset's value) or ``"preset rule"`` (derived by the preset's
    rule from the others); ``{}`` for a preset itself (every value is its own)."""
    if isinstance(spec, str) and spec in PRESETS:
        return {}
    _, document = read(spec)
    given = set(document.get("parameters", {}))
    preset = PRESETS[document.get("preset", DEFAULT_PRESET)]
    return {
        name: "file" if name in given else "preset rule" if name in preset.rules else "preset"
        for name in NAMES
    }


def load(spec: str | Path = DEFAULT_PRESET) -> Parameters:
    """Parameters from a preset name (``"paper"``, ``"table-i"``) or a TOML file path.

    Parameters
    ----------
    spec
        A key of :data:`PRESETS`, or the path of a TOML file with an optional
        ``preset = "..."``, a ``[parameters]`` table and the tables of
        :data:`HARDWARE_TABLES` (read by :func:`twr_symbolic.hardware.load`).

    Raises
    ------
    ParameterError
        With one message naming the file, the field and the rule broken.
    """
    return read(spec)[0]


def read(spec: str | Path = DEFAULT_PRESET) -> tuple[Parameters, dict]:
    """:func:`load`'s parameters, and the file's whole TOML document (``{}`` for a preset)."""
    if not isinstance(spec, (str, Path)):
        raise ParameterError(
            f"parameters: expected a preset name or a TOML file path, got {spec!r}"
        )
    text = str(spec)
    if isinstance(spec, str) and text in PRESETS:
        return from_mapping({}, preset=text), {}
    path = Path(spec)
    if isinstance(spec, Path) and not path.exists():
        hint = f"; the preset is the string {text!r}" if text in PRESETS else ""
        raise ParameterError(f"{text}: no such parameter file (a Path is read as a file{hint})")
    if path.suffix != ".toml" and not path.exists():
        raise ParameterError(
            f"unknown preset {text!r} and no such file "
            f"(presets: {', '.join(sorted(PRESETS))}; or give a .toml file)"
        )
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ParameterError(f"{text}: cannot read parameter file: {exc.strerror}") from None
    try:
        document = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{text}: not valid TOML: {exc}") from None
    known = ("preset", "parameters", "motor", *HARDWARE_TABLES, FIT_TABLE, DESIGN_TABLE,
             TUNING_TABLE)  # fmt: skip
    unknown = sorted(set(document) - set(known))
    if unknown:
        tables = ", ".join(f"[{name}]" for name in known[1:])
        raise ParameterError(
            f"{text}: unknown top-level key {unknown[0]!r} (expected 'preset' and the tables "
            f"{tables})"
        )
    preset = document.get("preset", DEFAULT_PRESET)
    if not isinstance(preset, str):
        raise ParameterError(f"{text}: 'preset' must be a string, got {preset!r}")
    table = document.get("parameters", {})
    if not isinstance(table, dict):
        raise ParameterError(f"{text}: 'parameters' must be a table ([parameters])")
    side = motor_side(document, text)
    if side != DEFAULT_MOTOR_SIDE and preset in PRESETS:
        given = {
            k: _check_value(k, v, text) for k, v in table.items() if k in ("K_t", "K_b", "J_m")
        }
        n = _check_value("n", table.get("n", PRESETS[preset].primary["n"]), text)
        table = {**table, **model_motor_constants(given, n, side)}
    params = from_mapping(table, preset=preset, source=text)
    check_consistent(params, text)
    if rotor_spin(document, text) == "absolute":
        params = absolute_rotor_spin(params, text)
    return params, document


def motor_side(document: Mapping, where: str) -> str:
    """The side of the gearbox a robot file gives its motor constants on (``[motor]
    constants``, one of :data:`MOTOR_SIDES`; default :data:`DEFAULT_MOTOR_SIDE`)."""
    motor = document.get("motor", {})
    if not isinstance(motor, dict):
        raise ParameterError(f"{where}: 'motor' must be a table ([motor])")
    unknown = sorted(set(motor) - {"constants", "rotor_spin"})
    if unknown:
        raise ParameterError(
            f"{where}: [motor] has no field {unknown[0]!r} (known: constants, rotor_spin)"
        )
    side = motor.get("constants", DEFAULT_MOTOR_SIDE)
    if side not in MOTOR_SIDES:
        raise ParameterError(
            f"{where}: [motor] constants must be one of {', '.join(map(repr, MOTOR_SIDES))} "
            f"(the side of the gearbox K_t, K_b and J_m are given on), got {side!r}"
        )
    return side


def rotor_spin(document: Mapping, where: str) -> str:
    """How a robot file's rotors spin (``[motor] rotor_spin``, one of :data:`ROTOR_SPINS`;
    default :data:`DEFAULT_ROTOR_SPIN`)."""
    motor_side(document, where)  # the table and its fields checked
    spin = document.get("motor", {}).get("rotor_spin", DEFAULT_ROTOR_SPIN)
    if spin not in ROTOR_SPINS:
        raise ParameterError(
            f"{where}: [motor] rotor_spin must be one of {', '.join(map(repr, ROTOR_SPINS))} "
            f"(the rotors' spin relative to the body, or in space), got {spin!r}"
        )
    return spin


def recorded(values: Mapping[str, object], label: str) -> Parameters:
    """The parameter set a manifest records: its values and the label outputs cite.

    ``label`` is a preset's name or a file's name (:attr:`Parameters.label`); the
    result has that label and the values' :func:`digest`.
    """
    source = f"preset {label!r}" if label in PRESETS else label
    # A manifest written before the body's roll and the wheels' diametral inertia
    # existed holds the robot those of the paper's body describe.
    values = dict(values)
    for name, rule in _PAPER_BODY.items():
        values.setdefault(name, rule(values))
    return Parameters(**{name: _check_value(name, values[name], label) for name in NAMES},
                      source=source)  # fmt: skip


def digest(values: Mapping[str, float]) -> str:
    """``sha256:…`` of a parameter set's values by name, whatever their order.

    Two robots with the same values have the same digest, whichever file or preset
    they came from; outputs cite it beside the source.
    """
    canonical = json.dumps({k: float(v) for k, v in sorted(values.items())}, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(canonical.encode()).hexdigest()
