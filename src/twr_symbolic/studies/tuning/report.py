"""A tuning's result as text, as the robot file ``regenerate`` takes, and as a figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ... import outputs, parameters
from ...runtime import artefacts
from .search import Evaluation, TuneResult, wilson

__all__ = ["figure", "robot_file", "text"]


def _share(row: dict, field: str) -> str:
    low, high = wilson(row[field], row["runs"])
    return f"{row[field] * 100:.1f} % [{low * 100:.1f}, {high * 100:.1f}]"


def _peak(row: dict) -> str:
    peak = row["peak_voltage_p95"]
    return "—" if peak is None else f"{peak:.2f}"


def _gains(evaluation: Evaluation) -> str:
    return "; ".join(
        f"{name} {', '.join(f'{v:.4g}' for v in values)}"
        for name, values in evaluation.design.items()
        if isinstance(values, list)
    )


def text(result: TuneResult) -> str:
    """The default against the tuned gains, on the tuning robots and on the held-out
    ones: the shares upright and settled (with their 95 % Wilson intervals) and the
    95th percentile of the peak voltage, per scenario."""
    s = result.settings
    lines = [
        f"tune: {s.controller} on the {s.estimator} estimator, {s.robots} robots "
        f"(seed {s.seed}), {result.evaluations} candidates in {len(result.progress)} "
        f"generations, {result.seconds:.1f} s",
        "uncertainty: " + "; ".join(s.uncertainty.describe()),
        f"default gains: {_gains(result.default)}",
        f"tuned gains:   {_gains(result.tuned)}",
        f"score J (lower is better): default {result.default.score:.4f}, "
        f"tuned {result.tuned.score:.4f}",
        "",
        "| robots | scenario | gains | upright [95 % CI] | settled [95 % CI] | peak |v| p95 [V] |",
        "|---|---|---|---|---|---|",
    ]
    groups = [(f"tuning ({s.robots})", result.default, result.tuned)]
    if result.held_out_tuned is not None:
        groups.append((f"held out ({s.held_out})", result.held_out_default,
                       result.held_out_tuned))  # fmt: skip
    for label, default, tuned in groups:
        for name, evaluation in (("default", default), ("tuned", tuned)):
            for row in evaluation.rows:
                lines.append(
                    f"| {label} | {row['scenario']} | {name} | {_share(row, 'upright')} | "
                    f"{_share(row, 'settled')} | {_peak(row)} |"
                )
    return "\n".join(lines) + "\n"


def robot_file(result: TuneResult, directory=None) -> str:
    """The design's robot with the tuned gains as its ``[design]``: every parameter as
    the artefacts record it, their hardware tables, and ``[tuning]`` (the statistics,
    which a robot file's reader ignores). ``regenerate --params`` takes it."""
    robot = artefacts.robot(directory)
    values = robot.as_dict()
    s = result.settings
    lines = [
        f"# Tuned by twr-symbolic tune: {s.controller} gains for {robot.label}, over "
        f"{s.robots} robots drawn from {s.uncertainty.source}.",
        "",
        "[parameters]",
        *(f"{name} = {values[name]!r}" for name in parameters.NAMES),
    ]
    tables = artefacts.hardware(directory).tables()
    design = ["", f"[{parameters.DESIGN_TABLE}]"]
    design += [f"{key} = {json.dumps(value)}" for key, value in result.tuned.design.items()]
    statistics = [
        "",
        f"# The search's statistics; a robot file's reader ignores [{parameters.TUNING_TABLE}].",
        f"[{parameters.TUNING_TABLE}]",
        f"controller = {json.dumps(s.controller)}",
        f"estimator = {json.dumps(s.estimator)}",
        f"uncertainty = {json.dumps(s.uncertainty.source)}",
        f"runs = {s.robots}",
        f"held_out = {s.held_out}",
        f"seed = {s.seed}",
        f"score_default = {result.default.score!r}",
        f"score_tuned = {result.tuned.score!r}",
    ]
    checked = result.held_out_tuned or result.tuned
    for name, evaluation in (("default", result.held_out_default or result.default),
                             ("tuned", checked)):  # fmt: skip
        for row in evaluation.rows:
            low, high = wilson(row["upright"], row["runs"])
            statistics.append(
                f"{name}_{row['scenario']} = {{ upright = {row['upright']!r}, "
                f"upright_interval = [{low!r}, {high!r}], settled = {row['settled']!r} }}"
            )
    return "\n".join(lines) + "\n" + tables + "\n".join(design + statistics) + "\n"


def figure(result: TuneResult, path: str | Path) -> Path:
    """The default against the tuned gains on the held-out robots (else the tuning
    ones): the shares upright per scenario with their 95 % intervals, the peak voltage
    and settling time distributions, and the search's best score by generation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    s = result.settings
    default = result.held_out_default or result.default
    tuned = result.held_out_tuned or result.tuned
    robots = s.held_out if result.held_out_tuned is not None else s.robots
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    ax = axes[0, 0]
    x = np.arange(len(s.scenarios))
    for offset, (name, evaluation) in zip((-0.2, 0.2), (("default", default), ("tuned", tuned))):
        shares = np.array([row["upright"] for row in evaluation.rows])
        bounds = np.array([wilson(row["upright"], row["runs"]) for row in evaluation.rows])
        ax.bar(x + offset, shares * 100, 0.38, label=name,
               yerr=np.abs(bounds.T * 100 - shares * 100), capsize=4)  # fmt: skip
    ax.set_xticks(x, s.scenarios)
    ax.set_ylabel("upright [% of robots]")
    ax.set_ylim(0, 105)
    ax.set_title(f"upright, {robots} held-out robots (95 % intervals)")
    ax.legend(loc="lower right")
    panels = ((axes[0, 1], "peak_voltages", "peak |v| of the upright runs [V]"),
              (axes[1, 0], "settling_times", "settling time of the settled runs [s]"))  # fmt: skip
    for ax, field, unit in panels:
        for name, evaluation in (("default", default), ("tuned", tuned)):
            values = (
                np.concatenate(getattr(evaluation, field)) if getattr(evaluation, field) else []
            )
            if len(values):
                ax.hist(values, bins=40, alpha=0.6, label=f"{name} ({len(values)} runs)")
        ax.set_xlabel(unit)
        ax.set_ylabel("runs")
        ax.set_title(unit.split(" of ")[0] + ", all scenarios")
        ax.legend()
    ax = axes[1, 1]
    if result.progress:
        ax.plot(np.arange(1, len(result.progress) + 1), result.progress, "o-", label="best so far")
        ax.axhline(result.default.score, color="grey", ls="--", label="default")
        ax.legend()
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_xlabel("generation")
    ax.set_ylabel("score J (lower is better)")
    ax.set_title(f"the search ({s.robots} tuning robots)")
    fig.suptitle(f"tune: {s.controller} on the {s.estimator} estimator, designed for "
                 f"{result.robot['designed_for']['source']}")  # fmt: skip
    fig.tight_layout()
    try:
        return outputs.write_figure(fig, Path(path))
    finally:
        plt.close(fig)
