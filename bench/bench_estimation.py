"""Estimation benchmark: what each generated estimator costs per sample.

The closed loop of ``bench_closed_loop`` (exact plant, 10 s at 1 kHz, one RK4 step per
sample) with LQR, which every estimator keeps upright (with backstepping the
complementary filter falls and its run stops), and each estimator of
``layout.ESTIMATORS``, timed in the
plain-C loop (``cloop.PreparedRun``, the raw call, runs of the alternatives
interleaved) and in the Python runtime (one CasADi call per run). The cost of the
sensors and the estimator is the difference from the loop without one (``none``),
per sample; the CasADi instruction count of each step is from the manifest.

Part of ``make bench``; ``python bench/bench_estimation.py [--quick]`` prints this
section alone.
"""

from __future__ import annotations

import time

import numpy as np
from bench_codegen import section_main, spread

from twr_symbolic import generated, layout, runtime
from twr_symbolic.runtime import cloop
from twr_symbolic.studies import scenarios

X0 = np.array([0.0, 0.1, 0.0, 0.0, 0.3, 0.0])


def _settings(estimator: str) -> runtime.LoopSettings:
    return runtime.LoopSettings(
        plant="exact", controller="lqr", substeps=1, estimator=estimator,
        sensors=runtime.Sensors(seed=1),
    )  # fmt: skip


def measure(quick: bool) -> dict:
    """Wall times of the C and Python loops with each estimator (``quick``: 1 s runs)."""
    duration, rounds, python_repeats = (1.0, 3, 1) if quick else (10.0, 15, 3)
    n = round(duration / layout.DEFAULT_SAMPLE_PERIOD)
    yd, phid = np.zeros((n, 5)), np.zeros((n, 3))
    p = generated.parameter_vector(scenarios.design_parameters())
    gains = runtime.controller_gains("lqr")
    prepared = {
        name: cloop.PreparedRun(X0, yd, phid, _settings(name), p, gains)
        for name in layout.ESTIMATORS
    }
    c_times: dict[str, list[float]] = {name: [] for name in layout.ESTIMATORS}
    for run in prepared.values():
        run()  # compile and load once
    for _ in range(rounds):  # interleaved: the machine drifts
        for name, run in prepared.items():
            start = time.perf_counter()
            run()
            c_times[name].append(time.perf_counter() - start)
    python_times: dict[str, list[float]] = {}
    for name in layout.ESTIMATORS:
        runtime.run(X0, yd, phid, _settings(name), p, gains)  # build the graph once
        python_times[name] = []
        for _ in range(python_repeats):
            start = time.perf_counter()
            runtime.run(X0, yd, phid, _settings(name), p, gains)
            python_times[name].append(time.perf_counter() - start)
    functions = generated.manifest()["functions"]
    return {
        "quick": quick,
        "duration": duration,
        "samples": n,
        "rounds": rounds,
        "python_repeats": python_repeats,
        "upright": {name: run.trajectory().status for name, run in prepared.items()},
        "c": {name: spread(t) for name, t in c_times.items()},
        "python": {name: spread(t) for name, t in python_times.items()},
        "instructions": {
            name: functions[layout.estimator_functions(name)[1]]["instructions"]
            for name in layout.ESTIMATORS[1:]
        },
        "sensor_instructions": functions[layout.SENSORS_FUNCTION]["instructions"],
    }


def section(data: dict) -> str:
    """This benchmark's part of docs/benchmarks.md."""
    n, c, python = data["samples"], data["c"], data["python"]
    lines = [
        "## Estimation (exact plant, LQR, the estimate in the loop)",
        "",
        f"{data['duration']:g} s at 1 kHz from ψ0 = {X0[1]} rad; C: medians of "
        f"{data['rounds']} interleaved raw calls, Python: of {data['python_repeats']} runs; "
        "min-max in brackets. Per sample: the loop's time less the time without an "
        "estimator, over the samples: the sensors (the plant's accelerations, "
        f"`twr_sensors`, {data['sensor_instructions']} CasADi instructions) and the "
        "estimator's step.",
        "",
        "| estimator | step [CasADi instructions] | C loop [ms] | C per sample [µs] "
        "| Python loop [s] | status |",
        "|---|---|---|---|---|---|",
    ]
    base = c["none"][0]
    for name in layout.ESTIMATORS:
        med, lo, hi = c[name]
        pmed, plo, phi = python[name]
        extra = "—" if name == "none" else f"{(med - base) / n * 1e6:.2f}"
        instructions = data["instructions"].get(name, "—")
        lines.append(
            f"| {name} | {instructions} | {1e3 * med:.2f} ({1e3 * lo:.2f}-{1e3 * hi:.2f}) "
            f"| {extra} | {pmed:.3f} ({plo:.3f}-{phi:.3f}) | {data['upright'][name]} |"
        )
    lines += [
        "",
        "No target: the figures say what an estimator adds to a 1 kHz sample on this host.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    return section_main(measure, section, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
