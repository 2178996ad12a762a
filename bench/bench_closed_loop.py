"""Closed-loop benchmark (issue 6, first part): exact plant + backstepping pitch and yaw,
10 s at 1 kHz with RK4, through

(a) our plain-C loop (``engine="c"``), (b) our Python runtime over the generated
functions, (c) the plain SymPy way: ``lambdify`` (with CSE) of the same symbolic plant
and laws and a Python RK4 loop; and a batch of runs with randomized parameters on
all cores through (a). The final states are checked to agree.

Still missing (issue 6): python-control's ``input_output_response`` and the
hand-written C floor. Run with ``python bench/bench_closed_loop.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import sympy as sp
from bench_codegen import machine

from twr_symbolic import design, mechanics, parameters, runtime, scenarios
from twr_symbolic.linearization import PITCH_STATE, YAW_STATE

ROOT = Path(__file__).resolve().parents[1]
PSI0 = 0.1


def sympy_baseline():
    """What a user would write without twr-symbolic's export: lambdify + a Python RK4.

    Returns the loop as a function of the duration (the lambdify set-up is not timed).
    """
    params = parameters.load("paper")
    d = design.design_controllers(params)
    p_symbols = [parameters.SYMBOLS[k] for k in parameters.NAMES]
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
    p = list(params.as_vector())
    h, substeps = runtime.DEFAULT_SAMPLE_PERIOD, runtime.DEFAULT_SUBSTEPS
    dt, zero5, zero3 = h / substeps, [0.0] * 5, [0.0] * 3
    v_max = runtime.DEFAULT_V_MAX

    def loop(duration: float) -> np.ndarray:
        x = [0.0, PSI0, 0.0, 0.0, 0.0, 0.0]
        for _ in range(round(duration / h)):
            u1, u2 = pitch(x[:4], zero5), yaw(x[4:], zero3)
            v = [min(max((u1 - u2) / 2, -v_max), v_max), min(max((u1 + u2) / 2, -v_max), v_max)]
            for _ in range(substeps):
                k1 = plant(x, v, p)
                k2 = plant([a + dt / 2 * b for a, b in zip(x, k1)], v, p)
                k3 = plant([a + dt / 2 * b for a, b in zip(x, k2)], v, p)
                k4 = plant([a + dt * b for a, b in zip(x, k3)], v, p)
                x = [
                    a + dt / 6 * (b + 2 * c + 2 * e + f) for a, b, c, e, f in zip(x, k1, k2, k3, k4)
                ]
        return np.array(x)

    return loop


def ours(engine: str, duration: float, backend: str = "casadi") -> np.ndarray:
    run = scenarios.simulate(
        "balance", "backstepping", "exact", psi0=PSI0, duration=duration, engine=engine,
        backend=backend,
    )  # fmt: skip
    return run.trajectory.x[-1]


def _batch_chunk(args) -> int:
    seeds, duration = args
    nominal = scenarios.design_parameters()
    upright = 0
    for seed in seeds:
        rng = np.random.default_rng(seed)
        p = nominal * rng.uniform(0.8, 1.2, nominal.size)
        run = scenarios.simulate(
            "balance", "backstepping", "exact", psi0=PSI0, duration=duration, engine="c", params=p
        )
        upright += run.trajectory.status == "ok"
    return upright


def batch(runs: int, duration: float, workers: int) -> tuple[float, int]:
    chunks = [(range(i, runs, workers), duration) for i in range(workers)]
    start = time.perf_counter()
    with ProcessPoolExecutor(workers) as pool:
        upright = sum(pool.map(_batch_chunk, chunks))
    return time.perf_counter() - start, upright


def timed(fn, repeats: int):
    samples, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples), min(samples), max(samples), result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1 s runs, few repetitions")
    parser.add_argument(
        "--output", type=Path, default=ROOT / "docs" / "benchmarks" / "closed_loop.md"
    )
    args = parser.parse_args(argv)
    duration, repeats, runs = (1.0, 1, 8) if args.quick else (10.0, 5, 1000)
    ours("c", 0.01)  # compile and load once, outside the timings
    ours("python", 0.01)
    baseline = sympy_baseline()
    rows = {
        "(a) our C loop": timed(lambda: ours("c", duration), repeats),
        "(b) our Python runtime, CasADi": timed(lambda: ours("python", duration), repeats),
        "(b) our Python runtime, C backend": timed(lambda: ours("python", duration, "c"), repeats),
        "(c) SymPy lambdify + Python RK4": timed(lambda: baseline(duration), 1),
    }
    floor = rows["(a) our C loop"][0]
    reference = rows["(a) our C loop"][3]
    lines = [
        "# Benchmark: closed loop (exact plant, backstepping pitch + yaw, RK4, 1 kHz)",
        "",
        f"Machine: {machine()}.",
        f"Command: `make bench` (bench/bench_closed_loop.py), {time.strftime('%Y-%m-%d')}.",
        f"{duration:g} s simulated from ψ0 = {PSI0} rad; medians of {repeats} runs (min-max).",
        "",
        "| path | wall [s] | × (a) | simulated s per wall s | max |final state − (a)| |",
        "|---|---|---|---|---|",
    ]
    for name, (med, lo, hi, final) in rows.items():
        lines.append(
            f"| {name} | {med:.4f} ({lo:.4f}-{hi:.4f}) | {med / floor:.1f} | "
            f"{duration / med:.0f} | {np.abs(final - reference).max():.1e} |"
        )
    workers = os.cpu_count() or 1
    wall, upright = batch(runs, duration, workers)
    lines += [
        "",
        f"Batch: {runs} runs of {duration:g} s, parameters uniform in ±20 % (seeded), "
        f"{workers} processes over (a): {wall:.2f} s wall, {upright}/{runs} stayed upright.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.quick:
        args.output.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
