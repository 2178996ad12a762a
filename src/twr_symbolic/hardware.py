"""The robot's electronics and timing: its control loop's sample period, supply, motor
driver and sensors.

What a design is made for besides the mechanics (:mod:`twr_symbolic.parameters`): the
sampled LQR and the estimators' constants at the loop's period, for the robot's IMU (its
mount and noise) and encoders, and the saturation at its supply. A robot file holds them
in four tables beside ``[parameters]``, each optional, each field at today's default
when absent::

    [timing]
    sample_period = 0.002          # s, the control loop's period (default 0.001)

    [supply]
    v_max = 7.4                    # V, the most a motor driver applies (default 8)

    [driver]
    pwm_steps = 255                # duty steps from 0 to full (default 0: continuous)
    deadband = 0.05                # the smallest duty that turns a wheel (default 0)
    internal_resistance = 0.2      # ohm, the supply's and driver's (default 0: no sag)

    [sensors]
    imu_height = 0.12              # m above the axle (default: the centre of mass, L)
    imu_forward = 0.0              # m ahead of the axle (default 0)
    gyro_noise_density = 8.73e-5   # rad/s/sqrt(Hz)   (defaults: an MPU-6050's)
    accel_noise_density = 3.92e-3  # m/s^2/sqrt(Hz)
    gyro_bias_random_walk = 1e-4   # rad/s/sqrt(s)
    gyro_initial_bias = 0.349      # rad/s
    accel_bias = 9.81e-3           # m/s^2
    encoder_counts = 360           # per wheel revolution (default 360)

and ``[motor] constants`` says on which side of the gearbox ``[parameters]`` gives the
motor constants (``twr_symbolic.parameters.MOTOR_SIDES``), read by the parameters' loader.

Numbers only (no SymPy), so that the runtime reads a robot file too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from . import layout, parameters
from .errors import InputError, integer_setting, number_setting
from .sensor_settings import SensorSettings

__all__ = ["SECTIONS", "UNITS", "Driver", "Hardware", "load"]

#: The robot file's tables of this module, each with its fields' units.
UNITS: dict[str, dict[str, str]] = {
    "timing": {"sample_period": "s"},
    "supply": {"v_max": "V"},
    "driver": {
        "pwm_steps": "duty steps from 0 to full",
        "deadband": "of the duty",
        "internal_resistance": "ohm",
    },
    "sensors": {
        "imu_height": "m",
        "imu_forward": "m",
        "gyro_noise_density": "rad/s/sqrt(Hz)",
        "accel_noise_density": "m/s^2/sqrt(Hz)",
        "gyro_bias_random_walk": "rad/s/sqrt(s)",
        "gyro_initial_bias": "rad/s",
        "accel_bias": "m/s^2",
        "encoder_counts": "counts per wheel revolution",
    },
}
SECTIONS: tuple[str, ...] = parameters.HARDWARE_TABLES
#: The longest sample period a design accepts [s] (a loop slower than 10 Hz balances nothing).
MAX_SAMPLE_PERIOD = 0.1


@dataclass(frozen=True)
class Driver:
    """The motor driver between a commanded voltage v and the motor (an H-bridge's PWM).

    The duty v / v_max (v_max: the supply) is quantized to ``pwm_steps`` steps from 0 to
    full (``0``: continuous), then the ``deadband`` is lost: a duty below it does not turn
    the wheel, a larger one drives it with its excess, sign(d) max(|d| − deadband, 0).
    Motor j then gets d_j V_s, V_s the supply under load: with the ``internal_resistance``
    r of the battery, wiring and bridge in series, the supply current Σ d_j i_j, and the
    motor currents of the model i_j = (d_j V_s + K_b (ψ̇ − θ̇_j)) / R_m,

        V_s = (v_max − (r K_b / R_m) Σ d_j (ψ̇ − θ̇_j)) / (1 + (r / R_m) Σ d_j²),

    taken at the state of the sample's start and held over it, like the duties. The
    defaults are an ideal driver (the applied voltage is the commanded one).

    Attributes
    ----------
    pwm_steps
        Duty steps from 0 to full, 0 … 2³¹ − 1 (255 for an 8-bit timer; 0: continuous).
    deadband
        The smallest duty that turns a wheel, in [0, 0.99] (e.g. 0.05: 5 % of the supply).
    internal_resistance
        The supply's series resistance [Ω], in [0, 100] (a 2S LiPo and its wiring:
        0.05–0.3 Ω); 0: a stiff supply, no sag.
    """

    pwm_steps: int = 0
    deadband: float = 0.0
    internal_resistance: float = 0.0

    def __post_init__(self) -> None:
        integer_setting("pwm_steps", self.pwm_steps, 0, 2**31 - 1)
        number_setting("deadband", self.deadband, 0.0, 0.99, unit="of the duty")
        number_setting("internal_resistance", self.internal_resistance, 0.0, 100.0, unit="ohm")

    @property
    def ideal(self) -> bool:
        """Whether the driver applies what it is given (no steps, no deadband, no sag)."""
        return self.pwm_steps == 0 and self.deadband == 0 and self.internal_resistance == 0


@dataclass(frozen=True)
class Hardware:
    """The robot's control loop, supply and sensors, checked when made.

    Attributes
    ----------
    sample_period
        The control loop's period h [s], in (0, :data:`MAX_SAMPLE_PERIOD`]. Default
        ``layout.DEFAULT_SAMPLE_PERIOD`` (1 ms).
    v_max
        The largest voltage a motor driver applies [V], > 0: the supply (a battery's
        nominal voltage less the driver's drop). Default ``layout.DEFAULT_V_MAX`` (8 V).
    sensors
        The IMU's mount and noise, the encoders' resolution
        (:class:`~twr_symbolic.sensor_settings.SensorSettings`, an MPU-6050 at the
        centre of mass and 360-count encoders by default).
    driver
        The motor driver's PWM steps and deadband (:class:`Driver`; default ideal).
    motor_constants
        The side of the gearbox the file gave K_t, K_b and J_m on
        (:data:`twr_symbolic.parameters.MOTOR_SIDES`; the parameters hold the model's
        values whatever it is). Default ``"paper"``.
    rotor_spin
        How the file's rotors spin (:data:`twr_symbolic.parameters.ROTOR_SPINS`; the
        parameters hold the model's values whatever it is). Default ``"relative"``.
    """

    sample_period: float = layout.DEFAULT_SAMPLE_PERIOD
    v_max: float = layout.DEFAULT_V_MAX
    sensors: SensorSettings = field(default_factory=SensorSettings)
    motor_constants: str = parameters.DEFAULT_MOTOR_SIDE
    driver: Driver = field(default_factory=Driver)
    rotor_spin: str = parameters.DEFAULT_ROTOR_SPIN

    def __post_init__(self) -> None:
        number_setting(
            "sample_period", self.sample_period, 0.0, MAX_SAMPLE_PERIOD, unit="s", low_open=True
        )
        number_setting("v_max", self.v_max, 0.0, 1e3, unit="V", low_open=True)
        if not isinstance(self.sensors, SensorSettings):
            raise InputError(f"sensors must be a SensorSettings, got {self.sensors!r}")
        if not isinstance(self.driver, Driver):
            raise InputError(f"driver must be a Driver, got {self.driver!r}")
        if self.motor_constants not in parameters.MOTOR_SIDES:
            raise InputError(
                f"motor_constants must be one of {', '.join(parameters.MOTOR_SIDES)}, "
                f"got {self.motor_constants!r}"
            )
        if self.rotor_spin not in parameters.ROTOR_SPINS:
            raise InputError(
                f"rotor_spin must be one of {', '.join(parameters.ROTOR_SPINS)}, "
                f"got {self.rotor_spin!r}"
            )

    def mounted(self, params: parameters.Parameters) -> Hardware:
        """The same with the IMU's mount resolved and checked on the robot ``params``."""
        height, forward = self.sensors.mount(params)
        sensors = dataclasses.replace(self.sensors, imu_height=height, imu_forward=forward)
        return dataclasses.replace(self, sensors=sensors)

    def recorded(self) -> dict:
        """As the manifest records it (JSON values; ``imu_height`` ``None``: at L)."""
        return {
            "sample_period": float(self.sample_period),
            "v_max": float(self.v_max),
            "sensors": dataclasses.asdict(self.sensors),
            "motor_constants": self.motor_constants,
            "rotor_spin": self.rotor_spin,
            "driver": dataclasses.asdict(self.driver),
        }

    @classmethod
    def from_recorded(cls, recorded: Mapping | None) -> Hardware:
        """What :meth:`recorded` wrote (a manifest from before it: the defaults)."""
        if not isinstance(recorded, Mapping):
            return cls()
        sensors = recorded.get("sensors", {})
        return cls(
            sample_period=recorded.get("sample_period", layout.DEFAULT_SAMPLE_PERIOD),
            v_max=recorded.get("v_max", layout.DEFAULT_V_MAX),
            sensors=SensorSettings(**sensors) if isinstance(sensors, Mapping) else sensors,
            motor_constants=recorded.get("motor_constants", parameters.DEFAULT_MOTOR_SIDE),
            driver=Driver(**recorded.get("driver", {})),
            rotor_spin=recorded.get("rotor_spin", parameters.DEFAULT_ROTOR_SPIN),
        )

    def tables(self) -> str:
        """The robot file's tables of this hardware (``""`` for the defaults): what
        :func:`from_document` reads back as the same ``Hardware`` (the motor constants'
        side and the rotors' spin aside: a file that holds the model's values is on its
        side, ``"paper"``, and in its convention, ``"relative"``)."""
        model = dataclasses.replace(
            self,
            motor_constants=parameters.DEFAULT_MOTOR_SIDE,
            rotor_spin=parameters.DEFAULT_ROTOR_SPIN,
        )
        if model == Hardware():
            return ""
        values = {
            "timing": {"sample_period": self.sample_period},
            "supply": {"v_max": self.v_max},
            "driver": dataclasses.asdict(self.driver),
            "sensors": dataclasses.asdict(self.sensors),
        }
        lines = []
        for section, fields in values.items():
            lines += ["", f"[{section}]"]
            lines += [f"{name} = {value!r}" for name, value in fields.items() if value is not None]
        return "\n".join(lines) + "\n"

    def describe(self) -> str:
        """``h 1 ms, ±8 V, IMU at 0.072 m, 360 counts``: how outputs name it."""
        height = self.sensors.imu_height
        imu = "IMU at L" if height is None else f"IMU at {height:g} m"
        return (
            f"h {self.sample_period * 1e3:g} ms, ±{self.v_max:g} V, {imu}, "
            f"{self.sensors.encoder_counts} counts"
        )


def from_document(document: Mapping, where: str) -> Hardware:
    """The hardware of a robot file's tables (:data:`SECTIONS`), each field checked.

    Raises
    ------
    twr_symbolic.parameters.ParameterError
        One message naming the file, the table, the field and the rule broken.
    """
    values: dict[str, dict] = {}
    for section, units in UNITS.items():
        table = document.get(section, {})
        if not isinstance(table, dict):
            raise parameters.ParameterError(f"{where}: '{section}' must be a table ([{section}])")
        unknown = sorted(set(table) - set(units))
        if unknown:
            raise parameters.ParameterError(
                f"{where}: [{section}] has no field {unknown[0]!r} (known: {', '.join(units)})"
            )
        values[section] = table
    try:
        return Hardware(
            **values["timing"], **values["supply"], sensors=SensorSettings(**values["sensors"]),
            driver=Driver(**values["driver"]),
            motor_constants=parameters.motor_side(document, where),
            rotor_spin=parameters.rotor_spin(document, where),
        )  # fmt: skip
    except InputError as exc:
        section = next(
            (s for s, units in UNITS.items() for name in units if str(exc).startswith(name)),
            "sensors",
        )
        raise parameters.ParameterError(f"{where}: [{section}] {exc}") from None


def load(spec: str | Path = parameters.DEFAULT_PRESET) -> tuple[parameters.Parameters, Hardware]:
    """The robot of a preset or a TOML file: its parameters and its hardware.

    A preset's hardware is the defaults. The IMU's mount is checked against the body.

    Raises
    ------
    twr_symbolic.parameters.ParameterError
        As :func:`twr_symbolic.parameters.load`, or a table of :data:`SECTIONS` that
        breaks a rule (the message names the file and the field).
    """
    params, document = parameters.read(spec)
    hardware = from_document(document, str(spec))
    try:
        hardware.sensors.mount(params)
    except InputError as exc:
        raise parameters.ParameterError(f"{spec}: [sensors] {exc}") from None
    return params, hardware
