"""The inputs of a run, checked, and what the generated folder records for them.

:func:`run_inputs` checks the arrays of one run as every engine reads them;
:func:`controller_gains`, :func:`estimation` and :func:`sensor_mount` read the recorded
design (the gains, an estimator's constants, the IMU's mount on the design robot) from
the generated folder's manifest; :func:`estimated_inputs` gathers what an estimated run
needs besides its arrays.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .. import layout
from ..errors import SettingsError
from . import artefacts
from .settings import Estimation, LoopSettings, Sensors

__all__ = [
    "checked_array",
    "controller_gains",
    "estimated_inputs",
    "estimation",
    "run_inputs",
    "sensor_mount",
]

_N_STATE = len(layout.STATE)
_N_PITCH, _N_YAW = len(layout.PITCH_STATE), len(layout.YAW_STATE)
_N_YD, _N_PHID = len(layout.PITCH_REFERENCE), len(layout.YAW_REFERENCE)


def checked_array(name: str, value, shape: tuple, shown: str | None = None) -> np.ndarray:
    """``value`` as a contiguous float array of ``shape``, finite, else a SettingsError
    naming it (``shown``: the shape as the message says it)."""
    try:
        array = np.ascontiguousarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SettingsError(f"{name} must be an array of numbers, got {value!r}") from None
    if array.shape != shape:
        raise SettingsError(f"{name} must have shape {shown or shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise SettingsError(f"{name} must be finite, got {array.tolist()!r}"[:200])
    return array


def _by_name(p, directory) -> np.ndarray:
    if hasattr(p, "as_dict") or isinstance(p, Mapping):
        return artefacts.parameter_vector(p, directory)
    return p


def run_inputs(x0, yd, phid, p, gains, directory=None):
    """The arrays of one run, checked as both loops read them (C reads whole rows).

    ``p`` is given by name (a mapping, or :class:`twr_symbolic.parameters.Parameters`)
    or as a vector in the artefacts' :func:`~twr_symbolic.runtime.artefacts.parameter_order`.
    Returns (x0, yd (n, ·), phid (n, ·), p, (pitch gains, yaw gains)), contiguous
    floats; a :class:`SettingsError` names an array that is not finite or not of its
    shape, or a run longer than ``MAX_SAMPLES``.
    """
    p = _by_name(p, directory)
    yd = np.atleast_2d(np.asarray(yd, dtype=float))
    n = len(yd)
    if n < 1:
        raise SettingsError("a run has at least one sample")
    pitch, yaw = gains
    return (
        checked_array("x0", x0, (_N_STATE,)),
        checked_array("yd", yd, (n, _N_YD), f"(n, {_N_YD})"),
        checked_array(
            "phid", np.atleast_2d(phid), (n, _N_PHID), f"(n, {_N_PHID}) with n = {n} as yd"
        ),
        checked_array("p", p, (len(artefacts.parameter_order(directory)),)),
        (
            checked_array("pitch gains", pitch, (_N_PITCH,)),
            checked_array("yaw gains", yaw, (_N_YAW,)),
        ),
    )


def controller_gains(controller: str, directory=None) -> tuple[np.ndarray, np.ndarray]:
    """The recorded defaults: LQR K (pitch 4, yaw 2) or backstepping c (4, 2)."""
    defaults = artefacts.recorded(directory)["default_inputs"]
    slot = layout.GAIN_SLOT[controller]
    return tuple(np.array(defaults[law][slot], dtype=float) for law in layout.LAWS[controller])


def estimation(settings: LoopSettings, directory=None, *, p=None, constants=None) -> Estimation:
    """The :class:`Estimation` of ``settings.estimator``: the recorded one, or ``p`` and
    ``constants`` given (checked). The Kalman filters' constants hold for the sample
    period they were designed for (their first constant): another one is an error; the
    complementary filter's sample period is the loop's."""
    info = artefacts.recorded(directory)
    order = artefacts.parameter_order(directory)
    if p is None:
        p = artefacts.parameter_vector(artefacts.robot(directory), directory)
    p = checked_array("estimator p", _by_name(p, directory), (len(order),))
    if settings.estimator == "none":
        return Estimation(p, np.zeros(0))
    step = layout.estimator_functions(settings.estimator)[1]
    recorded_e = info.get("default_inputs", {}).get(step, {}).get("e")
    if recorded_e is None:
        raise SettingsError(f"{artefacts.artefacts(directory)} holds no {step}; regenerate")
    e = np.array(recorded_e if constants is None else constants, dtype=float)
    e = checked_array(f"{settings.estimator} constants", e, (len(recorded_e),))
    h = layout.ESTIMATOR_PERIOD_SLOT
    if settings.estimator == "complementary":  # its h is the loop's
        e = e.copy()
        e[h] = settings.sample_period
    elif not np.isclose(e[h], settings.sample_period, rtol=1e-12, atol=0):
        raise SettingsError(
            f"the {settings.estimator} estimator was designed for a sample period of "
            f"{e[h]:g} s, not the loop's {settings.sample_period:g} s: regenerate for "
            "that period (the robot file's [timing] sample_period), or design its "
            "constants for it (twr_symbolic.design.estimators.design_constants)"
        )
    return Estimation(p, e)


def sensor_mount(sensors: Sensors, directory=None) -> np.ndarray:
    """The simulated IMU's [imu_height, imu_forward], placed on the design robot.

    The IMU sits where it was mounted, ``imu_height`` (default the design's centre of
    mass height L) above the axle, whatever the simulated plant's L: checked to lie in
    the design robot's body.
    """
    return np.array(sensors.imu.mount(artefacts.robot(directory)))


def estimated_inputs(settings: LoopSettings, p, n: int, directory=None, given=None):
    """(estimation, noise rows (n + 1, 4), mount, sensor bias (3, ``layout.IMU`` order))
    of an estimated run; the estimation ``given``, else the recorded one."""
    chosen = given if isinstance(given, Estimation) else estimation(settings, directory)
    sensors = settings.sensors
    noise = sensors.noise_rows(n, settings.sample_period, settings.estimator)
    mount = sensor_mount(sensors, directory)
    imu = sensors.imu
    biases = {"gyro_y": imu.gyro_initial_bias, "acc_x": imu.accel_bias, "acc_z": imu.accel_bias}
    return chosen, noise, mount, np.array([biases[name] for name in layout.SENSOR_BIAS])
