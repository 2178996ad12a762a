"""The Monte Carlo study: model mismatch and imperfect sensors, sample by sample.

The controllers are designed once, on the nominal model (their laws are baked into
the generated functions); each Monte Carlo sample perturbs only the simulated plant
and the sensors the controllers see:

* **mismatch:** every parameter of the plant except g and n is multiplied by its own
  factor 1 + δ u, u uniform in [−1, 1] (δ = 0.2: ±20 %). g is not uncertain, and n is
  a gear ratio (a ratio of tooth counts, 1 here: the NXT motors' gearing is inside
  K_t and K_b). The derived parameters (J_w, L, J_psi, J_phi) are drawn on their own,
  not recomputed: the design's J_psi = M L²/3 and L = H/2 are themselves idealizations
  of the real body. f_w is 0 in the ``paper`` preset, so it stays 0.
* **gyro noise:** white noise of σ = 0.02 rad/s (≈ 1.1 °/s) on ψ̇, about one step of
  the 1 °/s HiTechnic gyro the NXTway-GS (whose parameters these are) uses, and
  well above a modern MEMS gyro's white noise at 1 kHz (≈ 0.002 rad/s); the margin
  stands for vibration and the estimation of ψ, which the loop takes as exact.
* **encoders:** 360 counts per wheel revolution, the NXT motor encoder's 1°.
* **delay:** one sample (1 ms) between measuring and acting.

The sensor model rebuilds θ and φ from the wheel angles with the simulated plant's own
W and R (``runtime.Sensors`` has no nominal geometry of its own), so a mismatch in W/R
does not reach the measured yaw; with φ_d = 0 in both scenarios this changes little,
but a yaw study would come out optimistic. ψ itself is taken as exact.

Each sample is run for every controller with the same plant and the same noise (a
paired comparison), on the scenarios ``balance`` (from ψ0 = 0.1 rad, 3 s) and
``sine`` (the flat output tracking 0.5 sin(π t), 8 s) of :mod:`scenarios`, through
the multi-threaded C loop (:func:`cloop.run_many`).

Sample i is drawn from the i-th child of ``numpy.random.SeedSequence(seed)``: the same
seed gives the same study whatever the number of threads, and the first k samples of
a study are those of any longer study with that seed. The factors u are drawn even
for δ = 0, so studies at different δ perturb each sample in the same direction.

Per run (:class:`RunRecord`): *upright* = never fell (|ψ| ≤ π/2 throughout);
*settled* = the scenario's tracked signal (ψ, or the flat-output error) is inside its
2 % band for good from before the last 10 % of the run, the window its steady-state
error is averaged over (so an error hovering at the band's edge does not count as
settled for entering it in the last samples); the settling time, the steady-state
error (mean |error| over that window), the RMS error and the peak voltage. The
statistics (:func:`summary_table`) are over the upright runs (settling time: over
the settled ones).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ... import layout, parameters
from ...errors import SettingsError, integer_setting, number_setting
from ...hardware import Hardware
from ...layout import DEFAULT_SAMPLE_PERIOD, DEFAULT_V_MAX
from ...physics import ModelError
from ...runtime import artefacts
from ...runtime import loop as runtime
from ...runtime.loop import CONTROLLERS, PLANTS, LoopSettings, Sensors, Trajectory
from ...sensor_settings import SensorSettings
from .. import campaign, metrics, robots, scenarios
from ..uncertainty import UNCERTAIN, Draw, Uncertainty

__all__ = [
    "DEFAULT_ENCODER_COUNTS",
    "DEFAULT_GYRO_NOISE",
    "MAX_RUNS",
    "STEADY_STATE_TAIL",
    "STUDY_SCENARIOS",
    "UNCERTAIN",
    "RobustnessSettings",
    "RunRecord",
    "StudyResult",
    "draw_samples",
    "run_study",
    "summary_table",
]

#: The scenarios of the study: regulation (settling of ψ) and tracking (flat output).
STUDY_SCENARIOS = ("balance", "sine")
DEFAULT_GYRO_NOISE = 0.02  # rad/s
DEFAULT_ENCODER_COUNTS = 360  # per wheel revolution
STEADY_STATE_TAIL = 0.1  # the last 10 % of a run, as metrics.steady_state_error
#: The most samples in one study (about 30 min on two cores; a record takes ~1 kB).
MAX_RUNS = 100_000


@dataclass(frozen=True)
class RobustnessSettings:
    """What the study perturbs and how much.

    Parameters
    ----------
    runs
        Monte Carlo samples (each run for every controller and scenario).
    seed
        Seed of the whole study.
    mismatch
        δ: each uncertain plant parameter is scaled by 1 + δ u, u ~ U(−1, 1); 0 ≤ δ < 1.
    gyro_noise
        Standard deviation of the white noise on ψ̇ [rad/s], without an estimator.
    encoder_counts
        Counts per wheel revolution; ``None``: exact wheel angles.
    delay
        Samples between measuring and acting.
    controllers, scenarios
        Subsets of :data:`runtime.CONTROLLERS` and :data:`STUDY_SCENARIOS`.
    plant
        The simulated plant: a generated form (:data:`runtime.PLANTS`), or a physics
        engine's (:data:`layout.PHYSICS_PLANTS`, run one sample at a time).
    gains
        controller → (pitch, yaw) gains; default: the recorded ones
        (:func:`runtime.controller_gains`).
    estimator
        What the controllers read (:data:`layout.ESTIMATORS`): the true state
        (``"none"``, with ``gyro_noise``) or an estimate from the simulated sensors
        (``imu``; ``gyro_noise`` is then not used).
    imu
        The simulated sensors of an estimator (default ``None``: the robot's, those the
        artefacts were designed for).
    sample_period, v_max
        The loops' period [s] and voltage limit [V] (default ``None``: the robot's).
    uncertainty
        The robots, drawn from a :class:`~twr_symbolic.studies.uncertainty.Uncertainty`
        (its parameters' spreads, delays and supplies) instead of ``mismatch`` and
        ``delay`` (default ``None``: ``Uncertainty.mismatch(mismatch, delay)``, the same
        robots).
    """

    runs: int = 200
    seed: int = 0
    mismatch: float = 0.2
    gyro_noise: float = DEFAULT_GYRO_NOISE
    encoder_counts: int | None = DEFAULT_ENCODER_COUNTS
    delay: int = 1
    controllers: tuple[str, ...] = CONTROLLERS
    scenarios: tuple[str, ...] = STUDY_SCENARIOS
    plant: str = "exact"
    gains: Mapping[str, tuple] | None = None
    estimator: str = "none"
    imu: SensorSettings | None = None
    sample_period: float | None = None
    v_max: float | None = None
    uncertainty: Uncertainty | None = None

    def __post_init__(self):
        if self.imu is not None and not isinstance(self.imu, SensorSettings):
            raise SettingsError(f"imu must be a SensorSettings, got {self.imu!r}")
        if self.uncertainty is not None and not isinstance(self.uncertainty, Uncertainty):
            raise SettingsError(f"uncertainty must be an Uncertainty, got {self.uncertainty!r}")
        if self.sample_period is not None or self.v_max is not None:
            LoopSettings(
                sample_period=self.sample_period or DEFAULT_SAMPLE_PERIOD,
                v_max=self.v_max or DEFAULT_V_MAX,
            )  # their messages
        integer_setting("runs", self.runs, 1, MAX_RUNS)
        integer_setting("seed", self.seed, 0, 2**64 - 1)
        number_setting("mismatch", self.mismatch, 0.0, 0.99)  # δ ≥ 1 could zero a mass
        self.sensors(0)  # gyro_noise, encoder_counts and delay, checked as every loop does
        if self.estimator not in layout.ESTIMATORS:
            raise SettingsError(
                f"unknown estimator {self.estimator!r} "
                f"(expected one of {', '.join(layout.ESTIMATORS)})"
            )

        _check_subset("controllers", self.controllers, CONTROLLERS)
        _check_subset("scenarios", self.scenarios, STUDY_SCENARIOS)
        if self.plant not in (*PLANTS, *layout.PHYSICS_PLANTS):
            raise SettingsError(
                f"unknown plant {self.plant!r} "
                f"(expected one of {', '.join((*PLANTS, *layout.PHYSICS_PLANTS))})"
            )
        unknown = sorted(set(self.gains or {}) - set(self.controllers))
        if unknown:
            raise SettingsError(
                f"gains given for controllers not in the study: {', '.join(unknown)}"
            )

    def sensors(self, seed: int, delay: int | None = None) -> Sensors:
        """The sensor model of one sample (its noise drawn from ``seed``; ``delay``:
        the sample's own, default :attr:`delay`)."""
        gyro_noise = float(self.gyro_noise) if self.estimator == "none" else 0.0
        imu = SensorSettings() if self.imu is None else self.imu
        return Sensors(self.encoder_counts, gyro_noise, self.delay if delay is None else delay,
                       seed, imu)  # fmt: skip

    def robots(self) -> Uncertainty:
        """The distribution the samples are drawn from."""
        if self.uncertainty is not None:
            return self.uncertainty
        return Uncertainty.mismatch(self.mismatch, self.delay)

    def on_hardware(self, designed: Hardware) -> RobustnessSettings:
        """These settings with what they leave open (``None``) at the robot's ``designed``."""
        return dataclasses.replace(
            self,
            imu=designed.sensors if self.imu is None else self.imu,
            sample_period=designed.sample_period
            if self.sample_period is None
            else self.sample_period,
            v_max=designed.v_max if self.v_max is None else self.v_max,
        )


@dataclass(frozen=True)
class RunRecord:
    """One closed-loop run of the study: a sample on a controller and a scenario.

    ``upright``: never fell. ``settled``: in the 2 % band for good from before the
    last 10 % of the run (where the steady-state error is taken); ``settling_time``
    is that of :func:`metrics.settling_time` (``None`` if never). The error fields
    are in the tracked signal's unit (rad: ψ, or the flat output y = c·x); they and
    ``settling_time`` are ``None`` after a fall.
    """

    controller: str
    scenario: str
    sample: int
    upright: bool
    settled: bool
    fell_at: float | None
    settling_time: float | None
    steady_state_error: float | None
    rms_error: float | None
    peak_voltage: float


@dataclass(frozen=True)
class StudyResult:
    """The runs of a study, with the plants and sensor seeds they were drawn from.

    ``plants`` (runs, n_p) holds each sample's plant parameters, ``nominal`` the
    design model's, both in ``parameter_order`` (the artefacts').
    """

    settings: RobustnessSettings
    parameter_order: tuple[str, ...]
    nominal: np.ndarray
    plants: np.ndarray
    sensor_seeds: tuple[int, ...]
    records: tuple[RunRecord, ...]
    robots: dict  # the design's robot (the plants are drawn around it)
    #: Samples a physics engine's plant cannot model (inertias no rigid body has): no runs.
    left_out: tuple[int, ...] = ()

    def select(self, controller: str, scenario: str) -> list[RunRecord]:
        """The runs of one controller on one scenario, in sample order."""
        return [r for r in self.records if r.controller == controller and r.scenario == scenario]

    def to_json(self) -> dict:
        """Settings, summary rows and every run, as JSON-ready values."""
        settings = dataclasses.asdict(self.settings)
        if self.settings.gains is not None:
            settings["gains"] = {
                name: [np.asarray(g, dtype=float).tolist() for g in pair]
                for name, pair in self.settings.gains.items()
            }
        return {
            "robots": self.robots,
            "settings": settings,
            "summary": summary_table(self),
            "left_out": list(self.left_out),
            "runs": [dataclasses.asdict(r) for r in self.records],
        }


def draw_samples(
    settings: RobustnessSettings, nominal: Mapping[str, float]
) -> tuple[np.ndarray, list]:
    """Each sample's plant parameters (runs, len(nominal)) and sensor seed.

    The columns are ``nominal``'s names, in its order. Sample i uses only the i-th
    child of ``SeedSequence(settings.seed)``: first the factors u of
    :data:`UNCERTAIN` (in that order), then the sensor seed
    (:meth:`Uncertainty.draw <twr_symbolic.studies.uncertainty.Uncertainty.draw>`).
    """
    drawn = settings.robots().draw(settings.runs, settings.seed)
    return drawn.plants(nominal), list(drawn.sensor_seeds)


def run_study(
    settings: RobustnessSettings | None = None, *, threads: int | None = None, directory=None,
    engine=None,
) -> StudyResult:  # fmt: skip
    """Run the Monte Carlo study in the C loop.

    Parameters
    ----------
    settings
        Default: :class:`RobustnessSettings` ().
    threads
        Worker threads of :func:`cloop.run_many` (default: one per core); the result
        does not depend on it.
    engine
        Where the runs go (:mod:`twr_symbolic.studies.campaign`): this process's
        ``threads`` (default), or ``campaign.Dask(...)``; the result does not depend on it.
    directory
        Generated artefacts (default: the installed or checked-out ones).

    Returns
    -------
    StudyResult
        Records ordered by scenario, then sample, then controller.
    """
    robot = artefacts.hardware(directory)
    settings = (settings or RobustnessSettings()).on_hardware(robot)
    driver = robot.driver  # each sample's motors are the robot's
    if threads is not None:
        integer_setting("threads", threads, 1, 1024)
    engine = campaign.Threads(threads) if engine is None else engine
    nominal = scenarios.design_parameters(directory)  # the model the controllers assume
    drawn: Draw = settings.robots().draw(settings.runs, settings.seed)
    plants, seeds = drawn.plants(nominal), drawn.sensor_seeds
    given = settings.gains or {}
    gains = {
        c: given[c] if c in given else runtime.controller_gains(c, directory)
        for c in settings.controllers
    }
    loops = {
        (i, c): LoopSettings(
            plant=settings.plant,
            controller=c,
            sample_period=settings.sample_period,
            v_max=settings.v_max if drawn.v_max[i] is None else drawn.v_max[i],
            driver=driver,
            sensors=settings.sensors(seed, drawn.delays[i]),
            estimator=settings.estimator,
        )
        for i, seed in enumerate(seeds)
        for c in settings.controllers
    }
    flat = scenarios.flat_coefficients(directory)  # loaded here, not in the worker threads
    if isinstance(engine, campaign.Dask) and settings.plant in layout.PHYSICS_PLANTS:
        raise SettingsError(
            f"the {settings.plant} plant's runs stay in this process (the engine steps in "
            "Python, one run at a time): a campaign on Dask runs the generated plants"
        )
    with campaign.session(engine):
        records, left_out = _scenarios(settings, loops, plants, gains, nominal, flat, engine,
                                       directory)  # fmt: skip
    if len(left_out) == settings.runs:
        raise SettingsError(
            f"no sample of ±{settings.mismatch:g} mismatch is a rigid body the "
            f"{settings.plant} plant can model (J_roll, J_psi, J_phi each at most the sum "
            "of the other two): lower the mismatch"
        )
    order = tuple(nominal)
    nominal_vector = np.array(list(nominal.values()), dtype=float)
    designed = robots.of_run(directory)
    designed["hardware"] = robots.hardware_differences(directory, next(iter(loops.values())))
    return StudyResult(
        settings, order, nominal_vector, plants, tuple(seeds), tuple(records), designed,
        tuple(sorted(left_out)),
    )  # fmt: skip


def _scenarios(settings, loops, plants, gains, nominal, flat, engine, directory):
    """(the records of every scenario's runs, the samples a physics engine cannot model)."""
    records, left_out = [], set()
    for scenario in settings.scenarios:
        psi0 = scenarios.DEFAULT_PSI0 if scenario == "balance" else 0.0
        h = settings.sample_period
        n = round(scenarios.DURATION[scenario] / h)
        # The references are the design model's: the controllers plan with it.
        yd, phid = scenarios.references(scenario, np.arange(n) * h, nominal, directory)
        x0 = np.zeros(len(layout.STATE))
        x0[layout.STATE.index("psi")] = psi0
        items = [(loop, plants[i], gains[c]) for (i, c), loop in loops.items()]
        reduce = functools.partial(_measure, scenario=scenario, psi0=psi0, flat=flat)
        if settings.plant in layout.PHYSICS_PLANTS:
            trajectories = [
                _sample_on_physics((x0, yd, phid, *item), tuple(nominal), directory)
                for item in items
            ]  # fmt: skip
            left_out |= {i for (i, _), tr in zip(loops, trajectories) if tr is None}
            results = [None if tr is None else reduce(tr) for tr in trajectories]
        else:
            results = campaign.run((x0, yd, phid), items, reduce, engine=engine,
                                   directory=directory)  # fmt: skip
        records += [
            RunRecord(c, scenario, i, **fields)
            for (i, c), fields in zip(loops, results)
            if fields is not None
        ]
    return records, left_out


def _sample_on_physics(run: tuple, names: tuple[str, ...], directory) -> Trajectory | None:
    """One sample on a physics engine's plant (MuJoCo steps in Python: one at a time);
    ``None`` for a perturbed body that is no rigid body (independent perturbations of
    its three inertias can break the triangle inequality a real body keeps)."""
    x0, yd, phid, loop, plant, gains = run
    robot = parameters.from_mapping(dict(zip(names, plant)), source="a perturbed plant")
    try:
        return scenarios.physics_run(x0, yd, phid, loop, robot, gains, directory)[0]
    except ModelError:
        return None


def _measure(tr: Trajectory, scenario: str, psi0: float, flat: np.ndarray) -> dict:
    """The record's metrics, as :func:`scenarios.simulate` computes them."""
    n = len(tr.v)
    tracked, scale = scenarios.tracked_signal(scenario, tr, psi0, flat)
    t, upright = tr.t[:n], tr.status == "ok"
    measured = upright and n > 1
    settling = metrics.settling_time(t, tracked, scale) if measured else None
    # Settled: in the band over the whole window the steady-state error is taken on, so
    # an error that oscillates about the band's edge does not "settle" by chance near the end.
    window = t[0] + (1 - STEADY_STATE_TAIL) * (t[-1] - t[0]) if measured else None
    return {
        "upright": upright,
        "settled": bool(settling is not None and settling <= window),
        "fell_at": tr.fell_at,
        "settling_time": settling,
        "steady_state_error": (
            metrics.steady_state_error(t, tracked, STEADY_STATE_TAIL) if measured else None
        ),
        "rms_error": metrics.rms(tracked) if measured else None,
        "peak_voltage": metrics.peak(tr.v),
    }


#: Columns of :func:`summary_table` beyond scenario, controller and runs.
_STATISTICS = {
    "settling_time": ("settled", (5, 50, 95)),
    "steady_state_error": ("upright", (50, 95)),
    "rms_error": ("upright", (50, 95)),
    "peak_voltage": ("upright", (50, 95, 100)),
}


def summary_table(result: StudyResult) -> list[dict]:
    """Per scenario and controller: fractions upright and settled, percentiles.

    Each row has ``scenario``, ``controller``, ``runs``, ``upright`` and ``settled``
    (fractions of all runs), and ``<metric>_p<q>`` for the percentiles of
    settling time (5, 50, 95; over the settled runs), steady-state and RMS error
    (50, 95) and peak voltage (50, 95, 100; over the upright runs). ``None`` where
    no run qualifies.
    """
    rows = []
    for scenario in result.settings.scenarios:
        for controller in result.settings.controllers:
            runs = result.select(controller, scenario)
            row = {
                "scenario": scenario,
                "controller": controller,
                "runs": len(runs),
                "upright": sum(r.upright for r in runs) / len(runs),
                "settled": sum(r.settled for r in runs) / len(runs),
            }
            for field, (over, percentiles) in _STATISTICS.items():
                values = [getattr(r, field) for r in runs if getattr(r, over)]
                for q in percentiles:
                    row[f"{field}_p{q}"] = float(np.percentile(values, q)) if values else None
            rows.append(row)
    return rows


def _check_subset(field: str, chosen, known: tuple[str, ...]) -> None:
    if isinstance(chosen, str) or not chosen:
        raise SettingsError(f"{field} must be a non-empty tuple of names from {', '.join(known)}")
    unknown = [name for name in chosen if name not in known]
    if unknown:
        raise SettingsError(
            f"unknown {field} {', '.join(map(repr, unknown))} (expected any of {', '.join(known)})"
        )
    if len(set(chosen)) != len(chosen):
        raise SettingsError(f"{field} lists a name twice: {', '.join(chosen)}")
