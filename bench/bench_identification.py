"""Identification benchmark: the wall time of a fit from a guess 30 % off, what it
recovers, and how often its intervals hold the truth on logs the toolkit did not make.

The logs: the toolkit's own (the ``table-i`` robot in the C loop, the exact plant, LQR
on the Kalman filter) and MuJoCo's (the generated robot on the engine's soft contacts,
with the engine's own sensors), both under the ``excitation`` scenario at the default
sensors, 6 s and 30 s; and the C demo's (``twr_demo --write-log``: the controller
library balancing the simulated robot from a tilt, 6 s and 20 s, its longest). The
guess: the log's robot with every fitted parameter 30 % off (× 1.3 and × 0.7 in turn).
The figures: wall time, iterations and status of ``identify``, and the largest error
of a parameter it reports as determined (a 95 % half-width under 10 %); then over 10
seeded MuJoCo logs of 4 s (the sensors' noise drawn anew), from the same guess, the
share of runs whose 95 % interval holds each parameter the engine's model was built
from.

Part of ``make bench``; ``python bench/bench_identification.py [--quick]`` prints this
section alone (``--quick``: 2 s logs, one repetition).
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_codegen import section_main

from twr_symbolic import cli, generated, parameters, runtime
from twr_symbolic.identification import identify
from twr_symbolic.model.identifiability import identifiability
from twr_symbolic.runtime import cloop
from twr_symbolic.runtime import log as logs
from twr_symbolic.studies import scenarios

ROOT = Path(__file__).resolve().parents[1]
TRUTH = "table-i"
REPETITIONS, REPEATED_DURATION = 10, 4.0
#: The goals: wall time of a fit [s] by log length [s], the recovery, the coverage.
TIME_GOALS = {6.0: 15.0, 30.0: 60.0}
RECOVERY_GOAL, COVERAGE_GOAL = 0.02, 0.90


def _off(robot: parameters.Parameters) -> parameters.Parameters:
    """The robot with every fitted parameter 30 % off, × 1.3 and × 0.7 in turn."""
    fitted = identifiability(robot.as_dict()).fitted
    return robot.replace(**{name: getattr(robot, name) * (1.3 if i % 2 == 0 else 0.7)
                            for i, name in enumerate(fitted)})  # fmt: skip


def _toolkit_log(path: Path, duration: float, seed: int = 3):
    truth = parameters.load(TRUTH)
    settings = runtime.LoopSettings(
        controller="lqr", estimator="kalman", sensors=runtime.Sensors(seed=seed)
    )
    n = round(duration / settings.sample_period)
    t = np.arange(n) * settings.sample_period
    yd, phid = scenarios.references("excitation", t, generated.robot().as_dict())
    run = cloop.run(np.zeros(6), yd, phid, settings, truth, runtime.controller_gains("lqr"))
    logs.write(path, logs.from_run(run, settings, generated.parameter_vector(truth)))
    return truth


def _mujoco_log(path: Path, duration: float, seed: int = 0):
    argv = ["simulate", "--plant", "mujoco", "--scenario", "excitation", "--duration",
            f"{duration:g}", "--controller", "lqr", "--estimator", "kalman", "--seed",
            str(seed), "--write-log", str(path)]  # fmt: skip
    with contextlib.redirect_stdout(io.StringIO()):  # the run's report: not this section's
        status = cli.main(argv)
    if status != 0:
        raise RuntimeError("simulate --plant mujoco failed")
    return generated.robot()


def _demo_log(path: Path, duration: float):
    """``twr_demo --write-log``: the controller library (C) balancing the simulated robot
    from a 0.3 rad tilt (no excitation: it cannot determine the yaw inertia)."""
    build = path.parent / "build"
    subprocess.run(["make", "-s", "c-demo", f"BUILD={build}"], cwd=ROOT, check=True,
                   capture_output=True)  # fmt: skip
    subprocess.run([build / "c-demo" / "twr_demo", "--write-log", path, "0.3", f"{duration:g}",
                    "backstepping", "kalman"], check=True, capture_output=True)  # fmt: skip
    return generated.robot()


def _fit(path: Path, truth: parameters.Parameters) -> dict:
    start = time.perf_counter()
    _, result, _ = identify.identify(path, _off(truth))
    wall = time.perf_counter() - start
    interval = result.interval()
    values = np.array([getattr(truth, name) for name in result.names])
    half = (interval[:, 1] - interval[:, 0]) / 2 / np.maximum(result.estimate, 1e-300)
    determined = half < identify.WEAK
    error = np.abs(result.estimate / np.where(values > 0, values, np.nan) - 1)
    return {
        "wall": wall, "iterations": result.iterations, "status": result.status,
        "names": list(result.names), "held": list(result.held),
        "determined": [n for n, d in zip(result.names, determined) if d],
        "worst": float(np.nanmax(np.where(determined, error, np.nan), initial=0.0)),
        "covered": dict(zip(result.names, ((interval[:, 0] <= values)
                                           & (values <= interval[:, 1])).tolist())),
        "error": dict(zip(result.names, error.tolist())),
    }  # fmt: skip


def measure(quick: bool) -> dict:
    """The four timed fits, then the repetitions on MuJoCo's logs."""
    durations = (2.0,) if quick else tuple(TIME_GOALS)
    repetitions, repeated = (1, 2.0) if quick else (REPETITIONS, REPEATED_DURATION)
    timed, coverage = [], []
    with tempfile.TemporaryDirectory() as tmp:
        sources = (
            ("toolkit (C loop)", _toolkit_log, durations),
            ("MuJoCo", _mujoco_log, durations),
            ("twr_demo (C library)", _demo_log, durations if quick else (6.0, 20.0)),
        )
        for source, make, lengths in sources:  # fmt: skip
            for duration in lengths:
                path = Path(tmp) / f"{len(timed)}.csv"
                timed.append({"source": source, "duration": duration,
                              **_fit(path, make(path, duration))})  # fmt: skip
        for seed in range(repetitions):
            path = Path(tmp) / f"repeat_{seed}.csv"
            coverage.append(_fit(path, _mujoco_log(path, repeated, seed=100 + seed)))
    names = sorted({name for run in coverage for name in run["covered"]},
                   key=parameters.NAMES.index)  # fmt: skip
    return {
        "timed": timed,
        "repetitions": repetitions,
        "repeated_duration": repeated,
        "coverage": {name: float(np.mean([run["covered"][name] for run in coverage
                                          if name in run["covered"]])) for name in names},
        "median_error": {name: float(np.median([run["error"][name] for run in coverage
                                                if name in run["error"]])) for name in names},
        "fitted_in": {name: sum(name in run["covered"] for run in coverage) for name in names},
        "mean_wall": float(np.mean([run["wall"] for run in coverage])),
    }  # fmt: skip


def section(data: dict) -> str:
    """This benchmark's part of docs/benchmarks.md."""
    lines = [
        "## Identification (a fit from a log)",
        "",
        "`identify` from a guess 30 % off in every fitted parameter (× 1.3 and × 0.7 in "
        "turn), on logs of the excitation at the default sensors: the toolkit's (the "
        "table-i robot in the C loop) and MuJoCo's (the generated robot on the engine's "
        "contacts, its own sensors); and the C demo's (`twr_demo --write-log`, the controller "
        "library recovering from a 0.3 rad tilt: nothing turns the robot, so the yaw inertia "
        "is not excited). Multiple shooting, Gauss-Newton, on one machine's two cores. "
        "Worst error: of the parameters the fit reports as determined (95 % half-width "
        "under 10 %).",
        "",
        "| log | length | wall time | goal | iterations | status | determined | worst error |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for run in data["timed"]:
        goal = TIME_GOALS.get(run["duration"])
        verdict = (
            "—" if goal is None else f"< {goal:g} s ({'met' if run['wall'] < goal else 'missed'})"
        )
        lines.append(
            f"| {run['source']} | {run['duration']:g} s | {run['wall']:.1f} s | {verdict} | "
            f"{run['iterations']} | {run['status']} | {', '.join(run['determined'])} | "
            f"{100 * run['worst']:.2f} % |"
        )
    lines += [
        "",
        f"Over {data['repetitions']} seeded MuJoCo logs of {data['repeated_duration']:g} s "
        f"(the sensors' noise drawn anew), from the same guess ({data['mean_wall']:.1f} s a "
        "fit on average): the share of fits whose 95 % interval holds the value the "
        "engine's model was built from, and the median error.",
        "",
        "| parameter | fitted in | covered | median error |",
        "|---|---|---|---|",
    ]
    for name, share in data["coverage"].items():
        median = data["median_error"][name]
        shown = "— (built with 0)" if not np.isfinite(median) else f"{100 * median:.2f} %"
        lines.append(f"| {name} | {data['fitted_in'][name]} | {share:.2f} | {shown} |")
    shares = list(data["coverage"].values())
    met = sum(share >= COVERAGE_GOAL for share in shares)
    runs = sum(data["fitted_in"].values())
    inside = round(sum(data["coverage"][n] * data["fitted_in"][n] for n in data["coverage"]))
    lines += [
        "",
        f"Goals: a 6 s log under 15 s and a 30 s log under 60 s; every determined parameter "
        f"within {100 * RECOVERY_GOAL:g} %; the truth inside the 95 % interval for at least "
        f"{100 * COVERAGE_GOAL:g} % of the parameters' runs (here {inside} of {runs}, "
        f"{inside / max(runs, 1):.2f}; {met} of {len(shares)} parameters at "
        f"{COVERAGE_GOAL:.2f} or more on their own).",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    return section_main(measure, section, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
