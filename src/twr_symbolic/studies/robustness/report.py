"""The robustness study written out: its summary as Markdown, its runs as histograms."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ... import outputs
from .study import STEADY_STATE_TAIL, RobustnessSettings, StudyResult, summary_table

__all__ = ["figure", "figures", "markdown"]


def _cells(row: dict, field: str, percentiles, fmt: str) -> list[str]:
    values = (row[f"{field}_p{q}"] for q in percentiles)
    return ["—" if value is None else fmt.format(value) for value in values]


def markdown(result: StudyResult) -> str:
    """The summary as a Markdown table, headed by the study's settings."""
    left_out = (
        [
            f"{len(result.left_out)} of {result.settings.runs} samples are left out: their "
            f"perturbed inertias are no rigid body's, which the {result.settings.plant} "
            "plant cannot model.",
            "",
        ]
        if result.left_out
        else []
    )
    lines = [
        f"# Robustness: {_title(result.settings)}",
        "",
        _designed(result) + ".",
        "",
        *left_out,
        "| scenario | controller | upright | settled | settling [s] median (5–95 %) "
        "| ss error [rad] median / p95 | RMS error [rad] median / p95 "
        "| peak [V] median / p95 / max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in summary_table(result):
        p5, p50, p95 = _cells(row, "settling_time", (5, 50, 95), "{:.3f}")
        settling = "—" if p50 == "—" else f"{p50} ({p5}–{p95})"
        lines.append(
            f"| {row['scenario']} | {row['controller']} | {100 * row['upright']:.1f} % "
            f"| {100 * row['settled']:.1f} % | {settling} | "
            + " | ".join(
                " / ".join(_cells(row, field, qs, fmt))
                for field, qs, fmt in (
                    ("steady_state_error", (50, 95), "{:.2e}"),
                    ("rms_error", (50, 95), "{:.2e}"),
                    ("peak_voltage", (50, 95, 100), "{:.2f}"),
                )
            )
            + " |"
        )
    tail = f"{100 * STEADY_STATE_TAIL:g} %"
    lines += [
        "",
        "Per run, on the tracked signal (ψ for balance, the flat-output error for sine);",
        "percentiles over the upright runs (settling: the settled ones), — where none is:",
        "",
        "- upright: |ψ| ≤ π/2 throughout the run.",
        f"- settled: inside the 2 % band over the last {tail} of the run.",
        "- settling time [s]: the last time the signal is outside its 2 % band.",
        f"- ss error [rad]: mean |error| over the last {tail} of the run.",
        "- RMS error [rad]: root mean square of the error over the run.",
        "- peak [V]: max |v_l|, |v_r| over the run.",
    ]
    return "\n".join(lines) + "\n"


def _designed(result: StudyResult) -> str:
    designed = result.robots["designed_for"]
    differences = result.robots.get("hardware")
    other = f"; the loops differ from its hardware: {'; '.join(differences)}" if differences else ""
    return (
        f"controllers designed for {designed['source']} ({designed['parameter_hash'][7:19]}); "
        f"each plant that robot, perturbed{other}"
    )


def _title(s: RobustnessSettings) -> str:
    if s.estimator == "none":
        encoders = (
            "exact encoders" if s.encoder_counts is None else f"{s.encoder_counts} counts/rev"
        )
        sensing = f"true state, gyro σ = {s.gyro_noise:g} rad/s, {encoders}"
    else:
        counts = s.imu.encoder_counts if s.encoder_counts is None else s.encoder_counts
        sensing = f"{s.estimator} estimator on the simulated IMU and {counts} counts/rev encoders"
    return (
        f"{s.runs} samples (seed {s.seed}), ±{100 * s.mismatch:g} % plant mismatch, "
        f"{sensing}, delay {s.delay} sample{'' if s.delay == 1 else 's'}, {s.plant} plant, "
        f"h = {1e3 * s.sample_period:g} ms, ±{s.v_max:g} V"
    )


def figures(result: StudyResult, out_dir: str | Path) -> list[Path]:
    """Write :func:`figure` of each scenario into ``out_dir``:
    ``robustness_<scenario>_<tag>.png``, the tag 8 hex digits of a hash of the study's
    settings and robots, so that studies of other options do not overwrite each other."""
    out_dir = outputs.check_folder(out_dir)
    tag = outputs.options_tag({"settings": dataclasses.asdict(result.settings),
                               "robots": _designed(result)})  # fmt: skip
    return [
        outputs.write_figure(figure(result, scenario), out_dir / f"robustness_{scenario}_{tag}.png")
        for scenario in result.settings.scenarios
    ]


def figure(result: StudyResult, scenario: str):
    """Histograms of one scenario's runs, controllers overlaid (a Matplotlib ``Figure``).

    Three panels: settling time (settled runs), steady-state error (upright runs,
    logarithmic bins) and peak voltage (upright runs); the legend gives each
    controller's upright and settled fractions; a panel without runs says so.
    """
    # A bare Figure renders without pyplot, so no backend is switched under a notebook.
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    rows = {(r["scenario"], r["controller"]): r for r in summary_table(result)}
    panels = (
        ("settling_time", "settled", "settling time [s]", False),
        ("steady_state_error", "upright", "steady-state error [rad]", True),
        ("peak_voltage", "upright", "peak voltage [V]", False),
    )
    fig = Figure(figsize=(12, 3.6))
    axes = fig.subplots(1, 3)
    for ax, (field, over, label, logarithmic) in zip(axes, panels):
        values = {
            c: np.array(
                [getattr(r, field) for r in result.select(c, scenario) if getattr(r, over)],
                dtype=float,
            )
            for c in result.settings.controllers
        }
        everything = np.concatenate(list(values.values()))
        bins = _bins(everything, logarithmic)
        for controller, v in values.items():
            row = rows[scenario, controller]
            ax.hist(
                v, bins=bins, alpha=0.6,
                label=f"{controller}: upright {100 * row['upright']:.1f} %, "
                f"settled {100 * row['settled']:.1f} %",  # as the table gives them
            )  # fmt: skip
        ax.set(xlabel=label, ylabel="runs", xscale="log" if logarithmic else "linear")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts of runs
        if not len(everything):
            ax.set(xticks=[], yticks=[])  # no axis to read, so none is drawn
            ax.text(0.5, 0.5, f"no data: no run {over}", transform=ax.transAxes,
                    ha="center", va="center", color="0.4")  # fmt: skip
        elif logarithmic:
            _log_ticks(ax.xaxis, everything)
        else:
            ax.xaxis.set_major_locator(MaxNLocator(nbins=6))
    axes[0].legend(loc="upper right", fontsize="small")
    fig.suptitle(f"{scenario}: {_title(result.settings)}\n{_designed(result)}", fontsize="small")
    fig.tight_layout()
    return fig


def _log_ticks(axis, values: np.ndarray) -> None:
    """Labels at 1, 2 and 5 per decade over a narrow range, else at the decades only:
    the minor ticks stay unlabelled, so no labels overlap."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    positive = values[np.isfinite(values) & (values > 0)]
    decades = np.log10(positive.max() / positive.min()) if len(positive) else 0.0
    subs = (1.0, 2.0, 5.0) if decades < 2 else (1.0,)
    axis.set_major_locator(LogLocator(subs=subs, numticks=12))
    axis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    axis.set_minor_formatter(NullFormatter())


def _bins(values: np.ndarray, logarithmic: bool) -> np.ndarray | int:
    """Shared bins for the controllers' histograms (30, log-spaced on request)."""
    values = values[np.isfinite(values) & (values > 0 if logarithmic else True)]
    if len(values) == 0 or values.min() == values.max():
        return 30
    if logarithmic:
        return np.geomspace(values.min(), values.max(), 31)
    return np.linspace(values.min(), values.max(), 31)
