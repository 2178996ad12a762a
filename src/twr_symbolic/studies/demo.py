"""``make demo``: every scenario for both controllers on every plant, figures, metrics.

Writes, under the output folder (default ``build/demo``): ``metrics.json``,
``metrics.md`` (also printed), and the figures ``balance.png``, ``sine.png``
(paper Figs. 2–3), ``yaw_ramp.png`` (Fig. 4) and ``xy.png`` (Fig. 5).

The comparison has two parts: the default gains (LQR with Q = I, R = 1 of eq. 26;
backstepping c = 15, yaw c = 20), and both controllers tuned to the same peak
voltage on the balance test (:func:`twr_symbolic.studies.scenarios.equal_peak_tuning`),
compared on settling time, error and region of attraction.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from .. import layout, outputs
from ..hardware import Hardware
from ..runtime import artefacts
from ..runtime import loop as runtime
from . import figures as figure
from . import robots, scenarios

__all__ = [
    "EQUAL_PEAK_VOLTAGE",
    "comparison",
    "contact_table",
    "figures",
    "main_table",
    "physics_missing",
    "plants",
    "run_demo",
]

#: The peak voltage both controllers are tuned to for the fair comparison: 75 % of
#: the 8 V limit on the balance test from ψ0 = 0.1 rad.
EQUAL_PEAK_VOLTAGE = 6.0

_COLUMNS = (
    ("settling_time", "settling [s]", "{:.3f}"),
    ("steady_state_error", "ss error [rad]", "{:.2e}"),
    ("overshoot_percent", "overshoot [%]", "{:.1f}"),
    ("peak_voltage", "peak [V]", "{:.2f}"),
    ("rms_voltage", "RMS [V]", "{:.2f}"),
    ("control_energy", "energy [V²s]", "{:.2f}"),
)


def physics_missing(directory=None) -> str | None:
    """Why the demo leaves MuJoCo's plant out (not installed, or the robot is no rigid
    body it can model), or ``None`` when it runs."""
    if importlib.util.find_spec("mujoco") is None:
        return "MuJoCo is not installed (pip install 'twr-symbolic[mujoco]')"
    from ..physics import ModelError, MujocoPlant

    try:
        MujocoPlant(artefacts.robot(directory))
    except ModelError as exc:
        return f"MuJoCo cannot model this robot: {exc}"
    return None


def plants(directory=None) -> tuple[str, ...]:
    """The plants of the demo: every generated form, and MuJoCo's when it can run."""
    physics = () if physics_missing(directory) else layout.PHYSICS_PLANTS
    return (*runtime.PLANTS, *physics)


def main_table(engine: str = "c", directory=None) -> list[dict]:
    """Every scenario × controller × plant with the default gains."""
    chosen = plants(directory)
    return [
        scenarios.simulate(s, c, p, engine=engine, directory=directory).summary()
        for s in scenarios.SCENARIOS
        for c in runtime.CONTROLLERS
        for p in chosen
    ]


def contact_table(directory=None) -> list[dict]:
    """The contact scenarios × controllers on each physics engine's plant that can run."""
    physics = [p for p in plants(directory) if p in layout.PHYSICS_PLANTS]
    return [
        scenarios.simulate(s, c, p, directory=directory).summary()
        for s in scenarios.CONTACT_SCENARIOS
        for c in runtime.CONTROLLERS
        for p in physics
    ]


def comparison(engine: str = "c", directory=None) -> dict:
    """Region of attraction at the default gains, and the equal-peak-voltage comparison."""
    tuned = scenarios.equal_peak_tuning(EQUAL_PEAK_VOLTAGE, engine=engine, directory=directory)
    result = {"target_peak_voltage": EQUAL_PEAK_VOLTAGE, "controllers": {}}
    options = {"engine": engine, "directory": directory}
    for controller in runtime.CONTROLLERS:
        gains = tuned[controller]["gains"]
        balance = scenarios.simulate("balance", controller, gains=gains, **options)
        sine = scenarios.simulate("sine", controller, gains=gains, **options)
        result["controllers"][controller] = {
            "tuning": {k: v for k, v in tuned[controller].items() if k != "gains"},
            "pitch_gains": np.asarray(gains[0]).tolist(),
            "roa_default": scenarios.region_of_attraction(controller, **options),
            "roa_tuned": scenarios.region_of_attraction(controller, gains=gains, **options),
            "balance": balance.metrics,
            "sine": sine.metrics,
            "fell_at": {"balance": balance.trajectory.fell_at, "sine": sine.trajectory.fell_at},
        }
    return result


def _cell(value, fmt: str) -> str:
    return "—" if value is None else fmt.format(value)


def _contact_lines(contact: list[dict], missing: str | None) -> list[str]:
    if missing:
        return [f"{missing}: its plant and the contact scenarios are left out.", ""]
    units = {"slope": " rad", "step_height": " m", "step_at": " m", "friction": ""}
    floors = "; ".join(
        f"{name}: " + ", ".join(f"{k} {v:g}{units[k]}" for k, v in floor.items())
        for name, floor in scenarios.CONTACT_SCENARIOS.items()
    )
    lines = [
        f"## What contact adds (MuJoCo; {floors})",
        "",
        "| scenario | controller | status | final X, Y [m] | rolling until [s] | max slip [m/s] "
        "| lift-off [samples] | friction needed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in contact:
        c = row["contact"]
        status = row["status"] if row["fell_at"] is None else f"fell at {row['fell_at']:.3f} s"
        x, y = row["final_position"]
        lines.append(
            f"| {row['scenario']} | {row['controller']} | {status} | {x:.3f}, {y:.3f} | "
            f"{c['rolling_until']:.3f} | {c['max_slip']:.2g} | {c['lift_off_samples']} | "
            f"{c['friction_needed']:.2f} |"
        )
    return [*lines, ""]


def markdown(
    rows: list[dict], compared: dict, robot: str = "", contact=None, missing=None, loop=None
) -> str:
    """The metrics table, the contact table (``None``: not run; ``missing``: why MuJoCo
    was left out), the equal-peak comparison and what each metric means; ``loop`` the
    hardware the runs had (default: the paper robot's 1 kHz and ±8 V)."""
    header = "| scenario | controller | plant | status | " + " | ".join(c[1] for c in _COLUMNS)
    shown = "/".join(dict.fromkeys(row["plant"] for row in rows))
    loop = loop or Hardware()
    timing = f"±{loop.v_max:g} V, {1 / loop.sample_period:g} Hz"
    lines = [
        f"# Closed-loop results (default gains, {timing}, {shown} plants)",
        "",
        *([f"The robot: {robot}.", ""] if robot else []),
        header + " |",
        "|" + "---|" * (4 + len(_COLUMNS)),
    ]
    for row in rows:
        cells = [_cell(row["metrics"][key], fmt) for key, _, fmt in _COLUMNS]
        status = (
            row["status"]
            if row["fell_at"] is None
            else f"{row['status']} at {row['fell_at']:.3f} s"
        )
        lines.append(
            f"| {row['scenario']} | {row['controller']} | {row['plant']} | {status} | "
            + " | ".join(cells)
            + " |"
        )
    lines += ["", *(_contact_lines(contact, missing) if contact is not None else [])]
    lines += [
        f"## Equal peak voltage ({compared['target_peak_voltage']} V on balance, ψ0 = 0.1 rad, "
        "exact plant)",
        "",
        "| controller | tuning | balance settling [s] | sine ss error [rad] | sine settling [s] | "
        "region of attraction, default → tuned [rad] |",
        "|---|---|---|---|---|---|",
    ]
    for name, entry in compared["controllers"].items():
        tuning = ", ".join(f"{k} = {v:.4g}" for k, v in entry["tuning"].items())
        lines.append(
            f"| {name} | {tuning} | {_cell(entry['balance']['settling_time'], '{:.3f}')} | "
            f"{_cell(entry['sine']['steady_state_error'], '{:.2e}')} | "
            f"{_cell(entry['sine']['settling_time'], '{:.3f}')} | "
            f"{entry['roa_default']:.2f} → {entry['roa_tuned']:.2f} |"
        )
    lines += [
        "",
        "The metrics, on each scenario's tracked signal (ψ for balance, the flat-output",
        "error for sine, the yaw error otherwise); — where one does not apply:",
        "",
    ]
    for key, _, _ in _COLUMNS:
        label, unit, definition = scenarios.METRICS[key]
        lines.append(f"- {label} [{unit}]: {definition}.")
    lines.append(
        "- region of attraction [rad]: the largest initial tilt the controller recovers from "
        "within ±8 V (bisection to 0.01 rad)."
    )
    return "\n".join(lines) + "\n"


#: The demo's figures, by file name: its scenario (both controllers, the exact plant).
FIGURES = {"balance.png": "balance", "sine.png": "sine", "yaw_ramp.png": "yaw-ramp", "xy.png": "xy"}


def figures(out: Path, engine: str = "c", directory=None) -> list[Path]:
    """The paper's Figs. 2–5 (and the balance test), both controllers, exact plant."""
    written = []
    for name, scenario in FIGURES.items():
        runs = {
            c: scenarios.simulate(scenario, c, "exact", engine=engine, directory=directory)
            for c in runtime.CONTROLLERS
        }
        flat = scenarios.flat_coefficients(directory)
        written.append(outputs.write_figure(figure.comparison_figure(runs, flat), out / name))
    return written


def run_demo(
    out: str | Path = "build/demo", engine: str = "c", plots: bool = True, directory=None
) -> str:
    """Run everything, write the results under ``out`` and return the Markdown table."""
    out = outputs.check_folder(out)
    rows = main_table(engine, directory)
    contact = contact_table(directory)
    compared = comparison(engine, directory)
    designed = robots.of_run(directory)
    missing = physics_missing(directory)
    text = markdown(
        rows, compared, robots.describe(designed), contact, missing, artefacts.hardware(directory)
    )
    outputs.write_text(out / "metrics.md", text)
    results = {
        "robots": designed,
        "runs": rows,
        "contact": contact,
        "equal_peak": compared,
        "artefacts": artefacts.provenance(directory),
    }
    outputs.write_text(out / "metrics.json", outputs.to_json(results, indent=2) + "\n")
    if plots:
        figures(out, engine, directory)
    return text
