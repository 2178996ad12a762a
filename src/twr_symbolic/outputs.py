"""Output files: checked before a run, written whole or not at all, JSON that parses.

A command that writes files checks first that it can (:func:`check_file`,
:func:`check_folder`), so that a bad path fails before a long run, and writes each
file to a temporary name beside it that replaces the target only when complete
(:func:`write_text`, :func:`write_figure`; :func:`options_tag` keeps the figures of
other options apart). Every failure is an
:class:`OutputError` naming the path. :func:`to_json` writes strict JSON: a number
that is not finite becomes ``null``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .errors import InputError, raise_if_interrupted

__all__ = ["OutputError", "check_file", "check_folder", "jsonable", "options_tag", "to_json",
           "write_figure", "write_text"]  # fmt: skip


class OutputError(InputError):
    """An output path that cannot be written (the message names it and says why)."""


def _probe(folder: Path, target: Path) -> None:
    """Create and remove a file in ``folder``: the only test every file system answers."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".twr-probe-"):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None


def check_file(path: str | os.PathLike) -> Path:
    """``path`` if a file can be written there: its folder exists, it is not a folder."""
    path = Path(path)
    if not str(path).strip():
        raise OutputError("the output file name is empty")
    if path.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder")
    folder = path.parent
    if not folder.is_dir():
        what = "is a file" if folder.exists() else "does not exist"
        raise OutputError(f"cannot write {path}: the folder {folder} {what}")
    _probe(folder, path)
    return path


_FIGURE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps")


def check_folder(path: str | os.PathLike) -> Path:
    """``path`` as a folder files can be written into, created if missing."""
    path = Path(path)
    if not str(path).strip():
        raise OutputError("the output folder name is empty")
    if path.exists() and not path.is_dir():
        raise OutputError(f"cannot write into {path}: it is a file, not a folder")
    if not path.exists() and path.suffix.lower() in _FIGURE_SUFFIXES:
        # A folder is created for what reads as a figure's file name: say so instead.
        raise OutputError(
            f"{path}: a folder is expected (the figures are named after their runs), "
            f"not a {path.suffix} file; try {path.parent}"
        )
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the folder {path}: {exc.strerror or exc}") from None
    _probe(path, path)
    return path


def _atomically(path: Path, write: Callable[[Path], None]) -> Path:
    path = Path(path)
    partial = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(partial)
        raise_if_interrupted()  # an interrupted command writes nothing
        os.replace(partial, path)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        partial.unlink(missing_ok=True)
    return path


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` (UTF-8, no newline translation), atomically."""
    return _atomically(Path(path), lambda partial: partial.write_bytes(text.encode()))


def write_figure(figure, path: str | os.PathLike, dpi: int = 110) -> Path:
    """Save a Matplotlib figure as PNG at ``path``, atomically."""
    return _atomically(Path(path), lambda partial: figure.savefig(partial, dpi=dpi, format="png"))


def options_tag(made) -> str:
    """8 hex digits of a hash of what made an output (settings as plain values): in a
    figure's file name, so that outputs of other options do not overwrite each other."""
    text = json.dumps(jsonable(made), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def jsonable(value):
    """``value`` with NumPy types as Python ones and every non-finite number as ``None``."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_json(value, **options) -> str:
    """Strict JSON of ``value`` (see :func:`jsonable`): never a bare NaN or Infinity."""
    return json.dumps(jsonable(value), allow_nan=False, **options)
