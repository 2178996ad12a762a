"""The runtime: generated artefacts evaluated in closed loop, without SymPy.

``artefacts``  load the generated functions (CasADi or compiled C), checked first
``settings``   a run's settings, sensors and result (``LoopSettings``, ``Trajectory``, …)
``inputs``     a run's arrays checked, and the recorded gains, estimator constants, mount
``sample``     one sample of the closed loop, written once for every engine
``loop``       the CasADi engine: a whole run as one CasADi call
``cloop``      the plain-C engine (``runtime/c``), single runs and batches
``log``        robot logs: what a robot read and was driven with
``drive``      driving commands (a speed and a yaw rate) into the laws' references

It reads ``generated/`` and ``twr_symbolic.layout`` only: never SymPy, nor the model,
design or codegen packages, so it loads fast and is what a batch worker (or, in C,
a firmware) runs. The names of :mod:`~twr_symbolic.runtime.loop` are here too.
"""

from . import artefacts, cloop, drive, inputs, loop, sample, settings
from .loop import (
    CONTROLLERS,
    DEFAULT_SAMPLE_PERIOD,
    DEFAULT_SUBSTEPS,
    DEFAULT_V_MAX,
    ESTIMATORS,
    MAX_DELAY,
    MAX_SAMPLES,
    PLANTS,
    Driver,
    Estimation,
    LoopSettings,
    Sensors,
    SensorSettings,
    Trajectory,
    controller_gains,
    estimated_inputs,
    estimation,
    readings,
    rk4,
    run,
    run_inputs,
    sensor_mount,
)

__all__ = [
    "CONTROLLERS",
    "DEFAULT_SAMPLE_PERIOD",
    "DEFAULT_SUBSTEPS",
    "DEFAULT_V_MAX",
    "ESTIMATORS",
    "MAX_DELAY",
    "MAX_SAMPLES",
    "PLANTS",
    "Driver",
    "Estimation",
    "LoopSettings",
    "SensorSettings",
    "Sensors",
    "Trajectory",
    "artefacts",
    "cloop",
    "controller_gains",
    "drive",
    "estimated_inputs",
    "estimation",
    "inputs",
    "loop",
    "readings",
    "rk4",
    "run",
    "run_inputs",
    "sample",
    "sensor_mount",
    "settings",
]
