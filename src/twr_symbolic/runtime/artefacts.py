"""The generated functions, as ``casadi.Function`` objects.

>>> from twr_symbolic.generated import load
>>> u = load("twr_backstepping_pitch")              # serialized CasADi
>>> u_c = load("twr_backstepping_pitch", backend="c")  # the generated C

The artefacts are those of ``make regenerate-model``: in a checkout the top-level
``generated/`` folder, in an installed wheel the package data
``twr_symbolic._generated`` (the same files), or any folder written by
``twr-symbolic regenerate --out DIR`` passed as ``directory``.

Nothing is used unchecked. The manifest carries the hash of its own content and of
every file; a file is checked against it (once per process while it is unchanged)
before it is deserialized or compiled, and a loaded function must have the name and
signature the manifest records. A file edited by hand is refused with an error
naming it; regenerate, or set ``TWR_SYMBOLIC_ALLOW_MODIFIED=1`` to use edited
artefacts anyway: each use then warns, and :func:`provenance` (which every output
of the studies records) lists the modified files.

The C backend compiles the generated C once per content hash into the private cache
of :mod:`twr_symbolic.cache` and loads it with ``casadi.external``.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import importlib.resources
import json
import os
import re
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from .. import cache, layout
from ..cache import CacheError, cache_directory
from ..compiler import C_NAME
from ..errors import InputError
from ..hardware import Hardware
from ..layout import (
    DO_NOT_EDIT,
    GENERATED,
    MARKER,
    MARKER_TEXT,
    default_folder,
    foreign_files,
    is_generated,
    lumped_names,
    lumped_source,
    manifest_digest,
)
from ..parameters import Parameters
from ..parameters import recorded as recorded_parameters

__all__ = [
    "ALLOW_MODIFIED",
    "BACKENDS",
    "DO_NOT_EDIT",
    "GENERATED",
    "MARKER",
    "MARKER_TEXT",
    "CacheError",
    "GeneratedError",
    "ModifiedArtefactWarning",
    "artefacts",
    "cache_directory",
    "default_folder",
    "foreign_files",
    "hardware",
    "is_generated",
    "library_sources",
    "load",
    "lumped_names",
    "lumped_source",
    "manifest",
    "manifest_digest",
    "names",
    "parameter_order",
    "parameter_vector",
    "provenance",
    "recorded",
    "robot",
    "runtime_sources",
    "shared_library",
]

BACKENDS = ("casadi", "c")

#: The environment variable that lets edited artefacts be used (recorded, with a warning).
ALLOW_MODIFIED = "TWR_SYMBOLIC_ALLOW_MODIFIED"


class GeneratedError(InputError, LookupError):
    """No generated artefacts, no function of that name, or an artefact that fails its check."""


class ModifiedArtefactWarning(UserWarning):
    """An artefact differs from its manifest and is used because ``ALLOW_MODIFIED`` is set."""


# --- where the artefacts are ---------------------------------------------------------------


@functools.cache
def _installed() -> tuple[Path, ...]:
    """A checkout's ``generated/`` and the wheel's artefacts: fixed for the process."""
    found = [Path(__file__).resolve().parents[3] / "generated"]
    try:
        found.append(Path(str(importlib.resources.files("twr_symbolic._generated"))))
    except ModuleNotFoundError:
        pass
    return tuple(found)


def _candidates() -> list[Path]:
    """The folders looked in when none is given, in order (see :func:`artefacts`).

    Called on every run: only ./generated, which follows the working folder, is
    looked up each time.
    """
    if os.environ.get(GENERATED):
        return [Path(os.environ[GENERATED])]
    return [Path("generated"), *_installed()]


def _distinct(paths: list[Path]) -> list[Path]:
    unique: list[Path] = []
    for path in paths:
        if path.resolve() not in {u.resolve() for u in unique}:
            unique.append(path)
    return unique


def artefacts(directory: str | os.PathLike | None = None) -> Path:
    """The folder holding ``manifest.json``, ``casadi/`` and ``c/``.

    ``directory`` if given; else ``$TWR_SYMBOLIC_GENERATED`` if set; else the first
    of ./generated (what ``twr-symbolic regenerate`` writes by default), a checkout's
    ``generated/`` and the artefacts an installed wheel carries that regeneration
    wrote (marker and manifest).

    Raises
    ------
    GeneratedError
        If there are no artefacts there (run ``make regenerate-model``).
    """
    candidates = [Path(directory)] if directory is not None else _candidates()
    for candidate in candidates:
        if (candidate / "manifest.json").is_file() and (
            directory is not None or is_generated(candidate)
        ):
            return candidate if directory is not None else candidate.resolve()
    candidates = _distinct(candidates)
    interrupted = [c for c in candidates if c.with_name(f".{c.name}.previous").is_dir()]
    hint = (
        f"; an interrupted regeneration left {interrupted[0].name} aside: run "
        "`twr-symbolic regenerate` again to restore or finish it"
        if interrupted
        else ""
    )
    raise GeneratedError(
        f"no generated artefacts (no manifest.json) in {', '.join(map(str, candidates))}: "
        f"run `make regenerate-model` (or `twr-symbolic regenerate`){hint}"
    )


# --- checking what is used ------------------------------------------------------------------


# Modified artefacts seen in this process, by folder (only with ALLOW_MODIFIED set).
_MODIFIED: dict[Path, set[str]] = {}


def _allow_modified() -> bool:
    return os.environ.get(ALLOW_MODIFIED, "") not in ("", "0")


def _mismatch(root: Path, relative: str, why: str) -> None:
    """Refuse an artefact, or with ``ALLOW_MODIFIED`` warn and record it."""
    if not _allow_modified():
        raise GeneratedError(
            f"{root / relative}: {why}; it was changed after regeneration. Run "
            "`make regenerate-model` (or `twr-symbolic regenerate`), or set "
            f"{ALLOW_MODIFIED}=1 to use edited artefacts (recorded in every output)"
        )
    if relative not in _MODIFIED.setdefault(root.resolve(), set()):
        warnings.warn(
            f"using the modified artefact {root / relative} ({why})",
            ModifiedArtefactWarning,
            stacklevel=3,
        )
    _MODIFIED[root.resolve()].add(relative)


@functools.lru_cache(maxsize=512)
def _digest_of(path: str, _stamp: tuple) -> str:
    with open(path, "rb") as file:
        return hashlib.sha256(file.read()).hexdigest()


def _file_digest(path: Path) -> str:
    """sha256 of a file, computed again only when its size, time or inode change."""
    return _digest_of(str(path), _stamp(path))


@functools.lru_cache(maxsize=64)
def _manifest_at(path: str, _stamp: tuple) -> dict:
    root = Path(path).parent
    try:
        data = json.loads(Path(path).read_bytes())
    except (ValueError, UnicodeDecodeError) as exc:
        raise GeneratedError(f"{path}: not a valid manifest ({exc})") from None
    required = ("parameters", "parameter_order", "functions", "files", "default_inputs")
    missing = [key for key in required if not isinstance(data, dict) or key not in data]
    if missing:
        raise GeneratedError(f"{path}: not a valid manifest (no {missing[0]!r})")
    if data.get("manifest_hash") != manifest_digest(data):
        _mismatch(root, "manifest.json", "its content does not match the hash it records")
    order = data["parameter_order"]
    recorded = data.get("layout", {}).get("parameters", order)
    if list(data["parameters"]) != order or recorded != order:
        raise GeneratedError(
            f"{path}: parameter_order {order} disagrees with the parameters or the layout "
            "recorded beside it; regenerate"
        )
    return data


def manifest(directory: str | os.PathLike | None = None) -> dict:
    """The manifest: parameters, default inputs (gains), versions, functions, files.

    Raises
    ------
    GeneratedError
        No artefacts, or a manifest that is not valid or was edited.
    """
    return copy.deepcopy(recorded(directory))


def recorded(directory: str | os.PathLike | None = None) -> dict:
    """The checked manifest, shared (not copied): read it, never change it.

    What the runtime and the studies read of a design (gains, parameters, the linear
    model) without the deep copy :func:`manifest` makes for a caller that may edit it.
    """
    path = artefacts(directory) / "manifest.json"
    return _manifest_at(str(path), _stamp(path))


def _check_file(root: Path, relative: str, info: dict) -> Path:
    """The path of ``relative`` once it matches the hash the manifest records."""
    path = root / relative
    expected = info["files"].get(relative)
    if expected is None:
        raise GeneratedError(f"{path}: not listed in the manifest")
    if path.is_symlink() or not path.is_file():
        raise GeneratedError(f"{path}: missing (or not a regular file); regenerate")
    if _file_digest(path) != expected:
        _mismatch(root, relative, "its content does not match the manifest's hash")
    return path


def _check_signature(function: ca.Function, name: str, info: dict, where: Path) -> ca.Function:
    """``function`` if it has the name, inputs and outputs the manifest records."""
    entry = info["functions"][name]

    def slots(n, slot_name, size):
        return [{"name": slot_name(i), "size": int(size(i))} for i in range(n)]

    found = {
        "inputs": slots(function.n_in(), function.name_in, function.nnz_in),
        "outputs": slots(function.n_out(), function.name_out, function.nnz_out),
    }
    expected = {key: entry.get(key) for key in found}
    if function.name() != name or found != expected:
        raise GeneratedError(
            f"{where}: holds {function.name()}({_slots(found['inputs'])}) → "
            f"({_slots(found['outputs'])}), not the {name}({_slots(expected['inputs'])}) "
            "of the manifest; regenerate"
        )
    if function.is_a("SXFunction"):  # its inputs' entries carry their names
        for i in range(function.n_in()):
            slot = function.name_in(i)
            if slot == "p":
                wanted = tuple(info["parameter_order"])
            else:
                wanted = _ENTRIES.get((slot, function.nnz_in(i)))
            entries = tuple(str(e) for e in ca.vertsplit(function.sx_in(i)))
            if wanted is not None and entries != wanted:
                raise GeneratedError(
                    f"{where}: input {slot} of {name} is [{', '.join(entries)}], not the "
                    f"[{', '.join(wanted)}] of the layout this runtime reads; regenerate"
                )
    return function


# The inputs whose order the runtime relies on, by (slot name, size).
_ENTRIES = {
    ("x", len(layout.STATE)): layout.STATE,
    ("x", len(layout.PITCH_STATE)): layout.PITCH_STATE,
    ("x", len(layout.YAW_STATE)): layout.YAW_STATE,
    ("v", len(layout.INPUTS)): layout.INPUTS,
    ("yd", len(layout.PITCH_REFERENCE)): layout.PITCH_REFERENCE,
    ("phid", len(layout.YAW_REFERENCE)): layout.YAW_REFERENCE,
    ("y", len(layout.MEASUREMENTS)): layout.MEASUREMENTS,
    ("mount", len(layout.MOUNT)): layout.MOUNT,
}


def _slots(slots) -> str:
    return ", ".join(f"{s['name']}[{s['size']}]" for s in slots or ())


def provenance(directory: str | os.PathLike | None = None) -> dict:
    """What a result was computed from: folder, parameter source, input hash, modifications.

    ``verified`` is false when an artefact that differs from the manifest was used
    (possible only with ``ALLOW_MODIFIED`` set); ``modified`` lists those files.
    """
    root = artefacts(directory)
    info = recorded(root)
    modified = sorted(_MODIFIED.get(root.resolve(), ()))
    return {
        "directory": str(root.resolve()),
        "parameter_source": info.get("parameter_source"),
        "input_hash": info.get("input_hash"),
        "verified": not modified,
        "modified": modified,
    }


def parameter_order(directory: str | os.PathLike | None = None) -> tuple[str, ...]:
    """The order of the parameter vector p of these artefacts (the manifest's)."""
    return tuple(recorded(directory)["parameter_order"])


def parameter_vector(values, directory: str | os.PathLike | None = None) -> np.ndarray:
    """p for these artefacts from parameters given by name.

    ``values`` is a mapping name → value (or anything with ``as_dict()``, such as
    :class:`twr_symbolic.parameters.Parameters`); every name of the artefacts'
    :func:`parameter_order` must be there.
    """
    values = values.as_dict() if hasattr(values, "as_dict") else dict(values)
    order = parameter_order(directory)
    missing = [name for name in order if name not in values]
    if missing:
        raise GeneratedError(
            f"the parameters lack {', '.join(missing)}, which these artefacts take"
        )
    return np.array([float(values[name]) for name in order])


def robot(directory: str | os.PathLike | None = None) -> Parameters:
    """The robot these artefacts were designed for, as recorded in their manifest.

    Its :attr:`~twr_symbolic.parameters.Parameters.label` is the recorded source (a
    preset's name or a file's name) and its digest the recorded ``parameter_hash``.
    """
    info = recorded(directory)
    return recorded_parameters(info["parameters"], info["parameter_source"])


def hardware(directory: str | os.PathLike | None = None) -> Hardware:
    """The robot's sample period, supply and sensors these artefacts were designed for
    (a manifest from before they were recorded: the defaults)."""
    return Hardware.from_recorded(recorded(directory).get("hardware"))


def names(directory: str | os.PathLike | None = None) -> list[str]:
    """The names of the generated functions."""
    return list(recorded(directory)["functions"])


def load(
    name: str, backend: str = "casadi", directory: str | os.PathLike | None = None
) -> ca.Function:
    """One generated function, checked against the manifest.

    Parameters
    ----------
    name
        E.g. ``"twr_plant_exact"``; :func:`names` lists them, the manifest documents them.
    backend
        ``"casadi"`` (the serialized function) or ``"c"`` (the generated C, compiled).
    directory
        Artefacts written with ``--out``; default: the installed or checked-out ones.

    Raises
    ------
    GeneratedError
        Unknown function, no artefacts, or an artefact that fails its check (edited,
        missing, another function's); unknown backend.
    """
    if backend not in BACKENDS:
        raise GeneratedError(f"unknown backend {backend!r} (expected one of {', '.join(BACKENDS)})")
    root = artefacts(directory)
    info = recorded(root)
    if name not in info["functions"]:
        raise GeneratedError(
            f"no generated function {name!r} (have: {', '.join(info['functions'])})"
        )
    if backend == "casadi":
        path = _check_file(root, f"casadi/{name}.casadi", info)
        try:
            function = ca.Function.load(str(path))
        except RuntimeError as exc:
            raise GeneratedError(f"{path}: cannot be loaded ({exc})") from None
        return _check_signature(function, name, info, path)
    library = shared_library(root)
    try:
        function = _external(name, str(library))
    except RuntimeError as exc:
        raise GeneratedError(f"{library}: has no function {name} ({exc})") from None
    return _check_signature(function, name, info, root / "c" / f"{C_NAME}.c")


@functools.cache
def _external(name: str, library: str) -> ca.Function:
    return ca.external(name, library)


# --- the compiled C ------------------------------------------------------------------------


def runtime_sources() -> Path:
    """The folder of the hand-written C runtime (the sample, the loop, the controller
    library, the simulated board, the log writer; the demo and the firmware example)."""
    return Path(str(importlib.resources.files("twr_symbolic.runtime") / "c"))


_MAIN = re.compile(r"^int main\b", re.M)


@functools.cache
def library_sources() -> tuple[Path, ...]:
    """The C runtime's library: every source of :func:`runtime_sources` but the programs
    (those that define ``main``: the demo and the firmware example); read once a process."""
    sources = sorted(runtime_sources().glob("*.c"))
    return tuple(path for path in sources if not _MAIN.search(path.read_text()))


def shared_library(directory: str | os.PathLike | None = None) -> Path:
    """The generated C with the C runtime's library (:func:`library_sources`) as one shared
    library, built once per content hash: the C backend loads the generated functions
    from it, and the C loop runs in it.

    The generated sources are checked against the manifest first, then compiled into the
    private cache (:mod:`twr_symbolic.cache`): the generated C with its own folder on
    the include path (the object regeneration's compile check left there), the
    runtime's with both, and linked.

    Raises
    ------
    GeneratedError
        A generated source that fails its check.
    CacheError
        A compile cache that cannot be trusted.
    twr_symbolic.compiler.CompileError
        No compiler, or the build failed.
    """
    root = artefacts(directory)
    c_dir = root / "c"
    sources = [c_dir / f"{C_NAME}.c", *library_sources()]
    # Hashing the sources costs more than a short closed-loop run: remember the
    # answer while the sources are unchanged (size and modification time; the
    # headers are written with them).
    files = _c_files(c_dir, tuple(sources), _stamp(c_dir))
    stats = [os.stat(path) for path in files]
    key = (
        cache.cache_directory(), *cache.build_command(), *files,
        *((st.st_size, st.st_mtime_ns) for st in stats),
    )  # fmt: skip
    if key in _LIBRARIES:
        library, stamp = _LIBRARIES[key]
        if _stamp(library) == stamp:  # still the object that was checked
            return library
    info = recorded(root)
    for relative in sorted(name for name in info["files"] if name.startswith("c/")):
        _check_file(root, relative, info)
    objects = [cache.compiled_object(sources[0], [c_dir])]
    objects += [cache.compiled_object(path, [c_dir, runtime_sources()]) for path in sources[1:]]
    library = cache.linked(objects, C_NAME)
    _LIBRARIES[key] = library, _stamp(library)
    return library


@functools.lru_cache(maxsize=32)
def _c_files(c_dir: Path, sources: tuple[Path, ...], folder_stamp) -> list[Path]:
    """The sources and headers a library is built from; listed again when the folder
    changes (its stamp is part of the key)."""
    headers = {h for folder in {c_dir, *(s.parent for s in sources)} for h in folder.glob("*.h")}
    files = sorted({*sources, *headers})
    return [path for path in files if path.is_file()]


def _stamp(path: Path) -> tuple | None:
    try:
        st = os.lstat(path)
    except OSError:
        return None
    return st.st_mode, st.st_size, st.st_mtime_ns, st.st_ino, st.st_dev


_LIBRARIES: dict[tuple, tuple[Path, tuple | None]] = {}
