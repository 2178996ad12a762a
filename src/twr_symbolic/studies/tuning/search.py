"""Gains that keep the robot up over what is not known about it: the search.

A candidate's gains are those the generated laws take: backstepping's pitch and yaw
c's directly; LQR's K from the pitch weights Q = diag(q), R = 1 by the same Riccati
solve regeneration uses (:func:`twr_symbolic.design.lqr.lqr`, on the linear model the
manifest records; the yaw K stays the recorded one, as regeneration's only LQR weights
are the pitch's). Each candidate runs on the same robots (the robustness study's runs,
:func:`~twr_symbolic.studies.robustness.run_study`, with the same seed: common random
numbers) and scores, over the scenarios,

    J = mean over scenarios of [(1 − upright) + 0.1 (1 − settled) + 0.01 p95(peak |v|) / v_max]

so that the share of robots kept upright comes first, settling second, and the peak
voltage (the stated cost) breaks what ties remain. A candidate that keeps fewer robots
upright than the default in any scenario is refused (J + 1): the tuned gains are no
worse than the default anywhere on the tuning robots.

The optimizer is CMA-ES (``cma``): derivative-free, for a handful of continuous
variables and an objective that a finite sample of robots makes piecewise constant,
with few evaluations per generation (4 + 3 ln n), invariant to the scale of the
variables; it searches the logarithms of the gains (c in [1, 200] 1/s, q in
[1e-3, 1e4]), starting at the default design, its step a factor of e^0.5. The best
candidate evaluated (the default among them) is the result; it is then checked on
robots it was not tuned on (a second seed's draw).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ... import layout
from ...design.lqr import lqr
from ...errors import SettingsError, integer_setting
from ...runtime import artefacts
from ...runtime import loop as runtime
from ..robots import of_run
from ..robustness import DEFAULT_ENCODER_COUNTS, RobustnessSettings, run_study, summary_table
from ..uncertainty import Uncertainty

__all__ = [
    "BOUNDS",
    "CONTROLLERS",
    "Evaluation",
    "TuneResult",
    "TuneSettings",
    "score",
    "tune",
    "wilson",
]

#: The controllers that can be tuned.
CONTROLLERS = runtime.CONTROLLERS
#: The search's range of each variable (log of a backstepping c [1/s], log of an LQR q).
BOUNDS = {"backstepping": (math.log(1.0), math.log(200.0)), "lqr": (math.log(1e-3), math.log(1e4))}
_STEP = 0.5  # CMA-ES's initial step in the logarithms: a factor of e^0.5
_REFUSED = 1.0  # J's penalty for a candidate worse than the default in a scenario


@dataclass(frozen=True)
class TuneSettings:
    """What to tune and over what.

    Parameters
    ----------
    controller
        ``"backstepping"`` (pitch and yaw c's) or ``"lqr"`` (the pitch weights q).
    uncertainty
        The robots (default: every parameter ±20 % uniform, one sample of delay).
    robots, held_out
        Robots a candidate is scored on, and robots the result is checked on.
    seed
        Of both draws (tuning: ``seed``; held out: ``seed + 1``) and of the search.
    estimator
        What the controllers read (default the Kalman filter on the robot's sensors).
    scenarios
        The robustness study's scenarios the score averages over.
    generations
        CMA-ES generations.
    """

    controller: str = "backstepping"
    uncertainty: Uncertainty = dataclasses.field(
        default_factory=lambda: Uncertainty.mismatch(RobustnessSettings.mismatch)
    )
    robots: int = 200
    held_out: int = 2000
    seed: int = 0
    estimator: str = "kalman"
    scenarios: tuple[str, ...] = ("balance", "sine")
    generations: int = 12

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise SettingsError(
                f"unknown controller {self.controller!r} (expected one of {', '.join(CONTROLLERS)})"
            )
        integer_setting("robots", self.robots, 10, 100_000)
        integer_setting("held_out", self.held_out, 0, 100_000)
        integer_setting("generations", self.generations, 0, 1000)
        integer_setting("seed", self.seed, 0, 2**63 - 2)
        self.study(self.robots, self.seed, None)  # the study's checks (estimator, scenarios)

    def study(self, runs: int, seed: int, gains) -> RobustnessSettings:
        """The robustness study of ``gains`` (None: the default) on ``runs`` robots."""
        return RobustnessSettings(
            runs=runs, seed=seed, controllers=(self.controller,), scenarios=self.scenarios,
            estimator=self.estimator, uncertainty=self.uncertainty,
            encoder_counts=None if self.estimator != "none" else DEFAULT_ENCODER_COUNTS,
            gains=None if gains is None else {self.controller: gains},
        )  # fmt: skip


@dataclass(frozen=True)
class Evaluation:
    """A candidate on a draw of robots: per scenario its summary row, and its score."""

    gains: tuple  # (pitch, yaw) as the laws take them
    design: dict  # the design options that give them (regenerate's [design])
    rows: tuple[dict, ...]
    score: float
    #: Per scenario: the peak |v| of the upright runs [V], the settling times of the
    #: settled ones [s].
    peak_voltages: tuple[np.ndarray, ...] = ()
    settling_times: tuple[np.ndarray, ...] = ()

    def upright(self) -> float:
        """The share of runs upright, over the scenarios."""
        return float(np.mean([row["upright"] for row in self.rows]))


@dataclass(frozen=True)
class TuneResult:
    """The search and its check: the default and the tuned gains, each on the tuning
    robots and on the held-out ones, and the best score of every generation."""

    settings: TuneSettings
    default: Evaluation
    tuned: Evaluation
    held_out_default: Evaluation | None
    held_out_tuned: Evaluation | None
    progress: tuple[float, ...]
    evaluations: int
    seconds: float
    robot: dict


def score(rows, v_max: float) -> float:
    """J of summary rows (the module's formula); a row with no upright run has peak v_max."""
    terms = []
    for row in rows:
        peak = row["peak_voltage_p95"]
        peak = v_max if peak is None else min(peak, v_max)
        terms.append((1 - row["upright"]) + 0.1 * (1 - row["settled"]) + 0.01 * peak / v_max)
    return float(np.mean(terms))


def wilson(share: float, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The 95 % Wilson interval of a share of ``n`` runs."""
    if n == 0:
        return (0.0, 1.0)
    centre = (share + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(share * (1 - share) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def tune(
    settings: TuneSettings | None = None,
    *,
    engine=None,
    directory=None,
    progress: Callable[[str], None] | None = None,
) -> TuneResult:
    """Search the gains of ``settings.controller`` (the module's description).

    Parameters
    ----------
    settings
        Default :class:`TuneSettings` ().
    engine
        Where the runs go (:mod:`twr_symbolic.studies.campaign`; default this
        process's threads); the result does not depend on it.
    directory
        Generated artefacts (default: the installed or checked-out ones).
    progress
        Called with one line after each generation.
    """
    import cma  # the search's optimizer (a core dependency; loaded only to tune)

    settings = settings or TuneSettings()
    progress = progress or (lambda line: None)
    start = time.perf_counter()
    v_max = artefacts.hardware(directory).v_max
    candidate = _candidates(settings.controller, directory)
    default_x = candidate.default

    def evaluate(x, runs, seed, reference=None) -> Evaluation:
        gains, design = candidate.gains(x)
        result = run_study(settings.study(runs, seed, gains), engine=engine, directory=directory)
        rows = tuple(summary_table(result))
        j = score(rows, v_max)
        if reference is not None and any(
            row["upright"] < ref["upright"] for row, ref in zip(rows, reference.rows)
        ):
            j += _REFUSED
        runs = [result.select(settings.controller, s) for s in settings.scenarios]
        peaks = tuple(np.array([r.peak_voltage for r in rs if r.upright]) for rs in runs)
        settling = tuple(np.array([r.settling_time for r in rs if r.settled]) for rs in runs)
        return Evaluation(gains, design, rows, j, peaks, settling)

    default = evaluate(default_x, settings.robots, settings.seed)
    best, history, count = default, [], 1
    if settings.generations:
        low, high = BOUNDS[settings.controller]
        options = {"bounds": [low, high], "seed": settings.seed + 1, "verbose": -9,
                   "maxiter": settings.generations, "tolfun": 0, "tolx": 1e-6}  # fmt: skip
        search = cma.CMAEvolutionStrategy(np.asarray(default_x, dtype=float), _STEP, options)
        while not search.stop():
            xs = search.ask()
            found = [evaluate(x, settings.robots, settings.seed, default) for x in xs]
            count += len(found)
            search.tell(xs, [e.score for e in found])
            best = min([best, *found], key=lambda e: e.score)
            history.append(best.score)
            progress(
                f"tune: generation {len(history):3d}: best J {best.score:.4f}, upright "
                f"{best.upright():.3f} (default {default.upright():.3f}), "
                f"{time.perf_counter() - start:.1f} s"
            )
    held = settings.held_out
    check = (
        (evaluate(default_x, held, settings.seed + 1),
         evaluate(candidate.of_gains(best), held, settings.seed + 1))
        if held else (None, None)
    )  # fmt: skip
    return TuneResult(settings, default, best, *check, tuple(history), count,
                      time.perf_counter() - start, of_run(directory))  # fmt: skip


@dataclass(frozen=True)
class _Candidates:
    default: np.ndarray
    gains: Callable  # x → ((pitch, yaw), design options)
    of_gains: Callable  # Evaluation → x


def _candidates(controller: str, directory) -> _Candidates:
    """How a point of the search becomes the laws' gains and regenerate's options."""
    pitch_default, yaw_default = runtime.controller_gains(controller, directory)
    if controller == "backstepping":
        n_pitch = len(layout.PITCH_STATE)

        def gains(x):
            c = np.exp(np.asarray(x, dtype=float))
            pitch, yaw = c[:n_pitch], c[n_pitch:]
            return (pitch, yaw), {"pitch_gains": pitch.tolist(), "yaw_gains": yaw.tolist()}

        return _Candidates(
            np.log(np.concatenate([pitch_default, yaw_default])),
            gains,
            lambda e: np.log(np.concatenate(e.gains)),
        )
    linear = artefacts.manifest(directory)["linear_model"]
    A, B = (np.array(linear[key], dtype=float) for key in ("pitch_A", "pitch_B"))
    design = artefacts.manifest(directory)["design"]  # only Q / R shapes K
    q0 = np.ones(len(A)) if design.get("lqr_q") is None else np.array(design["lqr_q"], float)
    q0 = q0 / (design.get("lqr_r") or 1.0)

    def lqr_gains(x):
        q = np.exp(np.asarray(x, dtype=float))
        K = lqr(A, B, np.diag(q), 1.0, name="the tuned pitch LQR").K[0]
        return (K, yaw_default), {"lqr_q": q.tolist(), "lqr_r": 1.0}

    return _Candidates(np.log(q0), lqr_gains, lambda e: np.log(np.array(e.design["lqr_q"])))
