"""The generated functions, as ``casadi.Function`` objects (SPEC §8).

>>> from twr_symbolic.generated import load
>>> u = load("twr_backstepping_pitch")              # serialized CasADi
>>> u_c = load("twr_backstepping_pitch", backend="c")  # the generated C

The artefacts are those of ``make regenerate-model``: in a checkout the top-level
``generated/`` folder, in an installed wheel the package data
``twr_symbolic._generated`` (the same files), or any folder written by
``twr-symbolic regenerate --out DIR`` passed as ``directory``. The C backend compiles
the generated C once per content hash into a user cache directory
(``$TWR_SYMBOLIC_CACHE``, else ``$XDG_CACHE_HOME/twr-symbolic``, else
``~/.cache/twr-symbolic``) and loads it with ``casadi.external``.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.resources
import json
import os
from pathlib import Path

import casadi as ca

from . import codegen

__all__ = [
    "BACKENDS",
    "GeneratedError",
    "artefacts",
    "cache_directory",
    "load",
    "lumped_names",
    "lumped_source",
    "manifest",
    "names",
    "shared_library",
]

BACKENDS = ("casadi", "c")


def lumped_names(name: str) -> tuple[str, str]:
    """(the function computing k, the function taking k) of a plant or a law.

    ``twr_plant_<form>`` → (``twr_lumped_parameters_<form>``, ``twr_plant_<form>_lumped``);
    a law ``twr_<law>`` → (``twr_lumped_gains_<law>``, ``twr_<law>_lumped``).
    """
    if name.startswith("twr_plant_"):
        return "twr_lumped_parameters_" + name.removeprefix("twr_plant_"), name + "_lumped"
    return "twr_lumped_gains_" + name.removeprefix("twr_"), name + "_lumped"


def lumped_source(name: str) -> str | None:
    """The function computing the input k of ``name`` (``None`` unless a ``_lumped`` one)."""
    return lumped_names(name.removesuffix("_lumped"))[0] if name.endswith("_lumped") else None


class GeneratedError(LookupError):
    """No generated artefacts, or no function of that name."""


def artefacts(directory: str | os.PathLike | None = None) -> Path:
    """The folder holding ``manifest.json``, ``casadi/`` and ``c/``.

    Raises
    ------
    GeneratedError
        If there is no manifest there (run ``make regenerate-model``).
    """
    if directory is not None:
        candidates = [Path(directory)]
    else:
        candidates = [Path(__file__).resolve().parents[2] / "generated"]  # a checkout
        try:
            candidates.insert(0, Path(str(importlib.resources.files("twr_symbolic._generated"))))
        except ModuleNotFoundError:
            pass
    for candidate in candidates:
        if (candidate / "manifest.json").is_file():
            return candidate
    raise GeneratedError(
        f"no generated artefacts in {', '.join(map(str, candidates))}: "
        "run `make regenerate-model` (or `twr-symbolic regenerate`)"
    )


def manifest(directory: str | os.PathLike | None = None) -> dict:
    """The manifest: parameters, default inputs (gains), versions, functions, files."""
    return json.loads((artefacts(directory) / "manifest.json").read_text())


def names(directory: str | os.PathLike | None = None) -> list[str]:
    """The names of the generated functions."""
    return list(manifest(directory)["functions"])


def load(
    name: str, backend: str = "casadi", directory: str | os.PathLike | None = None
) -> ca.Function:
    """One generated function.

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
        Unknown function or no artefacts; ValueError for an unknown backend.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r} (expected one of {', '.join(BACKENDS)})")
    root = artefacts(directory)
    known = names(root)
    if name not in known:
        raise GeneratedError(f"no generated function {name!r} (have: {', '.join(known)})")
    if backend == "casadi":
        return ca.Function.load(str(root / "casadi" / f"{name}.casadi"))
    return _external(name, str(shared_library(root)))


@functools.cache
def _external(name: str, library: str) -> ca.Function:
    return ca.external(name, library)


def cache_directory() -> Path:
    """Where compiled generated C is kept (never inside the package)."""
    if "TWR_SYMBOLIC_CACHE" in os.environ:
        return Path(os.environ["TWR_SYMBOLIC_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "twr-symbolic"


def shared_library(
    directory: str | os.PathLike | None = None, extra_sources: tuple[Path, ...] = ()
) -> Path:
    """The generated C (plus ``extra_sources``) as a shared library, built once per content hash.

    ``extra_sources`` are compiled with the generated folder and their own folder on
    the include path (the plain-C runtime uses this).
    """
    c_dir = artefacts(directory) / "c"
    sources = [c_dir / f"{codegen.C_NAME}.c", *map(Path, extra_sources)]
    build = [os.environ.get("CC", "cc"), *codegen.compile_flags()]
    # Hashing the sources costs more than a short closed-loop run: remember the
    # answer while the sources are unchanged (size and modification time; the
    # headers are written with them).
    stats = [os.stat(path) for path in sources]
    key = (cache_directory(), *build, *sources, *((st.st_size, st.st_mtime_ns) for st in stats))
    if key in _LIBRARIES:
        return _LIBRARIES[key]
    files = sorted({*sources, *c_dir.glob("*.h"), *(s.with_suffix(".h") for s in sources)})
    files = [path for path in files if path.is_file()]
    digest = hashlib.sha256(" ".join(build).encode())
    for path in files:
        digest.update(path.name.encode() + path.read_bytes())
    name = "twr_loop" if extra_sources else codegen.C_NAME
    library = cache_directory() / digest.hexdigest()[:20] / f"lib{name}.so"
    if not library.is_file():
        includes = sorted({f"-I{c_dir}", *(f"-I{Path(s).parent}" for s in extra_sources)})
        codegen.compile_c(sources, library, extra_flags=[*includes, "-lm"])
    _LIBRARIES[key] = library
    return library


_LIBRARIES: dict[tuple, Path] = {}
