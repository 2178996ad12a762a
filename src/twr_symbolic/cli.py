"""The ``twr-symbolic`` command line (SPEC §8)."""

from __future__ import annotations

import argparse
import sys

from . import __version__, parameters, report
from .codegen import CompileError
from .design import DEFAULT_PITCH_GAINS, DEFAULT_YAW_GAINS
from .errors import DesignError
from .flatness import NORMALIZATIONS
from .regenerate import DesignOptions, regenerate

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
    return parser


def _numbers(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def _options(args: argparse.Namespace) -> DesignOptions:
    return DesignOptions(
        pitch_gains=args.pitch_gains,
        yaw_gains=args.yaw_gains,
        lqr_q=args.lqr_q,
        lqr_r=args.lqr_r,
        flat_normalization=args.flat_normalization,
    )


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 for bad input, 1 for a build failure)."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "report":
            params = parameters.load(args.params)
            result = report.build(params, _options(args).design(params))
            print(report.to_json(result) if args.json else report.to_text(result))
        elif args.command == "regenerate":
            regenerate(
                args.params, args.out, _options(args), compile_check=not args.no_compile_check
            )
    except (parameters.ParameterError, DesignError) as exc:
        print(f"twr-symbolic: error: {exc}", file=sys.stderr)
        return 2
    except CompileError as exc:
        print(f"twr-symbolic: error: {exc}", file=sys.stderr)
        return 1
    return 0
