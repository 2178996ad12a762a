"""The constants e of the generated estimators: packed in the layout's order, designed for
a robot and its sensors."""

from __future__ import annotations

import numpy as np

from ... import layout
from ...errors import SettingsError
from ...model.sensors import SensorSettings
from ...parameters import Parameters
from .complementary import DEFAULT_CROSSOVER, DEFAULT_RATE_CUTOFF, complementary_filter
from .initial import initial_covariance
from .kalman import kalman_filter
from .linear import (
    DEFAULT_MODEL_NOISE,
    DEFAULT_VOLTAGE_NOISE,
    linear_noise,
    noise_densities,
    sample_period_setting,
)

__all__ = ["design_constants", "pack_constants"]


def pack_constants(estimator: str, values: dict) -> np.ndarray:
    """e of ``estimator`` from its constants by name, column-major, in the order of
    ``layout.ESTIMATOR_CONSTANTS``."""
    parts = []
    for name, shape in layout.ESTIMATOR_CONSTANTS[estimator]:
        value = np.asarray(values[name], dtype=float)
        if value.shape != shape:
            raise ValueError(f"{estimator} constant {name}: shape {value.shape}, not {shape}")
        parts.append(value.ravel(order="F"))
    return np.concatenate(parts)


def design_constants(
    estimator: str,
    params: Parameters,
    settings: SensorSettings | None = None,
    *,
    sample_period: float = layout.DEFAULT_SAMPLE_PERIOD,
    crossover: float = DEFAULT_CROSSOVER,
    rate_cutoff: float = DEFAULT_RATE_CUTOFF,
    voltage_noise_density: float = DEFAULT_VOLTAGE_NOISE,
    model_noise_density: float = DEFAULT_MODEL_NOISE,
) -> np.ndarray:
    """e of a generated estimator designed for the robot ``params`` and the sensors.

    What regeneration records for each estimator (manifest ``default_inputs``, with the
    default sensors); call it to design for other sensors or tunings, and give the result
    to the loops.
    """
    settings = SensorSettings() if settings is None else settings
    h = sample_period_setting(sample_period)
    if estimator == "complementary":
        cf = complementary_filter(crossover, h, rate_cutoff)
        values = {"h": h, "crossover": cf.crossover, "rate_cutoff": cf.rate_cutoff}
    elif estimator == "kalman":
        kf = kalman_filter(
            params, settings, sample_period=h, voltage_noise_density=voltage_noise_density,
            model_noise_density=model_noise_density,
        )  # fmt: skip
        values = {"h": h, "F": kf.F, "G": kf.G, "H": kf.H, "c": kf.c}
    elif estimator == "ekf":
        q_v, q_m = noise_densities(voltage_noise_density, model_noise_density)
        noise = linear_noise(params, settings, h, q_v, "exact", q_m)
        values = {
            "h": h, "mount": settings.mount(params), "Q": noise.Q, "R": noise.R, "N": noise.N,
            "P0": initial_covariance(
                params, settings, n_samples=layout.INITIAL_SAMPLES, sample_period=h
            ),
        }  # fmt: skip
    else:
        raise SettingsError(
            f"unknown estimator {estimator!r} "
            f"(expected one of {', '.join(layout.ESTIMATOR_CONSTANTS)})"
        )
    return pack_constants(estimator, values)
