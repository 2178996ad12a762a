"""Driving commands in Python: the generated ``twr_drive_references`` over a run.

The twin of the controller library's ``twr_drive_step`` (the same generated function):
a remote control's forward speed [m/s] and yaw rate [rad/s], one pair per sample, into
the references ``yd`` and ``phid`` a run's laws take (see
:mod:`twr_symbolic.codegen.drive` for how they are followed and smoothed).
"""

from __future__ import annotations

import numpy as np

from .. import layout
from ..errors import SettingsError
from . import artefacts

__all__ = ["references", "settings"]


def settings(directory=None, **limits: float) -> np.ndarray:
    """The generated folder's settings (``layout.DRIVE_SETTINGS``: the design's flat
    output per metre and sample period), with any of the limits given by name
    (``acceleration=1.0``)."""
    recorded = artefacts.manifest(directory)["default_inputs"][layout.DRIVE_FUNCTION]
    values = np.array(recorded["settings"], dtype=float)
    for name, value in limits.items():
        if name not in layout.DRIVE_LIMITS:
            raise SettingsError(
                f"unknown driving limit {name!r} (known: {', '.join(layout.DRIVE_LIMITS)})"
            )
        if not (np.isfinite(value) and value > 0):
            raise SettingsError(f"driving limit {name} must be finite and > 0, got {value!r}")
        values[layout.DRIVE_SETTINGS.index(name)] = value
    return values


def references(commands, drive_settings=None, *, backend: str = "casadi", directory=None):
    """(yd (n, 5), phid (n, 3)) of the commands (n, 2) = [speed, yaw_rate] per sample,
    starting at rest (one generated call over the whole run: CasADi's ``mapaccum``)."""
    commands = np.asarray(commands, dtype=float)
    if commands.ndim != 2 or commands.shape[1] != len(layout.DRIVE_COMMAND):
        raise SettingsError(f"commands must be (n, 2) [speed, yaw_rate], got {commands.shape}")
    if not np.all(np.isfinite(commands)):
        raise SettingsError("commands must be finite")
    drive_settings = settings(directory) if drive_settings is None else drive_settings
    function = artefacts.load(layout.DRIVE_FUNCTION, backend=backend, directory=directory)
    n = len(commands)
    run = function.mapaccum(n)
    _, yd, phid = run(np.zeros(len(layout.DRIVE_STATE)), commands.T,
                      np.tile(np.asarray(drive_settings, float)[:, None], (1, n)))  # fmt: skip
    return np.array(yd).T, np.array(phid).T
