"""Stability margins of a sampled SISO loop from its frequency response (python-control).

For a loop transfer function L(z) with negative feedback (the closed loop 1 + L), on
z = e^{jωh} from a low frequency up to the Nyquist frequency π/h:

- the **gain margins**: the factors k by which L may be scaled, below and above 1,
  before the Nyquist plot passes through −1 (its crossings of the negative real axis:
  an open loop that is unstable, as a balancing robot's, has a lower one too);
- the **phase margin**: the least rotation of L at a gain crossover |L| = 1 that brings
  it onto −1, and the **delay margin**: the least extra delay that does, the phase
  lag to −1 over the crossover frequency (a delay of k samples is the lag ω k h,
  exactly, in a sampled loop);
- the **sensitivity peak** Ms = max |S|, S = 1/(1 + L), and the **bandwidth** ω_B,
  where |S| first rises through 1/√2: up to it the loop attenuates what enters there.

python-control gives the response (``frequency_response`` of the state-space model,
evaluated directly, never through a polynomial) and the crossings
(``stability_margins`` on that frequency response, refined between the grid's points).
"""

from __future__ import annotations

import dataclasses
import math

import control
import numpy as np

__all__ = [
    "BOUNDS",
    "LOWEST_FREQUENCY",
    "Margins",
    "frequencies",
    "loop_margins",
    "response",
]

#: The usual bounds of a loop an engineer accepts: the gain margins 6 dB either way
#: (a factor 2), a phase margin of 30°, Ms ≤ 2 (6 dB), a delay margin of one sample.
BOUNDS = {"gain_margin_db": 6.0, "phase_margin_deg": 30.0, "sensitivity_peak": 2.0,
          "delay_margin_samples": 1.0}  # fmt: skip
#: The lowest frequency of the responses [Hz].
LOWEST_FREQUENCY = 0.01
_POINTS = 3000
_HALF_POWER = 1 / math.sqrt(2)


def frequencies(sample_period: float) -> np.ndarray:
    """ω [rad/s]: log-spaced from :data:`LOWEST_FREQUENCY` to the Nyquist frequency π/h
    (never above it: 10^log10 may round up)."""
    nyquist = math.pi / sample_period
    omega = np.logspace(math.log10(2 * math.pi * LOWEST_FREQUENCY), math.log10(nyquist), _POINTS)
    return np.minimum(omega, np.nextafter(nyquist, 0.0))


def response(a, b, c, sample_period: float, omega: np.ndarray) -> np.ndarray:
    """L(e^{jωh}) = c (e^{jωh} I − a)⁻¹ b of a SISO sampled system, at ``omega``."""
    system = control.ss(a, b, c, np.zeros((1, 1)), dt=sample_period)
    return np.asarray(control.frequency_response(system, omega).complex).ravel()


@dataclasses.dataclass(frozen=True)
class Margins:
    """The margins of one loop (:mod:`this module's <twr_symbolic.studies.analysis.margins>`
    definitions); ``None`` where there is no such crossing (that margin is infinite).

    Attributes
    ----------
    gain_lower, gain_upper
        The factors below and above 1 by which the loop gain may change.
    phase, crossover
        The phase margin [deg] and the gain crossover it is at [Hz].
    delay
        The delay margin [s].
    sensitivity_peak, peak_frequency
        Ms and where it is [Hz].
    bandwidth
        ω_B [Hz] (``None`` when |S| is above 1/√2 at the lowest frequency).
    sample_period
        h [s], the unit of the delay margin in samples.
    """

    gain_lower: float | None
    gain_upper: float | None
    phase: float | None
    crossover: float | None
    delay: float | None
    sensitivity_peak: float
    peak_frequency: float
    bandwidth: float | None
    sample_period: float

    @property
    def delay_samples(self) -> float | None:
        """The delay margin in samples."""
        return None if self.delay is None else self.delay / self.sample_period

    def below_bounds(self) -> list[str]:
        """The margins below :data:`BOUNDS`, each as a phrase naming it and its bound."""
        out = []
        bound = 10 ** (BOUNDS["gain_margin_db"] / 20)
        if self.gain_upper is not None and self.gain_upper < bound:
            out.append(f"gain margin {_signed(_db(self.gain_upper))} dB (×{self.gain_upper:.3g}) "
                       f"is below {BOUNDS['gain_margin_db']:g} dB")  # fmt: skip
        if self.gain_lower is not None and self.gain_lower > 1 / bound:
            out.append(f"lower gain margin {_signed(_db(self.gain_lower))} dB "
                       f"(×{self.gain_lower:.3g}) is above "
                       f"−{BOUNDS['gain_margin_db']:g} dB")  # fmt: skip
        if self.phase is not None and self.phase < BOUNDS["phase_margin_deg"]:
            out.append(f"phase margin {self.phase:.1f}° is below {BOUNDS['phase_margin_deg']:g}°")
        if self.sensitivity_peak > BOUNDS["sensitivity_peak"]:
            out.append(f"sensitivity peak Ms {self.sensitivity_peak:.3g} is above "
                       f"{BOUNDS['sensitivity_peak']:g}")  # fmt: skip
        samples = self.delay_samples
        if samples is not None and samples < BOUNDS["delay_margin_samples"]:
            out.append(f"delay margin {1e3 * self.delay:.3g} ms ({samples:.2f} samples) is "
                       f"below {BOUNDS['delay_margin_samples']:g} sample")  # fmt: skip
        return out

    def to_json(self) -> dict:
        out = dataclasses.asdict(self)
        out["delay_samples"] = self.delay_samples
        for name in ("gain_lower", "gain_upper"):
            out[f"{name}_db"] = None if out[name] is None else _db(out[name])
        return out


def _db(gain: float) -> float:
    return 20 * math.log10(gain)


def _signed(value: float) -> str:
    """``+2.0`` or ``−3.4`` (a true minus sign)."""
    return f"{value:+.1f}".replace("-", "−")


def loop_margins(values: np.ndarray, omega: np.ndarray, sample_period: float) -> Margins:
    """The :class:`Margins` of the loop whose response at ``omega`` [rad/s] is ``values``."""
    to_hz = 1 / (2 * math.pi)
    data = control.FrequencyResponseData(values, omega, smooth=True)
    gm, pm, _sm, _wpc, wgc, _wms = control.stability_margins(data, returnall=True)
    gm, pm, wgc = (np.asarray(a, dtype=float) for a in (gm, pm, wgc))
    lower, upper = gm[gm < 1], gm[gm > 1]
    lag = np.radians(np.where(pm >= 0, pm, pm + 360.0))  # clockwise, as a delay turns L
    sensitivity = np.abs(1 / (1 + values))
    peak = int(np.argmax(sensitivity))
    return Margins(
        gain_lower=float(lower.max()) if lower.size else None,
        gain_upper=float(upper.min()) if upper.size else None,
        phase=float(np.abs(pm).min()) if pm.size else None,
        crossover=float(wgc[np.argmin(np.abs(pm))] * to_hz) if pm.size else None,
        delay=float((lag / wgc).min()) if pm.size else None,
        sensitivity_peak=float(sensitivity[peak]),
        peak_frequency=float(omega[peak] * to_hz),
        bandwidth=_bandwidth(sensitivity, omega) * to_hz if sensitivity[0] < _HALF_POWER else None,
        sample_period=sample_period,
    )


def _bandwidth(sensitivity: np.ndarray, omega: np.ndarray) -> float:
    """Where |S| first rises through 1/√2, interpolated in log frequency [rad/s]."""
    above = np.flatnonzero(sensitivity >= _HALF_POWER)
    if not above.size:
        return float(omega[-1])
    i = int(above[0])
    s0, s1 = sensitivity[i - 1], sensitivity[i]
    t = (_HALF_POWER - s0) / (s1 - s0)
    return float(np.exp(np.log(omega[i - 1]) + t * (np.log(omega[i]) - np.log(omega[i - 1]))))
