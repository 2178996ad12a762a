"""The errors a user can cause, and the interruptions the command line reports.

Every error a user can fix (a bad parameter file, a bad option, tampered artefacts,
an output path that cannot be written) is an :class:`InputError`: its message names
the culprit and the rule, and the command line prints it as one line with exit
status 2. Anything else is a bug and shows as one.
"""

import math
import numbers
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = [
    "DesignError",
    "InputError",
    "Interrupted",
    "SettingsError",
    "integer_setting",
    "number_setting",
    "terminate_raises",
]


class InputError(ValueError):
    """Input a user can fix; the message names the field (or file) and the rule broken."""


class DesignError(InputError):
    """A controller design cannot be made: bad gains, weights, or an uncontrollable plant."""


class SettingsError(InputError):
    """A simulation or study setting out of its range (duration, delay, noise, ...)."""


class NotConverged(RuntimeError):
    """A fit that stopped before it converged (its iteration or time limit, or no step
    that improves it): the command says what it reached, and exits with status 3."""


class Interrupted(BaseException):
    """SIGTERM (or another terminating signal) received; ``signal`` is its number.

    A ``BaseException`` like ``KeyboardInterrupt``, so that clean-up (``finally``)
    runs and no ``except Exception`` swallows it.
    """

    def __init__(self, signal: int):
        super().__init__(f"terminated by signal {signal}")
        self.signal = signal


def integer_setting(name: str, value, low: int, high: int | None = None) -> int:
    """``value`` if it is an integer (not a bool) in [low, high], else a :class:`SettingsError`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise SettingsError(f"{name} must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        bound = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise SettingsError(f"{name} must be {bound}, got {value!r}")
    return int(value)


def number_setting(
    name: str,
    value,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    unit: str = "",
    low_open: bool = False,
) -> float:
    """``value`` as a finite float in [low, high] (or (low, high]), else a SettingsError."""
    unit = f" {unit}" if unit else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SettingsError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise SettingsError(f"{name} must be a finite number, got {value!r}")
    if (value <= low if low_open else value < low) or value > high:
        lower = "(" if low_open else "["
        raise SettingsError(f"{name} must be in {lower}{low:g}, {high:g}]{unit}, got {value!r}")
    return value


@contextmanager
def terminate_raises() -> Iterator[None]:
    """SIGTERM raises :class:`Interrupted` meanwhile, so that clean-up code runs.

    Only in the main thread, and only where SIGTERM still has its default action (a
    program that handles it itself keeps its handler).
    """
    main = threading.current_thread() is threading.main_thread()
    if not main or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def handler(signum, _frame):
        raise Interrupted(signum)

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
