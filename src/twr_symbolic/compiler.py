"""The C compiler, with the strict flags every build of the generated C uses.

The generated C and the plain-C runtime compile with ``-std=c99 -pedantic -Wall
-Wextra -Werror`` (:data:`STRICT_FLAGS`), in double or single precision
(``-Dcasadi_real=float``). Regeneration compiles the generated C once to check it,
into the compile cache (:mod:`twr_symbolic.cache`) where the runtime later finds the
object it links into the library it loads; both through :func:`compile_c`.
"""

from __future__ import annotations

import functools
import os
import shlex
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "C_NAME",
    "SINGLE_PRECISION_FLAGS",
    "STRICT_FLAGS",
    "CompileError",
    "compile_c",
    "compile_flags",
    "compiler",
    "link_shared",
    "object_flags",
]

#: Base name of the generated C file and header (``generated/c/twr_generated.{c,h}``).
C_NAME = "twr_generated"

#: Flags every build of the generated C uses.
STRICT_FLAGS: tuple[str, ...] = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror")
#: What a single-precision build adds: no float may promote to double, nor a double
#: narrow to float unseen (the generated C and the runtime build with them).
SINGLE_PRECISION_FLAGS: tuple[str, ...] = ("-Wdouble-promotion", "-Wfloat-conversion")


class CompileError(RuntimeError):
    """The C compiler is missing or rejected the code (the message holds its output)."""


def compiler() -> list[str]:
    """The C compiler command: ``$CC`` split as a shell would (``ccache gcc``), else ``cc``.

    Raises
    ------
    CompileError
        If ``$CC`` cannot be parsed or its program is not found.
    """
    return list(_compiler(os.environ.get("CC", ""), os.environ.get("PATH", "")))


@functools.lru_cache(maxsize=8)
def _compiler(cc: str, path: str) -> tuple[str, ...]:
    # Cached on what decides it: every closed-loop run asks (a PATH search otherwise).
    text = cc.strip() or "cc"
    try:
        command = shlex.split(text)
    except ValueError as exc:
        raise CompileError(f"cannot parse CC={text!r}: {exc}") from None
    if shutil.which(command[0], path=path or None) is None:
        raise CompileError(f"no C compiler found (tried {command[0]!r}; set CC)")
    return tuple(command)


def compile_flags(shared: bool = True, single_precision: bool = False) -> list[str]:
    """The flags :func:`compile_c` passes before the sources."""
    flags = [*STRICT_FLAGS, "-O2"]
    if shared:
        # Without it every call to an exported function of the same library, CasADi's
        # casadi_sq included, goes through the PLT (measured: the C loop 15 % slower).
        flags += ["-fPIC", "-shared", "-fno-semantic-interposition"]
    if single_precision:
        flags.append("-Dcasadi_real=float")
    return flags


def object_flags() -> list[str]:
    """The flags an object of a shared library is compiled with (``-c``): those of
    :func:`compile_flags` but the link's ``-shared``."""
    return [flag for flag in compile_flags() if flag != "-shared"] + ["-c"]


def compile_c(
    sources: Sequence[Path],
    output: Path,
    *,
    shared: bool = True,
    single_precision: bool = False,
    extra_flags: Sequence[str] = (),
    object_only: bool = False,
) -> Path:
    """Compile with :data:`STRICT_FLAGS`; the output appears only if the build succeeds.

    Parameters
    ----------
    sources
        C files (with the generated header next to the generated source).
    output
        The shared library (``shared=True``), executable, or object (``object_only``)
        to write.
    single_precision
        Build with ``casadi_real`` = ``float``.
    extra_flags
        Appended to the command line (e.g. ``-lm`` for an executable).
    object_only
        Compile one source into an object of a shared library (:func:`object_flags`).

    Raises
    ------
    CompileError
        No compiler, or a diagnostic (the message holds the compiler's output).
    """
    flags = object_flags() if object_only else compile_flags(shared, single_precision)
    return _run([*compiler(), *flags, *map(str, sources)], Path(output), extra_flags)


def link_shared(objects: Sequence[Path], output: Path) -> Path:
    """The shared library ``output`` linked from ``objects`` (and the C math library).

    Raises
    ------
    CompileError
        No compiler, or the link failed.
    """
    return _run([*compiler(), "-shared", *map(str, objects)], Path(output), ["-lm"])


def _run(command: list[str], output: Path, extra_flags: Sequence[str]) -> Path:
    """``command -o output extra_flags``; the output appears only if it succeeds."""
    output.parent.mkdir(parents=True, exist_ok=True)
    partial = output.with_name(f".{output.name}.{os.getpid()}.tmp")
    command = [*command, "-o", str(partial), *extra_flags]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        partial.unlink(missing_ok=True)
        raise CompileError(f"{' '.join(command)} failed:\n{result.stderr.strip()}")
    os.replace(partial, output)
    return output
