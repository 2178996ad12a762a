"""What estimation costs: each estimator against the loop that reads the true state.

Three measurements, each for every estimator of ``layout.ESTIMATORS`` (``none`` is the
perfect-state loop they are compared with) and both controllers, in the C loop:

``errors``
    The paper's four scenarios with the simulated sensors: the closed-loop metrics of
    :func:`scenarios.simulate` and the RMS and peak of the estimate's error
    (:func:`metrics.estimation_errors`), for each set of sensors asked for.
``attraction``
    The region of attraction (:func:`scenarios.region_of_attraction`).
``upright``
    The robustness study's fraction of upright runs (:func:`robustness.run_study`).

The estimators and controllers use the design robot's parameters, the plant and the
sensors the simulated robot's; the sensors' defaults are ``SensorSettings()``, and
:data:`WORSE_SENSORS` a cheaper set.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .. import layout
from ..runtime import loop as runtime
from ..sensor_settings import SensorSettings
from . import metrics, robustness, scenarios

__all__ = [
    "WORSE_SENSORS",
    "ErrorRow",
    "attraction",
    "errors",
    "errors_table",
    "upright",
    "upright_fractions",
]

#: A cheaper IMU and encoder: five times the noise densities of the MPU-6050, a bias
#: that walks ten times faster, a 10 mg accelerometer offset (a rough calibration) and
#: encoders of 90 counts per turn.
WORSE_SENSORS = SensorSettings(
    gyro_noise_density=5 * SensorSettings().gyro_noise_density,
    gyro_bias_random_walk=10 * SensorSettings().gyro_bias_random_walk,
    accel_noise_density=5 * SensorSettings().accel_noise_density,
    accel_bias=10e-3 * 9.80665,
    encoder_counts=90,
)


@dataclass(frozen=True)
class ErrorRow:
    """One run of :func:`errors`: what was run, how it ended, its metrics and errors."""

    estimator: str
    sensors: str
    controller: str
    scenario: str
    status: str
    metrics: dict
    errors: dict | None  # metrics.estimation_errors; None for the perfect-state loop


def errors(
    sensor_sets: Mapping[str, SensorSettings] | None = None,
    *,
    estimators: Sequence[str] = layout.ESTIMATORS,
    controllers: Sequence[str] = layout.CONTROLLERS,
    study_scenarios: Sequence[str] = scenarios.SCENARIOS,
    estimations: Mapping[tuple[str, str], runtime.Estimation] | None = None,
    seed: int = 0,
    directory=None,
) -> list[ErrorRow]:
    """Every scenario with every estimator, controller and set of sensors.

    ``sensor_sets`` names the sensors simulated (default ``{"default":
    SensorSettings()}``); ``estimations`` maps (estimator, sensor set) to the
    estimator's parameters and constants (say designed for those sensors; default: the
    recorded ones). The perfect-state loop (``none``) runs once per controller and
    scenario, without sensor errors.
    """
    sensor_sets = {"default": SensorSettings()} if sensor_sets is None else dict(sensor_sets)
    estimations = estimations or {}
    rows = []
    for estimator in estimators:
        sets = {"exact": SensorSettings()} if estimator == "none" else sensor_sets
        for name, imu in sets.items():
            for controller in controllers:
                for scenario in study_scenarios:
                    result = scenarios.simulate(
                        scenario, controller, engine="c", directory=directory,
                        sensors=runtime.Sensors(seed=seed, imu=imu), estimator=estimator,
                        estimation=estimations.get((estimator, name)),
                    )  # fmt: skip
                    rows.append(
                        ErrorRow(
                            estimator,
                            name,
                            controller,
                            scenario,
                            result.trajectory.status,
                            result.metrics,
                            metrics.estimation_errors(result.trajectory),
                        )
                    )
    return rows


def errors_table(rows: Sequence[ErrorRow]) -> str:
    """The rows as a Markdown table: the estimate's errors and the closed loop's metrics."""
    deg = 180 / 3.141592653589793
    lines = [
        "| estimator | sensors | controller | scenario | status | ψ RMS / peak [°] "
        "| ψ̇ RMS [rad/s] | θ̇ RMS [rad/s] | bias RMS [rad/s] | settling [s] "
        "| ss error [rad] | peak [V] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def number(value, scale=1.0, digits=3):
        return "—" if value is None else f"{value * scale:.{digits}g}"

    for r in rows:
        e = r.errors
        if e is None:
            estimated = ["—"] * 4
        else:
            estimated = [
                f"{number(e['psi']['rms'], deg)} / {number(e['psi']['peak'], deg)}",
                number(e["psi_dot"]["rms"]),
                number(e["theta_dot"]["rms"]),
                number(e["gyro_bias"]["rms"]),
            ]
        m = r.metrics
        cells = [
            r.estimator, r.sensors, r.controller, r.scenario, r.status, *estimated,
            number(m["settling_time"]), number(m["steady_state_error"]), number(m["peak_voltage"]),
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def attraction(
    *,
    estimators: Sequence[str] = layout.ESTIMATORS,
    controllers: Sequence[str] = layout.CONTROLLERS,
    resolution: float = 0.01,
    directory=None,
) -> dict[tuple[str, str], float]:
    """(estimator, controller) → the region of attraction [rad], default sensors."""
    return {
        (estimator, controller): scenarios.region_of_attraction(
            controller,
            resolution=resolution,
            engine="c",
            estimator=estimator,
            directory=directory,
        )
        for estimator in estimators
        for controller in controllers
    }


def upright(
    runs: int = 100,
    *,
    estimators: Sequence[str] = layout.ESTIMATORS,
    seed: int = 0,
    directory=None,
) -> dict[str, robustness.StudyResult]:
    """estimator → the robustness study with it (default settings otherwise).

    The perfect-state loop has the study's own gyro noise; the estimators read the
    default sensors. :func:`upright_fractions` tabulates them.
    """
    return {
        estimator: robustness.run_study(
            robustness.RobustnessSettings(runs=runs, seed=seed, estimator=estimator),
            directory=directory,
        )
        for estimator in estimators
    }


def upright_fractions(studies: Mapping[str, robustness.StudyResult]) -> dict:
    """estimator → (controller, scenario) → the fraction of runs that stayed upright."""
    out = {}
    for estimator, study in studies.items():
        fractions = {}
        for controller in study.settings.controllers:
            for scenario in study.settings.scenarios:
                records = study.select(controller, scenario)
                fractions[(controller, scenario)] = sum(r.upright for r in records) / len(records)
        out[estimator] = fractions
    return out
