"""The plain-C closed loop (``twr_symbolic/c/twr_loop.c``) called from Python.

The same loop as :func:`twr_symbolic.runtime.run`, compiled once with the generated C
into a shared library (cached like the C backend) and called through ``ctypes``
for batch runs; the results agree with the Python runtime to 1e-9.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.resources
from pathlib import Path

import numpy as np

from . import generated
from .runtime import LoopSettings, Trajectory

__all__ = ["library", "run", "runtime_sources"]

_PLANT = {"linear": 0, "paper": 1, "exact": 2}
_CONTROLLER = {"lqr": 0, "backstepping": 1}
MAX_DELAY = 64
_double_p = ctypes.POINTER(ctypes.c_double)


class _Settings(ctypes.Structure):
    _fields_ = [
        ("plant", ctypes.c_int),
        ("controller", ctypes.c_int),
        ("sample_period", ctypes.c_double),
        ("substeps", ctypes.c_int),
        ("v_max", ctypes.c_double),
        ("p", _double_p),
        ("pitch_gains", _double_p),
        ("yaw_gains", _double_p),
        ("encoder_counts", ctypes.c_long),
        ("delay", ctypes.c_int),
    ]


def runtime_sources() -> Path:
    """The folder of the hand-written C runtime (twr_loop.c, twr_loop.h, twr_demo.c)."""
    return Path(str(importlib.resources.files("twr_symbolic") / "c"))


@functools.cache
def _load(path: str) -> ctypes.CDLL:
    lib = ctypes.CDLL(path)
    lib.twr_loop_run.restype = ctypes.c_long
    lib.twr_loop_run.argtypes = [
        ctypes.POINTER(_Settings), ctypes.c_long, _double_p, _double_p, _double_p,
        _double_p, _double_p, _double_p, ctypes.POINTER(ctypes.c_int),
    ]  # fmt: skip
    return lib


def library(directory=None) -> ctypes.CDLL:
    """The compiled loop over the generated C of ``directory`` (default artefacts)."""
    path = generated.shared_library(directory, (runtime_sources() / "twr_loop.c",))
    return _load(str(path))


def _pointer(array: np.ndarray):
    return array.ctypes.data_as(_double_p)


def run(x0, yd, phid, settings: LoopSettings, p, gains, *, directory=None) -> Trajectory:
    """:func:`twr_symbolic.runtime.run`, in C. Same arguments, same result."""
    yd = np.ascontiguousarray(np.atleast_2d(yd), dtype=float)
    phid = np.ascontiguousarray(np.atleast_2d(phid), dtype=float)
    n = len(yd)
    if settings.sensors.delay >= MAX_DELAY:
        raise ValueError(f"the C loop supports delays below {MAX_DELAY} samples")
    p = np.ascontiguousarray(p, dtype=float)
    g_pitch, g_yaw = (np.ascontiguousarray(g, dtype=float) for g in gains)
    noise = np.ascontiguousarray(settings.sensors.noise(n))
    x0 = np.ascontiguousarray(x0, dtype=float)
    states, voltages = np.zeros((n + 1, 8)), np.zeros((n, 2))
    c_settings = _Settings(
        _PLANT[settings.plant],
        _CONTROLLER[settings.controller],
        settings.sample_period,
        settings.substeps,
        settings.v_max,
        _pointer(p),
        _pointer(g_pitch),
        _pointer(g_yaw),
        settings.sensors.encoder_counts or 0,
        settings.sensors.delay,
    )
    fell = ctypes.c_int(0)
    done = library(directory).twr_loop_run(
        ctypes.byref(c_settings), n, _pointer(x0), _pointer(yd), _pointer(phid),
        _pointer(noise), _pointer(states), _pointer(voltages), ctypes.byref(fell),
    )  # fmt: skip
    if done < 0:
        raise ValueError("the C loop rejected its settings")
    return Trajectory.from_loop(
        states, voltages, yd, phid, done, bool(fell.value), settings.sample_period
    )
