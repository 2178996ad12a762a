"""Robot logs: what a robot measured and what it was driven with, one row per sample.

A log is a CSV file: comment lines starting with ``#`` (the metadata, ``# key = value``,
values in JSON), then a header naming each column with its unit, then one row per
sample k at t_k = k h::

    # twr-symbolic log, format 1
    # sample_period = 0.001
    # encoder_counts = 360
    # v_max = 8.0
    # parameters = "paper (sha256:b71b5de0ffd6…)"
    # sensors = {"gyro_noise_density": 8.7e-05, …, "imu_height": 0.072, "imu_forward": 0.0}
    # source = "twr-symbolic simulate: exact plant, backstepping on the kalman estimate"
    t [s],v_l [V],v_r [V],enc_l [count],enc_r [count],gyro_y [rad/s],acc_x [m/s^2],acc_z [m/s^2]

Row k holds the readings taken at t_k (before the new voltage: the accelerometer reads
the accelerations under the voltages of row k − 1) and the voltages applied over
[t_k, t_k + h). The encoders count each wheel's angle relative to the body
(``encoder_counts`` per revolution), the IMU is in the body frame of the sensor model
(``layout.MEASUREMENTS``). ``parameters`` names the parameter set the controller ran
with; ``sensors`` is a :class:`~twr_symbolic.sensor_settings.SensorSettings` without
its ``encoder_counts`` (its noise densities weight the fit; the IMU's mount is in
metres). The format's fixed parts are :mod:`twr_symbolic.log_format`'s, which the C
writer (``twr_log.h``) shares through the generated ``twr_defaults.h``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import layout
from ..errors import InputError
from ..log_format import COLUMN_LINE, COLUMNS, FORMAT, KINDS, MIN_SAMPLES, columns, header
from ..sensor_settings import SensorSettings
from . import loop

__all__ = ["COLUMNS", "FORMAT", "MIN_SAMPLES", "Log", "LogError", "from_run", "read", "write"]

_REQUIRED = ("sample_period", "encoder_counts", "v_max", "sensors")
# Where the log's encoders and IMU go in y; how each kind of column is written.
_Y_ENCODERS = [layout.MEASUREMENTS.index(c.name) for c in COLUMNS if c.kind == "count"]
_Y_IMU = [layout.MEASUREMENTS.index(c.name) for c in COLUMNS if c.kind == "imu"]
_WRITE = {
    "time": lambda value: f"{value:.6f}",
    "input": lambda value: repr(float(value)),
    "count": lambda value: str(int(value)),
    "imu": lambda value: repr(float(value)),
}


class LogError(InputError):
    """A log that cannot be read or used, with what is wrong in it."""


@dataclass(frozen=True)
class Log:
    """A robot's log (see the module's description).

    Attributes
    ----------
    t, v, counts, imu
        (n,) times [s], (n, 2) voltages [v_l, v_r] [V], (n, 2) encoder counts
        [enc_l, enc_r], (n, 3) [gyro_y, acc_x, acc_z] [rad/s, m/s², m/s²].
    sample_period, encoder_counts, v_max, sensors, parameters, source
        The metadata.
    """

    t: np.ndarray
    v: np.ndarray
    counts: np.ndarray
    imu: np.ndarray
    sample_period: float
    encoder_counts: int
    v_max: float
    sensors: SensorSettings
    parameters: str = ""
    source: str = ""

    @property
    def n(self) -> int:
        return len(self.t)

    def readings(self) -> np.ndarray:
        """(n, 5) y in ``layout.MEASUREMENTS`` order, the encoders in radians."""
        y = np.empty((self.n, len(layout.MEASUREMENTS)))
        y[:, _Y_IMU] = self.imu
        y[:, _Y_ENCODERS] = self.counts * (2 * math.pi / self.encoder_counts)
        return y


def from_run(
    trajectory, settings, p, *, parameters: str = "", source: str = "", directory=None
) -> Log:
    """The log a robot would have written on an estimated run: its readings
    (:func:`twr_symbolic.runtime.loop.readings`) and voltages; ``p`` is the simulated
    robot's, ``parameters`` names the set the controller ran with."""
    y = loop.readings(trajectory, settings, p, directory)
    counts = settings.sensors.estimated_counts()
    encoders = y[:, _Y_ENCODERS] / (2 * math.pi / counts)
    height, forward = (float(value) for value in loop.sensor_mount(settings.sensors, directory))
    return Log(
        t=trajectory.t[: len(trajectory.v)], v=trajectory.v,
        counts=np.rint(encoders).astype(np.int64),
        imu=y[:, _Y_IMU],
        sample_period=settings.sample_period, encoder_counts=counts,
        v_max=settings.v_max, sensors=dataclasses.replace(
            settings.sensors.imu, encoder_counts=counts, imu_height=height, imu_forward=forward),
        parameters=parameters, source=source,
    )  # fmt: skip


def write(path: str | Path, log: Log) -> Path:
    """Write ``log`` to ``path`` (CSV, the metadata in comment lines); the path."""
    path = Path(path)
    lines = header(log.sample_period, log.encoder_counts, log.v_max, log.parameters,
                   log.sensors, log.source)  # fmt: skip
    rows = np.empty((log.n, len(COLUMNS)))
    for kind, values in zip(KINDS, (log.t, log.v, log.counts, log.imu)):
        rows[:, columns(kind)] = values.reshape(log.n, -1)
    written = [_WRITE[column.kind] for column in COLUMNS]
    body = [",".join(write(value) for write, value in zip(written, row)) for row in rows]
    temporary = path.with_name(path.name + ".partial")
    temporary.write_text("\n".join([*lines, *body]) + "\n")
    temporary.replace(path)  # nothing half-written under the name
    return path


def _metadata(comments: list[str], path: Path) -> dict:
    if not comments or comments[0] != FORMAT:
        raise LogError(f"{path}: not a twr-symbolic log (its first line must be '# {FORMAT}')")
    meta = {}
    for line in comments[1:]:
        key, sep, value = line.partition("=")
        if not sep:
            raise LogError(f"{path}: a metadata line must read '# key = value', got '# {line}'")
        try:
            meta[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            raise LogError(
                f"{path}: the value of {key.strip()!r} is not JSON: {value.strip()}"
            ) from None
    missing = [key for key in _REQUIRED if key not in meta]
    if missing:
        raise LogError(f"{path}: the metadata lack {', '.join(missing)}")
    return meta


def read(path: str | Path) -> Log:
    """The log at ``path``, checked.

    Raises
    ------
    LogError
        One message naming what is wrong: not a log, missing metadata, wrong or missing
        columns or units, a value that is not a number, too few samples, time going
        backwards, times that do not step by the sample period, encoder counts that are
        not whole.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise LogError(f"cannot read the log {path}: {error}") from None
    lines = text.splitlines()
    comments = [line[1:].strip() for line in lines if line.startswith("#")]
    data = [line for line in lines if line.strip() and not line.startswith("#")]
    meta = _metadata(comments, path)
    if not data:
        raise LogError(f"{path}: no header line and no samples")
    names = [cell.strip() for cell in data[0].split(",")]
    expected = COLUMN_LINE.split(",")
    if names != expected:
        missing = [c for c in expected if c not in names]
        extra = [c for c in names if c not in expected]
        detail = "; ".join(
            part for part in (
                f"missing {', '.join(missing)}" if missing else "",
                f"unexpected {', '.join(extra)}" if extra else "",
                "" if missing or extra else "in another order",
            ) if part
        )  # fmt: skip
        raise LogError(f"{path}: the columns must be {','.join(expected)} ({detail})")
    rows = []
    for number, line in enumerate(data[1:], start=1):
        cells = line.split(",")
        if len(cells) != len(COLUMNS):
            raise LogError(f"{path}: sample {number} has {len(cells)} values, not {len(COLUMNS)}")
        try:
            values = [float(cell) for cell in cells]
        except ValueError:
            raise LogError(f"{path}: sample {number} holds a value that is not a number") from None
        bad = [COLUMNS[i].name for i, value in enumerate(values) if not math.isfinite(value)]
        if bad:
            raise LogError(f"{path}: sample {number} (t = {cells[0]}): {', '.join(bad)} not finite")
        rows.append(values)
    if len(rows) < MIN_SAMPLES:
        raise LogError(f"{path}: {len(rows)} samples; a fit needs at least {MIN_SAMPLES}")
    table = np.array(rows)
    h = float(meta["sample_period"])
    steps = np.diff(table[:, columns("time")[0]])
    if np.any(steps <= 0):
        back = int(np.argmax(steps <= 0))
        raise LogError(
            f"{path}: the time goes backwards (or stands still) from sample {back + 1} to "
            f"{back + 2} (t = {table[back, 0]:g} s, then {table[back + 1, 0]:g} s): a log's "
            "rows must be in the order they were read, one sample period apart"
        )
    if not (h > 0 and np.allclose(steps, h, rtol=0, atol=max(1e-6, 1e-3 * h))):
        worst = int(np.argmax(np.abs(steps - h)))
        raise LogError(
            f"{path}: the times must step by the sample period {h:g} s; samples {worst + 1} "
            f"to {worst + 2} are {steps[worst]:g} s apart"
        )
    counts = table[:, columns("count")]
    if np.any(counts != np.round(counts)):
        raise LogError(f"{path}: the encoder counts must be whole numbers")
    try:
        if not isinstance(meta["sensors"], dict):
            raise TypeError(f"must be a JSON object, got {meta['sensors']!r}")
        sensors = SensorSettings(**{**meta["sensors"], "encoder_counts": meta["encoder_counts"]})
    except (TypeError, InputError) as error:
        raise LogError(f"{path}: the sensors in the metadata: {error}") from None
    return Log(
        t=table[:, columns("time")[0]], v=table[:, columns("input")],
        counts=counts.astype(np.int64), imu=table[:, columns("imu")],
        sample_period=h, encoder_counts=int(meta["encoder_counts"]),
        v_max=float(meta["v_max"]), sensors=sensors, parameters=str(meta.get("parameters", "")),
        source=str(meta.get("source", "")),
    )  # fmt: skip
