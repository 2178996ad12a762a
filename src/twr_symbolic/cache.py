"""The private cache of compiled C: each object and library built once per content hash,
checked before use.

:func:`compiled_object` compiles one C source into an object under
:func:`cache_directory` (``$TWR_SYMBOLIC_CACHE``, else ``$XDG_CACHE_HOME/twr-symbolic``,
else ``~/.cache/twr-symbolic``; created 0700), in a folder named after the hash of the
compiler, its flags, the source and every header of its include folders;
:func:`linked` links objects into a shared library in a folder named after their
hashes. So regeneration's compile check leaves the
generated C's object where the runtime's first build of its library finds it, and a
library rebuilt for a damaged entry is a link, not a compilation.

A cache folder that is a symbolic link, not yours, or writable by others is refused;
each object's and library's hash is recorded when it is built and checked before it is
used, and one that does not match (truncated, corrupt, replaced) is rebuilt, never
linked nor loaded.
"""

from __future__ import annotations

import hashlib
import os
import stat
from collections.abc import Callable, Sequence
from pathlib import Path

from .compiler import compile_c, compile_flags, compiler, link_shared, object_flags
from .errors import InputError

__all__ = [
    "CacheError",
    "build_command",
    "cache_directory",
    "compiled_object",
    "linked",
]


class CacheError(InputError):
    """The compile cache folder cannot be trusted or created (the message says why)."""


def build_command() -> list[str]:
    """The compiler and the flags of the shared library's build (part of every key)."""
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


def _entry(digest: str, name: str) -> Path:
    """``name`` in the cache folder of ``digest`` (both folders checked, created if missing)."""
    return _private_folder(_private_folder(cache_directory()) / digest[:20]) / name


def _build(path: Path, make: Callable[[Path], object]) -> Path:
    """``path`` made by ``make(path)`` unless the cache holds it intact; its hash recorded
    beside it (both replaced atomically)."""
    if _trusted(path):
        return path
    for stale in (path, path.with_name(path.name + ".sha256")):
        if stale.is_symlink() or (stale.exists() and not stale.is_file()):
            stale.unlink()
    make(path)
    record = path.with_name(f".{path.name}.sha256.{os.getpid()}.tmp")
    record.write_text(_sha256(path) + "\n")
    os.replace(record, path.with_name(path.name + ".sha256"))
    return path


def compiled_object(source: Path, include_dirs: Sequence[Path]) -> Path:
    """``source`` compiled (:func:`twr_symbolic.compiler.object_flags`) into the cache,
    or found there: its key is the compiler and flags, the source's name and bytes, and
    the names and bytes of every header (``*.h``) of ``include_dirs``, which are the
    ``-I`` folders.

    Raises
    ------
    CacheError
        A compile cache that cannot be trusted.
    twr_symbolic.compiler.CompileError
        No compiler, or a diagnostic.
    """
    source, folders = Path(source), [Path(folder) for folder in include_dirs]
    key = hashlib.sha256(" ".join([*compiler(), *object_flags()]).encode())
    # Folder by folder, in the -I order: a key independent of where the folders are.
    headers = [h for folder in folders for h in sorted(folder.glob("*.h")) if h.is_file()]
    for path in [source, *headers]:
        content = path.read_bytes()
        key.update(f"{path.name}\0{len(content)}\0".encode() + content)
    includes = [f"-I{folder}" for folder in folders]
    return _build(
        _entry(key.hexdigest(), f"{source.stem}.o"),
        lambda out: compile_c([source], out, object_only=True, extra_flags=includes),
    )


def linked(objects: Sequence[Path], name: str) -> Path:
    """The shared library ``lib<name>.so`` linked from ``objects`` (cached ones, whose
    recorded hashes are its key), from the cache or linked there.

    Raises
    ------
    CacheError
        A compile cache that cannot be trusted.
    twr_symbolic.compiler.CompileError
        No compiler, or the link failed.
    """
    key = hashlib.sha256(" ".join(build_command()).encode())
    for path in objects:
        key.update(path.name.encode() + _sha256(path).encode())
    return _build(_entry(key.hexdigest(), f"lib{name}.so"), lambda out: link_shared(objects, out))


def _sha256(path: Path) -> str:
    with open(path, "rb") as file:
        return hashlib.sha256(file.read()).hexdigest()
