"""The ``twr-symbolic`` command line (SPEC §8)."""

from __future__ import annotations

import argparse
import sys

from . import __version__, parameters, report
from .mechanics import FORMS

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="twr-symbolic",
        description="Symbolic dynamics and controllers of a two-wheeled balancing robot.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    rep = commands.add_parser("report", help="print the linearized models and designs")
    rep.add_argument(
        "--params",
        default=parameters.DEFAULT_PRESET,
        metavar="NAME_OR_TOML",
        help=f"preset ({', '.join(sorted(parameters.PRESETS))}) or TOML file "
        f"(default: {parameters.DEFAULT_PRESET})",
    )
    rep.add_argument("--form", choices=FORMS, default="exact", help="equations linearized")
    rep.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 for bad input)."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        params = parameters.load(args.params)
    except parameters.ParameterError as exc:
        print(f"twr-symbolic: error: {exc}", file=sys.stderr)
        return 2
    if args.command == "report":
        result = report.build(params, form=args.form)
        print(report.to_json(result) if args.json else report.to_text(result))
    return 0
