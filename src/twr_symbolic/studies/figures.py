"""Figures of closed-loop runs: what each scenario asks for, against what it got.

Every figure has the same parts: the tracked signal with its reference (dashed), the
tracking error (for ``balance``, whose reference is 0 and whose error is the signal
itself, the axle's travel instead), and both motors' voltages (v_l solid, v_r dashed)
with the ±v_max limit; ``xy`` shows the path in the plane against the reference path,
with its start and end marked. Every axis has a unit; the flat output is labelled
with its definition y = c·x in the design's coefficients; the title names the robot
the controllers were designed for and the plant's (``studies.robots``). Figures are
bare Matplotlib ``Figure`` objects: no pyplot, so no backend is switched under a
notebook.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from .. import layout, outputs
from . import robots, scenarios

__all__ = ["comparison_figure", "file_name", "flat_output_label", "run_figure"]

_PSI, _PHI = layout.STATE.index("psi"), layout.STATE.index("phi")
_FLAT = "flat output y = c·x [rad]"  # without the design's coefficients
#: The signal each scenario's figure shows: (label [unit], the reference's label,
#: the tracking error's label [unit]).
_SIGNAL = {
    "balance": ("pitch ψ [rad]", "ψ = 0", "axle travel X [m]"),
    "sine": (_FLAT, "y_d", "error y − y_d [rad]"),
    "yaw-ramp": ("yaw φ [rad]", "φ_d", "error φ − φ_d [rad]"),
    "xy": ("yaw φ [rad]", "φ_d", "error φ − φ_d [rad]"),
    "forward": (_FLAT, "y_d", "error y − y_d [rad]"),
    "excitation": (_FLAT, "y_d (multisine)", "error y − y_d [rad]"),
}
_TITLES = {
    "balance": "Balance from a tilt",
    "sine": "Figs. 2–3: sinusoid tracking of the flat output",
    "yaw-ramp": "Fig. 4: yaw ramp tracking",
    "xy": "Fig. 5: motion in the X–Y plane",
    "slope": "Balance on a slope",
    "step": "Forward into a step in the floor",
    "low-friction": "X–Y motion on a low-friction floor",
    "excitation": "Excitation for identify: multisines on the flat output and the heading",
}
_SYMBOLS = ("θ", "ψ", "θ̇", "ψ̇")  # the pitch state, in the order of c


def flat_output_label(flat: Sequence[float] | None) -> str:
    """``flat output y = 0.482 θ + ψ [rad]``: the axis label, with the design's
    coefficients c (:func:`twr_symbolic.studies.scenarios.flat_coefficients`) if given."""
    if flat is None:
        return _FLAT
    terms: list[str] = []
    for c, symbol in zip(flat, _SYMBOLS):
        if abs(c) <= 1e-9:
            continue
        sign = ("− " if c < 0 else "+ ") if terms else ("−" if c < 0 else "")
        size = "" if abs(abs(c) - 1) < 5e-4 else f"{abs(c):.3g} "
        terms.append(sign + size + symbol)
    return f"flat output y = {' '.join(terms)} [rad]"


def file_name(result: scenarios.Result, *extra) -> str:
    """``<scenario>_<controller>_<plant>_<estimator>_<tag>.png``: the tag, 8 hex digits
    of a hash of everything that made the run (its settings, start, length, robots and
    ``extra``), so that figures of other options do not overwrite each other."""
    s = result.settings
    tag = outputs.options_tag({
        "settings": dataclasses.asdict(s), "start": result.trajectory.x[0],
        "samples": len(result.trajectory.v), "robots": result.robots, "extra": list(extra),
    })  # fmt: skip
    return f"{result.scenario}_{s.controller}_{s.plant}_{s.estimator}_{tag}.png"


_WITH_PATH = ("xy", "forward")  # scenarios whose figure shows the path in the plane


def _signal(result: scenarios.Result) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t at the samples, the signal, its reference) of a run's scenario."""
    tr, n = result.trajectory, len(result.trajectory.v)
    t = tr.t[:n]
    scenario = scenarios.follows(result.scenario)
    if scenario == "balance":
        return t, tr.x[:n, _PSI], np.zeros(n)
    if scenario in ("sine", "forward", "excitation"):
        return t, tr.yd[:, 0] + result.tracked, tr.yd[:, 0]
    return t, tr.x[:n, _PHI], tr.phid[:, 0]


def _limits(ax, v_max: float) -> None:
    for sign, label in ((1, f"±v_max = {v_max:g} V"), (-1, None)):
        ax.axhline(sign * v_max, color="0.4", linestyle=":", linewidth=1, label=label)


def _end(result: scenarios.Result) -> str:
    tr = result.trajectory
    return "" if tr.status == "ok" else f", {tr.status} at {tr.fell_at:.3f} s"


def _panels(fig, scenario: str):
    if scenarios.follows(scenario) in _WITH_PATH:
        grid = fig.add_gridspec(3, 2, width_ratios=(1.1, 1))
        path = fig.add_subplot(grid[:, 0])
        signal = fig.add_subplot(grid[0, 1])
        return (
            path,
            signal,
            fig.add_subplot(grid[1, 1], sharex=signal),
            fig.add_subplot(grid[2, 1], sharex=signal),
        )
    axes = fig.subplots(3, 1, sharex=True)
    return None, *axes


def _draw(fig, results: Mapping[str, scenarios.Result], title: str, flat=None) -> None:
    """Overlay the runs (label → result) of one scenario on the figure's panels."""
    first = next(iter(results.values()))
    scenario = first.scenario
    path, signal, error, volts = _panels(fig, scenario)
    label, reference, error_label = _SIGNAL[scenarios.follows(scenario)]
    label = flat_output_label(flat) if label == _FLAT else label
    balance = scenarios.follows(scenario) == "balance"
    for name, result in results.items():
        t, y, y_ref = _signal(result)
        tr = result.trajectory
        signal.plot(t, y, label=f"{name}{_end(result)}")
        # Balance's error is ψ itself: its second panel shows how far the axle rolled.
        error.plot(t, tr.position[: len(t), 0] if balance else y - y_ref, label=name)
        line = volts.plot(t, tr.v[:, 0], label=f"{name}: v_l")[0]
        volts.plot(t, tr.v[:, 1], color=line.get_color(), linestyle="--", label=f"{name}: v_r")
        if path is not None:
            path.plot(tr.position[:, 0], tr.position[:, 1], label=name, color=line.get_color())
            path.plot(*tr.position[-1], marker="s", color=line.get_color())
    t, _, y_ref = _signal(first)
    signal.plot(t, y_ref, "k--", linewidth=1, label=reference)
    signal.set(ylabel=label)
    error.set(ylabel=error_label)
    error.axhline(0.0, color="0.6", linewidth=0.8)
    volts.set(ylabel="voltage [V]", xlabel="t [s]")
    _limits(volts, first.settings.v_max)
    if path is not None:
        track = scenarios.reference_path(scenario, first.trajectory.t)
        path.plot(track[:, 0], track[:, 1], "k--", linewidth=1, label="reference path")
        floor = scenarios.CONTACT_SCENARIOS.get(scenario, {})
        if "step_at" in floor:
            path.axvline(floor["step_at"], color="0.5", linewidth=2,
                         label=f"step, {100 * floor['step_height']:g} cm")  # fmt: skip
        path.plot(0, 0, marker="o", color="k", linestyle="none", label="start")
        path.plot([], [], marker="s", color="0.3", linestyle="none", label="end")
        if scenarios.follows(scenario) == "forward":  # a straight line: no circle to keep round
            path.set(xlabel="X [m]", ylabel="Y [m]", ylim=(-0.1, 0.1))
        else:
            path.set(xlabel="X [m]", ylabel="Y [m]", aspect="equal")
        path.legend(loc="best", fontsize="small")
    for ax in (signal, error, volts):
        ax.legend(loc="best", fontsize="small")
    plant, estimator = first.settings.plant, first.settings.estimator
    reads = "" if estimator == "none" else f", on the {estimator} estimate"
    fig.suptitle(
        f"{title} ({plant} plant{reads})\n{robots.describe(first.robots)}", fontsize="medium"
    )


def run_figure(result: scenarios.Result, flat: Sequence[float] | None = None):
    """One run (``simulate --plot``): its scenario's figure; ``flat``, the flat output's
    coefficients c, label its axis (:func:`flat_output_label`)."""
    return comparison_figure({result.settings.controller: result}, flat)


def comparison_figure(results: Mapping[str, scenarios.Result], flat: Sequence[float] | None = None):
    """Runs (name → result) of one scenario, overlaid (``make demo``: both controllers)."""
    from matplotlib.figure import Figure

    scenario = next(iter(results.values())).scenario
    wide = scenarios.follows(scenario) in _WITH_PATH
    fig = Figure(figsize=(11, 6.5) if wide else (8, 7.5), layout="constrained")
    _draw(fig, results, _TITLES[scenario], flat)
    return fig
