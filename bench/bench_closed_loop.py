"""Closed-loop benchmark: exact plant + backstepping pitch and yaw, 10 s at 1 kHz, RK4.

One RK4 step per 1 ms sample with the voltages held (zero-order hold), ±8 V, from
ψ0 = 0.1 rad and φ0 = 0.3 rad (so that both laws act), through

(a) our plain-C loop (``twr_symbolic.runtime.cloop``): the raw call, and ``cloop.run`` with
    its Python set-up and the returned trajectory;
(b) our Python runtime over the generated functions (CasADi and C backends);
(c) the plain SymPy way: ``lambdify`` (with CSE) of the same symbolic plant and laws
    and a Python RK4 loop;
(d) python-control's ``input_output_response`` on the same sampled loop: a
    discrete-time ``nlsys`` whose update is one control sample and one RK4 step of (c)'s
    lambdified functions (a continuous-time interconnection would not be the same
    loop: its controller would not be sampled);
(e) the floor: ``bench/c/floor.c``, the same plant and laws written by hand in C
    (``bench/handwritten.py``).

Every path's state after 1 s (while the robot still moves) is compared with (a)'s; at
10 s everything but the position has decayed to ~1e-44. (a) against (e) is timed in
paired, alternating runs (the machine drifts). The batch: 1000 runs of 10 s with every
parameter but g uniform within ±20 % (seeded), through ``cloop.run_batch`` on all
cores, against the floor on one core and on all cores.

Part of ``make bench``; ``python bench/bench_closed_loop.py [--quick]`` prints this
section alone.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ThreadPoolExecutor

import control
import numpy as np
import sympy as sp
from bench_codegen import section_main, spread
from handwritten import backstepping_coefficients, run_floor

from twr_symbolic import generated, parameters, runtime
from twr_symbolic.design import controllers as design
from twr_symbolic.model import mechanics, symbols
from twr_symbolic.model.symbols import PITCH_STATE, YAW_STATE
from twr_symbolic.runtime import cloop
from twr_symbolic.studies import scenarios

X0 = np.array([0.0, 0.1, 0.0, 0.0, 0.3, 0.0])
SETTINGS = runtime.LoopSettings(plant="exact", controller="backstepping", substeps=1)
H, V_MAX = SETTINGS.sample_period, SETTINGS.v_max


def samples(duration: float) -> int:
    return round(duration / H)


def lambdified():
    """(plant, pitch law, yaw law, p) by SymPy's lambdify, what a user would write."""
    params = parameters.load("paper")
    d = design.design_controllers(params)
    p_symbols = [symbols.SYMBOLS[k] for k in parameters.NAMES]
    plant = sp.lambdify(
        [list(mechanics.STATE), list(mechanics.INPUTS), p_symbols],
        list(mechanics.derive("exact").state_derivative),
        "math",
        cse=True,
    )
    # The pitch and yaw designs name their gains alike (c1, c2, …): substitute apart.
    pitch_law = d.pitch_law().xreplace(dict(zip(d.pitch.gains, d.pitch_gains)))
    yaw_law = d.yaw.law.xreplace(dict(zip(d.yaw.gains, d.yaw_gains)))
    pitch = sp.lambdify([list(PITCH_STATE), list(design.PITCH_REFERENCE)], pitch_law, "math")
    yaw = sp.lambdify([list(YAW_STATE), list(design.YAW_REFERENCE)], yaw_law, "math")
    return plant, pitch, yaw, list(params.as_vector())


def _sample_step(plant, pitch, yaw, p):
    """One sample of the loop in plain Python: the control, then one RK4 step."""
    zero5, zero3 = [0.0] * 5, [0.0] * 3

    def step(x: list) -> list:
        u1, u2 = pitch(x[:4], zero5), yaw(x[4:6], zero3)
        v = [min(max((u1 - u2) / 2, -V_MAX), V_MAX), min(max((u1 + u2) / 2, -V_MAX), V_MAX)]

        def rate(s):  # [x (6), X, Y]
            speed = p[2] * s[2]
            return [*plant(s[:6], v, p), speed * math.cos(s[4]), speed * math.sin(s[4])]

        k1 = rate(x)
        k2 = rate([a + H / 2 * b for a, b in zip(x, k1)])
        k3 = rate([a + H / 2 * b for a, b in zip(x, k2)])
        k4 = rate([a + H * b for a, b in zip(x, k3)])
        return [a + H / 6 * (b + 2 * c + 2 * e + f) for a, b, c, e, f in zip(x, k1, k2, k3, k4)]

    return step


def sympy_baseline(functions):
    """(c): the loop as a function of the duration (the lambdify set-up is not timed)."""
    step = _sample_step(*functions)

    def loop(duration: float) -> np.ndarray:
        x = [*X0, 0.0, 0.0]
        for _ in range(samples(duration)):
            x = step(x)
        return np.array(x)

    return loop


def python_control_baseline(functions):
    """(d): a discrete-time nlsys (dt = h) of the same sample, input_output_response."""
    step = _sample_step(*functions)
    system = control.nlsys(
        lambda t, x, u, params: step(list(x)), None, inputs=0, states=8, outputs=8, dt=H
    )

    def loop(duration: float) -> np.ndarray:
        n = samples(duration)
        response = control.input_output_response(system, np.arange(n + 1) * H, 0, [*X0, 0, 0])
        return np.asarray(response.states)[:, -1]

    return loop


def _zero_references(duration: float):
    n = samples(duration)
    return np.zeros((n, 5)), np.zeros((n, 3))


def _nominal():
    """The parameters and gains every path uses (read once, as (c) reads them once)."""
    return generated.parameter_vector(scenarios.design_parameters()), runtime.controller_gains(
        "backstepping"
    )


def ours_c(duration: float, nominal=None) -> np.ndarray:
    """(a) with cloop.run: its set-up (buffers), the C loop, the trajectory."""
    p, gains = nominal or _nominal()
    trajectory = cloop.run(X0, *_zero_references(duration), SETTINGS, p, gains)
    return np.concatenate([trajectory.x[-1], trajectory.position[-1]])


def prepared_state(duration: float, p, gains) -> np.ndarray:
    """(a)'s raw call for ``duration``: the state after its last sample."""
    prepared = cloop.PreparedRun(X0, *_zero_references(duration), SETTINGS, p, gains)
    prepared()
    return prepared.states[prepared.done]


def ours_python(duration: float, backend: str, nominal=None) -> np.ndarray:
    """(b): twr_symbolic.runtime.run."""
    p, gains = nominal or _nominal()
    trajectory = runtime.run(X0, *_zero_references(duration), SETTINGS, p, gains, backend=backend)
    return np.concatenate([trajectory.x[-1], trajectory.position[-1]])


def state_after(path, duration: float = 1.0) -> np.ndarray:
    """A path's final state [x, X, Y] after ``duration`` (the agreement check)."""
    return np.asarray(path(duration), dtype=float)


def timed(fn, repeats: int):
    """(median, min, max) wall time of ``repeats`` calls, and the last result."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return (*spread(times), result)


def paired(first, second, repeats: int):
    """Alternating runs of two callables: (median, min, max) of each and of the ratio."""
    a, b = [], []
    for _ in range(repeats):
        for fn, store in ((first, a), (second, b)):
            start = time.perf_counter()
            fn()
            store.append(time.perf_counter() - start)
    return spread(a), spread(b), spread([x / y for x, y in zip(a, b)])


def random_parameters(runs: int, seed: int = 0) -> np.ndarray:
    """(runs, parameters) vectors, each but g uniform within ±20 % of nominal."""
    nominal = generated.parameter_vector(scenarios.design_parameters())
    scale = np.random.default_rng(seed).uniform(0.8, 1.2, (runs, nominal.size))
    scale[:, parameters.NAMES.index("g")] = 1.0
    return nominal * scale


def batch_ours(p: np.ndarray, duration: float, threads: int) -> cloop.Batch:
    gains = runtime.controller_gains("backstepping")
    x0 = np.tile(X0, (len(p), 1))
    return cloop.run_batch(x0, p, *_zero_references(duration), SETTINGS, gains, threads=threads)


def batch_floor(p: np.ndarray, duration: float, threads: int) -> int:
    """The floor over the same batch (ctypes releases the GIL, so threads run in parallel)."""
    kp, ky = backstepping_coefficients()
    n = samples(duration)
    with ThreadPoolExecutor(threads) as pool:
        runs = pool.map(lambda q: run_floor(q, kp, ky, X0, n), p)
        return sum(not fell for _, _, fell in runs)


def _verdict(holds: bool, quick: bool = False) -> str:
    if quick:
        return "not judged (--quick: 1 s runs)"
    return "holds" if holds else "MISSED"


def measure(quick: bool) -> dict:
    """This benchmark's figures (``quick``: 1 s runs, few repetitions)."""
    duration, repeats, pairs, runs = (1.0, 1, 3, 40) if quick else (10.0, 5, 21, 1000)
    n = samples(duration)
    functions = lambdified()
    ours_c(0.01)  # compile and load once, outside the timings
    ours_python(0.01, "casadi")
    ours_python(0.01, "c")
    kp, ky = backstepping_coefficients()
    p, gains = _nominal()
    prepared = cloop.PreparedRun(X0, *_zero_references(duration), SETTINGS, p, gains)

    def floor():
        return run_floor(p, kp, ky, X0, n)

    floor()  # compile and load once, outside the timings
    ours_raw, floor_time, ratio = paired(prepared, floor, pairs)
    baseline_repeats = 1 if quick else 3
    sympy_loop, control_loop = sympy_baseline(functions), python_control_baseline(functions)
    paths = {
        "(a) our C loop, raw call": (ours_raw, None),
        "(a) our C loop, `cloop.run`": (None, lambda d: ours_c(d, (p, gains))),
        "(b) our Python runtime, CasADi": (None, lambda d: ours_python(d, "casadi", (p, gains))),
        "(b) our Python runtime, C backend": (None, lambda d: ours_python(d, "c", (p, gains))),
        "(c) SymPy lambdify + Python RK4": (None, sympy_loop),
        "(d) python-control `input_output_response`": (None, control_loop),
        "(e) hand-written C (the floor)": (
            floor_time,
            lambda d: run_floor(p, kp, ky, X0, samples(d))[0],
        ),
    }
    slow = ("(c)", "(d)")
    reference = state_after(ours_c)
    scale = np.maximum(np.abs(reference), 1e-3)
    measured_paths = {}
    for name, (measured, path) in paths.items():
        if measured is None:
            count = baseline_repeats if name.startswith(slow) else repeats
            measured = timed(lambda path=path: path(duration), count)[:3]
        check = path or (lambda d: prepared_state(d, p, gains))
        error = float(np.max(np.abs(state_after(check) - reference) / scale))
        measured_paths[name] = {"wall": measured, "state_error": error}
    workers = os.cpu_count() or 1
    p_runs = random_parameters(runs)
    batch_repeats = 1 if quick else 3
    ours = timed(lambda: batch_ours(p_runs, duration, workers), batch_repeats)
    return {
        "quick": quick,
        "duration": duration,
        "repeats": repeats,
        "baseline_repeats": baseline_repeats,
        "pairs": pairs,
        "paired_ratio": ratio,
        "paths": measured_paths,
        "batch": {
            "runs": runs,
            "workers": workers,
            "ours": ours[:3],
            "upright": int((~ours[3].fell).sum()),
            "simulated": float(ours[3].done.sum() / (runs * samples(duration))),
            "floor_one": timed(lambda: batch_floor(p_runs, duration, 1), batch_repeats),
            "floor_all": timed(lambda: batch_floor(p_runs, duration, workers), batch_repeats),
        },
    }


def section(data: dict) -> str:
    """This benchmark's part of docs/benchmarks.md."""
    quick, duration, paths = data["quick"], data["duration"], data["paths"]
    ours_raw = paths["(a) our C loop, raw call"]["wall"]
    lines = [
        "## Closed loop (exact plant, backstepping pitch + yaw, RK4, 1 kHz)",
        "",
        f"{duration:g} s simulated from ψ0 = {X0[1]} rad, φ0 = {X0[4]} rad, one RK4 step per",
        f"sample; medians of {data['repeats']} runs ((c), (d): {data['baseline_repeats']}), "
        "min-max in brackets;",
        f"(a, raw) and (e) from {data['pairs']} paired, alternating runs. Last column: the "
        "largest over",
        "the 8 states [x, X, Y] after 1 s of |state − (a)'s| / max(|(a)'s|, 1e-3).",
        "",
        "| path | wall [s] | × (a, raw) | simulated s per wall s | state at 1 s vs (a) |",
        "|---|---|---|---|---|",
    ]
    for name, entry in paths.items():
        med, lo, hi = entry["wall"]
        lines.append(
            f"| {name} | {med:.4f} ({lo:.4f}-{hi:.4f}) | {med / ours_raw[0]:.1f} | "
            f"{duration / med:.0f} | {entry['state_error']:.1e} |"
        )
    sympy_wall = paths["(c) SymPy lambdify + Python RK4"]["wall"][0]
    raw_speedup = sympy_wall / ours_raw[0]
    run_speedup = sympy_wall / paths["(a) our C loop, `cloop.run`"]["wall"][0]
    speedup_holds = min(raw_speedup, run_speedup) >= 150
    ratio = data["paired_ratio"]
    lines += [
        "",
        f"- (a, raw) / (e), paired: median {ratio[0]:.2f} (min-max {ratio[1]:.2f}-{ratio[2]:.2f});"
        f" target ≤ 1.2: {_verdict(ratio[0] <= 1.2, quick)}.",
        f"- (c) / (a): {raw_speedup:.0f}× for the raw call, {run_speedup:.0f}× for `cloop.run`"
        f" (with its Python set-up); target ≥ 150×: {_verdict(speedup_holds, quick)}.",
    ]
    batch = data["batch"]
    runs, workers, ours = batch["runs"], batch["workers"], batch["ours"]
    one, every = batch["floor_one"], batch["floor_all"]
    verdict = f"{_verdict(ours[0] < 0.25, quick)} ({ours[0]:.3f} s)."
    lines += [
        "",
        f"### Batch: {runs} runs of {duration:g} s, parameters (but g) uniform within ±20 %",
        "",
        "| path | wall [s] | upright |",
        "|---|---|---|",
        f"| `cloop.run_batch`, {workers} threads | {ours[0]:.3f} ({ours[1]:.3f}-{ours[2]:.3f}) "
        f"| {batch['upright']}/{runs} |",
        f"| floor, 1 thread | {one[0]:.3f} ({one[1]:.3f}-{one[2]:.3f}) | {one[3]}/{runs} |",
        f"| floor, {workers} threads | {every[0]:.3f} ({every[1]:.3f}-{every[2]:.3f}) | "
        f"{every[3]}/{runs} |",
        f"| (c) SymPy lambdify + Python RK4, 1 core, from its run above × {runs} | "
        f"{runs * sympy_wall:.0f} (not run) | — |",
        "",
        f"Batch throughput: {runs * duration / ours[0]:.0f} simulated s per wall s, "
        f"{runs * sympy_wall / ours[0]:.0f}× the SymPy baseline's.",
        "",
        f"The runs that fall stop there: {100 * batch['simulated']:.1f} % of the samples are"
        " simulated (the same runs fall in every path).",
        "",
        f"Target < 0.25 s on both cores (1000 runs of 10 s): {verdict}",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    return section_main(measure, section, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
