"""What is not known about the robot, as data: the distribution tuning samples robots from.

A TOML file (``tune --uncertainty FILE``)::

    [parameters]
    spread = 0.2                 # every parameter but g and n: ±20 % ...
    distribution = "uniform"     # ... uniform (or "normal", "lognormal": spread = σ)
    exact = ["M", "R", "W"]      # measured: no uncertainty
    J_psi = 0.3                  # its own spread, in the default distribution
    K_t = { distribution = "normal", spread = 0.05 }
    from_fit = "fitted.toml"     # identify's fit: each fitted parameter log-normal, σ
                                 # from its 95 % interval (the others as above)

    [loop]
    delay = [1, 2]               # samples between measuring and acting, each equally likely
    v_max = [7.0, 8.0]           # the supply's voltage limit [V], uniform

Each spread is relative to the nominal robot, the one the controllers were designed
for: a factor ``1 + s u`` with u ~ U(−1, 1) (uniform, 0 ≤ s < 1), ``1 + s z`` with z
standard normal cut at ±3 (normal, s < 1/3, so no factor reaches 0), or ``exp(s z)``
(log-normal, s ≤ 1). g is known and n a ratio of tooth counts: neither is uncertain.
Without ``[loop]`` the delay is one sample and the supply the robot's. The sensors'
noise and biases are the robot's own (its ``[sensors]``), drawn anew for every robot.

Robot i of a draw uses only the i-th child of ``numpy.random.SeedSequence(seed)``: one
uniform u per uncertain parameter (in the order of :data:`UNCERTAIN`; the normal ones
through the inverse normal distribution of (u + 1)/2), the sensors' seed, then the
delay and the supply where they are ranges. So the first k robots of a draw are those
of any longer draw, and two candidate controllers see the same robots (common random
numbers). The robustness study's ±δ mismatch is :meth:`Uncertainty.mismatch`: the
same robots, drawn the same way.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.special import ndtri

from .. import layout, parameters
from ..errors import InputError

__all__ = [
    "DISTRIBUTIONS",
    "UNCERTAIN",
    "Draw",
    "Spread",
    "Uncertainty",
    "load",
]

#: The parameters that can be uncertain (all but gravity and the gear ratio).
UNCERTAIN: tuple[str, ...] = tuple(name for name in layout.PARAMETERS if name not in ("g", "n"))
#: How a spread turns into a factor on the nominal value.
DISTRIBUTIONS = ("uniform", "normal", "lognormal")
_NORMAL_CUT = 3.0  # a normal factor's z is cut at ±3 σ
_Z95 = 1.959963984540054  # the 97.5 % point of the standard normal


class UncertaintyError(InputError):
    """An uncertainty that is not a distribution (the message names the file and key)."""


@dataclass(frozen=True)
class Spread:
    """One parameter's uncertainty: ``distribution`` of :data:`DISTRIBUTIONS`, ``spread``."""

    distribution: str = "uniform"
    spread: float = 0.0

    def check(self, where: str) -> Spread:
        if self.distribution not in DISTRIBUTIONS:
            raise UncertaintyError(
                f"{where}: unknown distribution {self.distribution!r} "
                f"(expected one of {', '.join(DISTRIBUTIONS)})"
            )
        s = self.spread
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s):
            raise UncertaintyError(f"{where}: the spread must be a number, got {s!r}")
        high, rule = {
            "uniform": (1.0, "below 1 (a factor 1 - s must stay above 0)"),
            "normal": (1 / _NORMAL_CUT, "below 1/3 (1 - 3 s must stay above 0)"),
            "lognormal": (1.0 + 1e-12, "at most 1"),
        }[self.distribution]
        if s < 0 or s >= high:
            raise UncertaintyError(
                f"{where}: a {self.distribution} spread must be >= 0 and {rule}, got {s!r}"
            )
        return Spread(self.distribution, float(s))

    def factor(self, u: np.ndarray) -> np.ndarray:
        """The factors of uniforms ``u`` in [−1, 1]."""
        if self.distribution == "uniform":
            return 1 + self.spread * u
        z = np.clip(ndtri(np.clip((u + 1) / 2, 1e-300, 1 - 1e-16)), -_NORMAL_CUT, _NORMAL_CUT)
        return 1 + self.spread * z if self.distribution == "normal" else np.exp(self.spread * z)


@dataclass(frozen=True)
class Draw:
    """Robots drawn from an :class:`Uncertainty`: per robot the plant's parameter factors
    (runs, len(UNCERTAIN)), the sensors' seed, the delay and the voltage limit (``None``:
    the robot's)."""

    factors: np.ndarray
    sensor_seeds: tuple[int, ...]
    delays: tuple[int, ...]
    v_max: tuple[float | None, ...]

    def plants(self, nominal: Mapping[str, float]) -> np.ndarray:
        """Each robot's parameters (runs, len(nominal)), in ``nominal``'s order."""
        order = list(nominal)
        columns = np.array([order.index(name) for name in UNCERTAIN])
        plants = np.tile(np.array(list(nominal.values()), dtype=float), (len(self.factors), 1))
        plants[:, columns] *= self.factors
        return plants


@dataclass(frozen=True)
class Uncertainty:
    """A distribution over the robot (see the module's description).

    ``parameters`` maps each uncertain parameter to its :class:`Spread` (the others are
    exact); ``delay`` the inclusive range of the delay [samples]; ``v_max`` the range of
    the voltage limit [V] (``None``: the robot's). ``source`` names it in outputs.
    """

    parameters: Mapping[str, Spread] = field(default_factory=dict)
    delay: tuple[int, int] = (1, 1)
    v_max: tuple[float, float] | None = None
    source: str = "the uncertainty"

    def __post_init__(self):
        for name, spread in self.parameters.items():
            if name not in UNCERTAIN:
                raise UncertaintyError(
                    f"{self.source}: {name!r} cannot be uncertain (expected any of "
                    f"{', '.join(UNCERTAIN)})"
                )
            spread.check(f"{self.source}: {name}")
        low, high = self.delay
        if not (0 <= low <= high < layout.MAX_DELAY):
            raise UncertaintyError(
                f"{self.source}: delay must be a range of samples in [0, {layout.MAX_DELAY - 1}], "
                f"got {list(self.delay)}"
            )
        if self.v_max is not None and not (0 < self.v_max[0] <= self.v_max[1] < 1e3):
            raise UncertaintyError(
                f"{self.source}: v_max must be a range [low, high] of volts, 0 < low <= high, "
                f"got {list(self.v_max)}"
            )

    @classmethod
    def mismatch(cls, spread: float, delay: int = 1) -> Uncertainty:
        """Every parameter but g and n uniform within ±``spread``, a fixed ``delay``."""
        return cls({name: Spread("uniform", spread) for name in UNCERTAIN}, (delay, delay),
                   source=f"±{spread * 100:g} % uniform, {_samples(delay)} of delay")  # fmt: skip

    def draw(self, runs: int, seed: int) -> Draw:
        """``runs`` robots from ``seed`` (robot i from the seed's i-th child alone)."""
        spreads = [self.parameters.get(name, Spread()) for name in UNCERTAIN]
        factors = np.ones((runs, len(UNCERTAIN)))
        seeds, delays, v_max = [], [], []
        for i, child in enumerate(np.random.SeedSequence(seed).spawn(runs)):
            rng = np.random.default_rng(child)
            u = rng.uniform(-1.0, 1.0, len(UNCERTAIN))
            factors[i] = [s.factor(np.array(x)) for s, x in zip(spreads, u)]
            seeds.append(int(rng.integers(2**63)))
            low, high = self.delay
            delays.append(int(rng.integers(low, high + 1)) if high > low else low)
            if self.v_max is None:
                v_max.append(None)
            else:
                v_max.append(float(rng.uniform(*self.v_max)) if self.v_max[1] > self.v_max[0]
                              else self.v_max[0])  # fmt: skip
        return Draw(factors, tuple(seeds), tuple(delays), tuple(v_max))

    def describe(self) -> list[str]:
        """One line per group of parameters that share a spread, then the loop's."""
        groups: dict[Spread, list[str]] = {}
        for name in UNCERTAIN:
            spread = self.parameters.get(name)
            if spread is not None and spread.spread > 0:
                groups.setdefault(spread, []).append(name)
        lines = [f"{', '.join(names)}: {_describe(spread)}" for spread, names in groups.items()]
        exact = [n for n in UNCERTAIN if not (self.parameters.get(n, Spread()).spread > 0)]
        if exact:
            lines.append(f"{', '.join(exact)}: exact")
        low, high = self.delay
        lines.append(f"delay: {_samples(low)}" if low == high else f"delay: {low}-{high} samples")
        if self.v_max is not None:
            lines.append(f"v_max: {self.v_max[0]:g}-{self.v_max[1]:g} V")
        return lines


def _samples(n: int) -> str:
    return "1 sample" if n == 1 else f"{n} samples"


def _describe(spread: Spread) -> str:
    if spread.distribution == "uniform":
        return f"uniform within ±{spread.spread * 100:.3g} %"
    if spread.distribution == "normal":
        return f"normal, σ {spread.spread * 100:.3g} % (cut at ±3 σ)"
    return f"log-normal, σ of the log {spread.spread:.3g}"


_PARAMETER_KEYS = ("spread", "distribution", "exact", "from_fit")
_LOOP_KEYS = ("delay", "v_max")


def load(path: str | Path) -> Uncertainty:
    """The :class:`Uncertainty` of a TOML file (see the module's description).

    Raises
    ------
    UncertaintyError
        A file that cannot be read, an unknown table or key, a spread that is no
        distribution's, a fitted file without intervals; one message naming the key.
    """
    path = Path(path)
    where = str(path)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UncertaintyError(f"{where}: no such uncertainty file") from None
    except OSError as exc:
        raise UncertaintyError(f"{where}: cannot read it: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UncertaintyError(f"{where}: not valid TOML: {exc}") from None
    unknown = sorted(set(document) - {"parameters", "loop"})
    if unknown:
        raise UncertaintyError(
            f"{where}: unknown table {unknown[0]!r} (expected [parameters] and [loop])"
        )
    table = _table(document, "parameters", where)
    loop = _table(document, "loop", where)
    for key in loop:
        if key not in _LOOP_KEYS:
            raise UncertaintyError(
                f"{where}: [loop] unknown key {key!r} (expected {', '.join(_LOOP_KEYS)})"
            )
    default = Spread(table.get("distribution", "uniform"), table.get("spread", 0.2))
    default = default.check(f"{where}: [parameters] spread")
    exact = table.get("exact", [])
    if not isinstance(exact, list) or any(name not in UNCERTAIN for name in exact):
        raise UncertaintyError(
            f"{where}: [parameters] exact must list parameter names of {', '.join(UNCERTAIN)}, "
            f"got {exact!r}"
        )
    spreads = {name: default for name in UNCERTAIN if name not in exact}
    if "from_fit" in table:
        fitted = path.parent / str(table["from_fit"])
        try:
            spreads.update(from_fit(fitted))
        except UncertaintyError as exc:
            raise UncertaintyError(f"{where}: [parameters] from_fit: {exc}") from None
    for key, value in table.items():
        if key in _PARAMETER_KEYS:
            continue
        if key not in UNCERTAIN:
            raise UncertaintyError(
                f"{where}: [parameters] unknown key {key!r} (expected a parameter of "
                f"{', '.join(UNCERTAIN)}, or {', '.join(_PARAMETER_KEYS)})"
            )
        if isinstance(value, dict):
            extra = sorted(set(value) - {"distribution", "spread"})
            if extra:
                raise UncertaintyError(
                    f"{where}: [parameters] {key}: unknown key {extra[0]!r} "
                    "(expected distribution and spread)"
                )
            spread = Spread(value.get("distribution", default.distribution),
                            value.get("spread", default.spread))  # fmt: skip
        else:
            spread = Spread(default.distribution, value)
        spreads[key] = spread.check(f"{where}: [parameters] {key}")
    delay = _range(loop.get("delay", 1), f"{where}: [loop] delay", integer=True)
    v_max = loop.get("v_max")
    v_max = None if v_max is None else _range(v_max, f"{where}: [loop] v_max", integer=False)
    return Uncertainty(spreads, delay, v_max, source=where)


def from_fit(path: Path) -> dict[str, Spread]:
    """The fitted parameters of ``identify``'s file as log-normal spreads, σ of the log
    from each 95 % interval: ln(high / low) / (2 × 1.96) (the fit's intervals are
    log-normal)."""
    where = str(path)
    try:
        _, document = parameters.read(path)
    except InputError as exc:
        raise UncertaintyError(str(exc)) from None
    estimates = document.get(parameters.FIT_TABLE, {}).get("estimates")
    if not isinstance(estimates, dict) or not estimates:
        raise UncertaintyError(
            f"{where}: no [{parameters.FIT_TABLE}.estimates] with intervals (a file "
            "`twr-symbolic identify` wrote has them)"
        )
    spreads = {}
    for name, entry in estimates.items():
        interval = entry.get("interval") if isinstance(entry, dict) else None
        if (name not in UNCERTAIN or not isinstance(interval, list) or len(interval) != 2
                or not 0 < interval[0] <= interval[1]):  # fmt: skip
            raise UncertaintyError(f"{where}: [fit.estimates] {name}: no usable 95 % interval")
        sigma = math.log(interval[1] / interval[0]) / (2 * _Z95)
        spreads[name] = Spread("lognormal", sigma).check(f"{where}: {name}'s interval")
    return spreads


def _table(document: dict, name: str, where: str) -> dict:
    table = document.get(name, {})
    if not isinstance(table, dict):
        raise UncertaintyError(f"{where}: '{name}' must be a table ([{name}])")
    return table


def _range(value, where: str, integer: bool) -> tuple:
    kind = (int,) if integer else (int, float)
    values = value if isinstance(value, list) else [value, value]
    if len(values) != 2 or any(isinstance(v, bool) or not isinstance(v, kind) for v in values):
        what = "an integer or [low, high] of integers" if integer else "a number or [low, high]"
        raise UncertaintyError(f"{where} must be {what}, got {value!r}")
    if values[0] > values[1]:
        raise UncertaintyError(f"{where}: low above high, got {value!r}")
    return tuple(int(v) if integer else float(v) for v in values)
