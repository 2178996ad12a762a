"""Closed-loop performance metrics on sampled signals."""

from __future__ import annotations

import numpy as np

from .. import layout

__all__ = [
    "ESTIMATED",
    "control_energy",
    "estimation_errors",
    "overshoot",
    "peak",
    "rms",
    "settling_time",
    "steady_state_error",
]

SETTLING_BAND = 0.02


def settling_time(t: np.ndarray, error: np.ndarray, scale: float, band: float = SETTLING_BAND):
    """The first time after which |error| ≤ band · |scale| for good; ``None`` if never.

    Linear interpolation between the last sample outside the band and the next one,
    so the result does not snap to the sample grid.
    """
    t, error = np.asarray(t, dtype=float), np.abs(np.asarray(error, dtype=float))
    limit = band * abs(scale)
    outside = np.flatnonzero(error > limit)
    if len(outside) == 0:
        return float(t[0])
    last = outside[-1]
    if last == len(t) - 1:
        return None
    e0, e1 = error[last], error[last + 1]
    return float(t[last] + (t[last + 1] - t[last]) * (e0 - limit) / (e0 - e1))


def steady_state_error(t: np.ndarray, error: np.ndarray, tail: float = 0.1) -> float:
    """Mean |error| over the last ``tail`` fraction of the run."""
    t, error = np.asarray(t), np.abs(np.asarray(error, dtype=float))
    return float(np.mean(error[t >= t[0] + (1 - tail) * (t[-1] - t[0])]))


def overshoot(error: np.ndarray, scale: float) -> float:
    """Largest excursion past zero against the initial error, in % of |scale|.

    For a response starting at error e0 ≠ 0 this is the classic overshoot; from
    e0 = 0 the direction is that of the first error above 1e-9 · |scale|.
    """
    error = np.asarray(error, dtype=float)
    significant = np.flatnonzero(np.abs(error) > 1e-9 * abs(scale))
    if len(significant) == 0:
        return 0.0
    direction = np.sign(error[significant[0]])
    return float(max(0.0, np.max(-direction * error)) / abs(scale) * 100)


def peak(v: np.ndarray) -> float:
    """max |v| over all samples and channels."""
    return float(np.max(np.abs(v))) if np.size(v) else 0.0


def rms(v: np.ndarray) -> float:
    """Root mean square over all samples and channels."""
    return float(np.sqrt(np.mean(np.square(v)))) if np.size(v) else 0.0


def control_energy(v: np.ndarray, sample_period: float) -> float:
    """∫ (v_l² + v_r²) dt under the zero-order hold [V² s]."""
    return float(np.sum(np.square(v)) * sample_period)


#: The estimates whose errors the studies report: the tilt, its rate, the wheel rate and
#: the gyro's bias (units rad, rad/s, rad/s, rad/s).
ESTIMATED = ("psi", "psi_dot", "theta_dot", "gyro_bias")


def estimation_errors(trajectory, tail: float = 0.0) -> dict | None:
    """RMS and peak of each :data:`ESTIMATED` error of a run with an estimator.

    The error is the estimate x̂_k the controller read minus the true state x_k (and
    the estimated minus the true gyro bias), over the run's samples, or over its last
    ``tail`` fraction when ``tail`` > 0. ``None`` without an estimator.
    """
    record = trajectory.estimate
    if record is None or not len(record):
        return None
    names = layout.ESTIMATE_RECORD
    truth = np.column_stack([trajectory.x[: len(record)], record[:, names.index("gyro_bias")]])
    error = record[:, : len(layout.ESTIMATE)] - truth
    if tail > 0:
        error = error[round((1 - tail) * len(error)) :]
    columns = {name: layout.ESTIMATE.index(name) for name in ESTIMATED}
    return {
        name: {"rms": rms(error[:, i]), "peak": peak(error[:, i])} for name, i in columns.items()
    }
