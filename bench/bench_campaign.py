"""Campaign benchmark: the C batch as tasks of Dask distributed, against the C batch alone.

``bench_closed_loop``'s batch (backstepping, exact plant, RK4, 1 kHz, every parameter
but g uniform within ±20 %) through ``campaign.run_batch`` on a LocalCluster of 1 and 2
worker processes (blocks of ``campaign.BLOCK`` runs a task; the cluster started once,
before the timing, its start-up timed alone), against ``cloop.run_batch`` on 1 and 2
threads of this process: the throughput in simulated robot-seconds per wall second,
the overhead of a task (a campaign of one-sample runs, one run a task), and a campaign
of 10⁵ runs of 10 s on 2 workers. Every campaign's result is the batch's, run for run.

Part of ``make bench``; ``python bench/bench_campaign.py [--quick]`` prints this
section alone.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import time

import numpy as np
from bench_closed_loop import SETTINGS, X0, random_parameters
from bench_codegen import section_main, spread

from twr_symbolic import layout, runtime
from twr_symbolic.runtime import cloop
from twr_symbolic.studies import campaign

#: The goal: a campaign on the machine's workers within 10 % of the batch on its cores.
GOAL = 1.10


def _batch_inputs(runs: int, duration: float, seed: int = 0):
    n = round(duration / layout.DEFAULT_SAMPLE_PERIOD)
    p = random_parameters(runs, seed)
    return (np.tile(X0, (runs, 1)), p, np.zeros((n, 5)), np.zeros((n, 3)), SETTINGS,
            runtime.controller_gains("backstepping"))  # fmt: skip


def _timed(call, repeats: int) -> tuple[list[float], object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = call()
        times.append(time.perf_counter() - start)
    return times, result


def measure(quick: bool) -> dict:
    runs, duration, repeats = (128, 1.0, 1) if quick else (1000, 10.0, 7)
    large = 0 if quick else 100_000
    inputs = _batch_inputs(runs, duration)
    reference = cloop.run_batch(*inputs, threads=1)  # compiled once
    out: dict = {"runs": runs, "duration": duration, "repeats": repeats, "block": campaign.BLOCK}
    engines = {workers: campaign.Dask(workers=workers) for workers in (1, 2)}
    with contextlib.ExitStack() as stack:
        for workers, engine in engines.items():
            start = time.perf_counter()
            stack.enter_context(campaign.session(engine))
            out[f"startup_{workers}"] = time.perf_counter() - start
            campaign.run_batch(*inputs, engine=engine)  # the folder to the workers: warm
        calls = {
            **{f"batch_{t}": functools.partial(cloop.run_batch, *inputs, threads=t)
               for t in (1, 2)},
            **{f"campaign_{w}": functools.partial(campaign.run_batch, *inputs, engine=e)
               for w, e in engines.items()},
        }  # fmt: skip
        times: dict[str, list[float]] = {name: [] for name in calls}
        for _ in range(repeats):  # interleaved: the machine drifts
            for name, call in calls.items():
                start = time.perf_counter()
                result = call()
                times[name].append(time.perf_counter() - start)
                if not (
                    np.array_equal(result.fell, reference.fell)
                    and np.array_equal(result.final_states, reference.final_states)
                ):
                    raise AssertionError(f"{name} did not give the batch's result")  # fmt: skip
        out.update({name: spread(t) for name, t in times.items()})
        out["ratio_2"] = spread([c / b for c, b in zip(times["campaign_2"], times["batch_2"])])
        # A task's overhead: one-sample runs, one a task.
        tiny = dataclasses.replace(engines[1], block=1)  # the 1-worker cluster
        few = _batch_inputs(64, layout.DEFAULT_SAMPLE_PERIOD)
        campaign.run_batch(*few, engine=tiny)
        overhead, _ = _timed(lambda: campaign.run_batch(*few, engine=tiny), repeats)
        out["task_overhead"] = spread([t / 64 for t in overhead])
        if large:
            big = _batch_inputs(large, 10.0, seed=1)
            start = time.perf_counter()
            result = campaign.run_batch(*big, engine=engines[2])
            out["large"] = {"runs": large, "duration": 10.0, "wall": time.perf_counter() - start,
                            "fell": int(result.fell.sum())}  # fmt: skip
    return out


def section(data: dict) -> str:
    """This benchmark's part of docs/benchmarks.md."""
    runs, duration = data["runs"], data["duration"]
    simulated = runs * duration

    def row(name, times, goal="—"):
        med, lo, hi = times
        return (f"| {name} | {med:.3f} ({lo:.3f}-{hi:.3f}) | {simulated / med:,.0f} "
                f"| {goal} |")  # fmt: skip

    two = data["ratio_2"][0]
    verdict = "met" if two <= GOAL else "MISSED"
    goal = f"≤ {GOAL:.2f}× the batch on 2 threads: {two:.2f}× ({verdict})"
    lines = [
        "## Campaigns on Dask distributed (`studies.campaign`)",
        "",
        f"{runs} runs of {duration:g} s at 1 kHz (backstepping, exact plant, RK4, every "
        "parameter but g uniform within ±20 %), medians of "
        f"{data['repeats']} (min-max in brackets); a campaign in blocks of {data['block']} "
        "runs a task on a LocalCluster started before the timing; the engines' runs "
        "interleaved, the ratio taken pair by pair. Every campaign gave the batch's result, "
        "run for run (checked at each call).",
        "",
        "| engine | wall [s] | robot-seconds per second | goal |",
        "|---|---|---|---|",
        row("`cloop.run_batch`, 1 thread", data["batch_1"]),
        row("`cloop.run_batch`, 2 threads", data["batch_2"]),
        row("campaign, 1 worker", data["campaign_1"]),
        row("campaign, 2 workers", data["campaign_2"], goal),
        "",
        f"A LocalCluster starts in {data['startup_1']:.2f} s (1 worker), "
        f"{data['startup_2']:.2f} s (2 workers); a task costs "
        f"{1e3 * data['task_overhead'][0]:.1f} ms of overhead (one-sample runs, one a task).",
    ]
    large = data.get("large")
    if large:
        rate = large["runs"] * large["duration"] / large["wall"]
        per_worker = rate / 2
        lines += [
            "",
            f"A campaign of {large['runs']:,} runs of {large['duration']:g} s on 2 workers: "
            f"{large['wall']:.1f} s ({rate:,.0f} robot-seconds per second; "
            f"{large['fell']} fell).",
            "",
            f"On paper: 10⁷ runs of 10 s are 10⁸ robot-seconds, {1e8 / per_worker / 3600:.1f} "
            f"worker-hours at this machine's {per_worker:,.0f} a worker: "
            f"{1e8 / per_worker / 3600 / 32:.2f} h on 32 workers. A task of "
            f"{data['block']} runs of 10 s is ~{data['block'] * 10 / per_worker:.2f} s of work "
            f"against {1e3 * data['task_overhead'][0]:.0f} ms of overhead, and returns "
            "~5 kB (final states, samples, falls): the scheduler (a few thousand tasks a "
            "second) and the results' volume stay far from the bottleneck until thousands "
            "of workers; with metrics that need whole trajectories (the robustness study) "
            "the reduction runs on the workers, so what travels is still the metrics.",
        ]
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    return section_main(measure, section, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
