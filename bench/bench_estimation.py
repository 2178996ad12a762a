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

import ctypes
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_codegen import section_main, spread

from twr_symbolic import compiler, generated, layout, runtime
from twr_symbolic.runtime import cloop, loop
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
        "mujoco": on_mujoco(0.5 if quick else 10.0, 1 if quick else 7),
        "precision": float_against_double(1.0 if quick else PRECISION_RUN),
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


#: The goal for an estimator on the MuJoCo plant: its run at most this many times the
#: run without one.
MUJOCO_GOAL = 1.3


def on_mujoco(duration: float, rounds: int) -> dict | None:
    """The Python loop on MuJoCo (balance, LQR) with each estimator, against the same run
    without one, with each backend of the generated functions: wall times of
    interleaved rounds, and each round's ratio (``None`` without MuJoCo installed)."""
    import importlib.util

    if importlib.util.find_spec("mujoco") is None:
        return None
    cases = [(name, backend) for backend in ("casadi", "c") for name in layout.ESTIMATORS]
    times: dict[tuple[str, str], list[float]] = {case: [] for case in cases}
    for warm_up in (True, *([False] * rounds)):
        for name, backend in cases:
            start = time.perf_counter()
            scenarios.simulate("balance", "lqr", "mujoco", estimator=name, duration=duration,
                               engine="python", backend=backend)  # fmt: skip
            if not warm_up:
                times[name, backend].append(time.perf_counter() - start)
    rows = []
    for (name, backend), t in times.items():
        ratio = (np.array(t) / np.array(times["none", backend])).tolist()
        rows.append({"estimator": name, "backend": backend, "seconds": spread(t),
                     "ratio": None if name == "none" else spread(ratio)})  # fmt: skip
    return {"duration": duration, "rounds": rounds, "rows": rows}


#: The replayed run, and when the float build's distance from the double build is read.
PRECISION_RUN, PRECISION_AT = 120.0, (1.0, 20.0, 120.0)


def _caller(library: ctypes.CDLL, function, real):
    """``function``'s C in ``library`` (built with ``casadi_real`` = ``real``) as a call
    on arrays; CasADi's calling convention: argument and result pointers, no work."""
    c_function, pointer = getattr(library, function.name()), ctypes.c_void_p
    assert function.sz_w() <= 512 and function.sz_iw() == 0

    def call(*arguments):
        inputs = [np.ascontiguousarray(a, dtype=real).ravel() for a in arguments]
        outputs = [np.zeros(function.nnz_out(i), dtype=real) for i in range(function.n_out())]
        work = np.zeros(512, dtype=real)
        status = c_function(
            (pointer * len(inputs))(*(a.ctypes.data for a in inputs)),
            (pointer * len(outputs))(*(o.ctypes.data for o in outputs)),
            None, work.ctypes.data_as(pointer), 0,
        )  # fmt: skip
        assert status == 0
        return outputs

    return call


def float_against_double(duration: float = PRECISION_RUN) -> dict:
    """A float build of each estimator against its double build, on the readings of one
    run (the sine, backstepping on the EKF, exact plant, the default sensors) replayed
    open loop: the largest distance of each estimated state up to each time of
    :data:`PRECISION_AT`."""
    run = scenarios.simulate(
        "sine", "backstepping", "exact", estimator="ekf", engine="c", duration=duration
    )
    p = generated.parameter_vector(scenarios.design_parameters())
    y = loop.readings(run.trajectory, run.settings, p)
    v = run.trajectory.v
    source = generated.artefacts() / "c" / "twr_generated.c"
    distances = {}
    with tempfile.TemporaryDirectory() as folder:
        single = compiler.compile_c([source], Path(folder) / "libfloat.so", single_precision=True)
        libraries = {
            np.float64: ctypes.CDLL(str(generated.shared_library())),  # what the loops load
            np.float32: ctypes.CDLL(str(single)),
        }
        for estimator in ("kalman", "ekf"):
            init_name, step_name = layout.estimator_functions(estimator)
            e = np.array(generated.manifest()["default_inputs"][step_name]["e"])
            estimates = {}
            for real, library in libraries.items():
                init = _caller(library, generated.load(init_name), real)
                step = _caller(library, generated.load(step_name), real)
                (z,) = init(y[: layout.INITIAL_SAMPLES].mean(axis=0), p, e)
                rows = []
                for k in range(1, len(v)):
                    z, x_hat = step(z, y[k], v[k - 1], p, e)
                    rows.append(x_hat.astype(float))
                estimates[real] = np.array(rows)
            apart = np.abs(estimates[np.float32] - estimates[np.float64])
            distances[estimator] = {
                f"{t:g}": apart[: round(t / layout.DEFAULT_SAMPLE_PERIOD)].max(axis=0).tolist()
                for t in PRECISION_AT
                if t <= duration
            }
    return {"run": duration, "state": list(layout.ESTIMATE), "distance": distances}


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
    mujoco = data.get("mujoco")
    if mujoco:
        lines += [
            "### On the MuJoCo plant (the Python loop)",
            "",
            f"Balance, LQR, {mujoco['duration']:g} s at 1 kHz; medians of {mujoco['rounds']} "
            "interleaved rounds (min-max in brackets), the ratio taken round by round against "
            "the run without an estimator on the same backend. One call a sample: the "
            "sensors' errors, the estimator and the laws are one CasADi function (expanded "
            "to one SX graph on the casadi backend; on c it calls the compiled functions).",
            "",
            "| estimator | backend | run [s] | against none | goal |",
            "|---|---|---|---|---|",
        ]
        for row in mujoco["rows"]:
            med, lo, hi = row["seconds"]
            shown = f"| {row['estimator']} | {row['backend']} | {med:.3f} ({lo:.3f}-{hi:.3f}) |"
            if row["ratio"] is None:
                lines.append(f"{shown} — | — |")
                continue
            r, rlo, rhi = row["ratio"]
            met = "met" if r <= MUJOCO_GOAL else "MISSED"
            lines.append(f"{shown} {r:.2f}× ({rlo:.2f}-{rhi:.2f}) | ≤ {MUJOCO_GOAL:g}× ({met}) |")
        lines.append("")
    precision = data.get("precision")
    if precision:
        state = precision["state"]
        lines += [
            "### Single precision",
            "",
            f"The readings of a {precision['run']:g} s run (the sine, backstepping on the EKF, "
            "exact plant, default sensors) replayed open loop through a float build "
            "(`-Dcasadi_real=float`) and a double build of the same generated C: the "
            "largest distance of each estimated state up to a time.",
            "",
            "| estimator | up to | " + " | ".join(state) + " |",
            "|---|---|" + "---|" * len(state),
        ]
        for name, rows in precision["distance"].items():
            for t, row in rows.items():
                cells = " | ".join(f"{value:.2g}" for value in row)
                lines.append(f"| {name} | {t} s | {cells} |")
        lines += [
            "",
            "No target. The steady-state Kalman filter keeps its float build within "
            "rounding of the double one; the EKF's, whose covariance is nearly singular "
            "(the accelerometer almost measures the disturbance that drives the state), "
            "stays a few hundred times farther, bounded over the run.",
            "",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    return section_main(measure, section, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
