"""``twr-symbolic identify``: from a robot's log to a fitted parameter file.

What the log can determine (:func:`twr_symbolic.model.identifiability.identifiability`),
the fit of those parameters (:func:`twr_symbolic.identification.fit.fit`), a report of
the estimates with their intervals, the combinations the log determines, the residuals,
and a parameter file that ``twr-symbolic regenerate --params`` (``make
regenerate-model PARAMS=…``) takes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from .. import layout, outputs, parameters
from ..errors import InputError, number_setting
from ..hardware import Hardware
from ..model.identifiability import Identifiability, identifiability
from ..runtime import log as logs
from . import gauss_newton
from .fit import ZERO_GUESS, Fit, accelerometer_tilt, fit
from .shooting import OFFSETS

__all__ = [
    "POOR", "STARTS", "WEAK", "check_log", "conditional", "identify", "parameter_file",
    "read_fit", "report", "unexcited", "write",
]  # fmt: skip

#: A relative 95 % half-width above which an estimate is called weakly determined.
WEAK = 0.10
#: Residuals' RMS over their noise above which the report warns that the model does not
#: explain the log.
POOR = 2.0


def identify(
    log_path: str | Path,
    guess: parameters.Parameters,
    *,
    free: Sequence[str] | None = None,
    interval: float = 0.02,
    directory=None,
    progress: Callable[[str], None] | None = None,
    held_std: Mapping[str, float] | None = None,
    max_time: float | None = None,
) -> tuple[Identifiability, Fit, logs.Log]:
    """The analysis, the fit and the log of ``log_path`` from ``guess``.

    ``free`` (default: what the analysis says can be fitted) names the parameters to
    fit; each must be among those the analysis can fit. When the fit leaves residuals
    over :data:`POOR` times the noise, it is tried again from the :data:`STARTS` and the
    best kept (``Fit.starts`` says which won). Parameters the log turns out not to
    excite (:func:`unexcited`) are then held at the guess and the rest fitted again
    (``Fit.held`` names them). ``held_std`` gives held parameters' relative
    uncertainty, which the intervals include; ``max_time`` [s] bounds the whole (the
    fit then reports the time limit as its status).

    Raises
    ------
    InputError
        A bad log (:class:`twr_symbolic.runtime.log.LogError`), a parameter that cannot
        be fitted, a log that cannot determine anything (:func:`check_log`).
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
    check_log(log, log_path)
    if max_time is not None:
        max_time = number_setting("max_time", max_time, 0.0, unit="s", low_open=True)
    deadline = None if max_time is None else time.perf_counter() + max_time
    options = dict(interval=interval, directory=directory, progress=progress,
                   deadline=deadline, held_std=held_std)  # fmt: skip
    result = fit(log, guess, chosen, **options)
    if _poor(result) and result.status != gauss_newton.TIME_LIMIT:
        result = _restart(log, guess, chosen, result, options)
    unseen = unexcited(result)
    if unseen and len(unseen) < len(chosen) and result.status != gauss_newton.TIME_LIMIT:
        # Left free, they wander along what the log cannot see and take the others along:
        # hold them at the guess and fit the rest again, from where the first fit ended.
        if progress:
            progress(f"not excited by the log: {', '.join(unseen)}; the others again with "
                     "them at the guess")  # fmt: skip
        rest = tuple(name for name in chosen if name not in unseen)
        start = {name: value for name, value in result.values.items() if name in rest}
        # Held at the guess, they are as uncertain as the log left them: the others'
        # intervals include that (unless the user stated an uncertainty for them).
        unknown = {name: min(UNEXCITED_STD, _relative_std(result, result.names.index(name)))
                   for name in unseen}  # fmt: skip
        again = fit(log, guess, rest, start=start,
                    **{**options, "held_std": {**unknown, **(held_std or {})}})  # fmt: skip
        result = dataclasses.replace(
            again, held=tuple(unseen), starts=result.starts,
            seconds=result.seconds + again.seconds,
            iterations=result.iterations + again.iterations,
            stages=result.stages + _labelled(again.stages, f"again without {', '.join(unseen)}"),
        )  # fmt: skip
    return analysis, result, log


def _relative_std(result: Fit, i: int) -> float:
    """The i-th estimate's standard deviation over its value (over ZERO_GUESS for one
    fitted as itself, which may be 0)."""
    scale = result.estimate[i]
    if result.linear and result.linear[i]:
        scale = max(abs(scale), ZERO_GUESS)
    return float(result.std[i] / scale) if scale > 0 else math.inf


def _poor(result: Fit) -> bool:
    return not np.all(result.residual_rms <= POOR)


def _restart(log, guess, chosen, first: Fit, options) -> Fit:
    """The best of the first fit and fits from :data:`STARTS` (the lowest objective)."""
    progress = options["progress"]
    tried, best = [("the guess", first)], first
    for label, factors in STARTS:
        if progress:
            progress(f"residuals over {POOR:g} times the noise: again from {label}")
        start = {name: guess.as_dict()[name] * factor for name, factor in
                 zip(chosen, itertools.cycle(factors))}  # fmt: skip
        start = {name: value if value > 0 else ZERO_GUESS for name, value in start.items()}
        result = fit(log, guess, chosen, start=start, **options)
        tried.append((label, result))
        if result.objective < best.objective:
            best = result
        if not _poor(best) or result.status == gauss_newton.TIME_LIMIT:
            break
    order = sorted(tried, key=lambda item: item[1].objective)
    return dataclasses.replace(
        best,
        starts=tuple((label, result.objective) for label, result in order),
        seconds=sum(result.seconds for _, result in tried),
        iterations=sum(result.iterations for _, result in tried),
        stages=sum((_labelled(result.stages, f"from {label}") if label != "the guess"
                    else result.stages for label, result in tried), ()),
    )  # fmt: skip


def _labelled(stages, label: str) -> tuple:
    """Stages of a fit run again, named by why."""
    return tuple((f"{what} ({label})", iterations, seconds)
                 for what, iterations, seconds in stages)  # fmt: skip


#: The largest relative standard deviation an unexcited parameter, held at the guess,
#: brings into the others' intervals (the first-order propagation means no more).
UNEXCITED_STD = 1.0
#: Where a fit whose residuals stay poor starts again: the free parameters' guesses
#: times each factor in turn (cycled over them).
STARTS: tuple[tuple[str, tuple[float, ...]], ...] = (
    ("the guess × 0.5", (0.5,)),
    ("the guess × 2", (2.0,)),
    ("the guess × 0.5, × 2 alternating", (0.5, 2.0)),
    ("the guess × 2, × 0.5 alternating", (2.0, 0.5)),
)
#: A log is refused when the robot's tilt (read off the accelerometer) exceeds this in
#: more than :data:`LYING_SHARE` of its samples: it lies on the floor [rad].
LYING_TILT = 1.2
LYING_SHARE = 0.1


def check_log(log: logs.Log, path) -> None:
    """Refuse a log that cannot determine anything: voltages saturated throughout or
    never changing, a robot that does not move or lies on the floor.

    Raises
    ------
    InputError
        One line naming what is wrong and what to log instead.
    """
    saturated = np.all(np.abs(log.v) >= log.v_max * (1 - 1e-9), axis=1)
    if saturated.mean() > 0.9:
        raise InputError(f"{path}: the voltages are at ±v_max in {saturated.mean():.0%} of the "
                         "samples: the motors' response cannot be seen; log a run that "
                         "balances")  # fmt: skip
    tilt = np.abs(accelerometer_tilt(log.readings()))
    lying = float(np.mean(tilt > LYING_TILT))
    if lying > LYING_SHARE:
        raise InputError(
            f"{path}: the robot lies on the floor (tilted over {math.degrees(LYING_TILT):.0f}° by "
            f"its accelerometer in {lying:.0%} of the samples): the model is of a robot on its "
            "wheels; log a run that balances, or cut the log where it fell"
        )
    moving = np.ptp(log.counts, axis=0).max()
    if np.ptp(log.v) < 1e-3:
        level = ", ".join(f"{name} {value:.3g} V" for name, value in zip(layout.INPUTS, log.v[0]))
        raise InputError(f"{path}: the voltages never change ({level} throughout): the "
                         "motors' response is not excited; log a run with an excitation "
                         "(`twr-symbolic simulate --scenario excitation` shows one)")  # fmt: skip
    if moving < 2:
        raise InputError(f"{path}: the robot does not move (the encoders span {int(moving)} "
                         "counts): the log does not excite the dynamics; log a run with an "
                         "excitation")  # fmt: skip


def report(analysis: Identifiability, result: Fit, log: logs.Log, log_path) -> str:
    """The text ``identify`` prints."""
    lines = [
        f"identify: {log_path} ({log.n} samples, {log.n * log.sample_period:g} s at "
        f"{1 / log.sample_period:g} Hz), guess {result.guess.label}",
        analysis.summary(),
        "",
        f"fit ({result.form} plant, multiple shooting, Gauss-Newton): {result.status}, "
        f"{result.iterations} iterations, {result.seconds:.1f} s",
    ]
    if result.stages:
        lines.append("stages: " + "; ".join(
            f"{what} {iterations} iterations {seconds:.1f} s"
            for what, iterations, seconds in result.stages))  # fmt: skip
    if result.starts:
        label, best = result.starts[0]
        guess_objective = dict(result.starts)["the guess"]
        lines.append(
            f"started again ({len(result.starts)} starts, the residuals from the guess over "
            f"{POOR:g} times the noise): {label} won, objective {best:.6g} against "
            f"{guess_objective:.6g} from the guess ({guess_objective / best:.3g}× lower)"
            if label != "the guess" else
            f"started again from {len(result.starts) - 1} other points: none did better "
            f"than the guess (objective {best:.6g})"
        )  # fmt: skip
    lines += [
        "",
        "| parameter | guess | estimate | 95 % interval | unit |",
        "|---|---|---|---|---|",
    ]
    interval = result.interval()
    given = conditional(analysis, result)
    for i, name in enumerate(result.names):
        weak = " (weakly determined)" if _spread(result, i) > WEAK else ""
        if given.get(name):
            weak += " given " + ", ".join(held for held, _ in given[name])
        lines.append(
            f"| {name} | {result.guess.as_dict()[name]:.6g} | {result.estimate[i]:.6g} | "
            f"[{interval[i, 0]:.6g}, {interval[i, 1]:.6g}]{weak} | {parameters.UNITS[name]} |"
        )
    for name, partners in given.items():
        for held, slope in partners:
            lines.append(
                f"{name} is known only given {held} = {result.values[held]:.6g} (held: "
                f"{_why_held(analysis, result, held)}): a 10 % error in {held} moves it "
                f"by {abs(slope) * 10:.2g} %, which its interval does not include. Give {held}'s "
                f"uncertainty (--held-std {held}=0.3 for ±30 %) to include it; the log "
                "determines the combination in the table below."
            )
    if result.held_std:
        why = {n: " (not excited: the first fit's)" for n in result.held}
        shown = [f"{n} ±{100 * v:.3g} %{why.get(n, '')}" for n, v in result.held_std.items()]
        lines.append("the intervals include the held values' uncertainty (1σ): " + ", ".join(shown))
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
    if not result.converged:
        lines.append(
            f"Warning: the fit did not converge ({result.status}): these are where it "
            "stopped, not estimates."
        )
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
    if any(_spread(result, i) > WEAK for i in range(len(result.names))):
        lines.append(
            "Weakly determined estimates move together along a direction the log hardly "
            "sees; the combinations above are what it does determine. A longer log, or "
            "more excitation (turning while tilting), narrows them."
        )
    return "\n".join(lines)


def _why_held(analysis: Identifiability, result: Fit, name: str) -> str:
    if name in result.held:
        return "not excited by this log, at the guess's value"
    return dict(analysis.fixed).get(name, "not fitted")


def conditional(analysis: Identifiability, result: Fit) -> dict[str, list[tuple[str, float]]]:
    """The estimates known only given a held value that is not a measurement (one the log
    cannot tell apart from a fitted one) and has no stated uncertainty: estimate →
    [(held, d log estimate / d log held)], where a 10 % error in the held value moves
    the estimate by more than a tenth of its 95 % half-width."""
    measured = {name for name, reason in analysis.fixed if reason == "measured"}
    out = {}
    for i, (name, partners) in enumerate(result.conditional().items()):
        half = _spread(result, i)
        kept = [(held, slope) for held, slope in partners
                if held not in measured and held not in result.held_std
                and abs(slope) * 0.1 > 0.1 * half]  # fmt: skip
        if kept:
            out[name] = kept
    return out


def _relative(bounds: np.ndarray, value: float) -> float:
    return float((bounds[1] - bounds[0]) / 2 / abs(value)) if value else float("inf")


def unexcited(result: Fit) -> list[str]:
    """The fitted parameters the log does not excite: a 95 % half-width over the value
    (over :data:`~twr_symbolic.identification.fit.ZERO_GUESS` for one that may be 0)."""
    return [n for i, n in enumerate(result.names) if _spread(result, i) > 1]


def _spread(result: Fit, i: int) -> float:
    """The i-th estimate's 95 % half-width over its value (or over ZERO_GUESS for one
    fitted as itself, which may be 0)."""
    if result.linear and result.linear[i]:
        return 1.96 * _relative_std(result, i)
    return _relative(result.interval()[i], result.estimate[i])


def parameter_file(
    result: Fit,
    log_path,
    robot_hardware: Hardware | None = None,
    analysis: Identifiability | None = None,
    log: logs.Log | None = None,
) -> str:
    """The fitted robot as a parameter file that ``regenerate`` reads as any robot file.

    ``[parameters]`` gives every value: the fitted ones, and the guess's others exactly as
    they were (none is derived again by a preset's rules), the parameters the log does
    not excite at the guess's values (a fit leaves them anywhere along the direction it
    cannot see; :func:`identify` holds them there and fits the others again). Then the
    guess's hardware tables (:meth:`~twr_symbolic.hardware.Hardware.tables`), and
    ``[fit]``: the fit's statistics (the estimates with their standard deviations and
    95 % intervals, the combinations the log determines, what the estimates are
    conditional on, the offsets, the residuals), the log's name and SHA-256, and the
    sensors it was read with. A robot file's reader ignores ``[fit]``;
    :func:`read_fit` reads it.
    """
    unseen = unexcited(result)
    fitted = [name for name in result.names if name not in unseen]
    held = [*result.held, *unseen]
    values = {**result.values, **{name: result.guess.as_dict()[name] for name in unseen}}
    lines = [
        f"# Fitted by twr-symbolic identify from {Path(log_path).name}, starting from "
        f"{result.guess.label}.",
        f"# Fitted: {', '.join(fitted) or 'none'}; every other value is the guess's, as given"
        + (f" (not excited by the log: {', '.join(held)})." if held else "."),
        "",
        "[parameters]",
        *(f"{name} = {values[name]!r}" for name in parameters.NAMES),
    ]
    tables = "" if robot_hardware is None else robot_hardware.tables()
    return "\n".join(lines) + "\n" + tables + _fit_table(result, log_path, analysis, log, held)


def _fit_table(result: Fit, log_path, analysis, log, held) -> str:
    interval, index = result.interval(), {name: i for i, name in enumerate(result.names)}
    path = Path(log_path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else ""
    lines = [
        "",
        f"# The fit's statistics; a robot file's reader ignores [{parameters.FIT_TABLE}].",
        f"[{parameters.FIT_TABLE}]",
        f"log = {json.dumps(path.name)}",
        f"log_sha256 = {json.dumps(digest)}",
        f"plant = {json.dumps(result.form)}",
        f"status = {json.dumps(result.status)}",
        f"iterations = {result.iterations}",
        f"objective = {result.objective!r}",
        f"fitted = {_array(n for n in result.names if n not in held)}",
        f"not_excited = {_array(held)}",
        f"residual_rms = {_inline(zip(layout.MEASUREMENTS, result.residual_rms.tolist()))}",
        "level = 0.95",
    ]
    if result.held_std:
        lines.append(f"held_std = {_inline(result.held_std.items())}")
    lines += ["", f"[{parameters.FIT_TABLE}.estimates]"]
    for name in result.names:
        i = index[name]
        lines.append(f"{name} = " + _inline([
            ("value", float(result.estimate[i])), ("std", float(result.std[i])),
            ("interval", interval[i].tolist()),
        ]))  # fmt: skip
    reference = result.k_names[result.reference]
    ratio_interval = result.ratio_interval()
    lines += ["", f"[{parameters.FIT_TABLE}.combinations]"]
    for j, i in enumerate(result.ratio_indices):
        lines.append(f'"{result.k_names[i]}/{reference}" = ' + _inline([
            ("value", float(result.ratios()[j])), ("interval", ratio_interval[j].tolist()),
        ]))  # fmt: skip
    given = result.conditional()
    if any(given.values()):
        lines += ["", "# d log(estimate) / d log(held value) of the held values that move "
                  "an estimate", f"[{parameters.FIT_TABLE}.conditional]"]  # fmt: skip
        lines += [f"{name} = {_inline(partners)}" for name, partners in given.items() if partners]
    lines += ["", f"[{parameters.FIT_TABLE}.offsets]"]
    for name, value, std in zip(OFFSETS, result.offsets, result.offsets_std):
        lines.append(f"{name} = {_inline([('value', float(value)), ('std', float(std))])}")
    if log is not None:
        sensors = {k: v for k, v in dataclasses.asdict(log.sensors).items() if v is not None}
        lines += ["", "# The log's metadata: the sensors it was read with",
                  f"[{parameters.FIT_TABLE}.log_sensors]",
                  f"sample_period = {log.sample_period!r}", f"v_max = {log.v_max!r}",
                  *(f"{name} = {value!r}" for name, value in sensors.items())]  # fmt: skip
    return "\n".join(lines) + "\n"


def _toml(value) -> str:
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(float(value)) if not isinstance(value, (bool, int)) else repr(value).lower()


def _array(items) -> str:
    return _toml(list(items))


def _inline(pairs) -> str:
    return "{ " + ", ".join(f"{name} = {_toml(value)}" for name, value in pairs) + " }"


def read_fit(path: str | Path) -> dict:
    """The ``[fit]`` table of a file :func:`parameter_file` wrote (``{}`` if it has none):
    the estimates with their standard deviations and intervals, and the rest."""
    _, document = parameters.read(Path(path))
    table = document.get(parameters.FIT_TABLE, {})
    if not isinstance(table, dict):
        raise InputError(f"{path}: '{parameters.FIT_TABLE}' must be a table")
    return table


def write(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` whole, or not at all."""
    path = Path(path)
    if path.exists() and path.is_dir():
        raise InputError(f"--output {path} is a folder, not a file")
    return outputs.write_text(path, text)  # atomic; nothing after an interrupt
