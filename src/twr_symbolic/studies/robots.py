"""Which robot a result is about: the one its controllers were designed for, and the one
its plant simulates.

Every output of the studies names both, by their source (a preset or a file name) and
the hash of their parameter values (``twr_symbolic.parameters.digest``), and warns
when they differ: a controller designed for one robot and simulated on another is a
mismatch study, never something to report by accident. So is a run at another sample
period, supply or IMU than the design's (its hardware, ``twr_symbolic.hardware``).
"""

from __future__ import annotations

from collections.abc import Mapping

from ..parameters import digest
from ..runtime import artefacts

__all__ = ["describe", "hardware_differences", "of_run", "warnings"]


def _entry(source: str, values: Mapping[str, float]) -> dict:
    return {"source": source, "parameter_hash": digest(values)}


def of_run(directory=None, plant=None, settings=None) -> dict:
    """``designed_for`` (the artefacts' robot), ``plant`` and whether they are the same;
    ``hardware``: how the run's loop differs from the design's hardware (empty if not).

    ``plant`` is the simulated robot (a :class:`~twr_symbolic.parameters.Parameters`
    or a mapping by name); ``None``: the design's own. ``settings``: the run's
    :class:`~twr_symbolic.runtime.settings.LoopSettings` (``None``: not compared).
    """
    recorded = artefacts.recorded(directory)
    designed = _entry(recorded["parameter_source"], recorded["parameters"])
    if plant is None:
        simulated = designed
    else:
        values = plant.as_dict() if hasattr(plant, "as_dict") else dict(plant)
        simulated = _entry(getattr(plant, "label", "given parameters"), values)
    return {
        "designed_for": designed,
        "plant": simulated,
        "same": designed["parameter_hash"] == simulated["parameter_hash"],
        "hardware": [] if settings is None else hardware_differences(directory, settings),
    }


def hardware_differences(directory, settings) -> list[str]:
    """What of the run's loop (period, voltage limit; with an estimator, its IMU and
    encoders) is not the hardware the artefacts were designed for, in words."""
    design = artefacts.hardware(directory)
    robot = artefacts.robot(directory)
    found = []
    if settings.sample_period != design.sample_period:
        found.append(
            f"sample period {settings.sample_period:g} s (designed for {design.sample_period:g} s)"
        )
    if settings.v_max != design.v_max:
        found.append(f"voltage limit ±{settings.v_max:g} V (designed for ±{design.v_max:g} V)")
    if settings.estimator != "none":
        imu, designed_imu = settings.sensors.imu, design.sensors
        if imu.mount(robot) != designed_imu.mount(robot):
            found.append(
                "IMU at {:g} m, {:g} m (designed for {:g} m, {:g} m)".format(
                    *imu.mount(robot), *designed_imu.mount(robot)
                )
            )
        if settings.sensors.estimated_counts() != designed_imu.encoder_counts:
            found.append(
                f"{settings.sensors.estimated_counts()}-count encoders (designed for "
                f"{designed_imu.encoder_counts})"
            )
        noise = ("gyro_noise_density", "accel_noise_density", "gyro_bias_random_walk")
        other = [name for name in noise if getattr(imu, name) != getattr(designed_imu, name)]
        if other:
            found.append(f"another IMU's noise ({', '.join(other)})")
    return found


def _name(entry: dict) -> str:
    return f"{entry['source']} ({entry['parameter_hash'][7:19]})"


def describe(robots: dict) -> str:
    """One line: ``controllers designed for <robot>; plant: <robot or the same>``."""
    plant = "the same robot" if robots["same"] else _name(robots["plant"])
    return f"controllers designed for {_name(robots['designed_for'])}; plant: {plant}"


def warnings(robots: dict) -> list[str]:
    """The warnings a mismatch deserves (none when the plant is the design's robot, run
    on the design's hardware)."""
    found = []
    if not robots["same"]:
        found.append(
            f"the plant {_name(robots['plant'])} is not the robot the controllers were "
            f"designed for, {_name(robots['designed_for'])}: this is a mismatch run"
        )
    if robots.get("hardware"):
        found.append(
            "the run differs from the hardware the controllers were designed for "
            f"({'; '.join(robots['hardware'])}): this is a mismatch run"
        )
    return found
