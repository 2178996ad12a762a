"""The robot log's format, written once for Python and C (``twr_defaults.h``).

The format is described in :mod:`twr_symbolic.runtime.log`, which reads and writes
logs; the C writer (``twr_log.c``) takes the lines that do not change from sample to
sample from the generated header, which :mod:`twr_symbolic.codegen.regenerate` fills
from here.
"""

from __future__ import annotations

import dataclasses
import json
from typing import NamedTuple

from . import layout
from .sensor_settings import SensorSettings

__all__ = [
    "COLUMNS",
    "COLUMN_LINE",
    "FORMAT",
    "KINDS",
    "MIN_SAMPLES",
    "Column",
    "c_row_macro",
    "columns",
    "header",
    "metadata_line",
    "sensors_metadata",
]

FORMAT = "twr-symbolic log, format 1"


class Column(NamedTuple):
    """One column of a log: its name, its unit and what it holds (:data:`KINDS`)."""

    name: str
    unit: str
    kind: str


#: What a column holds: the sample's time, an input (a motor voltage), an encoder's whole
#: count, an IMU reading. Each kind is written its own way, in Python and in C.
KINDS = ("time", "input", "count", "imu")
#: The columns, in order: time, the inputs, the encoders, the IMU.
COLUMNS: tuple[Column, ...] = (
    Column("t", "s", "time"),
    *(Column(name, "V", "input") for name in layout.INPUTS),
    Column("enc_l", "count", "count"),
    Column("enc_r", "count", "count"),
    *(Column(name, layout.MEASUREMENT_UNITS[name], "imu") for name in layout.IMU),
)


def columns(kind: str) -> list[int]:
    """The positions of the columns of ``kind``, in order."""
    return [i for i, column in enumerate(COLUMNS) if column.kind == kind]


def c_row_macro() -> str:
    """``TWR_LOG_ROW(TIME, INPUT, COUNT, IMU)``: the row's columns in order, for the C
    writer: ``TIME()``, ``INPUT(index)`` (``TWR_INPUT_*``), ``COUNT(field)`` and
    ``IMU(field)`` (fields of ``twr_measurement``)."""
    calls = {
        "time": lambda c: "TIME()",
        "input": lambda c: f"INPUT(TWR_INPUT_{c.name.upper()})",
        "count": lambda c: f"COUNT({c.name})",
        "imu": lambda c: f"IMU({c.name})",
    }
    if COLUMNS[0].kind != "time":
        raise ValueError("the C writer starts each row with the time, without a comma")
    return " ".join(calls[c.kind](c) for c in COLUMNS)


#: The fewest samples a log can have (shorter logs cannot determine a robot).
MIN_SAMPLES = 500


def metadata_line(key: str, value) -> str:
    """One metadata line, ``# key = value`` with the value in JSON."""
    return f"# {key} = {json.dumps(value)}"


def sensors_metadata(sensors: SensorSettings) -> dict:
    """The ``sensors`` metadata: the settings without the encoders' resolution (the
    ``encoder_counts`` line gives it)."""
    return {k: v for k, v in dataclasses.asdict(sensors).items() if k != "encoder_counts"}


#: The line naming the columns with their units.
COLUMN_LINE = ",".join(f"{column.name} [{column.unit}]" for column in COLUMNS)


def header(
    sample_period: float,
    encoder_counts: int,
    v_max: float,
    parameters: str,
    sensors: SensorSettings,
    source: str,
) -> list[str]:
    """The lines before a log's first sample: the format, the metadata, the columns."""
    meta = {
        "sample_period": sample_period, "encoder_counts": encoder_counts, "v_max": v_max,
        "parameters": parameters, "sensors": sensors_metadata(sensors), "source": source,
    }  # fmt: skip
    return [f"# {FORMAT}", *(metadata_line(key, value) for key, value in meta.items()),
            COLUMN_LINE]  # fmt: skip
