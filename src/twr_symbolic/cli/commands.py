"""The ``twr-symbolic`` subcommands: each turns its parsed arguments into a run and its output.

Every command that uses a generated folder knows which robot it holds (:func:`folder`):
``--params`` names the robot, and a command regenerates the folder exactly when its
manifest's ``input_hash`` differs from the robot, design options and toolkit asked for.
The symbolic side is imported only when a command needs it, so that ``simulate``,
``demo`` and ``robustness`` start without SymPy when nothing is stale.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import math
import sys
from pathlib import Path

from .. import hardware, outputs, parameters
from ..errors import InputError, NotConverged, SettingsError, number_setting
from ..layout import (
    CONTROLLERS,
    MAX_SAMPLES,
    STATE,
    default_folder,
    is_generated,
)
from ..runtime import artefacts
from ..runtime import loop as runtime
from ..sensor_settings import SensorSettings
from ..studies import demo, robots, robustness, scenarios

__all__ = ["COMMANDS"]


def _overrides(args: argparse.Namespace) -> dict:
    """The design options given on the command line (the others stay as recorded)."""
    names = ("pitch_gains", "yaw_gains", "lqr_q", "lqr_r", "flat_normalization")
    return {name: getattr(args, name) for name in names if getattr(args, name) is not None}


def _folder(args: argparse.Namespace) -> Path:
    """The generated folder of a command, regenerated first if it is not the robot asked for.

    ``--generated DIR`` names it; else, with ``--params`` or a design option, the
    default folder (``$TWR_SYMBOLIC_GENERATED``, else ./generated); else the folder
    found (:func:`twr_symbolic.runtime.artefacts.artefacts`). It is regenerated when
    its ``input_hash`` is not that of the robot, options and toolkit asked for;
    without ``--params`` the robot it holds is kept.
    """
    from ..codegen import request

    overrides = _overrides(args)
    folder = args.generated
    if folder is None:
        folder = default_folder()
        if args.params is None and not overrides:
            try:
                folder = artefacts.artefacts()
            except artefacts.GeneratedError:
                pass  # none anywhere: the default robot, into the default folder
    elif args.params is None and not is_generated(folder):
        # A mistyped folder is not silently filled with the default robot.
        what = (
            "is a file, not a folder" if Path(folder).is_file() else "holds no generated artefacts"
        )
        raise InputError(
            f"--generated {folder}: {what}; create them with "
            f"'twr-symbolic regenerate --generated {folder}', or name the robot with --params"
        )
    wanted = request.request(args.params, overrides, folder)
    if not request.is_current(wanted, folder):
        from ..codegen.regenerate import regenerate

        regenerate(wanted.params, folder, wanted.options, if_stale=True, hardware=wanted.hardware)
    return Path(folder)


def _warn(lines) -> None:
    for line in lines:
        print(f"twr-symbolic: warning: {line}", file=sys.stderr)


def _loop_options(args: argparse.Namespace, defaults: dict) -> dict:
    """gyro_noise, encoder_counts (0: exact) and delay, each given or at its default."""
    chosen = {k: getattr(args, k) for k in defaults if getattr(args, k) is not None}
    values = {**defaults, **chosen}
    values["encoder_counts"] = values["encoder_counts"] or None
    return values


_IMU_OPTIONS = {
    "gyro_noise_density": "gyro_noise_density",
    "accel_noise_density": "accel_noise_density",
    "accel_bias": "accel_bias",
    "gyro_bias": "gyro_initial_bias",
    "imu_height": "imu_height",
}


def _imu(args: argparse.Namespace, robot: SensorSettings | None = None) -> SensorSettings:
    """The simulated sensors an estimator reads: the robot's (``robot``, else the
    defaults) with the options given."""
    given = {
        field: getattr(args, o) for o, field in _IMU_OPTIONS.items() if getattr(args, o) is not None
    }
    if given and args.estimator == "none":
        names = ", ".join(
            "--" + o.replace("_", "-") for o in _IMU_OPTIONS if getattr(args, o) is not None
        )
        raise InputError(f"{names}: the simulated IMU is read by an estimator only (--estimator)")
    if args.estimator != "none" and args.encoder_counts == 0:
        raise InputError(
            "--encoder-counts 0 (exact wheel angles) is for the true state; an estimator "
            "reads encoders of a resolution: counts ≥ 1 (default: 360)"
        )
    if args.estimator != "none" and args.gyro_noise is not None:
        raise InputError(
            "--gyro-noise is the noise on the true pitch rate without an estimator; with "
            "--estimator the gyro's noise is --gyro-noise-density"
        )
    return dataclasses.replace(robot or SensorSettings(), **given)


def _timing(args: argparse.Namespace, folder: Path) -> dict:
    """sample_period and v_max: given, else the robot's (the folder's hardware)."""
    robot = artefacts.hardware(folder)
    return {
        "sample_period": robot.sample_period if args.sample_period is None else args.sample_period,
        "v_max": robot.v_max if args.v_max is None else args.v_max,
    }


def _report(args: argparse.Namespace) -> None:
    from .. import report
    from ..codegen import request

    folder = args.generated if args.generated is not None else default_folder()
    wanted = request.request(args.params, _overrides(args), folder)
    design = wanted.design()
    origins = parameters.origins(args.params) if args.params is not None else None
    result = report.build(wanted.params, design, wanted.hardware, origins)
    warnings = design.warnings(wanted.hardware.v_max)
    if args.json:
        print(outputs.to_json({**result, "warnings": warnings}, indent=2, sort_keys=True))
    else:
        print(report.to_text(result))
    _warn(warnings)


def _identify(args: argparse.Namespace) -> None:
    from ..identification import identify

    guess, robot_hardware = hardware.load(args.params)
    free = None if args.free is None else [n.strip() for n in args.free.split(",") if n.strip()]
    interval = number_setting("interval", args.interval, 0.0, 1.0, unit="s", low_open=True)
    analysis, result, log = identify.identify(
        args.log, guess, free=free, interval=interval, held_std=_held_std(args.held_std),
        max_time=args.max_time,
        progress=lambda line: print(f"identify: {line}", file=sys.stderr, flush=True),
    )  # fmt: skip
    print(identify.report(analysis, result, log, args.log))
    if result.converged or args.write_anyway:
        text = identify.parameter_file(result, args.log, robot_hardware, analysis, log)
        identify.write(args.output, text)
        print(f"wrote {args.output}: make regenerate-model PARAMS={args.output}")
    if not result.converged:
        written = f"wrote {args.output} anyway" if args.write_anyway else "wrote nothing"
        raise NotConverged(
            f"the fit did not converge ({result.status}, {result.iterations} iterations, "
            f"{result.seconds:.1f} s, objective {result.objective:.6g}): {written}"
            + ("" if args.write_anyway else " (--write-anyway writes where it stopped)")
        )


def _held_std(text: str | None) -> dict[str, float]:
    """``f_m=0.3,J_roll=0.1`` → {name: relative standard deviation}."""
    if not text:
        return {}
    out = {}
    for item in (part.strip() for part in text.split(",") if part.strip()):
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value) if sep else float("nan")
        except ValueError:
            out[name.strip()] = float("nan")
        if not sep or not math.isfinite(out[name.strip()]) or out[name.strip()] <= 0:
            raise SettingsError(
                f"--held-std takes NAME=REL pairs (a held parameter and its relative "
                f"standard deviation, e.g. f_m=0.3 for ±30 %), got {item!r}"
            )
    return out


def _simulate(args: argparse.Namespace) -> None:
    if args.plot is not None:
        _require_matplotlib()
        outputs.check_folder(args.plot)
    if args.write_log is not None:
        if args.estimator == "none":
            raise InputError("--write-log needs --estimator: a run on the exact state "
                             "simulates no IMU to log")  # fmt: skip
        if args.write_log.is_dir():
            raise InputError(f"--write-log {args.write_log} is a folder, not a file")
    _imu(args)  # its options checked before a regeneration
    folder = _folder(args)
    plant = None if args.plant_params is None else parameters.load(args.plant_params)
    sensors = runtime.Sensors(
        seed=args.seed,
        imu=_imu(args, artefacts.hardware(folder).sensors),
        **_loop_options(args, {"gyro_noise": 0.0, "encoder_counts": 0, "delay": 0}),
    )
    timing = _timing(args, folder)
    max_samples = MAX_SAMPLES
    if args.max_duration is not None:
        longest = number_setting("max_duration", args.max_duration, 0.0, unit="s", low_open=True)
        period = number_setting(
            "sample_period", timing["sample_period"], 0.0, unit="s", low_open=True
        )
        max_samples = max(1, round(longest / period))
    result = scenarios.simulate(
        args.scenario, args.controller, args.plant, psi0=args.psi0, duration=args.duration,
        backend=args.backend, engine=args.engine, params=plant, sensors=sensors,
        estimator=args.estimator, directory=folder, max_samples=max_samples, **timing,
    )  # fmt: skip
    summary = {**result.summary(), "artefacts": artefacts.provenance(folder)}
    if args.write_log is not None:
        from ..runtime import log as logs

        robot = plant or artefacts.robot(folder)
        design = artefacts.robot(folder)
        logs.write(args.write_log, logs.from_run(
            result.trajectory, result.settings, artefacts.parameter_vector(robot, folder),
            parameters=f"{design.label} ({design.digest()})", directory=folder,
            source=f"twr-symbolic simulate: {args.scenario}, {args.plant} plant ({robot.label}), "
            f"{args.controller} on the {args.estimator} estimate",
        ))  # fmt: skip
    if args.plot is not None:
        from ..studies import figures

        flat = scenarios.flat_coefficients(folder)
        name = figures.file_name(result, args.backend, args.engine, args.seed)
        outputs.write_figure(figures.run_figure(result, flat), args.plot / name)
    if args.json:
        print(outputs.to_json(summary, indent=2))
        _warn(summary["warnings"])
        return
    ended = {"ok": "ok", "fell": "fell at {:.3f} s", "diverged": "diverged at {:.3f} s"}
    status = ended[summary["status"]].format(summary["fell_at"])
    reads = "" if args.estimator == "none" else f", {args.estimator} estimator"
    print(f"{args.scenario}, {args.controller}, {args.plant} plant{reads}: {status}")
    print(f"  {robots.describe(result.robots)}")
    print(f"  loop: {_loop_line(summary['loop'])}")
    for key, value in summary["metrics"].items():
        label, unit, _ = scenarios.METRICS[key]
        shown = "—" if value is None else f"{_stable(value)} {unit}"
        print(f"  {label:<28} {shown}")
    state = ", ".join(f"{n} {_stable(v)}" for n, v in zip(STATE, summary["final_state"]))
    print(f"  final state [rad, rad/s]: {state}")
    x, y = summary["final_position"]
    print(f"  final position [m]: X {_stable(x)}, Y {_stable(y)}")
    if "estimation" in summary:
        errors = summary["estimation"]
        shown = ", ".join(
            f"{name} {errors[name]['rms']:.3g} / {errors[name]['peak']:.3g}" for name in errors
        )
        print(f"  estimate's error, RMS / peak [rad, rad/s]: {shown}")
    if "contact" in summary:
        c = summary["contact"]
        friction = (
            f"friction needed {c['friction_needed']:.2f}"
            if c["max_friction_use"] < 0.999
            else f"all the friction there is ({c['friction_needed']:.2g}): a tyre slid"
        )
        print(
            f"  contact: both tyres rolling until {c['rolling_until']:.3f} s, slip up to "
            f"{c['max_slip']:.2g} m/s, {c['lift_off_samples']} samples with a tyre lifting, "
            f"{friction}"
        )
    _warn(summary["warnings"])


def _loop_line(loop: dict) -> str:
    """``h = 1 ms, ±8 V, ideal driver``: the run's period, voltage limit and motor driver."""
    driver = loop["driver"]
    if hardware.Driver(**driver).ideal:
        shown = "ideal driver"
    else:
        steps = f"{driver['pwm_steps']} PWM steps" if driver["pwm_steps"] else "continuous PWM"
        shown = f"driver of {steps}, deadband {100 * driver['deadband']:g} %"
        if driver["internal_resistance"]:
            shown += f", supply {driver['internal_resistance']:g} ohm"
    return f"h = {1e3 * loop['sample_period']:g} ms, ±{loop['v_max']:g} V, {shown}"


def _stable(value) -> str:
    """A number of a run as text, to the digits that do not depend on the C library: four
    significant ones, and 0 below 1e-9 (the rounding residue of a quantity that is zero);
    ``--json`` keeps every digit."""
    return f"{0.0 if abs(value) < 1e-9 else value:.4g}"  # NaN and inf as they are


def _require_matplotlib(what: str = "--plot") -> None:
    if importlib.util.find_spec("matplotlib") is None:
        raise InputError(
            f"{what} needs matplotlib: pip install 'twr-symbolic[notebooks]' (or matplotlib)"
        )


def _demo(args: argparse.Namespace) -> None:
    if not args.no_plots:
        _require_matplotlib("demo (its figures)")
    outputs.check_folder(args.out)
    folder = _folder(args)
    print(demo.run_demo(args.out, args.engine, plots=not args.no_plots, directory=folder), end="")


def _robustness(args: argparse.Namespace) -> None:
    study = robustness.RobustnessSettings()
    defaults = {
        "gyro_noise": study.gyro_noise,
        "encoder_counts": study.encoder_counts,
        "delay": study.delay,
    }
    options = dict(
        runs=args.runs, seed=args.seed, mismatch=args.mismatch, plant=args.plant,
        estimator=args.estimator, **_loop_options(args, defaults),
        sample_period=args.sample_period, v_max=args.v_max,
    )  # fmt: skip
    robustness.RobustnessSettings(imu=_imu(args), **options)  # checked before a regeneration
    if args.plot is not None:
        _require_matplotlib()
        outputs.check_folder(args.plot)
    engine = _campaign_engine(args)
    folder = _folder(args)
    settings = robustness.RobustnessSettings(
        imu=_imu(args, artefacts.hardware(folder).sensors), **options
    )
    result = robustness.run_study(settings, threads=args.threads, directory=folder, engine=engine)
    if args.plot is not None:
        robustness.figures(result, args.plot)
    if args.json:
        summary = {**result.to_json(), "artefacts": artefacts.provenance(folder)}
        print(outputs.to_json(summary, indent=2))
    else:
        print(robustness.markdown(result), end="")


def _tune(args: argparse.Namespace) -> None:
    from ..studies import uncertainty
    from ..studies.tuning import report, search

    given = {} if args.uncertainty is None else {"uncertainty": uncertainty.load(args.uncertainty)}
    settings = search.TuneSettings(
        controller=args.controller, **given, robots=args.robots,
        held_out=args.held_out, seed=args.seed, estimator=args.estimator,
        generations=args.generations,
    )  # fmt: skip
    if args.output is not None:
        outputs.check_file(args.output)
    if args.plot is not None:
        _require_matplotlib()
        outputs.check_folder(args.plot)
    engine = _campaign_engine(args)
    folder = _folder(args)
    progress = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
    result = search.tune(settings, engine=engine, directory=folder, progress=progress)
    print(report.text(result), end="")
    if args.plot is not None:
        path = report.figure(result, Path(args.plot) / f"tune_{args.controller}.png")
        print(f"tune: wrote {path}", file=sys.stderr)
    if args.output is not None:
        path = outputs.write_text(args.output, report.robot_file(result, folder))
        print(f"tune: wrote {path}: make regenerate-model PARAMS={path}", file=sys.stderr)


def _analyze(args: argparse.Namespace) -> None:
    from ..studies import analysis

    runtime.Sensors(delay=args.delay)  # checked before a regeneration
    if args.plot is not None:
        _require_matplotlib()
        outputs.check_folder(args.plot)
    folder = _folder(args)
    controllers = CONTROLLERS if args.controller == "both" else (args.controller,)
    result = analysis.analyze(controllers, args.estimator, args.delay, args.form, folder)
    if args.plot is not None:
        from ..studies.analysis import figures

        for path in figures.figures(result, args.plot):
            print(f"analyze: wrote {path}", file=sys.stderr)
    if args.json:
        print(outputs.to_json({**result.to_json(), "artefacts": artefacts.provenance(folder)},
                              indent=2))  # fmt: skip
    else:
        print(analysis.to_text(result), end="")
    _warn(result.warnings())


def _campaign_engine(args: argparse.Namespace):
    """The engine of a study's runs: this process's threads, or Dask (checked here)."""
    from ..studies import campaign

    on_dask = args.dask or args.scheduler is not None
    if not on_dask:
        given = [f"--{name}" for name in ("workers", "checkpoint") if getattr(args, name)]
        if given:
            raise InputError(f"{', '.join(given)}: for a study on Dask (--dask or --scheduler)")
        return None
    if args.threads is not None:
        raise InputError("--threads is this process's; on Dask a worker is a process (--workers)")
    if args.workers is not None and args.scheduler is not None:
        raise InputError("--workers sizes the LocalCluster; a --scheduler's cluster has its own")
    if importlib.util.find_spec("distributed") is None:
        raise InputError("--dask needs dask.distributed: pip install 'twr-symbolic[dask]'")
    if args.checkpoint is not None and args.checkpoint.exists() and not args.checkpoint.is_dir():
        raise InputError(f"--checkpoint {args.checkpoint} is a file, not a folder")
    return campaign.Dask(
        scheduler=args.scheduler, workers=args.workers, checkpoint=args.checkpoint,
        progress=campaign.progress_to_stderr,
    )  # fmt: skip


def _mjcf(args: argparse.Namespace) -> None:
    from ..physics.mjcf import mjcf

    if args.params is not None:
        robot = parameters.load(args.params)
    else:  # as everywhere: the robot of the generated folder found, else the default
        try:
            robot = artefacts.robot()
        except artefacts.GeneratedError:
            robot = parameters.load(parameters.DEFAULT_PRESET)
    text = mjcf(
        robot, slope=args.slope, step_height=args.step_height, step_at=args.step_at,
        friction=args.friction,
    )  # fmt: skip
    if args.output is None:
        print(text, end="")
    else:
        outputs.write_text(args.output, text)
        print(
            f"mjcf: wrote {args.output} for {robot.label} ({robot.digest()[7:19]})",
            file=sys.stderr,
        )


def _regenerate(args: argparse.Namespace) -> None:
    from ..codegen.regenerate import regenerate

    regenerate(
        args.params, args.out, _overrides(args),
        if_stale=args.if_stale, compile_check=not args.no_compile_check,
    )  # fmt: skip


#: Each subcommand's function.
COMMANDS = {
    "report": _report,
    "regenerate": _regenerate,
    "simulate": _simulate,
    "demo": _demo,
    "robustness": _robustness,
    "tune": _tune,
    "mjcf": _mjcf,
    "identify": _identify,
    "analyze": _analyze,
}
