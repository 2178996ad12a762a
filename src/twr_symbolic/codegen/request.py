"""What a regeneration is for, and whether a generated folder already holds it.

A request is a robot (a parameter set and the label outputs cite), the design
options, and the tools: together they are the ``input_hash`` a manifest records.
Everything here is numbers and file hashes (no SymPy), so a command can tell in a few
milliseconds whether ``generated/`` is current for the robot asked for, and only then
pay for a regeneration (:mod:`twr_symbolic.codegen.regenerate`).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import importlib.metadata
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from .. import __version__, layout, parameters
from ..design.lqr import check_weights
from ..design.options import (
    DEFAULT_PITCH_GAINS,
    DEFAULT_YAW_GAINS,
    NORMALIZATIONS,
    check_gains,
)
from ..errors import DesignError, InputError
from ..hardware import Hardware
from ..hardware import load as load_robot

__all__ = [
    "ENTRY",
    "DesignOptions",
    "Request",
    "file_options",
    "is_current",
    "of_manifest",
    "recorded",
    "request",
    "shaping_sources",
    "stale_because",
    "toolkit_digest",
]


@dataclass(frozen=True)
class DesignOptions:
    """The design choices regeneration bakes in (the gains are only recorded defaults)."""

    pitch_gains: Sequence[float] = DEFAULT_PITCH_GAINS
    yaw_gains: Sequence[float] = DEFAULT_YAW_GAINS
    lqr_q: Sequence[float] | None = None
    lqr_r: float | None = None
    flat_normalization: str = "pitch"

    def __post_init__(self) -> None:
        # Checked here, before anything is regenerated for them (the design checks again).
        check_gains(self.pitch_gains, len(layout.PITCH_STATE), "pitch backstepping")
        check_gains(self.yaw_gains, len(layout.YAW_STATE), "yaw backstepping")
        if self.lqr_q is not None or self.lqr_r is not None:
            q = None if self.lqr_q is None else [list(self.lqr_q)]
            check_weights(len(layout.PITCH_STATE), 1, q, self.lqr_r, "pitch LQR")
        if self.flat_normalization not in NORMALIZATIONS:
            raise DesignError(
                f"unknown flat-output normalization {self.flat_normalization!r} "
                f"(known: {', '.join(NORMALIZATIONS)})"
            )

    def recorded(self) -> dict:
        """The options as the manifest records them (``design``), JSON values."""
        return {
            "pitch_gains": [float(c) for c in self.pitch_gains],
            "yaw_gains": [float(c) for c in self.yaw_gains],
            "lqr_q": None if self.lqr_q is None else [float(q) for q in self.lqr_q],
            "lqr_r": None if self.lqr_r is None else float(self.lqr_r),
            "flat_normalization": self.flat_normalization,
        }

    @classmethod
    def from_recorded(cls, recorded: Mapping) -> DesignOptions:
        """The options a manifest's ``design`` records (any missing one at its default)."""
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in recorded.items() if k in known and v is not None})

    def design(self, params: parameters.Parameters, sample_period: float | None = None):
        """The controllers of ``params`` with these options (a ``ControllerDesign``), the
        sampled LQR at ``sample_period`` (default ``layout.DEFAULT_SAMPLE_PERIOD``)."""
        from ..design.controllers import design_controllers

        return design_controllers(
            params,
            sample_period=layout.DEFAULT_SAMPLE_PERIOD if sample_period is None else sample_period,
            pitch_gains=self.pitch_gains,
            yaw_gains=self.yaw_gains,
            Q=None if self.lqr_q is None else [list(self.lqr_q)],
            R=self.lqr_r,
            normalization=self.flat_normalization,
        )


#: The module regeneration runs: what it imports, directly or not, shapes the artefacts.
ENTRY = "twr_symbolic.codegen.regenerate"
_PACKAGE = Path(__file__).resolve().parents[1]


def _module_file(root: Path, module: str) -> Path | None:
    """The source of ``module`` (``twr_symbolic.…``) under the package folder ``root``."""
    parts = module.split(".")[1:]
    package = root.joinpath(*parts, "__init__.py")
    if package.is_file():
        return package
    source = root.joinpath(*parts).with_suffix(".py") if parts else None
    return source if source is not None and source.is_file() else None


def _imports(root: Path, module: str, path: Path) -> set[str]:
    """The package's modules that ``module`` imports anywhere in its source (at the top or
    inside a function), with the packages they sit in."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")
            base = base[: len(base) - node.level + 1] if node.level else []
            origin = ".".join([*base, *(node.module.split(".") if node.module else [])])
            found.add(origin)
            found |= {f"{origin}.{alias.name}" for alias in node.names}  # submodules
    modules = set()
    for name in found:
        if name.split(".")[0] != "twr_symbolic":
            continue
        parts = name.split(".")
        modules |= {".".join(parts[:i]) for i in range(1, len(parts) + 1)}  # and its packages
    return {name for name in modules if _module_file(root, name) is not None}


def shaping_sources(root: str | os.PathLike | None = None) -> dict[str, Path]:
    """The package's modules whose source shapes the artefacts, with their files: :data:`ENTRY`
    and every module it imports, directly or through others, read from the sources.

    ``root`` is the package folder (default: this one's).
    """
    root = _PACKAGE if root is None else Path(root)
    seen, todo = {}, [ENTRY]
    while todo:
        module = todo.pop()
        if module not in seen:
            seen[module] = _module_file(root, module)
            todo += sorted(_imports(root, module, seen[module]) - set(seen))
    return dict(sorted(seen.items()))


def toolkit_digest(root: str | os.PathLike | None = None) -> str:
    """``sha256:…`` of the sources of :func:`shaping_sources`.

    A change to any module regeneration imports (the derivation, the design, the code
    generation and every module they use) makes every generated folder stale, whatever
    the version number says. ``root``: the package folder (default: this one's, whose
    digest a process computes once).
    """
    return _own_digest() if root is None else _digest(Path(root))


@functools.cache
def _own_digest() -> str:
    return _digest(_PACKAGE)


def _digest(root: Path) -> str:
    digest = hashlib.sha256()
    for path in shaping_sources(root).values():
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return "sha256:" + digest.hexdigest()


@dataclass(frozen=True)
class Request:
    """What a regeneration is asked for: a robot (its parameters, label and hardware) and
    the design options."""

    params: parameters.Parameters
    label: str
    options: DesignOptions
    hardware: Hardware = dataclasses.field(default_factory=Hardware)

    def inputs(self) -> dict:
        """Everything the artefacts are a function of (hashed into ``input_hash``)."""
        return {
            "parameters": self.params.as_dict(),
            "parameter_source": self.label,  # outputs cite it: a new name is a new request
            "design": self.options.recorded(),
            "hardware": self.hardware.recorded(),
            "tools": {
                "twr-symbolic": __version__,
                "sympy": importlib.metadata.version("sympy"),
                "casadi": importlib.metadata.version("casadi"),
                "toolkit": toolkit_digest(),
            },
        }

    def input_hash(self) -> str:
        text = json.dumps(self.inputs(), sort_keys=True)
        return "sha256:" + hashlib.sha256(text.encode()).hexdigest()

    def design(self):
        """The controllers of this robot with these options (a ``ControllerDesign``), at
        its sample period."""
        return self.options.design(self.params, self.hardware.sample_period)

    def describe(self) -> str:
        """``<label> (<parameter hash, 12 digits>)``: how outputs name this robot."""
        return f"{self.label} ({self.params.digest()[7:19]})"


def recorded(out: str | os.PathLike) -> dict | None:
    """The manifest of ``out`` if regeneration wrote it and it reads, else ``None``."""
    out = Path(out)
    if not layout.is_generated(out):
        return None
    try:
        return json.loads((out / "manifest.json").read_bytes())
    except (OSError, ValueError):
        return None


def request(
    params_source: str | os.PathLike | parameters.Parameters | None = None,
    options: DesignOptions | Mapping | None = None,
    out: str | os.PathLike | None = None,
    hardware: Hardware | None = None,
) -> Request:
    """The robot and options a regeneration into ``out`` is for.

    Without ``params_source``, the robot ``out`` already holds (as its manifest records
    it), else the default preset: a generated folder keeps its robot unless another is
    named. A robot file's hardware tables come with it (a preset's or a
    :class:`~twr_symbolic.parameters.Parameters`' is the default hardware);
    ``hardware`` replaces it. ``options`` is a :class:`DesignOptions`, or a
    mapping of the options to change over those of the robot file's ``[design]``
    (:func:`file_options`), else over those ``out`` records, else the defaults.
    """
    out = Path(out or layout.default_folder())
    found = recorded(out)
    try:
        kept = None if found is None else of_manifest(found)
    except (KeyError, TypeError, ValueError):  # InputError is a ValueError
        kept = None
    if params_source is None and kept is None and layout.is_generated(out):
        raise InputError(
            f"{out / 'manifest.json'}: unreadable or incomplete, so the robot this folder "
            "holds is unknown; name it (--params, or PARAMS= for make) to regenerate"
        )
    designed = None
    if params_source is None and kept is not None:
        params, label, held = kept.params, kept.label, kept.hardware
    elif isinstance(params_source, parameters.Parameters):
        params, label, held = params_source, params_source.label, Hardware()
    else:
        source = parameters.DEFAULT_PRESET if params_source is None else params_source
        params, held = load_robot(source)
        label = params.label
        designed = file_options(source)
    if hardware is None:
        hardware = held
    if not isinstance(options, DesignOptions):
        # What is asked for, over the robot file's [design], over the folder's options.
        base = designed or (DesignOptions() if kept is None else kept.options)
        options = dataclasses.replace(base, **dict(options or {}))
    return Request(params, label, options, hardware)


def file_options(source) -> DesignOptions | None:
    """The design options of a robot file's ``[design]`` table (``None`` without one, or
    for a preset): the pitch and yaw gains, the pitch LQR's q's and r, the flat output's
    normalization; the others at their defaults.

    Raises
    ------
    twr_symbolic.errors.DesignError
        An unknown key, or a value the design refuses (the message names the file).
    """
    if isinstance(source, str) and source in parameters.PRESETS:
        return None
    _, document = parameters.read(source)
    table = document.get(parameters.DESIGN_TABLE)
    if table is None:
        return None
    known = [f.name for f in dataclasses.fields(DesignOptions)]
    if not isinstance(table, dict):
        raise DesignError(f"{source}: '{parameters.DESIGN_TABLE}' must be a table")
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise DesignError(
            f"{source}: [{parameters.DESIGN_TABLE}] unknown key {unknown[0]!r} "
            f"(expected any of {', '.join(known)})"
        )
    try:
        return DesignOptions(**table)
    except (DesignError, TypeError, ValueError) as exc:
        raise DesignError(f"{source}: [{parameters.DESIGN_TABLE}] {exc}") from None


def of_manifest(manifest: Mapping) -> Request:
    """The robot and design options a manifest records (``generated.manifest()``).

    ``of_manifest(m).design()`` designs the controllers those artefacts hold again, with
    the SymPy objects of every step (what the derivation notebooks show).
    """
    options = manifest.get("design")
    label = manifest["parameter_source"]
    return Request(
        parameters.recorded(manifest["parameters"], label),
        label,
        DesignOptions.from_recorded(options) if isinstance(options, Mapping) else DesignOptions(),
        Hardware.from_recorded(manifest.get("hardware")),
    )


def stale_because(wanted: Request, out: str | os.PathLike) -> str | None:
    """Why ``out`` does not hold the artefacts of ``wanted``, in words; ``None`` if it does."""
    found = recorded(out)
    if found is None:
        return f"{out} holds no generated artefacts"
    if found.get("manifest_hash") != layout.manifest_digest(found):
        return f"{out}/manifest.json was changed after regeneration"
    if found.get("input_hash") == wanted.input_hash():
        return None
    held = found.get("parameter_source", "an unknown robot")
    inputs = wanted.inputs()
    if found.get("parameter_hash") != wanted.params.digest():
        return f"{out} holds {held}, not {wanted.describe()}"
    if held != wanted.label:
        return f"{out} holds these values under the name {held}, not {wanted.label}"
    if found.get("design") != inputs["design"]:
        return f"{out} holds {held} with other design options"
    if found.get("hardware", Hardware().recorded()) != inputs["hardware"]:
        asked = wanted.hardware.describe()
        return f"{out} holds {held} for other hardware (asked for {asked})"
    return f"{out} holds {held} made by another version of the toolkit or its tools"


def is_current(wanted: Request, out: str | os.PathLike) -> bool:
    """Whether ``out`` holds, unmodified, the artefacts of ``wanted`` by this toolkit."""
    return stale_because(wanted, out) is None
