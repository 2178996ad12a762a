"""``python -m twr_symbolic`` and the ``twr-symbolic`` script: the command line."""

import sys


def run() -> int:
    """Load the command line and run it; Ctrl-C while the modules load is status 130."""
    try:
        from .cli import main
    except KeyboardInterrupt:
        print("twr-symbolic: interrupted", file=sys.stderr)
        return 130
    return main()


if __name__ == "__main__":
    sys.exit(run())
