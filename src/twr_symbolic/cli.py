"""The ``twr-symbolic`` command line.

Every command that uses a generated folder knows which robot it holds: ``--params``
names the robot (a preset or a TOML file), and a command regenerates the folder
exactly when its manifest's ``input_hash`` differs from the robot, design options and
toolkit asked for; without ``--params`` (or a design option) the robot the folder
holds is kept. The symbolic side is imported only when a command needs it, so that
``simulate``, ``demo`` and ``robustness`` start without SymPy when nothing is stale.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import re
import sys
from pathlib import Path

from . import __version__, outputs, parameters
from .compiler import CompileError
from .design.options import DEFAULT_PITCH_GAINS, DEFAULT_YAW_GAINS, NORMALIZATIONS
from .errors import InputError, Interrupted, number_setting, terminate_raises
from .layout import (
    CONTROLLERS,
    ESTIMATORS,
    GENERATED,
    MAX_DELAY,
    MAX_SAMPLES,
    PHYSICS_PLANTS,
    PLANTS,
    STATE,
    default_folder,
    is_generated,
)
from .physics.mjcf import DEFAULT_FRICTION as MJCF_FRICTION
from .physics.mjcf import DEFAULT_STEP_AT as MJCF_STEP_AT
from .runtime import artefacts
from .runtime import loop as runtime
from .runtime.artefacts import BACKENDS
from .sensor_settings import SensorSettings
from .studies import demo, robots, robustness, scenarios
from .studies.scenarios import (
    CONTACT_SCENARIOS,
    ENGINES,
    IDENTIFICATION_SCENARIOS,
    SCENARIOS,
)

__all__ = ["main"]

#: The options that take a comma-separated list of numbers (which may be negative).
_LISTS = ("--pitch-gains", "--yaw-gains", "--lqr-q")
_NUMBER_LIST = re.compile(r"^-?[0-9.eE+-]+(,-?[0-9.eE+-]*)*$")


def _numbers(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def _glued(argv: list[str]) -> list[str]:
    """``--pitch-gains -1,15,15,15`` as ``--pitch-gains=-1,15,15,15``.

    argparse reads a value that starts with ``-`` and is not a plain number as the
    next option; a list of numbers is glued to its option so that its validation
    (not argparse) says what is wrong with it.
    """
    out, i = [], 0
    while i < len(argv):
        if argv[i] in _LISTS and i + 1 < len(argv) and _NUMBER_LIST.match(argv[i + 1]):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="twr-symbolic",
        description="Symbolic dynamics and controllers of a two-wheeled balancing robot.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    presets = ", ".join(sorted(parameters.PRESETS))

    robot = argparse.ArgumentParser(add_help=False)
    robot.add_argument(
        "--params", default=None, metavar="NAME_OR_TOML",
        help=f"the robot: a preset ({presets}) or a TOML file (default: the robot the "
        f"generated folder holds, else {parameters.DEFAULT_PRESET})",
    )  # fmt: skip
    robot.add_argument(
        "--pitch-gains", type=_numbers, default=None, metavar="C1,C2,C3,C4",
        help="backstepping gains c of the pitch law, each > 0 [1/s] (default: as recorded, "
        f"else {','.join(f'{c:g}' for c in DEFAULT_PITCH_GAINS)})",
    )  # fmt: skip
    robot.add_argument(
        "--yaw-gains", type=_numbers, default=None, metavar="C1,C2",
        help="backstepping gains c of the yaw law, each > 0 [1/s] (default: as recorded, "
        f"else {','.join(f'{c:g}' for c in DEFAULT_YAW_GAINS)})",
    )  # fmt: skip
    robot.add_argument(
        "--lqr-q", type=_numbers, default=None, metavar="Q1,Q2,Q3,Q4",
        help="diagonal of the pitch LQR state weight Q, ≥ 0 (default: as recorded, else 1,1,1,1)",
    )  # fmt: skip
    robot.add_argument(
        "--lqr-r", type=float, default=None, metavar="R",
        help="LQR input weight R > 0 [1/V²] (default: as recorded, else 1)",
    )  # fmt: skip
    robot.add_argument(
        "--flat-normalization", choices=NORMALIZATIONS, default=None,
        help="scale of the flat output (default: as recorded, else pitch: ψ coefficient 1, "
        "as eq. 23)",
    )  # fmt: skip

    folder = argparse.ArgumentParser(add_help=False)
    folder.add_argument(
        "--generated", type=Path, default=None, metavar="DIR",
        help=f"the generated folder (default: ${GENERATED}, else ./generated, else the "
        "installed artefacts)",
    )  # fmt: skip

    study = robustness.RobustnessSettings()  # the study's defaults, in one place
    plant_option = dict(
        choices=(*PLANTS, *PHYSICS_PLANTS), default="exact",
        help="the simulated plant: a generated form, or mujoco, a physics engine's contact "
        "model (pip install 'twr-symbolic[mujoco]') (default: exact)",
    )  # fmt: skip
    loop = argparse.ArgumentParser(add_help=False)
    loop.add_argument(
        "--engine", choices=ENGINES, default="c",
        help="the closed loop: the Python runtime or the plain-C loop (default: c)",
    )  # fmt: skip
    loop.add_argument(
        "--seed", type=int, default=0, metavar="N",
        help="seed of every random draw, ≥ 0 (default: 0)",
    )  # fmt: skip
    loop.add_argument(
        "--gyro-noise", type=float, default=None, metavar="RAD_PER_S",
        help="std of the white noise on the pitch rate [rad/s] "
        f"(default: 0, robustness {study.gyro_noise:g})",
    )  # fmt: skip
    loop.add_argument(
        "--encoder-counts", type=int, default=None, metavar="N",
        help="counts per wheel revolution, 0 for exact wheel angles "
        f"(default: 0, robustness {study.encoder_counts})",
    )  # fmt: skip
    loop.add_argument(
        "--delay", type=int, default=None, metavar="SAMPLES",
        help=f"samples between measuring and acting, below {MAX_DELAY} and the run's length "
        f"(default: 0, robustness {study.delay})",
    )  # fmt: skip
    imu = SensorSettings()  # the simulated sensors' defaults, in one place
    loop.add_argument(
        "--estimator", choices=ESTIMATORS, default="none",
        help="what the controllers read: the true state (none), or the estimate of a "
        "complementary, Kalman or extended Kalman filter from the simulated IMU and "
        "encoders (default: none)",
    )  # fmt: skip
    loop.add_argument(
        "--gyro-noise-density", type=float, default=None, metavar="RAD_PER_S_SQRT_HZ",
        help="with an estimator: the gyro's rate noise density [rad/s/√Hz] "
        f"(default: {imu.gyro_noise_density:.3g}, MPU-6050)",
    )  # fmt: skip
    loop.add_argument(
        "--accel-noise-density", type=float, default=None, metavar="M_PER_S2_SQRT_HZ",
        help="with an estimator: the accelerometer's noise density [m/s²/√Hz] "
        f"(default: {imu.accel_noise_density:.3g}, MPU-6050)",
    )  # fmt: skip
    loop.add_argument(
        "--accel-bias", type=float, default=None, metavar="M_PER_S2",
        help="with an estimator: the accelerometer's offset on x and z [m/s²] "
        f"(default: {imu.accel_bias:.3g}, 1 mg after calibration; uncalibrated up to 0.49)",
    )  # fmt: skip
    loop.add_argument(
        "--gyro-bias", type=float, default=None, metavar="RAD_PER_S",
        help="with an estimator: the gyro's bias at the start [rad/s] "
        f"(default: {imu.gyro_initial_bias:.3g}, 20 °/s)",
    )  # fmt: skip
    loop.add_argument(
        "--imu-height", type=float, default=None, metavar="M",
        help="with an estimator: the IMU's height above the axle, in [0, H] [m] "
        "(default: the body's centre of mass, L)",
    )  # fmt: skip
    loop.add_argument(
        "--plot", type=Path, default=None, metavar="DIR",
        help="write the figures into DIR (PNG; needs matplotlib; default: none)",
    )  # fmt: skip
    loop.add_argument("--json", action="store_true", help="print one JSON object instead of text")

    rep = commands.add_parser(
        "report", parents=[robot, folder],
        help="print the robot's parameters, linearized models and controller designs",
    )  # fmt: skip
    rep.add_argument("--json", action="store_true", help="print one JSON object instead of text")

    regen = commands.add_parser(
        "regenerate", parents=[robot],
        help="write the CasADi functions, C code and manifest of a robot (atomically)",
    )  # fmt: skip
    regen.add_argument(
        "--generated", "--out", dest="out", default=None, metavar="DIR",
        help=f"the generated folder (default: ${GENERATED}, else ./generated)",
    )  # fmt: skip
    regen.add_argument(
        "--if-stale", action="store_true",
        help="do nothing when the folder already holds this robot, options and toolkit",
    )  # fmt: skip
    regen.add_argument(
        "--no-compile-check", action="store_true",
        help="skip compiling the C with the strict flags before accepting it",
    )  # fmt: skip

    sim = commands.add_parser(
        "simulate", parents=[robot, folder, loop], help="run one closed-loop scenario"
    )
    sim.add_argument(
        "--scenario", choices=(*SCENARIOS, *CONTACT_SCENARIOS, *IDENTIFICATION_SCENARIOS),
        default="balance",
        help="balance from a tilt, sine tracking, a yaw ramp, X-Y motion; on the mujoco "
        "plant also a slope, a step in the floor, low friction; excitation (multisines on "
        "the flat output and the heading, for a log to identify from; default: balance)",
    )  # fmt: skip
    sim.add_argument(
        "--controller", choices=CONTROLLERS, default="backstepping",
        help="the control laws (default: backstepping)",
    )  # fmt: skip
    sim.add_argument("--plant", **plant_option)
    sim.add_argument(
        "--plant-params", default=None, metavar="NAME_OR_TOML",
        help="simulate another robot than the one designed for (a mismatch run; default: "
        "the design's robot)",
    )  # fmt: skip
    sim.add_argument(
        "--psi0", type=float, default=None, metavar="RAD",
        help=f"initial tilt [rad] (default: {scenarios.DEFAULT_PSI0} for balance, else 0)",
    )  # fmt: skip
    sim.add_argument(
        "--duration", type=float, default=None, metavar="S",
        help="length of the run [s] (default: "
        + ", ".join(f"{name} {value:g}" for name, value in scenarios.DURATION.items())
        + ")",
    )  # fmt: skip
    sim.add_argument(
        "--max-duration", type=float, default=None, metavar="S",
        help=f"the longest run accepted [s] (default: {MAX_SAMPLES} samples, 600 s at 1 kHz; "
        "a run takes ~150 bytes a sample)",
    )  # fmt: skip
    sim.add_argument(
        "--v-max", type=float, default=runtime.DEFAULT_V_MAX, metavar="V",
        help=f"saturation of each motor voltage [V] (default: {runtime.DEFAULT_V_MAX:g})",
    )  # fmt: skip
    sim.add_argument(
        "--backend", choices=BACKENDS, default="casadi",
        help="the generated functions the Python engine calls (default: casadi)",
    )  # fmt: skip
    sim.add_argument(
        "--write-log", type=Path, default=None, metavar="CSV",
        help="also write what the robot measured and was driven with, as a robot's log for "
        "`identify` (default: none; needs --estimator)",
    )  # fmt: skip

    ide = commands.add_parser(
        "identify", help="fit a robot's parameters to its log and write a parameter file"
    )
    ide.add_argument(
        "--log", type=Path, required=True, metavar="CSV",
        help="the robot's log to fit (default: none, required)",
    )  # fmt: skip
    ide.add_argument(
        "--params", default=parameters.DEFAULT_PRESET, metavar="NAME_OR_TOML",
        help=f"the robot: a preset ({presets}) or a TOML file (default: "
        f"{parameters.DEFAULT_PRESET}; the guess the fit starts from)",
    )  # fmt: skip
    ide.add_argument(
        "--output", type=Path, required=True, metavar="TOML",
        help="the file to write (default: none, required; the fitted parameter file, which "
        "regenerate --params takes)",
    )  # fmt: skip
    ide.add_argument(
        "--free", default=None, metavar="LIST",
        help="the parameters to fit, comma-separated (default: all a log can determine)",
    )  # fmt: skip
    ide.add_argument(
        "--interval", type=float, default=0.02, metavar="S",
        help="the multiple-shooting interval [s] (default: 0.02)",
    )  # fmt: skip

    dem = commands.add_parser(
        "demo", parents=[robot, folder],
        help="every scenario on every plant for both controllers: the table and the figures",
    )  # fmt: skip
    dem.add_argument(
        "--out", type=Path, default=Path("build/demo"), metavar="DIR",
        help="where the metrics (Markdown, JSON) and figures go (default: build/demo)",
    )  # fmt: skip
    dem.add_argument(
        "--engine", choices=ENGINES, default="c",
        help="the closed loop: the Python runtime or the plain-C loop (default: c)",
    )  # fmt: skip
    dem.add_argument("--no-plots", action="store_true", help="write the metrics only")

    rob = commands.add_parser(
        "robustness", parents=[robot, folder, loop],
        help="Monte Carlo over plant mismatch and sensor imperfections, both controllers",
    )  # fmt: skip
    rob.add_argument(
        "--runs", type=int, default=study.runs, metavar="N",
        help=f"Monte Carlo samples, 1 … {robustness.MAX_RUNS} (default: {study.runs})",
    )  # fmt: skip
    rob.add_argument(
        "--mismatch", type=float, default=study.mismatch, metavar="F",
        help="relative plant-parameter mismatch, uniform in ±F, 0 ≤ F ≤ 0.99 "
        f"(default: {study.mismatch:g})",
    )  # fmt: skip
    rob.add_argument("--plant", **plant_option)
    rob.add_argument(
        "--threads", type=int, default=None, metavar="N",
        help="worker threads (default: one per core; the result does not depend on it)",
    )  # fmt: skip
    model = commands.add_parser(
        "mjcf", parents=[robot],
        help="write the robot as a MuJoCo model (MJCF): free body, hinged wheels, motors",
    )  # fmt: skip
    model.add_argument(
        "--output", type=Path, default=None, metavar="FILE",
        help="the file to write (default: standard output; the MJCF model)",
    )  # fmt: skip
    model.add_argument(
        "--slope", type=float, default=0.0, metavar="RAD",
        help="incline of the floor, rising towards +x [rad] (default: 0)",
    )  # fmt: skip
    model.add_argument(
        "--step-height", type=float, default=0.0, metavar="M",
        help="height of a step in the floor [m] (default: 0, none)",
    )  # fmt: skip
    model.add_argument(
        "--step-at", type=float, default=MJCF_STEP_AT, metavar="M",
        help=f"where the step starts, ahead along +x [m] (default: {MJCF_STEP_AT:g})",
    )  # fmt: skip
    model.add_argument(
        "--friction", type=float, default=MJCF_FRICTION, metavar="MU",
        help=f"friction coefficient of tyre and floor (default: {MJCF_FRICTION:g})",
    )  # fmt: skip
    return parser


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
    from .codegen import request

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
        from .codegen.regenerate import regenerate

        regenerate(wanted.params, folder, wanted.options, if_stale=True)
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


def _imu(args: argparse.Namespace) -> SensorSettings:
    """The simulated sensors an estimator reads, from the options given."""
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
    return SensorSettings(**given)


def _report(args: argparse.Namespace) -> None:
    from . import report
    from .codegen import request

    folder = args.generated if args.generated is not None else default_folder()
    wanted = request.request(args.params, _overrides(args), folder)
    design = wanted.design()
    result = report.build(wanted.params, design)
    warnings = design.warnings()
    if args.json:
        print(outputs.to_json({**result, "warnings": warnings}, indent=2, sort_keys=True))
    else:
        print(report.to_text(result))
    _warn(warnings)


def _identify(args: argparse.Namespace) -> None:
    from .identification import identify

    guess = parameters.load(args.params)
    free = None if args.free is None else [n.strip() for n in args.free.split(",") if n.strip()]
    interval = number_setting("interval", args.interval, 0.0, 1.0, unit="s", low_open=True)
    analysis, result, log = identify.identify(
            args.log, guess, free=free, interval=interval,
        progress=lambda line: print(f"identify: {line}", file=sys.stderr, flush=True),
    )  # fmt: skip
    identify.write(args.output, identify.parameter_file(result, args.log))
    print(identify.report(analysis, result, log, args.log))
    print(f"wrote {args.output}: make regenerate-model PARAMS={args.output}")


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
    folder = _folder(args)
    plant = None if args.plant_params is None else parameters.load(args.plant_params)
    sensors = runtime.Sensors(
        seed=args.seed,
        imu=_imu(args),
        **_loop_options(args, {"gyro_noise": 0.0, "encoder_counts": 0, "delay": 0}),
    )
    max_samples = MAX_SAMPLES
    if args.max_duration is not None:
        longest = number_setting("max_duration", args.max_duration, 0.0, unit="s", low_open=True)
        max_samples = max(1, round(longest / runtime.DEFAULT_SAMPLE_PERIOD))
    result = scenarios.simulate(
        args.scenario, args.controller, args.plant, psi0=args.psi0, duration=args.duration,
        backend=args.backend, engine=args.engine, params=plant, v_max=args.v_max,
        sensors=sensors, estimator=args.estimator, directory=folder, max_samples=max_samples,
    )  # fmt: skip
    summary = {**result.summary(), "artefacts": artefacts.provenance(folder)}
    if args.write_log is not None:
        from .runtime import log as logs

        robot = plant or artefacts.robot(folder)
        design = artefacts.robot(folder)
        logs.write(args.write_log, logs.from_run(
            result.trajectory, result.settings, artefacts.parameter_vector(robot, folder),
            parameters=f"{design.label} ({design.digest()})", directory=folder,
            source=f"twr-symbolic simulate: {args.scenario}, {args.plant} plant ({robot.label}), "
            f"{args.controller} on the {args.estimator} estimate",
        ))  # fmt: skip
    if args.plot is not None:
        from .studies import figures

        name = f"{args.scenario}_{args.controller}_{args.plant}.png"
        outputs.write_figure(figures.run_figure(result), args.plot / name)
    if args.json:
        print(outputs.to_json(summary, indent=2))
        _warn(summary["warnings"])
        return
    ended = {"ok": "ok", "fell": "fell at {:.3f} s", "diverged": "diverged at {:.3f} s"}
    status = ended[summary["status"]].format(summary["fell_at"])
    reads = "" if args.estimator == "none" else f", {args.estimator} estimator"
    print(f"{args.scenario}, {args.controller}, {args.plant} plant{reads}: {status}")
    print(f"  {robots.describe(result.robots)}")
    for key, value in summary["metrics"].items():
        label, unit, _ = scenarios.METRICS[key]
        shown = "—" if value is None else f"{value:.6g} {unit}"
        print(f"  {label:<28} {shown}")
    state = ", ".join(f"{n} {v:.4g}" for n, v in zip(STATE, summary["final_state"]))
    print(f"  final state [rad, rad/s]: {state}")
    x, y = summary["final_position"]
    print(f"  final position [m]: X {x:.4g}, Y {y:.4g}")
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
    settings = robustness.RobustnessSettings(
        runs=args.runs, seed=args.seed, mismatch=args.mismatch, plant=args.plant,
        estimator=args.estimator, imu=_imu(args), **_loop_options(args, defaults),
    )  # fmt: skip
    if args.plot is not None:
        _require_matplotlib()
        outputs.check_folder(args.plot)
    folder = _folder(args)
    result = robustness.run_study(settings, threads=args.threads, directory=folder)
    if args.plot is not None:
        robustness.figures(result, args.plot)
    if args.json:
        summary = {**result.to_json(), "artefacts": artefacts.provenance(folder)}
        print(outputs.to_json(summary, indent=2))
    else:
        print(robustness.markdown(result), end="")


def _mjcf(args: argparse.Namespace) -> None:
    from .physics.mjcf import mjcf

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
    from .codegen.regenerate import regenerate

    regenerate(
        args.params, args.out, _overrides(args),
        if_stale=args.if_stale, compile_check=not args.no_compile_check,
    )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    0 on success; 2 for input the user can fix (one line on standard error naming
    the culprit); 1 when the generated C fails to build; 130 on Ctrl-C and 128 + n
    on another terminating signal n, with one line; a closed output pipe ends the
    command quietly. Any other exception is a bug and keeps its traceback.
    """
    parser = _parser()
    args = parser.parse_args(_glued(sys.argv[1:] if argv is None else list(argv)))
    try:
        with terminate_raises():
            {
                "report": _report,
                "regenerate": _regenerate,
                "simulate": _simulate,
                "demo": _demo,
                "robustness": _robustness,
                "mjcf": _mjcf,
                "identify": _identify,
            }[args.command](args)
    except InputError as exc:
        _error(str(exc))
        return 2
    except CompileError as exc:
        _error(str(exc))
        return 1
    except KeyboardInterrupt:
        _error("interrupted", prefix="")
        return 130
    except Interrupted as exc:
        _error(f"terminated (signal {exc.signal})", prefix="")
        return 128 + exc.signal
    except BrokenPipeError:
        # The reader went away (`report | head`): say nothing more, on stdout or at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    return 0


def _error(message: str, prefix: str = "error: ") -> None:
    print(f"twr-symbolic: {prefix}{message}", file=sys.stderr)
