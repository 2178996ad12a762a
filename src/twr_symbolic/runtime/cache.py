"""The private cache of compiled C: built once per content hash, checked before use.

:func:`compiled` builds C sources into a shared library under :func:`cache_directory`
(``$TWR_SYMBOLIC_CACHE``, else ``$XDG_CACHE_HOME/twr-symbolic``, else
``~/.cache/twr-symbolic``; created 0700), in a folder named after the hash of the
compiler, its flags and every file it reads. A cache folder that is a symbolic link,
not yours, or writable by others is refused; each compiled object's hash is recorded
when it is built and checked before it is returned, and an object that does not match
(truncated, corrupt, replaced) is rebuilt, never loaded.
"""

from __future__ import annotations

import hashlib
import os
import stat
from collections.abc import Sequence
from pathlib import Path

from ..compiler import compile_c, compile_flags, compiler
from ..errors import InputError

__all__ = ["CacheError", "build_command", "cache_directory", "compiled"]


class CacheError(InputError):
    """The compile cache folder cannot be trusted or created (the message says why)."""


def build_command() -> list[str]:
    """The compiler and the flags every cached library is built with (part of its key)."""
    return [*compiler(), *compile_flags()]


def cache_directory() -> Path:
    """Where compiled generated C is kept (never inside the package); not created here."""
    if os.environ.get("TWR_SYMBOLIC_CACHE"):
        return Path(os.environ["TWR_SYMBOLIC_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "twr-symbolic"


def _private_folder(path: Path) -> Path:
    """``path`` as a folder only this user can write, created 0700 if missing."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.mkdir(mode=0o700)
    except FileExistsError:
        pass  # checked below, whatever it is
    except OSError as exc:
        raise CacheError(f"cannot create the compile cache {path}: {exc.strerror}") from None
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise CacheError(
            f"the compile cache {path} is a symbolic link or not a folder: point "
            "TWR_SYMBOLIC_CACHE at a folder of your own"
        )
    if st.st_uid != os.getuid():
        raise CacheError(
            f"the compile cache {path} belongs to user id {st.st_uid}, not to you: point "
            "TWR_SYMBOLIC_CACHE at a folder of your own"
        )
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise CacheError(
            f"the compile cache {path} is writable by others (mode {stat.S_IMODE(st.st_mode):o}): "
            "delete it, or check its contents and `chmod 700` it"
        )
    if st.st_mode & 0o077:
        os.chmod(path, 0o700)  # ours, merely readable by others: make it private
    return path


def _trusted(library: Path) -> bool:
    """Whether ``library`` is a regular file of ours whose hash matches its record."""
    record = library.with_name(library.name + ".sha256")
    try:
        st = os.lstat(library)
        if (
            not stat.S_ISREG(st.st_mode)
            or st.st_uid != os.getuid()
            or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
            or os.lstat(record).st_uid != os.getuid()
        ):
            return False
        fd = os.open(library, os.O_RDONLY | os.O_NOFOLLOW)
        with os.fdopen(fd, "rb") as file:
            digest = hashlib.sha256(file.read()).hexdigest()
        return record.read_text().strip() == digest
    except (OSError, UnicodeDecodeError):
        return False


def _build(sources: list[Path], library: Path, includes: list[str]) -> None:
    """Compile ``library`` and record its hash beside it (both replaced atomically)."""
    for stale in (library, library.with_name(library.name + ".sha256")):
        if stale.is_symlink() or (stale.exists() and not stale.is_file()):
            stale.unlink()
    compile_c(sources, library, extra_flags=[*includes, "-lm"])
    digest = _sha256(library)
    record = library.with_name(f".{library.name}.sha256.{os.getpid()}.tmp")
    record.write_text(digest + "\n")
    os.replace(record, library.with_name(library.name + ".sha256"))


def compiled(sources: Sequence[Path], files: Sequence[Path], includes: Sequence[str],
             name: str) -> Path:  # fmt: skip
    """The shared library ``lib<name>.so`` of ``sources``, from the cache or built there.

    ``files`` are every file the build reads (the sources and their headers): their
    names and bytes, with :func:`build_command`, name the cache folder. ``includes`` are
    the ``-I`` flags.

    Raises
    ------
    CacheError
        A compile cache that cannot be trusted.
    twr_symbolic.compiler.CompileError
        No compiler, or the build failed.
    """
    digest = hashlib.sha256(" ".join(build_command()).encode())
    for path in files:
        digest.update(path.name.encode() + path.read_bytes())
    folder = _private_folder(_private_folder(cache_directory()) / digest.hexdigest()[:20])
    library = folder / f"lib{name}.so"
    if not _trusted(library):
        _build(list(sources), library, list(includes))
    return library


def _sha256(path: Path) -> str:
    with open(path, "rb") as file:
        return hashlib.sha256(file.read()).hexdigest()
