"""``make demo``: every scenario for both controllers on the three plants, figures, metrics.

Writes, under the output folder (default ``build/demo``): ``metrics.json``,
``metrics.md`` (also printed), and the figures ``balance.png``, ``sine.png``
(paper Figs. 2–3), ``yaw_ramp.png`` (Fig. 4) and ``xy.png`` (Fig. 5).

The comparison has two parts: the default gains (LQR with Q = I, R = 1 of eq. 26;
backstepping c = 15, yaw c = 20), and both controllers tuned to the same peak
voltage on the balance test (:func:`twr_symbolic.studies.scenarios.equal_peak_tuning`),
compared on settling time, error and region of attraction.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import outputs
from ..runtime import artefacts
from ..runtime import loop as runtime
from . import scenarios

__all__ = ["EQUAL_PEAK_VOLTAGE", "comparison", "figures", "main_table", "run_demo"]

#: The peak voltage both controllers are tuned to for the fair comparison: 75 % of
#: the 8 V limit on the balance test from ψ0 = 0.1 rad.
EQUAL_PEAK_VOLTAGE = 6.0

_COLUMNS = (
    ("settling_time", "settling [s]", "{:.3f}"),
    ("steady_state_error", "ss error", "{:.2e}"),
    ("overshoot_percent", "overshoot [%]", "{:.1f}"),
    ("peak_voltage", "peak [V]", "{:.2f}"),
    ("rms_voltage", "RMS [V]", "{:.2f}"),
    ("control_energy", "energy [V²s]", "{:.2f}"),
)


def main_table(engine: str = "c") -> list[dict]:
    """Every scenario × controller × plant with the default gains."""
    return [
        scenarios.simulate(s, c, p, engine=engine).summary()
        for s in scenarios.SCENARIOS
        for c in runtime.CONTROLLERS
        for p in runtime.PLANTS
    ]


def comparison(engine: str = "c") -> dict:
    """Region of attraction at the default gains, and the equal-peak-voltage comparison."""
    tuned = scenarios.equal_peak_tuning(EQUAL_PEAK_VOLTAGE, engine=engine)
    result = {"target_peak_voltage": EQUAL_PEAK_VOLTAGE, "controllers": {}}
    for controller in runtime.CONTROLLERS:
        gains = tuned[controller]["gains"]
        balance = scenarios.simulate("balance", controller, engine=engine, gains=gains)
        sine = scenarios.simulate("sine", controller, engine=engine, gains=gains)
        result["controllers"][controller] = {
            "tuning": {k: v for k, v in tuned[controller].items() if k != "gains"},
            "pitch_gains": np.asarray(gains[0]).tolist(),
            "roa_default": scenarios.region_of_attraction(controller, engine=engine),
            "roa_tuned": scenarios.region_of_attraction(controller, engine=engine, gains=gains),
            "balance": balance.metrics,
            "sine": sine.metrics,
        }
    return result


def _cell(value, fmt: str) -> str:
    return "—" if value is None else fmt.format(value)


def markdown(rows: list[dict], compared: dict) -> str:
    header = "| scenario | controller | plant | status | " + " | ".join(c[1] for c in _COLUMNS)
    lines = [
        "# Closed-loop results (default gains, ±8 V, 1 kHz, exact/paper/linear plants)",
        "",
        header + " |",
        "|" + "---|" * (4 + len(_COLUMNS)),
    ]
    for row in rows:
        cells = [_cell(row["metrics"][key], fmt) for key, _, fmt in _COLUMNS]
        status = row["status"] if row["fell_at"] is None else f"fell at {row['fell_at']:.3f} s"
        lines.append(
            f"| {row['scenario']} | {row['controller']} | {row['plant']} | {status} | "
            + " | ".join(cells)
            + " |"
        )
    lines += [
        "",
        f"## Equal peak voltage ({compared['target_peak_voltage']} V on balance, ψ0 = 0.1 rad, "
        "exact plant)",
        "",
        "| controller | tuning | balance settling [s] | sine ss error | sine settling [s] | "
        "region of attraction, default → tuned [rad] |",
        "|---|---|---|---|---|---|",
    ]
    for name, entry in compared["controllers"].items():
        tuning = ", ".join(f"{k} = {v:.4g}" for k, v in entry["tuning"].items())
        lines.append(
            f"| {name} | {tuning} | {_cell(entry['balance']['settling_time'], '{:.3f}')} | "
            f"{entry['sine']['steady_state_error']:.2e} | "
            f"{_cell(entry['sine']['settling_time'], '{:.3f}')} | "
            f"{entry['roa_default']:.2f} → {entry['roa_tuned']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def figures(out: Path, engine: str = "c") -> list[Path]:
    """The paper's Figs. 2–5 (and the balance test), both controllers, exact plant."""
    # A bare Figure renders without pyplot: no backend is switched under a notebook.
    from matplotlib.figure import Figure

    runs = {
        (s, c): scenarios.simulate(s, c, "exact", engine=engine)
        for s in scenarios.SCENARIOS
        for c in runtime.CONTROLLERS
    }
    written = []

    def save(fig, name):
        fig.tight_layout()
        written.append(outputs.write_figure(fig, out / name))

    fig = Figure(figsize=(7, 5))
    ax, av = fig.subplots(2, 1, sharex=True)
    for c in runtime.CONTROLLERS:
        tr = runs["balance", c].trajectory
        ax.plot(tr.t, tr.x[:, 1], label=c)
        av.plot(tr.t[:-1], tr.v[:, 0], label=c)
    ax.set(ylabel="pitch ψ [rad]", title="Balance from ψ0 = 0.1 rad (exact plant)")
    av.set(xlabel="t [s]", ylabel="v_l [V]")
    ax.legend()
    save(fig, "balance.png")

    fig = Figure(figsize=(7, 5))
    axes = fig.subplots(2, 1, sharex=True)
    for ax, c, number in zip(axes, runtime.CONTROLLERS, (2, 3)):
        result = runs["sine", c]
        tr = result.trajectory
        y = tr.yd[:, 0] + result.tracked
        ax.plot(tr.t[:-1], tr.yd[:, 0], "k--", label="y_d")
        ax.plot(tr.t[:-1], y, label=f"y ({c})")
        ax.set(ylabel="flat output y", title=f"Fig. {number}: sinusoid tracking, {c}")
        ax.legend(loc="upper right")
    axes[-1].set(xlabel="t [s]")
    save(fig, "sine.png")

    fig = Figure(figsize=(7, 3.5))
    ax = fig.subplots()
    for c in runtime.CONTROLLERS:
        tr = runs["yaw-ramp", c].trajectory
        ax.plot(tr.t, tr.x[:, 4], label=f"φ ({c})")
    ax.plot(tr.t[:-1], tr.phid[:, 0], "k--", label="φ_d")
    ax.set(xlabel="t [s]", ylabel="yaw φ [rad]", title="Fig. 4: yaw ramp tracking")
    ax.legend()
    save(fig, "yaw_ramp.png")

    fig = Figure(figsize=(5, 5))
    ax = fig.subplots()
    for c in runtime.CONTROLLERS:
        tr = runs["xy", c].trajectory
        ax.plot(tr.position[:, 0], tr.position[:, 1], label=c)
    ax.set(xlabel="X [m]", ylabel="Y [m]", title="Fig. 5: motion in the X–Y plane", aspect="equal")
    ax.legend()
    save(fig, "xy.png")
    return written


def run_demo(out: str | Path = "build/demo", engine: str = "c", plots: bool = True) -> str:
    """Run everything, write the results under ``out`` and return the Markdown table."""
    out = outputs.check_folder(out)
    rows = main_table(engine)
    compared = comparison(engine)
    text = markdown(rows, compared)
    outputs.write_text(out / "metrics.md", text)
    results = {"runs": rows, "equal_peak": compared, "artefacts": artefacts.provenance()}
    outputs.write_text(out / "metrics.json", outputs.to_json(results, indent=2) + "\n")
    if plots:
        figures(out, engine)
    return text
