"""Bode, Nyquist and sensitivity figures of an :class:`~.study.Analysis`, one of each per
controller, every loop break on it.

Bare Matplotlib ``Figure`` objects (no pyplot, so no backend is switched under a
notebook); :func:`figures` writes them as ``<kind>_<controller>_<estimator>_<tag>.png``,
the tag 8 hex digits of a hash of what made them, so that analyses of other options
or robots do not overwrite each other.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ... import outputs
from .margins import BOUNDS
from .study import BREAK_LABELS, Analysis, shown_or

__all__ = ["KINDS", "bode_figure", "figures", "nyquist_figure", "sensitivity_figure"]

#: Each break's line style: the two motors solid and dashed, pitch and yaw thicker.
_STYLE = {
    "left": {"color": "C0", "linestyle": "-"},
    "right": {"color": "C1", "linestyle": "--"},
    "pitch": {"color": "C2", "linestyle": "-", "linewidth": 2.0},
    "yaw": {"color": "C3", "linestyle": "-", "linewidth": 2.0},
}
_NYQUIST_VIEW = ((-3.5, 1.5), (-2.5, 2.5))  # around −1 [re, im]


def _title(analysis: Analysis, controller: str, what: str) -> str:
    reads = "true state" if analysis.estimator == "none" else f"{analysis.estimator} estimate"
    samples = "sample" if analysis.delay == 1 else "samples"
    return (f"{what}: {controller} on the {reads}, delay {analysis.delay} {samples}, "
            f"h = {1e3 * analysis.sample_period:g} ms\n{analysis.robot}, linearized "
            f"{analysis.plant} plant, loop broken at the plant input")  # fmt: skip


def _hz(analysis: Analysis) -> np.ndarray:
    return analysis.omega / (2 * math.pi)


def bode_figure(analysis: Analysis, controller: str):
    """|L| [dB] and its phase [deg] against frequency [Hz] up to the Nyquist frequency,
    each break's gain crossover marked; 0 dB and −180° drawn."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import MultipleLocator

    c = analysis.controllers[controller]
    fig = Figure(figsize=(9, 6.5), constrained_layout=True)
    gain, phase = fig.subplots(2, 1, sharex=True)
    f = _hz(analysis)
    for at, values in c.responses.items():
        m = c.margins[at]
        gm = f"×{shown_or(m.gain_lower, '{:.2g}', '0')}…×{shown_or(m.gain_upper, '{:.2g}')}"
        shown = f"{BREAK_LABELS[at]} (PM {shown_or(m.phase, '{:.0f}°')}, GM {gm})"
        gain.semilogx(f, 20 * np.log10(np.abs(values)), label=shown, **_STYLE[at])
        degrees = np.degrees(np.unwrap(np.angle(values)))
        degrees -= 360 * np.ceil(degrees[0] / 360)  # start in (−360, 0]
        phase.semilogx(f, degrees, **_STYLE[at])
        if m.crossover is not None:
            gain.plot(m.crossover, 0.0, "o", color=_STYLE[at]["color"], markersize=4)
    gain.axhline(0.0, color="k", linewidth=0.8)
    low, high = phase.get_ylim()
    for k in range(math.floor((low + 180) / 360), math.ceil((high + 180) / 360) + 1):
        phase.axhline(-180 + 360 * k, color="k", linewidth=0.8, linestyle=":")
    phase.set_ylim(low, high)
    gain.set_ylabel("|L| [dB]")
    phase.set_ylabel("phase of L [deg]")
    phase.set_xlabel("frequency [Hz] (up to the Nyquist frequency)")
    phase.yaxis.set_major_locator(MultipleLocator(90))
    for axis in (gain, phase):
        axis.grid(True, which="both", alpha=0.3)
        axis.set_xlim(f[0], f[-1])
    gain.legend(fontsize=8, loc="lower left")
    fig.suptitle(_title(analysis, controller, "Bode plot of the loop gain L"), fontsize=10)
    return fig


def nyquist_figure(analysis: Analysis, controller: str):
    """L(e^{jωh}) in the complex plane near −1: ω > 0 solid, ω < 0 (its mirror) dotted;
    the unit circle and the disc |1 + L| < 1/Ms of the sensitivity bound around −1."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    c = analysis.controllers[controller]
    fig = Figure(figsize=(7.5, 7), constrained_layout=True)
    axis = fig.subplots()
    bound = BOUNDS["sensitivity_peak"]
    axis.add_patch(Circle((-1, 0), 1 / bound, color="C3", alpha=0.12,
                          label=f"|1 + L| < 1/{bound:g} (Ms > {bound:g})"))  # fmt: skip
    turn = np.linspace(0, 2 * math.pi, 400)
    axis.plot(np.cos(turn), np.sin(turn), color="0.6", linewidth=0.8, linestyle=":",
              label="|L| = 1")  # fmt: skip
    for at, values in c.responses.items():
        m = c.margins[at]
        shown = f"{BREAK_LABELS[at]} (Ms {m.sensitivity_peak:.2g})"
        axis.plot(values.real, values.imag, label=shown, **_STYLE[at])
        mirror = {**_STYLE[at], "linestyle": ":", "linewidth": 0.8}
        axis.plot(values.real, -values.imag, **mirror)
    axis.plot([], [], color="0.3", linestyle=":", linewidth=0.8, label="dotted: ω < 0 (the mirror)")
    axis.plot(-1, 0, "k+", markersize=12, markeredgewidth=2)
    axis.annotate("−1", (-1, 0), textcoords="offset points", xytext=(6, 6))
    (x0, x1), (y0, y1) = _NYQUIST_VIEW
    axis.set_xlim(x0, x1)
    axis.set_ylim(y0, y1)
    axis.set_aspect("equal")
    axis.axhline(0, color="k", linewidth=0.6)
    axis.axvline(0, color="k", linewidth=0.6)
    axis.set_xlabel("Re L [1]")
    axis.set_ylabel("Im L [1]")
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8, loc="upper left")
    fig.suptitle(_title(analysis, controller, "Nyquist plot (near −1)"), fontsize=10)
    return fig


def sensitivity_figure(analysis: Analysis, controller: str):
    """|S| = |1/(1 + L)| and |T| = |L/(1 + L)| [dB] against frequency [Hz]; the bound
    on Ms and the −3 dB line that marks the bandwidth drawn."""
    from matplotlib.figure import Figure

    c = analysis.controllers[controller]
    fig = Figure(figsize=(11, 4.5), constrained_layout=True)
    sens, comp = fig.subplots(1, 2, sharex=True)
    f = _hz(analysis)
    for at, values in c.responses.items():
        m = c.margins[at]
        width = shown_or(m.bandwidth, "{:.2g} Hz", "—")
        shown = f"{BREAK_LABELS[at]} (Ms {m.sensitivity_peak:.2g}, ω_B {width})"
        sens.semilogx(f, 20 * np.log10(np.abs(1 / (1 + values))), label=shown, **_STYLE[at])
        comp.semilogx(f, 20 * np.log10(np.abs(values / (1 + values))), **_STYLE[at])
    bound = 20 * math.log10(BOUNDS["sensitivity_peak"])
    sens.axhline(bound, color="C3", linewidth=0.8, linestyle="--",
                 label=f"Ms bound {BOUNDS['sensitivity_peak']:g} ({bound:.0f} dB)")  # fmt: skip
    sens.axhline(-3.0, color="0.4", linewidth=0.8, linestyle=":", label="−3 dB")
    comp.axhline(0.0, color="k", linewidth=0.8)
    sens.set_ylabel("|S| [dB]")
    comp.set_ylabel("|T| [dB]")
    for axis in (sens, comp):
        axis.set_xlabel("frequency [Hz]")
        axis.grid(True, which="both", alpha=0.3)
        axis.set_xlim(f[0], f[-1])
    sens.set_ylim(-60, 30)
    comp.set_ylim(-60, 30)
    sens.legend(fontsize=7, loc="lower right")
    fig.suptitle(_title(analysis, controller, "Sensitivity S and complementary sensitivity T"),
                 fontsize=10)  # fmt: skip
    return fig


#: Each kind of figure and what draws it.
KINDS = {"bode": bode_figure, "nyquist": nyquist_figure, "sensitivity": sensitivity_figure}


def figures(analysis: Analysis, out_dir: str | Path) -> list[Path]:
    """Write every kind of figure of every controller into ``out_dir``."""
    out_dir = outputs.check_folder(out_dir)
    tag = outputs.options_tag(analysis.settings())
    return [
        outputs.write_figure(draw(analysis, name),
                             out_dir / f"{kind}_{name}_{analysis.estimator}_{tag}.png")
        for name in analysis.controllers for kind, draw in KINDS.items()
    ]  # fmt: skip
