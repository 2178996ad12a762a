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
    "raise_if_interrupted",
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


#: The signals :func:`terminate_raises`' handlers received, in order.
_RECEIVED: list[int] = []


@contextmanager
def terminate_raises() -> Iterator[None]:
    """SIGTERM raises :class:`Interrupted` meanwhile, so that clean-up code runs; SIGINT
    raises ``KeyboardInterrupt`` as always; both are recorded for
    :func:`raise_if_interrupted`.

    Only in the main thread, and only for a signal that still has its default handling
    (a program that handles one itself keeps its handler). Nested, the outer one keeps
    its handlers and its record; the record is cleared when the outer one ends.
    """
    main = threading.current_thread() is threading.main_thread()
    handlers = {}
    if main and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        handlers[signal.SIGINT] = _on_interrupt
    if main and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        handlers[signal.SIGTERM] = _on_terminate
    if handlers:
        _RECEIVED.clear()
    previous = {signum: signal.signal(signum, handler) for signum, handler in handlers.items()}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if handlers:
            _RECEIVED.clear()  # what follows (a library caller's code) starts clean


def _on_interrupt(signum, _frame):
    _RECEIVED.append(signum)
    raise KeyboardInterrupt


def _on_terminate(signum, _frame):
    _RECEIVED.append(signum)
    raise Interrupted(signum)


def raise_if_interrupted() -> None:
    """Raise again the interrupt :func:`terminate_raises` received, if any.

    CasADi's Python bindings clear an exception raised while they convert a call's
    arguments: a Ctrl-C that lands there is lost (measured: about half of those sent to
    a loop of CasADi calls on NumPy arrays). The record is not, so a long loop checks
    it between its steps and a writer before it writes: an interrupted command stops,
    late but whole, and writes nothing.
    """
    if not _RECEIVED:
        return
    if _RECEIVED[0] == signal.SIGINT:
        raise KeyboardInterrupt
    raise Interrupted(_RECEIVED[0])
