"""The ``twr-symbolic`` command line's arguments: every subcommand, its options and defaults.

Each option's help says its default and unit; the defaults are the modules' own
(``layout``, the studies' settings, ``SensorSettings``), read here, never retyped.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from .. import __version__, parameters
from ..design.options import DEFAULT_PITCH_GAINS, DEFAULT_YAW_GAINS, NORMALIZATIONS
from ..layout import (
    CONTROLLERS,
    ESTIMATORS,
    GENERATED,
    MAX_DELAY,
    MAX_SAMPLES,
    PHYSICS_PLANTS,
    PLANTS,
)
from ..physics.mjcf import DEFAULT_FRICTION as MJCF_FRICTION
from ..physics.mjcf import DEFAULT_STEP_AT as MJCF_STEP_AT
from ..runtime import loop as runtime
from ..runtime.artefacts import BACKENDS
from ..sensor_settings import SensorSettings
from ..studies import robustness, scenarios
from ..studies.scenarios import (
    CONTACT_SCENARIOS,
    ENGINES,
    IDENTIFICATION_SCENARIOS,
    SCENARIOS,
)
from ..studies.tuning.search import TuneSettings

__all__ = ["build", "glued"]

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


def glued(argv: list[str]) -> list[str]:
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


def build() -> argparse.ArgumentParser:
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
        f"(default: 0, robustness {study.encoder_counts}; with an estimator the robot's)",
    )  # fmt: skip
    loop.add_argument(
        "--sample-period", type=float, default=None, metavar="S",
        help="the control loop's period [s] (default: the robot's, [timing] sample_period "
        f"of its file, else {runtime.DEFAULT_SAMPLE_PERIOD:g}; another is a mismatch run)",
    )  # fmt: skip
    loop.add_argument(
        "--v-max", type=float, default=None, metavar="V",
        help="saturation of each motor voltage [V] (default: the robot's, [supply] v_max of "
        f"its file, else {runtime.DEFAULT_V_MAX:g}; another is a mismatch run)",
    )  # fmt: skip
    loop.add_argument(
        "--delay", type=int, default=None, metavar="SAMPLES",
        help=f"samples between measuring and acting, 0 … {MAX_DELAY - 1} (default: 0, "
        f"robustness {study.delay}; below the run's length)",
    )  # fmt: skip
    imu = SensorSettings()  # the simulated sensors' defaults, in one place
    estimator_option = dict(
        choices=ESTIMATORS, default="none",
        help="what the controllers read: the true state (none), or the estimate of a "
        "complementary, Kalman or extended Kalman filter from the simulated IMU and "
        "encoders (default: none)",
    )  # fmt: skip
    loop.add_argument("--estimator", **estimator_option)
    loop.add_argument(
        "--gyro-noise-density", type=float, default=None, metavar="RAD_PER_S_SQRT_HZ",
        help="with an estimator: the gyro's rate noise density [rad/s/√Hz] "
        f"(default: the robot's, else {imu.gyro_noise_density:.3g}, MPU-6050)",
    )  # fmt: skip
    loop.add_argument(
        "--accel-noise-density", type=float, default=None, metavar="M_PER_S2_SQRT_HZ",
        help="with an estimator: the accelerometer's noise density [m/s²/√Hz] "
        f"(default: the robot's, else {imu.accel_noise_density:.3g}, MPU-6050)",
    )  # fmt: skip
    loop.add_argument(
        "--accel-bias", type=float, default=None, metavar="M_PER_S2",
        help="with an estimator: the accelerometer's offset on x and z [m/s²] "
        f"(default: the robot's, else {imu.accel_bias:.3g}, 1 mg after calibration; "
        "uncalibrated up to 0.49)",
    )  # fmt: skip
    loop.add_argument(
        "--gyro-bias", type=float, default=None, metavar="RAD_PER_S",
        help="with an estimator: the gyro's bias at the start [rad/s] "
        f"(default: the robot's, else {imu.gyro_initial_bias:.3g}, 20 °/s)",
    )  # fmt: skip
    loop.add_argument(
        "--imu-height", type=float, default=None, metavar="M",
        help="with an estimator: the IMU's height above the axle, in [0, H] [m] "
        "(default: the robot's, else the body's centre of mass, L)",
    )  # fmt: skip
    plot_option = dict(
        type=Path, default=None, metavar="DIR",
        help="write the figures into DIR (PNG; needs matplotlib; default: none)",
    )  # fmt: skip
    loop.add_argument("--plot", **plot_option)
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
    ide.add_argument(
        "--held-std", default=None, metavar="NAME=REL,...",
        help="the relative standard deviation of held parameters' values, e.g. f_m=0.3 "
        "(default: none; the intervals then hold given the held values)",
    )  # fmt: skip
    ide.add_argument(
        "--max-time", type=float, default=None, metavar="S",
        help="stop the fit after this many seconds [s] (default: no limit); a fit stopped "
        "before it converged writes nothing and exits 3",
    )  # fmt: skip
    ide.add_argument(
        "--write-anyway", action="store_true",
        help="write the file even when the fit did not converge (default: off; the exit "
        "status is 3 all the same)",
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

    # Where a study's runs go: this process's threads, or Dask distributed.
    engine = argparse.ArgumentParser(add_help=False)
    engine.add_argument(
        "--threads", type=int, default=None, metavar="N",
        help="worker threads (default: one per core; the result does not depend on it)",
    )  # fmt: skip
    engine.add_argument(
        "--dask", action="store_true",
        help="run the runs as tasks of Dask distributed, on a LocalCluster of this machine's "
        "cores (pip install 'twr-symbolic[dask]'; the result does not depend on it)",
    )  # fmt: skip
    engine.add_argument(
        "--workers", type=int, default=None, metavar="N",
        help="with --dask: the LocalCluster's worker processes (default: one per core)",
    )  # fmt: skip
    engine.add_argument(
        "--scheduler", default=None, metavar="ADDRESS",
        help="run on the Dask cluster whose scheduler is at ADDRESS, e.g. tcp://host:8786 "
        "(default: none; implies --dask)",
    )  # fmt: skip
    engine.add_argument(
        "--checkpoint", type=Path, default=None, metavar="DIR",
        help="with --dask: keep each finished block of runs in DIR, and take them from there "
        "when the same runs start again (default: none)",
    )  # fmt: skip

    rob = commands.add_parser(
        "robustness", parents=[robot, folder, loop, engine],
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

    tuning = TuneSettings()  # the search's defaults, in one place
    tun = commands.add_parser(
        "tune", parents=[robot, folder, engine],
        help="search the gains that keep the most sampled robots upright; check them on others",
    )  # fmt: skip
    tun.add_argument(
        "--controller", choices=CONTROLLERS, default=tuning.controller,
        help=f"the control laws (default: {tuning.controller}: its pitch and yaw c's; lqr: "
        "its pitch weights q)",
    )  # fmt: skip
    tun.add_argument(
        "--estimator", choices=ESTIMATORS, default=tuning.estimator,
        help=estimator_option["help"].split(" (default")[0]
        + f" (default: {tuning.estimator}, on the robot's sensors)",
    )  # fmt: skip
    tun.add_argument(
        "--uncertainty", type=Path, default=None, metavar="FILE",
        help="the robots: a TOML file of parameter spreads, delays and supplies, or identify's "
        "fit (default: every parameter ±20 %% uniform, one sample of delay)",
    )  # fmt: skip
    tun.add_argument(
        "--robots", type=int, default=tuning.robots, metavar="N",
        help=f"robots each candidate is scored on, 10 … 100000 (default: {tuning.robots})",
    )  # fmt: skip
    tun.add_argument(
        "--held-out", type=int, default=tuning.held_out, metavar="N",
        help="other robots the result is checked on, 0 … 100000 "
        f"(default: {tuning.held_out})",
    )  # fmt: skip
    tun.add_argument(
        "--generations", type=int, default=tuning.generations, metavar="N",
        help=f"CMA-ES generations (default: {tuning.generations})",
    )  # fmt: skip
    tun.add_argument(
        "--seed", type=int, default=tuning.seed, metavar="N",
        help="seed of every random draw, ≥ 0 (default: 0; of the robots and of the search, "
        "whatever the engine)",
    )  # fmt: skip
    tun.add_argument(
        "--output", type=Path, default=None, metavar="FILE",
        help="the file to write (default: none; the robot with the tuned gains as its "
        "[design], which regenerate --params takes)",
    )  # fmt: skip
    tun.add_argument("--plot", **plot_option)
    ana = commands.add_parser(
        "analyze", parents=[robot, folder],
        help="stability margins and frequency responses of the sampled loop, each controller",
    )  # fmt: skip
    ana.add_argument(
        "--controller", choices=(*CONTROLLERS, "both"), default="both",
        help="the control laws (default: both)",
    )  # fmt: skip
    ana.add_argument("--estimator", **estimator_option)
    ana.add_argument(
        "--delay", type=int, default=0, metavar="SAMPLES",
        help=f"samples between measuring and acting, 0 … {MAX_DELAY - 1} (default: 0)",
    )  # fmt: skip
    ana.add_argument(
        "--form", choices=PLANTS, default="exact",
        help="the generated plant form linearized at rest (default: exact)",
    )  # fmt: skip
    ana.add_argument("--plot", **plot_option)
    ana.add_argument("--json", action="store_true", help="print one JSON object instead of text")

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
