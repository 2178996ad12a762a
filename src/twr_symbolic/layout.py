"""The one contract between the generated code and the runtime, written once.

Everything both sides of the seam must agree on lives here: the names and order of
the parameters, the state, the inputs and the references; the plants and
controllers and their generated functions; the record of loop settings; the
defaults and limits of the loop. Regeneration writes it into the manifest
(``manifest["layout"]``) and as the C header ``generated/c/twr_layout.h``; the plain-C
runtime, the ``ctypes`` binding and the Python runtime take it from there or from
here, and nothing else spells these facts out. So does the format of the generated
folder itself: its marker file, the manifest's note and the hash a manifest records
of its own content. See ``docs/conventions.md``.

Nothing here imports SymPy or CasADi: the runtime, a firmware build or a batch
worker use this module as it is.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "ACCEL_FULL_SCALE",
    "CALLS",
    "CONTROLLERS",
    "CONTROLLER_CONFIG",
    "DEFAULT_DRIVE_LIMITS",
    "DEFAULT_SAMPLE_PERIOD",
    "DEFAULT_SUBSTEPS",
    "DEFAULT_V_MAX",
    "DO_NOT_EDIT",
    "DRIVE_COMMAND",
    "DRIVE_FUNCTION",
    "DRIVE_LIMITS",
    "DRIVE_SETTINGS",
    "DRIVE_STATE",
    "ESTIMATE",
    "ESTIMATE_RECORD",
    "ESTIMATORS",
    "ESTIMATOR_CONSTANTS",
    "ESTIMATOR_PERIOD_SLOT",
    "FALL_ANGLE",
    "GAIN_SLOT",
    "GENERATED",
    "GYRO_FULL_SCALE",
    "IMU",
    "INITIAL_SAMPLES",
    "INPUTS",
    "LAWS",
    "LAW_OUTPUTS",
    "LOOP_SETTINGS",
    "LOOP_STATE",
    "MARKER",
    "MARKER_TEXT",
    "MAX_DELAY",
    "MAX_ENCODER_COUNTS",
    "MAX_SAMPLES",
    "MEASUREMENTS",
    "MEASUREMENT_RECORD",
    "MEASUREMENT_UNITS",
    "MIXING",
    "MOUNT",
    "NOISE",
    "N_ARG",
    "N_RES",
    "PARAMETERS",
    "PHYSICS_PLANTS",
    "PITCH_REFERENCE",
    "PITCH_STATE",
    "PLANTS",
    "REBASE_TURNS",
    "SENSORS_FUNCTION",
    "SENSOR_BIAS",
    "STATE",
    "YAW_REFERENCE",
    "YAW_STATE",
    "Call",
    "Field",
    "default_folder",
    "estimator_constant_slices",
    "estimator_functions",
    "foreign_files",
    "is_generated",
    "lumped_names",
    "lumped_source",
    "manifest_digest",
    "manifest_section",
    "plant_function",
    "runtime_calls",
]

#: The robot's parameters, in the order of every parameter vector p (SI units).
PARAMETERS: tuple[str, ...] = (
    "g", "m", "R", "J_w", "M", "W", "D", "H", "L",
    "J_psi", "J_phi", "J_m", "R_m", "K_b", "K_t", "n", "f_m", "f_w", "J_roll", "J_wd",
)  # fmt: skip

#: x = [θ, ψ, θ̇, ψ̇, φ, φ̇]: mean wheel angle, body pitch, their rates, yaw, its rate.
STATE: tuple[str, ...] = ("theta", "psi", "theta_dot", "psi_dot", "phi", "phi_dot")
#: v = [v_l, v_r], the motor voltages [V]; u1 = v_l + v_r (pitch), u2 = v_r − v_l (yaw).
INPUTS: tuple[str, ...] = ("v_l", "v_r")
#: u = [u1, u2], what the pitch and the yaw law give; mixed into v_l = (u1 − u2)/2 and
#: v_r = (u1 + u2)/2.
LAW_OUTPUTS: tuple[str, ...] = ("u1", "u2")
#: v = MIXING · u, the mixing of the laws' outputs into the motors' voltages.
MIXING: tuple[tuple[float, float], tuple[float, float]] = ((0.5, -0.5), (0.5, 0.5))
#: The pitch / drive subsystem (driven by u1) and the yaw subsystem (driven by u2).
PITCH_STATE: tuple[str, ...] = STATE[:4]
YAW_STATE: tuple[str, ...] = STATE[4:]
#: yd = [y_d, ẏ_d, ÿ_d, y⃛_d, y_d⁽⁴⁾] of the flat output, phid = [φ_d, φ̇_d, φ̈_d].
PITCH_REFERENCE: tuple[str, ...] = tuple(f"y_d{k}" for k in range(5))
YAW_REFERENCE: tuple[str, ...] = tuple(f"phi_d{k}" for k in range(3))
#: What the loops integrate: the state and the planar position [X, Y] of the axle [m].
LOOP_STATE: tuple[str, ...] = (*STATE, "X", "Y")

#: The plant forms, in the order of their enumeration (``TWR_PLANT_<FORM>`` in C).
PLANTS: tuple[str, ...] = ("linear", "paper", "exact", "rigid")
#: Plants that are not generated: a physics engine's contact model of the robot
#: (``twr_symbolic.physics``), run by the Python loop only.
PHYSICS_PLANTS: tuple[str, ...] = ("mujoco",)
#: The controllers (``TWR_<CONTROLLER>`` in C) and their (pitch, yaw) laws, each
#: ``twr_<law>(x, reference, gains) -> u``: state feedback K for LQR, c for backstepping.
CONTROLLERS: tuple[str, ...] = ("lqr", "backstepping")
LAWS: dict[str, tuple[str, str]] = {
    "lqr": ("twr_state_feedback_pitch", "twr_state_feedback_yaw"),
    "backstepping": ("twr_backstepping_pitch", "twr_backstepping_yaw"),
}
#: The input slot of each law's gains (manifest ``default_inputs``).
GAIN_SLOT: dict[str, str] = {"lqr": "K", "backstepping": "c"}

#: Driving commands (``twr_drive_references``): what a remote control gives each sample,
#: a forward speed [m/s] and a yaw rate [rad/s], turned into yd and phid.
DRIVE_FUNCTION = "twr_drive_references"
DRIVE_COMMAND: tuple[str, ...] = ("speed", "yaw_rate")
#: Its settings: the largest acceleration [m/s²] and yaw acceleration [rad/s²] the
#: commands are followed with, the smoothing filters' bandwidths [rad/s], the flat
#: output's rise per metre driven, c_θ / R [rad/m], and the sample period h [s].
DRIVE_LIMITS: tuple[str, ...] = ("acceleration", "yaw_acceleration", "bandwidth", "yaw_bandwidth")
DRIVE_SETTINGS: tuple[str, ...] = (*DRIVE_LIMITS, "flat_per_metre", "h")
#: Its state: the flat output's reference, the rate-limited speed and the smoothed speed
#: with its two derivatives; the heading's reference, the rate-limited and the smoothed
#: yaw rate with its derivative.
DRIVE_STATE: tuple[str, ...] = (
    "y_d", "speed_limited", "speed", "speed_dot", "speed_ddot",
    "phi_d", "yaw_rate_limited", "yaw_rate", "yaw_rate_dot",
)  # fmt: skip
#: The defaults of DRIVE_LIMITS (the other settings are the design's).
DEFAULT_DRIVE_LIMITS: tuple[float, ...] = (0.5, 2.0, 8.0, 8.0)
assert len(DEFAULT_DRIVE_LIMITS) == len(DRIVE_LIMITS)

#: y, what the estimators read each sample: the IMU's pitch rate [rad/s] and specific
#: force along the body's x and z [m/s²], the two motor encoders relative to the body [rad].
MEASUREMENTS: tuple[str, ...] = ("gyro_y", "acc_x", "acc_z", "enc_l", "enc_r")
#: The IMU's mount on the body [m]: height above the axle, forward offset.
MOUNT: tuple[str, ...] = ("imu_height", "imu_forward")
#: The generated sensors: ``twr_sensors(x, xdot, p, mount) -> y`` without bias or noise.
SENSORS_FUNCTION = "twr_sensors"
#: The IMU's readings, in the order of every triple of them (biases, errors, a start's means):
#: the gyro's pitch rate [rad/s], the accelerometer's specific force along x and z [m/s²].
IMU: tuple[str, ...] = ("gyro_y", "acc_x", "acc_z")
#: The unit of each measurement (the encoders' in y; a firmware counts them).
MEASUREMENT_UNITS: dict[str, str] = {
    "gyro_y": "rad/s", "acc_x": "m/s^2", "acc_z": "m/s^2", "enc_l": "rad", "enc_r": "rad",
}  # fmt: skip
#: The simulated sensors' biases: the gyro's at t = 0 [rad/s], the accelerometer's [m/s²].
SENSOR_BIAS: tuple[str, ...] = IMU
#: The noise of one sample, a row of the loops' noise input: white noise on the gyro and
#: the accelerometer, and the gyro bias's random-walk step. Row 0 is the initialisation's
#: (the noise of the mean of INITIAL_SAMPLES readings at rest), row k + 1 sample k's.
NOISE: tuple[str, ...] = ("gyro_y", "acc_x", "acc_z", "gyro_bias_walk")
#: Readings averaged at rest before a run to initialise an estimator (0.2 s at 1 kHz).
INITIAL_SAMPLES = 200
#: The state estimators (``TWR_ESTIMATOR_<NAME>`` in C). ``none``: the controller reads
#: the true state (with quantized wheel angles and gyro noise on ψ̇, if asked for); each
#: other is a generated pair ``twr_<name>_init(y, p, e) -> z`` (from the mean of readings
#: at rest) and ``twr_<name>_step(z, y, v, p, e) -> (z, x_hat)`` (a sample's readings y and
#: the voltages v applied over the sample before), e its recorded constants.
ESTIMATORS: tuple[str, ...] = ("none", "complementary", "kalman", "ekf")
#: x_hat, what an estimator's step gives: the state and the gyro's bias [rad/s].
ESTIMATE: tuple[str, ...] = (*STATE, "gyro_bias")
#: What the loops record of the estimation each sample: x_hat, and the true gyro bias.
ESTIMATE_RECORD: tuple[str, ...] = (*(f"{name}_hat" for name in ESTIMATE), "gyro_bias")


#: The constants e of each generated estimator, in the order of the vector: (name, shape),
#: matrices column-major (as CasADi stores them). The complementary filter: h [s] and the
#: two frequencies [Hz]; the Kalman filter: the h it was designed for and its step's
#: matrices; the EKF: h, the IMU's mount [m], the noise covariances and the initial
#: covariance.
ESTIMATOR_CONSTANTS: dict[str, tuple[tuple[str, tuple[int, ...]], ...]] = {
    "complementary": (("h", ()), ("crossover", ()), ("rate_cutoff", ())),
    "kalman": (
        ("h", ()), ("F", (len(ESTIMATE), len(ESTIMATE))),
        ("G", (len(ESTIMATE), len(MEASUREMENTS))), ("H", (len(ESTIMATE), len(INPUTS))),
        ("c", (len(ESTIMATE),)),
    ),
    "ekf": (
        ("h", ()), ("mount", (len(MOUNT),)), ("Q", (len(ESTIMATE), len(ESTIMATE))),
        ("R", (len(MEASUREMENTS), len(MEASUREMENTS))), ("N", (len(ESTIMATE), len(MEASUREMENTS))),
        ("P0", (len(ESTIMATE), len(ESTIMATE))),
    ),
}  # fmt: skip


#: Every estimator's constants start with the sample period they were designed for:
#: its slot in e (what a loop and the controller library check against their period).
ESTIMATOR_PERIOD_SLOT = 0
assert all(c[ESTIMATOR_PERIOD_SLOT] == ("h", ()) for c in ESTIMATOR_CONSTANTS.values())


def estimator_constant_slices(estimator: str) -> dict[str, tuple[slice, tuple[int, ...]]]:
    """Where each constant of ``estimator`` lies in e: name → (slice, shape)."""
    slices, start = {}, 0
    for name, shape in ESTIMATOR_CONSTANTS[estimator]:
        size = math.prod(shape)
        slices[name] = (slice(start, start + size), shape)
        start += size
    return slices


def estimator_functions(estimator: str) -> tuple[str, str]:
    """(init, step) of a generated estimator: ``twr_<name>_init``, ``twr_<name>_step``."""
    return f"twr_{estimator}_init", f"twr_{estimator}_step"


#: Controller sample period [s] (1 kHz), RK4 substeps per sample, voltage limit [V].
DEFAULT_SAMPLE_PERIOD = 1e-3
DEFAULT_SUBSTEPS = 2
DEFAULT_V_MAX = 8.0
#: |ψ| beyond which the robot has fallen [rad].
FALL_ANGLE = math.pi / 2
#: The longest sensor delay [samples] the loops hold (exclusive bound).
MAX_DELAY = 64
#: The most samples in one run (10 min at 1 kHz: memory stays below ~100 MB).
MAX_SAMPLES = 600_000
#: The largest encoder resolution [counts per wheel revolution] (a C ``long`` anywhere).
MAX_ENCODER_COUNTS = 2**31 - 1
#: The whole wheel turns from its origin after which the controller library's
#: ``twr_controller_rebase`` moves the origin (with the estimate and the references) by
#: whole turns: the wheel angles a float build holds stay within about this many turns,
#: however far the robot drives.
REBASE_TURNS = 2
#: The IMU's full scales: a reading beyond them is a fault, not a measurement. Those of an
#: MPU-6050 at its widest ranges (±2000 °/s, ±16 g: InvenSense PS-MPU-6000A-00 §6.1–6.2).
GYRO_FULL_SCALE = math.radians(2000.0)  # rad/s
ACCEL_FULL_SCALE = 16 * 9.80665  # m/s², 16 g₀


def plant_function(form: str) -> str:
    """The generated plant of a form: ``twr_plant_<form>(x, v, p) -> xdot``."""
    return f"twr_plant_{form}"


def lumped_names(name: str) -> tuple[str, str]:
    """(the function computing k, the function taking k) of a plant or a law.

    ``twr_plant_<form>`` → (``twr_lumped_parameters_<form>``, ``twr_plant_<form>_lumped``);
    a law ``twr_<law>`` → (``twr_lumped_gains_<law>``, ``twr_<law>_lumped``).
    """
    if name.startswith("twr_plant_"):
        return "twr_lumped_parameters_" + name.removeprefix("twr_plant_"), name + "_lumped"
    return "twr_lumped_gains_" + name.removeprefix("twr_"), name + "_lumped"


def lumped_source(name: str) -> str | None:
    """The function computing the input k of ``name`` (``None`` unless a ``_lumped`` one)."""
    return lumped_names(name.removesuffix("_lumped"))[0] if name.endswith("_lumped") else None


@dataclass(frozen=True)
class Field:
    """One field of the loop settings record: its name, C type and meaning.

    ``kind`` is ``"int"``, ``"long"``, ``"real"`` (``casadi_real``) or ``"array"``
    (``const casadi_real *``).
    """

    name: str
    kind: str
    doc: str


#: ``twr_loop_settings`` in C, the ``ctypes`` structure in Python, field by field.
LOOP_SETTINGS: tuple[Field, ...] = (
    Field("plant", "int", "TWR_PLANT_*"),
    Field("controller", "int", "TWR_LQR (gains = K) or TWR_BACKSTEPPING (gains = c)"),
    Field("sample_period", "real", "h [s]"),
    Field("substeps", "int", "RK4 steps per sample, >= 1"),
    Field("v_max", "real", "saturation of each motor voltage [V]: the supply"),
    Field("pwm_steps", "long", "the motor driver's duty steps from 0 to full; 0: continuous"),
    Field("deadband", "real", "the smallest duty that turns a wheel, in [0, 1)"),
    Field("internal_resistance", "real", "the supply's series resistance [ohm]; 0: no sag"),
    Field("p", "array", "TWR_N_PARAMETERS plant parameters, in TWR_P_* order"),
    Field("pitch_gains", "array", "TWR_N_PITCH_GAINS"),
    Field("yaw_gains", "array", "TWR_N_YAW_GAINS"),
    Field("encoder_counts", "long", "counts per wheel revolution; 0: exact angles"),
    Field("delay", "int", "samples between measuring and acting, < TWR_MAX_DELAY"),
    Field("estimator", "int", "TWR_ESTIMATOR_*; NONE: the controller reads the true state"),
    Field("estimator_p", "array", "TWR_N_PARAMETERS the estimator's (design) parameters"),
    Field("estimator_constants", "array", "e of the estimator (manifest default_inputs)"),
    Field("mount", "array", "TWR_N_MOUNT [imu_height, imu_forward] of the simulated IMU [m]"),
    Field("sensor_bias", "array", "TWR_N_SENSOR_BIAS simulated biases [gyro_y, acc_x, acc_z]"),
)


#: ``twr_controller_config`` in C: the design a firmware gives the controller library.
CONTROLLER_CONFIG: tuple[Field, ...] = (
    Field("controller", "int", "TWR_LQR (gains K) or TWR_BACKSTEPPING (gains c)"),
    Field("estimator", "int", "TWR_ESTIMATOR_*; NONE: twr_controller_act only"),
    Field("p", "array", "TWR_N_PARAMETERS design parameters"),
    Field("pitch_gains", "array", "TWR_N_PITCH_GAINS"),
    Field("yaw_gains", "array", "TWR_N_YAW_GAINS"),
    Field("estimator_constants", "array", "e of the estimator (the manifest's), or NULL for NONE"),
    Field("sample_period", "real", "[s] the period the library runs at: the design's"),
    Field("encoder_counts", "long", "counts per wheel revolution: the design's"),
    Field("v_max", "real", "[V] the supply: the design's"),
    Field(
        "deadband", "real", "the motor driver's deadband to make up for, a duty in [0, 1); 0: none"
    ),
)
#: ``twr_measurement`` in C: one sample's readings as a firmware has them, the encoders
#: in whole counts relative to the body, the IMU (``IMU``) in SI units.
MEASUREMENT_RECORD: tuple[Field, ...] = (
    Field("enc_l", "long", "counts, relative to the body"),
    Field("enc_r", "long", "counts, relative to the body"),
    *(Field(name, "real", MEASUREMENT_UNITS[name]) for name in IMU),
)


@dataclass(frozen=True)
class Call:
    """How the C runtime calls one kind of generated function: the names of its input
    and output slots, in order (``TWR_<KIND>_<SLOT>`` in C, the index of ``arg`` or
    ``res``). ``accepts`` names a slot that the functions of this kind name otherwise
    (the gains of a law, the reference of the pitch or the yaw law)."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    accepts: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def names(self, slot: str) -> tuple[str, ...]:
        """The names a function's slot ``slot`` may carry."""
        return dict(self.accepts).get(slot, (slot,))


#: Every kind of generated function the C runtime calls. The runtime passes argument
#: arrays of ``N_ARG`` and ``N_RES`` pointers and no work memory (``iw = w = NULL``):
#: regeneration refuses a function that needs more (:func:`runtime_calls` lists them).
CALLS: dict[str, Call] = {
    "lumped": Call(("in",), ("k",), (("in", ("p", "K", "c")),)),
    "plant": Call(("x", "v", "k"), ("xdot",)),
    "law": Call(("x", "reference", "k"), ("u",), (("reference", ("yd", "phid")),)),
    "sensors": Call(("x", "xdot", "p", "mount"), ("y",)),
    "init": Call(("y", "p", "e"), ("z",)),
    "step": Call(("z", "y", "v", "p", "e"), ("z_next", "x_hat")),
    "drive": Call(("s", "command", "settings"), ("s_next", "yd", "phid")),
}
N_ARG = max(len(call.inputs) for call in CALLS.values())
N_RES = max(len(call.outputs) for call in CALLS.values())


def runtime_calls() -> dict[str, str]:
    """Each generated function the C runtime calls, with its kind (:data:`CALLS`)."""
    calls = {SENSORS_FUNCTION: "sensors", DRIVE_FUNCTION: "drive"}
    laws = [law for controller in CONTROLLERS for law in LAWS[controller]]
    for name in (*(plant_function(form) for form in PLANTS), *laws):
        of_inputs, apply = lumped_names(name)
        calls[of_inputs] = "lumped"
        calls[apply] = "plant" if name.startswith("twr_plant_") else "law"
    for estimator in ESTIMATORS[1:]:
        init, step = estimator_functions(estimator)
        calls[init], calls[step] = "init", "step"
    return calls


def manifest_section(parameter_order: tuple[str, ...] = PARAMETERS) -> dict:
    """The layout as the manifest records it (the order of ``p`` is the artefacts')."""
    return {
        "parameters": list(parameter_order),
        "state": list(STATE),
        "inputs": list(INPUTS),
        "pitch_state": list(PITCH_STATE),
        "yaw_state": list(YAW_STATE),
        "pitch_reference": list(PITCH_REFERENCE),
        "yaw_reference": list(YAW_REFERENCE),
        "loop_state": list(LOOP_STATE),
        "measurements": list(MEASUREMENTS),
        "mount": list(MOUNT),
        "sensor_bias": list(SENSOR_BIAS),
        "noise": list(NOISE),
        "estimate": list(ESTIMATE),
        "estimate_record": list(ESTIMATE_RECORD),
        "estimators": {
            name: list(estimator_functions(name)) for name in ESTIMATORS if name != "none"
        },
        "plants": list(PLANTS),
        "controllers": {name: list(LAWS[name]) for name in CONTROLLERS},
        "imu": list(IMU),
        "loop_settings": [{"name": f.name, "kind": f.kind} for f in LOOP_SETTINGS],
        "controller_config": [{"name": f.name, "kind": f.kind} for f in CONTROLLER_CONFIG],
        "measurement_record": [{"name": f.name, "kind": f.kind} for f in MEASUREMENT_RECORD],
        "calls": {
            kind: {"inputs": list(call.inputs), "outputs": list(call.outputs)}
            for kind, call in CALLS.items()
        },
        "defaults": {
            "sample_period": DEFAULT_SAMPLE_PERIOD,
            "substeps": DEFAULT_SUBSTEPS,
            "v_max": DEFAULT_V_MAX,
            "fall_angle": FALL_ANGLE,
            "max_delay": MAX_DELAY,
            "initial_samples": INITIAL_SAMPLES,
            "gyro_full_scale": GYRO_FULL_SCALE,
            "accel_full_scale": ACCEL_FULL_SCALE,
        },
    }


# --- the generated folder ---------------------------------------------------------------
# What regeneration writes and the loader reads besides the layout: the marker that makes
# a folder regeneration's to replace, the manifest's note, and its hash of itself.

#: The file that marks a folder as regeneration's own (and so replaceable by it).
MARKER = ".twr-symbolic-generated"
MARKER_TEXT = (
    "This folder was written by `twr-symbolic regenerate`, which replaces it whole.\n"
    "Keep nothing else here.\n"
)


#: The note every manifest starts with.
DO_NOT_EDIT = "Generated by twr-symbolic; do not edit: run `make regenerate-model`."


def is_generated(directory: str | os.PathLike) -> bool:
    """Whether ``directory`` is regeneration's: a manifest, and the marker beside it.

    A folder from before the marker existed counts when its manifest carries
    regeneration's note.
    """
    directory = Path(directory)
    marker, manifest_file = directory / MARKER, directory / "manifest.json"
    if not manifest_file.is_file() or manifest_file.is_symlink():
        return False
    if marker.is_file() and not marker.is_symlink():
        return marker.read_bytes() == MARKER_TEXT.encode()
    try:
        return json.loads(manifest_file.read_bytes()).get("note") == DO_NOT_EDIT
    except (OSError, ValueError, AttributeError):
        return False


# The files of a regenerated folder, for one whose manifest cannot be read.
_FOLDER_FILES = ("manifest.json", MARKER, "README.md", "__init__.py", "casadi/*.casadi", "c/*.[ch]")


def foreign_files(directory: str | os.PathLike) -> list[str]:
    """Files under ``directory`` that its manifest does not list (``__pycache__`` aside).

    With an unreadable manifest, the files outside the layout regeneration writes.
    """
    directory = Path(directory)
    try:
        listed = set(json.loads((directory / "manifest.json").read_bytes())["files"])
        listed |= {"manifest.json"}
    except (OSError, ValueError, KeyError, TypeError):
        listed = {
            str(p.relative_to(directory))
            for pattern in _FOLDER_FILES
            for p in directory.glob(pattern)
        }
    present = (
        str(p.relative_to(directory))
        for p in directory.rglob("*")
        if (p.is_file() or p.is_symlink()) and "__pycache__" not in p.relative_to(directory).parts
    )
    return sorted(set(present) - listed)


def manifest_digest(data: dict) -> str:
    """The hash a manifest records of its own content (all but ``manifest_hash``)."""
    content = {key: value for key, value in data.items() if key != "manifest_hash"}
    text = json.dumps(content, sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


#: The environment variable naming the generated folder to use (as ``--generated DIR``).
GENERATED = "TWR_SYMBOLIC_GENERATED"


def default_folder() -> Path:
    """Where regeneration writes by default: ``$TWR_SYMBOLIC_GENERATED``, else ./generated."""
    return Path(os.environ.get(GENERATED) or "generated")
