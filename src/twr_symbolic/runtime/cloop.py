"""The plain-C closed loop (``runtime/c/twr_loop.c``) called from Python.

The same loop as :func:`twr_symbolic.runtime.loop.run`, compiled once with the
generated C into a shared library (cached like the C backend) and called through
``ctypes`` for batch runs; the results agree with the Python runtime to 1e-9. The
settings record, the enumerations and the widths are those of
:mod:`twr_symbolic.layout` (in C: the generated ``twr_layout.h``).
"""

from __future__ import annotations

import ctypes
import functools
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from .. import layout
from ..errors import SettingsError
from . import artefacts
from .artefacts import library_sources, runtime_sources
from .loop import (
    Estimation,
    LoopSettings,
    Trajectory,
    estimated_inputs,
    generated_plant,
    run_inputs,
)

__all__ = [
    "Batch",
    "PreparedRun",
    "c_record",
    "library",
    "library_sources",
    "run",
    "run_batch",
    "run_many",
    "runtime_sources",
]

_double_p = ctypes.POINTER(ctypes.c_double)
_C_TYPES = {"int": ctypes.c_int, "long": ctypes.c_long, "real": ctypes.c_double, "array": _double_p}
_N_STATE, _N_LOOP = len(layout.STATE), len(layout.LOOP_STATE)


def c_record(name: str, fields: Sequence[layout.Field]) -> type[ctypes.Structure]:
    """A record of the layout (``layout.LOOP_SETTINGS``, ``CONTROLLER_CONFIG``, …) as a
    ``ctypes`` structure of the double-precision C, field by field."""
    return type(
        name, (ctypes.Structure,), {"_fields_": [(f.name, _C_TYPES[f.kind]) for f in fields]}
    )


#: ``twr_loop_settings``, as the binding passes it.
_Settings = c_record("twr_loop_settings", layout.LOOP_SETTINGS)


@functools.cache
def _load(path: str) -> ctypes.CDLL:
    lib = ctypes.CDLL(path)
    lib.twr_loop_batch.restype = ctypes.c_int
    lib.twr_loop_batch.argtypes = [
        ctypes.POINTER(_Settings), ctypes.c_long, ctypes.c_long, _double_p, _double_p,
        _double_p, _double_p, _double_p, _double_p, ctypes.POINTER(ctypes.c_long),
        ctypes.POINTER(ctypes.c_int),
    ]  # fmt: skip
    lib.twr_loop_run.restype = ctypes.c_long
    lib.twr_loop_run.argtypes = [
        ctypes.POINTER(_Settings), ctypes.c_long, _double_p, _double_p, _double_p,
        _double_p, _double_p, _double_p, _double_p, ctypes.POINTER(ctypes.c_int),
    ]  # fmt: skip
    return lib


def library(directory=None) -> ctypes.CDLL:
    """The C runtime's library (:func:`library_sources`: the loop, the sample, the
    controller library, the simulated board, the log writer) compiled with the generated
    C of ``directory`` (default artefacts)."""
    path = artefacts.shared_library(directory)
    return _load(str(path))


class _Estimated(NamedTuple):
    """The arrays an estimated C run reads (the settings point into them)."""

    p: np.ndarray
    constants: np.ndarray
    mount: np.ndarray
    sensor_bias: np.ndarray


def _c_settings(settings: LoopSettings, p, g_pitch, g_yaw, estimated=None) -> _Settings:
    """The C loop's settings; the arrays must outlive it (only pointers are kept)."""
    sensors = settings.sensors
    none = settings.estimator == "none"
    values = {
        "plant": layout.PLANTS.index(settings.plant),
        "controller": layout.CONTROLLERS.index(settings.controller),
        "sample_period": settings.sample_period,
        "substeps": settings.substeps,
        "v_max": settings.v_max,
        "pwm_steps": settings.driver.pwm_steps,
        "deadband": settings.driver.deadband,
        "internal_resistance": settings.driver.internal_resistance,
        "p": _pointer(p),
        "pitch_gains": _pointer(g_pitch),
        "yaw_gains": _pointer(g_yaw),
        "encoder_counts": (sensors.encoder_counts or 0) if none else sensors.estimated_counts(),
        "delay": sensors.delay,
        "estimator": layout.ESTIMATORS.index(settings.estimator),
    }
    arrays = {"estimator_p": "p", "estimator_constants": "constants"}
    arrays |= {"mount": "mount", "sensor_bias": "sensor_bias"}
    for name, attribute in arrays.items():
        values[name] = None if estimated is None else _pointer(getattr(estimated, attribute))
    return _Settings(**{f.name: values[f.name] for f in layout.LOOP_SETTINGS})


def _estimated(settings: LoopSettings, p, n: int, directory, estimation):
    """(noise rows, the estimated arrays or None) of a C run."""
    if settings.estimator == "none":
        return settings.sensors.noise_rows(n, settings.sample_period, "none"), None
    estimation, noise, mount, bias = estimated_inputs(settings, p, n, directory, estimation)
    return noise, _Estimated(
        *(
            np.ascontiguousarray(a, dtype=float)
            for a in (estimation.p, estimation.constants, mount, bias)
        )
    )


def _pointer(array: np.ndarray):
    return array.ctypes.data_as(_double_p)


class PreparedRun:
    """One closed-loop run with its buffers allocated: call it to run the C loop.

    ``trajectory()`` then cuts the buffers into a :class:`Trajectory`. Calling again
    runs the same loop again (for timing without the Python set-up).
    """

    def __init__(
        self, x0, yd, phid, settings: LoopSettings, p, gains, *, directory=None, estimation=None
    ):
        generated_plant(settings)
        self._x0, self.yd, self.phid, p, (g_pitch, g_yaw) = run_inputs(
            x0, yd, phid, p, gains, directory
        )
        n = len(self.yd)
        settings.check_delay(n)
        self.settings = settings
        self._noise, estimated = _estimated(settings, p, n, directory, estimation)
        self._arrays = [p, g_pitch, g_yaw, estimated]  # the C settings point into these
        self.states = np.zeros((n + 1, _N_LOOP))
        self.voltages = np.zeros((n, len(layout.INPUTS)))
        self.estimates = None if estimated is None else np.zeros((n, len(layout.ESTIMATE_RECORD)))
        self._settings = _c_settings(settings, p, g_pitch, g_yaw, estimated)
        self._function = library(directory).twr_loop_run
        self._fell = ctypes.c_int(0)
        self.done = 0

    def __call__(self) -> int:
        """Run the loop (the GIL is released meanwhile); the number of samples done."""
        estimates = None if self.estimates is None else _pointer(self.estimates)
        self.done = self._function(
            ctypes.byref(self._settings), len(self.yd), _pointer(self._x0),
            _pointer(self.yd), _pointer(self.phid), _pointer(self._noise),
            _pointer(self.states), _pointer(self.voltages), estimates, ctypes.byref(self._fell),
        )  # fmt: skip
        if self.done < 0:
            raise RuntimeError("the C loop rejected settings that Python accepted (a bug)")
        return self.done

    def trajectory(self) -> Trajectory:
        """The last run's trajectory."""
        return Trajectory.from_loop(
            self.states, self.voltages, self.yd, self.phid, self.done,
            bool(self._fell.value), self.settings.sample_period, self.estimates,
        )  # fmt: skip


def run(
    x0,
    yd,
    phid,
    settings: LoopSettings,
    p,
    gains,
    *,
    directory=None,
    estimation: Estimation | None = None,
) -> Trajectory:
    """:func:`twr_symbolic.runtime.loop.run`, in C. Same arguments, same result."""
    prepared = PreparedRun(
        x0, yd, phid, settings, p, gains, directory=directory, estimation=estimation
    )
    prepared()
    return prepared.trajectory()


def run_many(
    runs: Iterable[tuple],
    *,
    reduce: Callable[[Trajectory], object] | None = None,
    threads: int | None = None,
    directory=None,
) -> list:
    """:func:`run` over many argument tuples ``(x0, yd, phid, settings, p, gains)``.

    The loop releases the GIL (``ctypes``), so ``threads`` (default: one per core)
    run in parallel in one process. ``reduce`` maps each trajectory to what is kept
    (say its metrics) in the worker thread, so a large batch need not hold every
    trajectory. Returns the results in the order of ``runs``.
    """
    threads = threads or os.cpu_count() or 1
    library(directory)  # compile (once) before the threads start

    def one(args):
        trajectory = run(*args, directory=directory)
        return trajectory if reduce is None else reduce(trajectory)

    with ThreadPoolExecutor(threads) as pool:
        return list(pool.map(one, runs))


class Batch(NamedTuple):
    """Final states (runs, 8: [x, X, Y]), samples done (runs,) and falls (runs,) of a batch."""

    final_states: np.ndarray
    done: np.ndarray
    fell: np.ndarray


def run_batch(
    x0,
    p,
    yd,
    phid,
    settings: LoopSettings,
    gains,
    *,
    gyro_noise=None,
    noise=None,
    threads: int | None = None,
    directory=None,
) -> Batch:
    """Many runs that differ in their parameters and initial states, all in C.

    Parameters
    ----------
    x0, p
        (runs, n_x) initial states and (runs, n_p) plant parameters, in the artefacts'
        parameter order.
    yd, phid
        The references of every run, (n, 5) and (n, 3).
    settings, gains
        As for :func:`run`, but the noise of each run is given: ``gyro_noise``
        (runs, n) on ψ̇ without an estimator, or ``noise`` (runs, n + 1, 4), the rows of
        :meth:`~twr_symbolic.runtime.loop.Sensors.noise_rows` (noise > 0 in the settings
        without either is an error). An estimator runs with the recorded
        :func:`~twr_symbolic.runtime.loop.estimation`, the IMU mounted as on the design
        robot.
    threads
        Contiguous chunks of runs, one ``twr_loop_batch`` call per thread (the GIL is
        released); default one per core. No trajectory is stored.
    """
    x0 = np.ascontiguousarray(np.atleast_2d(x0), dtype=float)
    p = np.ascontiguousarray(np.atleast_2d(p), dtype=float)
    runs, n_p = len(p), len(artefacts.parameter_order(directory))
    if x0.shape != (runs, _N_STATE) or p.shape[1:] != (n_p,):
        raise SettingsError(
            f"expected x0 (runs, {_N_STATE}) and p (runs, {n_p}), got {x0.shape} and {p.shape}"
        )
    if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(p))):
        raise SettingsError("x0 and p must be finite")
    _, yd, phid, _, (g_pitch, g_yaw) = run_inputs(x0[0], yd, phid, p[0], gains, directory)
    n = len(yd)
    settings.check_delay(n)
    rows = (runs, n + 1, len(layout.NOISE))
    if gyro_noise is not None:
        gyro_noise = np.asarray(gyro_noise, dtype=float)
        if gyro_noise.shape != (runs, n) or settings.estimator != "none":
            raise SettingsError(
                f"gyro_noise must be (runs, n) = {(runs, n)} without an estimator, got "
                f"{gyro_noise.shape} with estimator {settings.estimator!r}"
            )
        noise = np.zeros(rows)
        noise[:, 1:, 0] = gyro_noise
    sensors = settings.sensors
    noisy = sensors.gyro_noise > 0 or settings.estimator != "none"
    if noise is None and noisy:
        raise SettingsError(
            "run_batch takes the noise of each run: gyro_noise (runs, n), or noise "
            "(runs, n + 1, 4) from Sensors.noise_rows"
        )
    if noise is not None:
        noise = np.ascontiguousarray(noise, dtype=float)
        if noise.shape != rows:
            raise SettingsError(f"noise must be (runs, n + 1, 4) = {rows}, got {noise.shape}")
    design = artefacts.parameter_vector(artefacts.robot(directory), directory)
    estimated = (
        None
        if settings.estimator == "none"
        else _estimated(settings, design, 0, directory, None)[1]
    )
    final = np.zeros((runs, _N_LOOP))
    done, fell = np.zeros(runs, dtype=ctypes.c_long), np.zeros(runs, dtype=ctypes.c_int)
    c_settings = _c_settings(settings, p, g_pitch, g_yaw, estimated)
    function = library(directory).twr_loop_batch
    threads = max(1, min(threads or os.cpu_count() or 1, runs))
    bounds = np.linspace(0, runs, threads + 1).astype(int)

    def chunk(start: int, stop: int) -> int:
        rows_of = None if noise is None else _pointer(noise[start:])
        return function(
            ctypes.byref(c_settings), stop - start, n, _pointer(x0[start:]), _pointer(p[start:]),
            _pointer(yd), _pointer(phid), rows_of, _pointer(final[start:]),
            done[start:].ctypes.data_as(ctypes.POINTER(ctypes.c_long)),
            fell[start:].ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
        )  # fmt: skip

    with ThreadPoolExecutor(threads) as pool:
        codes = list(pool.map(chunk, bounds[:-1], bounds[1:]))
    if any(code < 0 for code in codes):
        raise RuntimeError("the C loop rejected settings that Python accepted (a bug)")
    return Batch(final, done.astype(int), fell.astype(bool))
