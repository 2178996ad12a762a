"""Which robot a result is about: the one its controllers were designed for, and the one
its plant simulates.

Every output of the studies names both, by their source (a preset or a file name) and
the hash of their parameter values (``twr_symbolic.parameters.digest``), and warns
when they differ: a controller designed for one robot and simulated on another is a
mismatch study, never something to report by accident.
"""

from __future__ import annotations

from collections.abc import Mapping

from ..parameters import digest
from ..runtime import artefacts

__all__ = ["describe", "of_run", "warnings"]


def _entry(source: str, values: Mapping[str, float]) -> dict:
    return {"source": source, "parameter_hash": digest(values)}


def of_run(directory=None, plant=None) -> dict:
    """``designed_for`` (the artefacts' robot), ``plant`` and whether they are the same.

    ``plant`` is the simulated robot (a :class:`~twr_symbolic.parameters.Parameters`
    or a mapping by name); ``None``: the design's own.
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
    }


def _name(entry: dict) -> str:
    return f"{entry['source']} ({entry['parameter_hash'][7:19]})"


def describe(robots: dict) -> str:
    """One line: ``controllers designed for <robot>; plant: <robot or the same>``."""
    plant = "the same robot" if robots["same"] else _name(robots["plant"])
    return f"controllers designed for {_name(robots['designed_for'])}; plant: {plant}"


def warnings(robots: dict) -> list[str]:
    """The warning a mismatch deserves (none when the plant is the design's robot)."""
    if robots["same"]:
        return []
    return [
        f"the plant {_name(robots['plant'])} is not the robot the controllers were designed "
        f"for, {_name(robots['designed_for'])}: this is a mismatch run"
    ]
