"""The ``twr-symbolic`` command line.

The symbolic side (``report``, ``regenerate``) is imported when a command needs it,
so that ``simulate``, ``demo`` and ``robustness`` start without SymPy.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
from pathlib import Path

from . import __version__, outputs, parameters
from .compiler import CompileError
from .design.options import DEFAULT_PITCH_GAINS, DEFAULT_YAW_GAINS, NORMALIZATIONS
from .errors import InputError, Interrupted, terminate_raises
from .layout import CONTROLLERS, PLANTS
from .runtime import artefacts
from .runtime import loop as runtime
from .runtime.artefacts import BACKENDS
from .studies import demo, robustness, scenarios
from .studies.scenarios import ENGINES, SCENARIOS

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="twr-symbolic",
        description="Symbolic dynamics and controllers of a two-wheeled balancing robot.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    design = argparse.ArgumentParser(add_help=False)
    design.add_argument(
        "--params",
        default=parameters.DEFAULT_PRESET,
        metavar="NAME_OR_TOML",
        help=f"preset ({', '.join(sorted(parameters.PRESETS))}) or TOML file "
        f"(default: {parameters.DEFAULT_PRESET})",
    )
    design.add_argument(
        "--pitch-gains",
        type=_numbers,
        default=DEFAULT_PITCH_GAINS,
        metavar="C1,C2,C3,C4",
        help="backstepping gains of the pitch law (default: %(default)s)",
    )
    design.add_argument(
        "--yaw-gains",
        type=_numbers,
        default=DEFAULT_YAW_GAINS,
        metavar="C1,C2",
        help="backstepping gains of the yaw law (default: %(default)s)",
    )
    design.add_argument(
        "--lqr-q", type=_numbers, default=None, metavar="Q1,..,Q4",
        help="diagonal of the pitch LQR weight Q (default: 1,1,1,1)",
    )  # fmt: skip
    design.add_argument("--lqr-r", type=float, default=None, metavar="R", help="LQR R (default 1)")
    design.add_argument(
        "--flat-normalization", choices=NORMALIZATIONS, default="pitch",
        help="scale of the flat output (default: pitch coefficient 1, as eq. 23)",
    )  # fmt: skip

    rep = commands.add_parser(
        "report", parents=[design], help="print the linearized models and designs"
    )
    rep.add_argument("--json", action="store_true", help="print one JSON object")

    regen = commands.add_parser(
        "regenerate",
        parents=[design],
        help="write the CasADi functions, C code and manifest (atomically)",
    )
    regen.add_argument(
        "--out", default="generated", metavar="DIR", help="target directory (default: generated)"
    )
    regen.add_argument(
        "--no-compile-check",
        action="store_true",
        help="skip compiling the C with the strict flags before accepting it",
    )
    sim = commands.add_parser("simulate", help="run one closed-loop scenario")
    sim.add_argument("--scenario", choices=SCENARIOS, default="balance")
    sim.add_argument("--controller", choices=CONTROLLERS, default="backstepping")
    sim.add_argument("--plant", choices=PLANTS, default="exact")
    sim.add_argument("--psi0", type=float, default=None, metavar="RAD", help="initial tilt")
    sim.add_argument("--duration", type=float, default=None, metavar="S")
    sim.add_argument("--backend", choices=BACKENDS, default="casadi")
    sim.add_argument(
        "--engine", choices=ENGINES, default="python",
        help="the Python runtime or the plain-C loop (default: python)",
    )  # fmt: skip
    sim.add_argument(
        "--params", default=None, metavar="NAME_OR_TOML",
        help="parameters of the simulated plant (default: those of generated/)",
    )  # fmt: skip
    sim.add_argument("--v-max", type=float, default=runtime.DEFAULT_V_MAX, metavar="V")
    sim.add_argument(
        "--encoder-counts", type=int, default=None, metavar="N",
        help="counts per wheel revolution, 0 for exact encoders (default: exact)",
    )  # fmt: skip
    sim.add_argument(
        "--gyro-noise", type=float, default=0.0, metavar="RAD_PER_S",
        help="std of the white noise on the pitch rate [rad/s] (default: 0)",
    )  # fmt: skip
    sim.add_argument(
        "--delay", type=int, default=0, metavar="SAMPLES",
        help=f"samples between measuring and acting, below {runtime.MAX_DELAY} (default: 0)",
    )  # fmt: skip
    sim.add_argument("--seed", type=int, default=0, help="seed of the noise (default: 0)")
    sim.add_argument("--plot", type=Path, default=None, metavar="FILE.png")
    sim.add_argument("--json", action="store_true", help="print one JSON object")

    dem = commands.add_parser("demo", help="all scenarios, figures and the metrics table")
    dem.add_argument("--out", type=Path, default=Path("build/demo"), metavar="DIR")
    dem.add_argument("--engine", choices=ENGINES, default="c")

    rob = commands.add_parser(
        "robustness",
        help="Monte Carlo over plant mismatch and sensor imperfections, both controllers",
    )
    study = robustness.RobustnessSettings()  # the defaults, in one place
    rob.add_argument("--runs", type=int, default=study.runs, metavar="N", help="samples")
    rob.add_argument("--seed", type=int, default=study.seed, metavar="S")
    rob.add_argument(
        "--mismatch", type=float, default=study.mismatch, metavar="F",
        help="relative plant-parameter mismatch, uniform in ±F (default: %(default)s)",
    )  # fmt: skip
    rob.add_argument(
        "--gyro-noise", type=float, default=study.gyro_noise, metavar="SIGMA",
        help="std of the noise on the pitch rate [rad/s] (default: %(default)s)",
    )  # fmt: skip
    rob.add_argument(
        "--encoder-counts", type=int, default=study.encoder_counts, metavar="N",
        help="counts per wheel revolution, 0 for exact encoders (default: %(default)s)",
    )  # fmt: skip
    rob.add_argument(
        "--delay", type=int, default=study.delay, metavar="K",
        help="samples between measuring and acting (default: %(default)s)",
    )  # fmt: skip
    rob.add_argument("--threads", type=int, default=None, metavar="N", help="default: one per core")
    rob.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write the histograms")
    rob.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


def _simulate(args: argparse.Namespace) -> None:
    if args.plot is not None:
        _require_matplotlib()
        outputs.check_file(args.plot)
    params = None if args.params is None else parameters.load(args.params)
    counts = args.encoder_counts or None  # 0: exact wheel angles, as in robustness
    sensors = runtime.Sensors(counts, args.gyro_noise, args.delay, args.seed)
    result = scenarios.simulate(
        args.scenario, args.controller, args.plant, psi0=args.psi0, duration=args.duration,
        backend=args.backend, engine=args.engine, params=params, v_max=args.v_max,
        sensors=sensors,
    )  # fmt: skip
    summary = {**result.summary(), "artefacts": artefacts.provenance()}
    if args.plot is not None:
        _plot(result, args.plot)
    if args.json:
        print(outputs.to_json(summary, indent=2))
        return
    ended = {"ok": "ok", "fell": "fell at {:.3f} s", "diverged": "diverged at {:.3f} s"}
    status = ended[summary["status"]].format(summary["fell_at"])
    print(f"{args.scenario}, {args.controller}, {args.plant} plant: {status}")
    for key, value in summary["metrics"].items():
        print(f"  {key:<28} {'—' if value is None else f'{value:.6g}'}")
    print("  final state", " ".join(f"{v:.4g}" for v in summary["final_state"]))


def _require_matplotlib() -> None:
    if importlib.util.find_spec("matplotlib") is None:
        raise InputError("--plot needs matplotlib: pip install 'twr-symbolic[notebooks]'")


def _robustness(args: argparse.Namespace) -> None:
    settings = robustness.RobustnessSettings(
        runs=args.runs, seed=args.seed, mismatch=args.mismatch, gyro_noise=args.gyro_noise,
        encoder_counts=args.encoder_counts or None, delay=args.delay,
    )  # fmt: skip
    if args.plot is not None:
        _require_matplotlib()
        outputs.check_folder(args.plot)
    result = robustness.run_study(settings, threads=args.threads)
    if args.plot is not None:
        robustness.figures(result, args.plot)
    if args.json:
        print(outputs.to_json({**result.to_json(), "artefacts": artefacts.provenance()}, indent=2))
    else:
        print(robustness.markdown(result), end="")


def _plot(result, path: Path) -> None:
    _require_matplotlib()
    from matplotlib.figure import Figure  # no pyplot: no backend to switch

    tr = result.trajectory
    fig = Figure(figsize=(7, 7))
    axes = fig.subplots(3, 1, sharex=True)
    for i, label in ((1, "ψ"), (0, "θ"), (4, "φ")):
        axes[0 if i == 1 else 1].plot(tr.t, tr.x[:, i], label=label)
    axes[2].plot(tr.t[:-1], tr.v[:, 0], label="v_l")
    axes[2].plot(tr.t[:-1], tr.v[:, 1], label="v_r")
    for ax, unit in zip(axes, ("rad", "rad", "V")):
        ax.set(ylabel=unit)
        ax.legend(loc="upper right")
    axes[0].set(title=f"{result.scenario}, {result.settings.controller}, {result.settings.plant}")
    axes[2].set(xlabel="t [s]")
    fig.tight_layout()
    outputs.write_figure(fig, path)


def _numbers(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def _options(args: argparse.Namespace):
    from .codegen.regenerate import DesignOptions

    return DesignOptions(
        pitch_gains=args.pitch_gains,
        yaw_gains=args.yaw_gains,
        lqr_q=args.lqr_q,
        lqr_r=args.lqr_r,
        flat_normalization=args.flat_normalization,
    )


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    0 on success; 2 for input the user can fix (one line on standard error naming
    the culprit); 1 when the generated C fails to build; 130 on Ctrl-C and 128 + n
    on another terminating signal n, with one line; a closed output pipe ends the
    command quietly. Any other exception is a bug and keeps its traceback.
    """
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        with terminate_raises():
            _run(args)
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


def _run(args: argparse.Namespace) -> None:
    if args.command == "report":
        from . import report

        params = parameters.load(args.params)
        result = report.build(params, _options(args).design(params))
        print(
            outputs.to_json(result, indent=2, sort_keys=True)
            if args.json
            else report.to_text(result)
        )
    elif args.command == "simulate":
        _simulate(args)
    elif args.command == "demo":
        outputs.check_folder(args.out)
        print(demo.run_demo(args.out, args.engine), end="")
    elif args.command == "robustness":
        _robustness(args)
    elif args.command == "regenerate":
        from .codegen.regenerate import regenerate

        regenerate(args.params, args.out, _options(args), compile_check=not args.no_compile_check)


def _error(message: str, prefix: str = "error: ") -> None:
    print(f"twr-symbolic: {prefix}{message}", file=sys.stderr)
