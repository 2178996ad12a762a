"""The ``twr-symbolic`` command line: ``main`` (the console script, ``python -m twr_symbolic``).

``parser``    the arguments of every subcommand, with their defaults and units
``commands``  what each subcommand does with them

Every command that uses a generated folder knows which robot it holds: ``--params``
names the robot (a preset or a TOML file), and a command regenerates the folder
exactly when its manifest's ``input_hash`` differs from the robot, design options and
toolkit asked for; without ``--params`` (or a design option) the robot the folder
holds is kept. The symbolic side is imported only when a command needs it, so that
``simulate``, ``demo`` and ``robustness`` start without SymPy when nothing is stale.
"""

from __future__ import annotations

import os
import sys

from ..compiler import CompileError
from ..errors import InputError, Interrupted, NotConverged, raise_if_interrupted, terminate_raises
from . import commands, parser

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    0 on success; 2 for input the user can fix (one line on standard error naming
    the culprit); 1 when the generated C fails to build; 3 when a fit did not
    converge (``identify``: it says where it stopped); 130 on Ctrl-C and 128 + n
    on another terminating signal n, with one line; a closed output pipe ends the
    command quietly. Any other exception is a bug and keeps its traceback.
    """
    args = parser.build().parse_args(parser.glued(sys.argv[1:] if argv is None else list(argv)))
    try:
        with terminate_raises():
            commands.COMMANDS[args.command](args)
            raise_if_interrupted()  # one the command's CasADi calls lost: still 130
    except InputError as exc:
        _error(str(exc))
        return 2
    except CompileError as exc:
        _error(str(exc))
        return 1
    except NotConverged as exc:
        _error(str(exc))
        return 3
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
