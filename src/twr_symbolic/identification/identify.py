"""``twr-symbolic identify``: from a robot's log to a fitted parameter file.

What the log can determine (:func:`twr_symbolic.model.identifiability.identifiability`),
the fit of those parameters (:func:`twr_symbolic.identification.fit.fit`), a report of
the estimates with their intervals, the combinations the log determines, the residuals,
and a parameter file that ``twr-symbolic regenerate --params`` (``make
regenerate-model PARAMS=…``) takes.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .. import layout, parameters
from ..errors import InputError
from ..hardware import Hardware
from ..model.identifiability import Identifiability, identifiability
from ..runtime import log as logs
from .fit import Fit, fit

__all__ = [
    "POOR", "WARM_UP", "WEAK", "identify", "parameter_file", "report", "unexcited", "write",
]  # fmt: skip

#: A relative 95 % half-width above which an estimate is called weakly determined.
WEAK = 0.10
#: Residuals' RMS over their noise above which the report warns that the model does not
#: explain the log.
POOR = 2.0
#: A log longer than twice this is fitted on its first WARM_UP seconds first [s].
WARM_UP = 5.0


def identify(
    log_path: str | Path,
    guess: parameters.Parameters,
    *,
    free: Sequence[str] | None = None,
    interval: float = 0.02,
    directory=None,
    progress: Callable[[str], None] | None = None,
) -> tuple[Identifiability, Fit, logs.Log]:
    """The analysis, the fit and the log of ``log_path`` from ``guess``.

    ``free`` (default: what the analysis says can be fitted) names the parameters to
    fit; each must be among those the analysis can fit. Those the log turns out not to
    excite (:func:`unexcited`) are then held at the guess and the rest fitted again
    (``Fit.held`` names them).

    Raises
    ------
    InputError
        A bad log (:class:`twr_symbolic.runtime.log.LogError`), a parameter that cannot
        be fitted, a log whose voltages are at the limit throughout or that does not move.
    """
    log = logs.read(log_path)
    analysis = identifiability(guess.as_dict())
    chosen = tuple(analysis.fitted if free is None else free)
    refused = [name for name in chosen if name not in analysis.fitted]
    if refused:
        reasons = dict(analysis.fixed)
        detail = "; ".join(f"{n}: {reasons.get(n, 'not a parameter of the model')}"
                           for n in refused)  # fmt: skip
        raise InputError(f"cannot fit {', '.join(refused)} from a log ({detail})")
    _check_excitation(log, log_path)
    start = None
    if log.n * log.sample_period > 2 * WARM_UP:
        # A long log from a poor guess: its first seconds first, then the whole from there
        # (a guess far off can make a long fit wander before it converges).
        if progress:
            progress(f"the first {WARM_UP:g} s first")
        head = dataclasses.replace(
            log, **{name: getattr(log, name)[: round(WARM_UP / log.sample_period)]
                    for name in ("t", "v", "counts", "imu")}
        )  # fmt: skip
        start = fit(head, guess, chosen, interval=interval, directory=directory,
                    progress=progress).values  # fmt: skip
        if progress:
            progress(f"the whole log ({log.n * log.sample_period:g} s)")
    result = fit(log, guess, chosen, interval=interval, directory=directory, progress=progress,
                 start=start)  # fmt: skip
    unseen = unexcited(result)
    if unseen and len(unseen) < len(chosen):
        # Left free, they wander along what the log cannot see and take the others along:
        # hold them at the guess and fit the rest again, from where the first fit ended.
        if progress:
            progress(f"not excited by the log: {', '.join(unseen)}; the others again with "
                     "them at the guess")  # fmt: skip
        rest = tuple(name for name in chosen if name not in unseen)
        again = fit(log, guess, rest, interval=interval, directory=directory,
                    progress=progress, start=result.values)  # fmt: skip
        result = dataclasses.replace(again, held=tuple(unseen),
                                     seconds=result.seconds + again.seconds)  # fmt: skip
    return analysis, result, log


def _check_excitation(log: logs.Log, path) -> None:
    """Refuse a log that cannot determine anything: saturated or still throughout."""
    saturated = np.all(np.abs(log.v) >= log.v_max * (1 - 1e-9), axis=1)
    if saturated.mean() > 0.9:
        raise InputError(f"{path}: the voltages are at ±v_max in {saturated.mean():.0%} of the "
                         "samples: the motors' response cannot be seen; log a run that "
                         "balances")  # fmt: skip
    moving = np.ptp(log.counts, axis=0).max()
    if np.ptp(log.v) < 1e-3 or moving < 2:
        raise InputError(f"{path}: the robot neither moves nor is driven (the voltages span "
                         f"{np.ptp(log.v):.2g} V, the encoders {int(moving)} counts): the log "
                         "does not excite the dynamics; log a run with an excitation")  # fmt: skip


def report(analysis: Identifiability, result: Fit, log: logs.Log, log_path) -> str:
    """The text ``identify`` prints."""
    lines = [
        f"identify: {log_path} ({log.n} samples, {log.n * log.sample_period:g} s at "
        f"{1 / log.sample_period:g} Hz), guess {result.guess.label}",
        analysis.summary(),
        "",
        f"fit ({result.form} plant, multiple shooting, IPOPT): {result.status}, "
        f"{result.iterations} iterations, {result.seconds:.1f} s",
        "",
        "| parameter | guess | estimate | 95 % interval | unit |",
        "|---|---|---|---|---|",
    ]
    interval = result.interval()
    for i, name in enumerate(result.names):
        weak = " (weakly determined)" if _relative(interval[i], result.estimate[i]) > WEAK else ""
        lines.append(
            f"| {name} | {result.guess.as_dict()[name]:.6g} | {result.estimate[i]:.6g} | "
            f"[{interval[i, 0]:.6g}, {interval[i, 1]:.6g}]{weak} | {parameters.UNITS[name]} |"
        )
    lines += [
        "",
        "What the log determines: the lumped parameters over "
        f"{result.k_names[result.reference]} = K_t n / R_m",
        "",
        "| combination | estimate | 95 % interval |",
        "|---|---|---|",
    ]
    ratio_interval = result.ratio_interval()
    for j, i in enumerate(result.ratio_indices):
        ratio = result.ratios()[j]
        if ratio_interval[j, 1] - ratio_interval[j, 0] <= 1e-12 * abs(ratio):
            continue  # fixed by the measured parameters alone
        weak = " (weakly determined)" if _relative(ratio_interval[j], ratio) > WEAK else ""
        lines.append(f"| {result.k_names[i]} / {result.k_names[result.reference]} | "
                     f"{ratio:.6g} | [{ratio_interval[j, 0]:.6g}, {ratio_interval[j, 1]:.6g}]"
                     f"{weak} |")  # fmt: skip
    offsets = ", ".join(
        f"{name} {value:.4g} ± {1.96 * std:.2g}"
        for name, value, std in zip(
            ("gyro bias [rad/s]", "acc_x offset [m/s²]", "acc_z offset [m/s²]"),
            result.offsets,
            result.offsets_std,
        )
    )
    rms = ", ".join(f"{name} {value:.3f}" for name, value in
                    zip(layout.MEASUREMENTS, result.residual_rms))  # fmt: skip
    lines += [
        "",
        f"sensor offsets: {offsets}",
        f"residuals (RMS over each sensor's noise; about 1 when the model explains the log): "
        f"{rms}; variance per degree of freedom {result.sigma2:.3f}",
        "signals used: " + ", ".join(layout.MEASUREMENTS) + " and the voltages v_l, v_r",
    ]
    poor = [n for n, rms in zip(layout.MEASUREMENTS, result.residual_rms) if not rms <= POOR]
    if poor:
        lines.append(
            f"Warning: the residuals are over {POOR:g} times the noise in {', '.join(poor)}: "
            "the model does not explain this log (a held value that is wrong, a fit stuck "
            "far from a poor guess, or what the model lacks); find why before using these "
            "estimates."
        )
    unseen = [*result.held, *unexcited(result)]
    if unseen:
        lines.append(
            f"Not excited by this log: {', '.join(unseen)} (uncertain by more than their "
            "value): held at the guess's values"
            + (", the others fitted again" if result.held else "")
            + ". Log a run that moves them: `twr-symbolic simulate --scenario excitation` "
            "shows one."
        )
    if any(_relative(interval[i], result.estimate[i]) > WEAK for i in range(len(result.names))):
        lines.append(
            "Weakly determined estimates move together along a direction the log hardly "
            "sees; the combinations above are what it does determine. A longer log, or "
            "more excitation (turning while tilting), narrows them."
        )
    return "\n".join(lines)


def _relative(bounds: np.ndarray, value: float) -> float:
    return float((bounds[1] - bounds[0]) / 2 / abs(value)) if value else float("inf")


def unexcited(result: Fit) -> list[str]:
    """The fitted parameters the log does not excite: a 95 % half-width over the value."""
    interval = result.interval()
    return [n for i, n in enumerate(result.names)
            if _relative(interval[i], result.estimate[i]) > 1]  # fmt: skip


def parameter_file(result: Fit, log_path, robot_hardware: Hardware | None = None) -> str:
    """The fitted robot as a parameter file: every value given (so none is derived),
    the parameters the log does not excite at the guess's values (a fit leaves them
    anywhere along the direction it cannot see; :func:`identify` holds them there and
    fits the others again), and the guess's hardware tables (its period, supply, driver
    and sensors: :meth:`~twr_symbolic.hardware.Hardware.tables`)."""
    unseen = unexcited(result)
    fitted = [name for name in result.names if name not in unseen]
    held = [*result.held, *unseen]
    lines = [
        f"# Fitted by twr-symbolic identify from {Path(log_path).name}, starting from "
        f"{result.guess.label}.",
        f"# Fitted: {', '.join(fitted) or 'none'}; the others are the guess's"
        + (f" (not excited by the log: {', '.join(held)})." if held else "."),
        f'preset = "{parameters.DEFAULT_PRESET}"',
        "",
        "[parameters]",
    ]
    values = {**result.values, **{name: result.guess.as_dict()[name] for name in unseen}}
    for name in parameters.NAMES:  # a derived value not fitted is derived again
        if name not in parameters.DERIVED or name in result.names:
            lines.append(f"{name} = {values[name]!r}")
    tables = "" if robot_hardware is None else robot_hardware.tables()
    return "\n".join(lines) + "\n" + tables


def write(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` whole, or not at all."""
    path = Path(path)
    if path.exists() and path.is_dir():
        raise InputError(f"--output {path} is a folder, not a file")
    temporary = path.with_name(path.name + ".partial")
    temporary.write_text(text)
    os.replace(temporary, path)
    return path
