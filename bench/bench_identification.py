"""Identification benchmark: the wall time of a fit, what it recovers, and how often its
intervals hold the truth.

The ``table-i`` robot (the "real" one) under the ``excitation`` scenario with the default
sensors (LQR on the Kalman filter, C loop), logged; ``identify`` from the ``paper``
guess with the truth's g (a builder measures g: held, a wrong one biases the fit), the
fitted set of the identifiability analysis, multiple shooting with 20 ms intervals,
IPOPT. The figures: wall time and iterations on a 30 s log, each determined
combination's error against the truth; then over 50 seeded repetitions of a 4 s log,
the share whose 95 % interval covers the truth.

Part of ``make bench``; ``python bench/bench_identification.py [--quick]`` prints this
section alone (``--quick``: a 1 s log, which stands for the repetitions too).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from bench_codegen import section_main

from twr_symbolic import generated, parameters, runtime
from twr_symbolic.identification import identify
from twr_symbolic.runtime import cloop
from twr_symbolic.runtime import log as logs
from twr_symbolic.studies import scenarios

TRUTH, GUESS = "table-i", "paper"
REPETITIONS, REPEATED_DURATION = 50, 4.0


def _fit(duration: float, seed: int, tmp: Path):
    """(the fit, the truth's ratios, wall time) of a log of ``duration`` s."""
    truth = parameters.load(TRUTH)
    settings = runtime.LoopSettings(
        controller="lqr", estimator="kalman", sensors=runtime.Sensors(seed=seed)
    )
    n = round(duration / settings.sample_period)
    t = np.arange(n) * settings.sample_period
    yd, phid = scenarios.references("excitation", t, generated.robot().as_dict())
    run = cloop.run(np.zeros(6), yd, phid, settings, truth, runtime.controller_gains("lqr"))
    p_true = generated.parameter_vector(truth)
    path = logs.write(tmp / f"run_{seed}.csv",
                      logs.from_run(run, settings, p_true, parameters=GUESS))  # fmt: skip
    start = time.perf_counter()
    _, result, _ = identify.identify(path, parameters.load(GUESS).replace(g=truth.g))
    wall = time.perf_counter() - start
    k_true = np.array(generated.load("twr_lumped_parameters_exact")(p_true)).ravel()
    return result, k_true[result.ratio_indices] / k_true[result.reference], wall


def measure(quick: bool) -> dict:
    """One fit of a 30 s log (``quick``: 1 s), then the repetitions."""
    duration = 1.0 if quick else 30.0
    repetitions, repeated = (1, 1.0) if quick else (REPETITIONS, REPEATED_DURATION)
    with tempfile.TemporaryDirectory() as tmp:
        result, truth_ratios, wall = _fit(duration, 3, Path(tmp))
        covered, errors = [], []
        for seed in range(1000, 1000 + repetitions):
            # --quick: the one fit stands for the repetition too (the same figures' code)
            repeat, repeat_truth, _ = (
                (result, truth_ratios, wall) if quick else _fit(repeated, seed, Path(tmp))
            )
            bounds = repeat.ratio_interval()
            covered.append((bounds[:, 0] <= repeat_truth) & (repeat_truth <= bounds[:, 1]))
            errors.append(np.abs(repeat.ratios() / repeat_truth - 1))
    interval = result.ratio_interval()
    return {
        "repetitions": repetitions,
        "repeated_duration": repeated,
        "coverage": np.mean(covered, axis=0).tolist(),
        "median_error": np.median(errors, axis=0).tolist(),
        "max_error": np.max(errors, axis=0).tolist(),
        "duration": duration,
        "wall": wall,
        "iterations": result.iterations,
        "status": result.status,
        "names": [result.k_names[i] for i in result.ratio_indices],
        "reference": result.k_names[result.reference],
        "error": (result.ratios() / truth_ratios - 1).tolist(),
        "half_width": ((interval[:, 1] - interval[:, 0]) / 2 / result.ratios()).tolist(),
        "covered": ((interval[:, 0] <= truth_ratios) & (truth_ratios <= interval[:, 1])).tolist(),
    }


def section(data: dict) -> str:
    """This benchmark's part of docs/benchmarks.md."""
    lines = [
        "## Identification (a fit from a log)",
        "",
        f"`identify` on a {data['duration']:g} s log of the table-i robot under the "
        "excitation (default sensors), from the paper guess with the truth's g: "
        f"{data['wall']:.1f} s wall time ({data['status']}; a first fit of the first "
        f"{identify.WARM_UP:g} s, then the whole log: {data['iterations']} iterations in "
        "the last), on one machine's two cores.",
        "",
        "| combination | error against the truth | 95 % half-width | covered |",
        "|---|---|---|---|",
    ]
    for name, error, width, covered in zip(data["names"], data["error"], data["half_width"],
                                           data["covered"]):  # fmt: skip
        if width < 1e-12:
            continue  # fixed by the measured parameters
        lines.append(f"| {name} / {data['reference']} | {100 * error:+.2f} % | "
                     f"{100 * width:.2f} % | {'yes' if covered else 'no'} |")  # fmt: skip
    lines += [
        "",
        f"Over {data['repetitions']} seeded repetitions of a {data['repeated_duration']:g} s "
        "log (the same robots and excitation, the sensors' noise drawn anew): the share of "
        "runs whose 95 % interval covers the truth, and the errors.",
        "",
        "| combination | covered | median error | largest error |",
        "|---|---|---|---|",
    ]
    for name, width, share, median, largest in zip(
        data["names"], data["half_width"], data["coverage"], data["median_error"],
        data["max_error"],
    ):  # fmt: skip
        if width < 1e-12:
            continue  # fixed by the measured parameters
        lines.append(f"| {name} / {data['reference']} | {share:.2f} | {100 * median:.2f} % | "
                     f"{100 * largest:.2f} % |")  # fmt: skip
    lines += ["", "No target for the time; the recovery goal: within 2 %, the coverage goal "
              "at least 0.90.", ""]  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    return section_main(measure, section, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
