"""The robot log's format, written once for Python and C (``twr_defaults.h``).

The format is described in :mod:`twr_symbolic.runtime.log`, which reads and writes
logs; the C writer (``twr_log.c``) takes the lines that do not change from sample to
sample from the generated header, which :mod:`twr_symbolic.codegen.regenerate` fills
from here.
"""

from __future__ import annotations

import dataclasses
import json

from . import layout
from .sensor_settings import SensorSettings

__all__ = ["COLUMNS", "COLUMN_LINE", "FORMAT", "MIN_SAMPLES", "header", "metadata_line",
           "sensors_metadata"]  # fmt: skip

FORMAT = "twr-symbolic log, format 1"
#: (name, unit) of each column, in order: time, the inputs, the readings.
COLUMNS = (
    ("t", "s"),
    *((name, "V") for name in layout.INPUTS),
    ("enc_l", "count"),
    ("enc_r", "count"),
    ("gyro_y", "rad/s"),
    ("acc_x", "m/s^2"),
    ("acc_z", "m/s^2"),
)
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
COLUMN_LINE = ",".join(f"{name} [{unit}]" for name, unit in COLUMNS)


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
