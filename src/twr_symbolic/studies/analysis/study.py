"""The analysis of a generated folder's design: each controller's sampled loop, broken at
every channel of the plant input, its margins and frequency responses.

:func:`analyze` is what ``twr-symbolic analyze`` prints; :func:`to_text` its table.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ... import layout
from ...runtime import artefacts
from ...runtime.settings import Driver
from .linear_loop import BREAKS, LinearLoop, linear_loop
from .margins import BOUNDS, Margins, frequencies, loop_margins, response

__all__ = ["BREAK_LABELS", "Analysis", "ControllerAnalysis", "analyze", "shown_or", "to_text"]

#: How each break is named in the text.
BREAK_LABELS = {
    "left": "left motor v_l",
    "right": "right motor v_r",
    "pitch": "pitch u1 = v_l + v_r",
    "yaw": "yaw u2 = v_r − v_l",
}


@dataclasses.dataclass(frozen=True)
class ControllerAnalysis:
    """One controller's loop (:class:`~.linear_loop.LinearLoop`), whether it is stable
    (its spectral radius below 1), and per break (:data:`~.linear_loop.BREAKS`) the
    loop's response L(e^{jωh}) and margins."""

    loop: LinearLoop
    spectral_radius: float
    responses: dict[str, np.ndarray]
    margins: dict[str, Margins]

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def warnings(self) -> list[str]:
        name = self.loop.controller
        if not self.stable:
            return [f"{name}: the closed loop is unstable (largest |eigenvalue| "
                    f"{self.spectral_radius:.6f} > 1): its margins do not apply"]  # fmt: skip
        return [f"{name}, {BREAK_LABELS[at]}: {'; '.join(m.below_bounds())}"
                for at, m in self.margins.items() if m.below_bounds()]  # fmt: skip

    def to_json(self) -> dict:
        k_pitch, k_yaw = self.loop.gains
        return {
            "stable": self.stable,
            "spectral_radius": self.spectral_radius,
            "equivalent_gains": {"pitch": k_pitch.tolist(), "yaw": k_yaw.tolist()},
            "loops": {at: m.to_json() for at, m in self.margins.items()},
        }


@dataclasses.dataclass(frozen=True)
class Analysis:
    """The analysis of every controller asked for, on one loop's settings."""

    controllers: dict[str, ControllerAnalysis]
    omega: np.ndarray
    estimator: str
    delay: int
    plant: str
    sample_period: float
    driver: Driver
    robot: str
    input_hash: str

    def settings(self) -> dict:
        """What made it (plain values): the loop's options and the generated folder's
        robot and design (its ``input_hash``)."""
        return {"estimator": self.estimator, "delay": self.delay, "plant": self.plant,
                "sample_period": self.sample_period, "robot": self.robot,
                "input_hash": self.input_hash}  # fmt: skip

    def warnings(self) -> list[str]:
        out = [w for c in self.controllers.values() for w in c.warnings()]
        if not self.driver.ideal:
            out.append("the motor driver's PWM steps and deadband are left out: they are "
                       "not linear (the analysis takes an ideal driver)")  # fmt: skip
        return out

    def to_json(self) -> dict:
        return {
            **self.settings(),
            "bounds": dict(BOUNDS),
            "controllers": {name: c.to_json() for name, c in self.controllers.items()},
            "warnings": self.warnings(),
        }


def analyze(
    controllers=layout.CONTROLLERS, estimator: str = "none", delay: int = 0,
    plant: str = "exact", directory=None,
) -> Analysis:  # fmt: skip
    """The margins and responses of each of ``controllers`` on the folder's robot.

    Parameters
    ----------
    controllers
        Names of ``layout.CONTROLLERS`` (default both).
    estimator
        What the laws read: ``"none"`` (the true state) or an estimator of
        ``layout.ESTIMATORS``, with its recorded constants.
    delay
        Samples between measuring and acting, in [0, ``layout.MAX_DELAY``).
    plant
        The generated plant form linearized (default ``"exact"``).
    directory
        The generated folder (default: the one found).
    """
    robot = artefacts.hardware(directory)
    omega = frequencies(robot.sample_period)
    analysed = {}
    for name in controllers:
        loop = linear_loop(name, estimator, delay, plant, directory)
        responses = {at: response(*loop.broken_at(at), loop.sample_period, omega) for at in BREAKS}
        analysed[name] = ControllerAnalysis(
            loop, loop.spectral_radius(), responses,
            {at: loop_margins(values, omega, loop.sample_period)
             for at, values in responses.items()},
        )  # fmt: skip
    return Analysis(
        analysed, omega, estimator, delay, plant, robot.sample_period, robot.driver,
        artefacts.robot(directory).label, artefacts.recorded(directory)["input_hash"],
    )  # fmt: skip


def shown_or(value, text: str, missing: str = "∞") -> str:
    """``text`` formatting ``value``, or ``missing`` for a margin that is not there."""
    return missing if value is None else text.format(value)


def _delay_text(m: Margins) -> str:
    """``23.5 ms (23.5 samples)``, ``3.05 s (3050 samples)``, or ∞."""
    if m.delay is None:
        return "∞"
    shown = f"{1e3 * m.delay:.3g} ms" if m.delay < 1 else f"{m.delay:.3g} s"
    samples = m.delay_samples
    count = f"{samples:.3g}" if samples < 100 else f"{samples:.0f}"
    return f"{shown} ({count} samples)"


def to_text(analysis: Analysis) -> str:
    """The analysis as a table a control engineer reads: one row per loop break."""
    estimator = analysis.estimator
    reads = "the true state" if estimator == "none" else f"the {estimator} estimate"
    lines = [
        f"Sampled loop at h = {1e3 * analysis.sample_period:g} ms, {reads}, "
        f"{analysis.delay} sample{'' if analysis.delay == 1 else 's'} of delay, linearized "
        f"{analysis.plant} plant of "
        f"{analysis.robot};",
        "broken at the plant input (the other channel closed), as 1 + L",
    ]
    header = (f"  {'loop':<22} {'gain margin':>19} {'phase margin':>18} "
              f"{'delay margin':>23} {'Ms':>12} {'bandwidth':>10}")  # fmt: skip
    for name, c in analysis.controllers.items():
        k_pitch, k_yaw = c.loop.gains
        lines += [
            "",
            f"{name}: closed loop {'stable' if c.stable else 'UNSTABLE'} (largest |eigenvalue| "
            f"{c.spectral_radius:.6f})",
            f"  linear law: u1 = −K x_pitch, K = [{', '.join(f'{k:.4g}' for k in k_pitch)}]; "
            f"u2 = −K x_yaw, K = [{', '.join(f'{k:.4g}' for k in k_yaw)}]",
            header,
        ]
        for at, m in c.margins.items():
            gain = f"×{shown_or(m.gain_lower, '{:.3g}', '0')} … ×{shown_or(m.gain_upper, '{:.3g}')}"
            phase = shown_or(m.phase, "{:.1f}°", "—") + shown_or(m.crossover, " @ {:.3g} Hz", "")
            delay = _delay_text(m)
            peak = f"{m.sensitivity_peak:.3g} ({20 * np.log10(m.sensitivity_peak):.1f} dB)"
            width = shown_or(m.bandwidth, "{:.3g} Hz", "—")
            lines.append(f"  {BREAK_LABELS[at]:<22} {gain:>19} {phase:>18} {delay:>23} "
                         f"{peak:>12} {width:>10}")  # fmt: skip
    lines += [
        "",
        f"Bounds: gain margins ±{BOUNDS['gain_margin_db']:g} dB, phase margin "
        f"{BOUNDS['phase_margin_deg']:g}°, Ms ≤ {BOUNDS['sensitivity_peak']:g}, delay margin "
        f"≥ {BOUNDS['delay_margin_samples']:g} sample; bandwidth: where |S| rises through −3 dB.",
    ]
    return "\n".join(lines) + "\n"
