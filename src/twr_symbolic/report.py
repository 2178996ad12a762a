"""The numbers of the derivation for one parameter set, as a dict, JSON or text."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from . import __version__, hardware, parameters
from .design.controllers import ControllerDesign, design_controllers
from .hardware import Hardware
from .model import linearization, mechanics
from .model.mechanics import STATE_NAMES
from .parameters import Parameters

__all__ = ["build", "to_json", "to_text"]


def _listed(array: np.ndarray) -> list:
    return np.asarray(array, dtype=float).tolist()


def _poles(values: np.ndarray) -> list[list[float]]:
    """Eigenvalues as sorted [re, im] pairs (JSON has no complex numbers)."""
    ordered = sorted(np.asarray(values).ravel(), key=lambda v: (v.real, v.imag))
    return [[float(np.real(v)), float(np.imag(v))] for v in ordered]


def _lqr(design) -> dict:
    out = {
        "Q": _listed(design.Q),
        "R": _listed(design.R),
        "K": _listed(design.K),
        "P": _listed(design.P),
        "poles": _poles(design.closed_loop_poles),
    }
    if design.sample_period is not None:
        out["sample_period"] = design.sample_period
    return out


def build(
    params: Parameters,
    design: ControllerDesign | None = None,
    robot_hardware: Hardware | None = None,
    origins: dict[str, str] | None = None,
) -> dict:
    """The report for ``params`` (what ``twr-symbolic report --json`` prints).

    Parameters
    ----------
    params
        Parameter set, e.g. ``parameters.load("paper")``.
    design
        The controller designs (default: :func:`design_controllers` with defaults).
    robot_hardware
        The robot's sample period, supply and sensors (default: the defaults), under
        ``hardware`` with the IMU's mount resolved on the body.
    origins
        Where each value came from (:func:`twr_symbolic.parameters.origins`), under
        ``origins`` and noted beside each value the file did not give.

    Returns
    -------
    dict
        ``pitch.A`` (4×4), ``pitch.B`` (4×1), ``yaw.A`` (2×2), ``yaw.B`` (2×1) (and
        ``yaw.rigid``: the rigid form's, with the wheels' diametral inertia),
        ``flat.c`` (4), ``flat.T`` (4×4), ``flat.a`` (4), ``flat.b``, ``lqr.K`` (1×4),
        ``backstepping.gains`` (4), ``backstepping.K_equivalent`` (1×4), the yaw
        counterparts under ``lqr.yaw`` and ``backstepping.yaw``, the sampled LQR under
        ``lqr.sampled``, with the parameters, state order and version.
    """
    robot_hardware = (robot_hardware or Hardware()).mounted(params)
    design = design or design_controllers(params, sample_period=robot_hardware.sample_period)
    linear = design.linear
    flat = design.flat.numeric()
    pitch_error = np.array(
        design.pitch.error_matrix().xreplace(design.pitch.substitute_gains(design.pitch_gains)),
        dtype=float,
    )
    yaw_error = np.array(
        design.yaw.error_matrix().xreplace(design.yaw.substitute_gains(design.yaw_gains)),
        dtype=float,
    )
    # The design's linearization is the exact form's; the rigid form's differs in yaw.
    rigid = linearization.evaluate(linearization.linearize(mechanics.derive("rigid")), params)
    return {
        "version": __version__,
        "robot": {"source": params.label, "parameter_hash": params.digest()},
        "parameters": params.as_dict(),
        "origins": origins or {},
        "parameter_warnings": parameters.inertia_warnings(params),
        "hardware": robot_hardware.recorded(),
        "motor": {
            "constants": robot_hardware.motor_constants,
            "rotor_spin": robot_hardware.rotor_spin,
            # eqs. (13)-(17): the wheel's torque per volt and its damping, relative to the body
            "torque_per_volt": params.n * params.K_t / params.R_m,
            "back_emf_damping": params.n * params.K_t * params.K_b / params.R_m,
            "reflected_rotor_inertia": params.n**2 * params.J_m,
        },
        "state_order": list(STATE_NAMES),
        "pitch": {
            "state": list(STATE_NAMES[:4]),
            "input": "u1 = v_l + v_r",
            "A": _listed(linear.pitch_A),
            "B": _listed(linear.pitch_B),
        },
        "yaw": {
            "state": list(STATE_NAMES[4:]),
            "input": "u2 = v_r - v_l",
            "A": _listed(linear.yaw_A),
            "B": _listed(linear.yaw_B),
            "rigid": {"A": _listed(rigid.yaw_A), "B": _listed(rigid.yaw_B)},
        },
        "flat": {
            "normalization": design.flat.normalization,
            "c": _listed(flat["c"]),
            "T": _listed(flat["T"]),
            "a": _listed(flat["a"]),
            "b": flat["b"],
        },
        "lqr": {
            **_lqr(design.lqr_pitch),
            "sampled": _lqr(design.dlqr_pitch),
            "yaw": {**_lqr(design.lqr_yaw), "sampled": _lqr(design.dlqr_yaw)},
        },
        "backstepping": {
            "gains": _listed(design.pitch_gains),
            "K_equivalent": _listed(design.pitch_equivalent_gain()),
            "poles": _poles(np.linalg.eigvals(pitch_error)),
            "yaw": {
                "gains": _listed(design.yaw_gains),
                "K_equivalent": _listed(design.yaw_equivalent_gain()),
                "poles": _poles(np.linalg.eigvals(yaw_error)),
            },
        },
    }


def to_json(report: dict) -> str:
    """Deterministic JSON (sorted keys, full float precision)."""
    return json.dumps(report, indent=2, sort_keys=True)


def _matrix_lines(name: str, rows: list, state: list[str], width: int = 12) -> list[str]:
    lines = [f"  {name} ="]
    for label, row in zip(state, rows):
        lines.append(f"    {label:>9}  " + "".join(f"{v:{width}.5g}" for v in row))
    return lines


def _hardware_lines(recorded: dict) -> list[str]:
    sensors = recorded["sensors"]
    driver = dataclasses.asdict(hardware.Driver(**recorded["driver"]))  # its defaults too
    rows = [
        ("sample_period", recorded["sample_period"], "s", "the control loop's period"),
        ("v_max", recorded["v_max"], "V", "the supply: the most a motor is driven with"),
        *((name, driver[name], unit, "") for name, unit in hardware.UNITS["driver"].items()),
        *((name, sensors[name], unit, "") for name, unit in hardware.UNITS["sensors"].items()),
    ]
    return [
        f"  {name:<22} {value:12.6g} {unit:<16} {what}".rstrip() for name, value, unit, what in rows
    ]


def _motor_lines(motor: dict) -> list[str]:
    rows = (
        ("torque per volt", "n K_t / R_m", motor["torque_per_volt"], "N m/V"),
        ("back-EMF damping", "n K_t K_b / R_m", motor["back_emf_damping"], "N m s/rad (and f_m)"),
        ("rotor, reflected", "n² J_m", motor["reflected_rotor_inertia"], "kg m^2"),
    )
    return [
        f"  {what:<17} {formula:<16} {value:12.6g} {unit}" for what, formula, value, unit in rows
    ]


def _origin(origin: str | None) -> str:
    """A value's note: where it came from, when the file did not give it."""
    return "" if origin in (None, "file") else f" [{origin}]"


def to_text(report: dict) -> str:
    """A readable summary for the terminal."""
    values, robot = report["parameters"], report["robot"]
    units = parameters.UNITS
    lines = [
        f"twr-symbolic {report['version']} — the robot: {robot['source']} "
        f"({robot['parameter_hash'][7:19]})",
        "",
        "Parameters:",
        *(
            f"  {name:<6} {value:12.6g} {units[name]:<10} {parameters.DESCRIPTIONS[name]}"
            + _origin(report.get("origins", {}).get(name))
            for name, value in values.items()
        ),
        *(f"  warning: {text}" for text in report.get("parameter_warnings", [])),
        "",
        "Hardware (the robot file's [timing], [supply], [driver], [sensors]):",
        *_hardware_lines(report["hardware"]),
        "",
        f"Motors, per wheel, relative to the body (constants given: "
        f"{parameters.MOTOR_SIDES[report['motor']['constants']]}):",
        *_motor_lines(report["motor"]),
        f"  rotors' spin      {parameters.ROTOR_SPINS[report['motor']['rotor_spin']]}",
        "",
        "Linearized at the upright equilibrium (the exact and paper forms agree, and the",
        "controllers are designed on it; the rigid form differs only in the yaw inertia,",
        "by the wheels' 2 J_wd).",
        "",
        "Pitch / drive subsystem (eq. 21), x = [θ, ψ, θ̇, ψ̇], u1 = v_l + v_r:",
        *_matrix_lines("A", report["pitch"]["A"], report["pitch"]["state"]),
        *_matrix_lines("B", report["pitch"]["B"], report["pitch"]["state"]),
        "",
        "Yaw subsystem (eq. 22), x = [φ, φ̇], u2 = v_r − v_l:",
        *_matrix_lines("A", report["yaw"]["A"], report["yaw"]["state"]),
        *_matrix_lines("B", report["yaw"]["B"], report["yaw"]["state"]),
        "  rigid form: a22 = {:.5g}, b2 = {:.5g}".format(
            report["yaw"]["rigid"]["A"][1][1], report["yaw"]["rigid"]["B"][1][0]
        ),
        "",
        f"Flat output (eq. 23, normalization '{report['flat']['normalization']}'):",
        "  y = "
        + " + ".join(
            f"{v:.6g}·{s}" for v, s in zip(report["flat"]["c"], report["pitch"]["state"]) if v
        ),
        "  ż4 = "
        + " + ".join(f"({v:.6g})·z{i + 1}" for i, v in enumerate(report["flat"]["a"]))
        + f" + ({report['flat']['b']:.6g})·u1",
        "",
        "LQR (Q = diag"
        + _vector(np.diag(report["lqr"]["Q"]))
        + f", R = {report['lqr']['R'][0][0]:g}):",
        "  pitch K = " + _vector(report["lqr"]["K"][0]) + "   (u1 = −K x; V/rad, V s/rad)",
        "  sampled K = "
        + _vector(report["lqr"]["sampled"]["K"][0])
        + f"   (h = {report['lqr']['sampled']['sample_period']:g} s)",
        "  yaw   K = " + _vector(report["lqr"]["yaw"]["K"][0]),
        "",
        "Backstepping:",
        "  pitch gains c [1/s] = "
        + _vector(report["backstepping"]["gains"])
        + ", K_equivalent = "
        + _vector(report["backstepping"]["K_equivalent"][0]),
        "  yaw   gains c [1/s] = "
        + _vector(report["backstepping"]["yaw"]["gains"])
        + ", K_equivalent = "
        + _vector(report["backstepping"]["yaw"]["K_equivalent"][0]),
    ]
    return "\n".join(lines)


def _vector(values) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in values) + "]"
