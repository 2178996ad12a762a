"""Tuning benchmark: `tune` on the paper robot at ±20 % mismatch, one sample of delay,
the Kalman filter on the default sensors, both laws; the search's size and wall time,
and the default against the tuned gains on 2 000 held-out robots.

The goals: tuned backstepping upright in at least 99 % of the held-out robots (in every
scenario); tuned LQR no worse than the default LQR in any scenario.

Part of ``make bench``; ``python bench/bench_tuning.py [--quick]`` prints this section
alone (``--quick``: 10 robots, one generation, 20 held out).
"""

from __future__ import annotations

from bench_codegen import section_main

from twr_symbolic import runtime
from twr_symbolic.runtime import artefacts
from twr_symbolic.studies.tuning import search

UPRIGHT_GOAL = 0.99
FULL = dict(robots=200, held_out=2000, generations=15)
QUICK = dict(robots=10, held_out=20, generations=1)


def _rows(evaluation: search.Evaluation) -> dict:
    return {row["scenario"]: {"upright": row["upright"], "settled": row["settled"],
                              "peak_p95": row["peak_voltage_p95"], "runs": row["runs"]}
            for row in evaluation.rows}  # fmt: skip


def measure(quick: bool) -> dict:
    """Each law tuned, and checked on the held-out robots."""
    sizes = QUICK if quick else FULL
    results = {}
    for controller in runtime.CONTROLLERS:
        result = search.tune(search.TuneSettings(controller=controller, **sizes))
        results[controller] = {
            "candidates": result.evaluations,
            "generations": len(result.progress),
            "seconds": result.seconds,
            "design": result.tuned.design,
            "default": _rows(result.held_out_default),
            "tuned": _rows(result.held_out_tuned),
        }
    return {"sizes": sizes, "v_max": artefacts.hardware().v_max, "controllers": results}


def _share(value: float) -> str:
    return f"{value * 100:.1f} %"


def _volts(value) -> str:
    return "—" if value is None else f"{value:.2f}"


def _cells(tuned: dict, default: dict, field: str, fmt) -> str:
    """``scenario: tuned (default)`` for each scenario."""
    return " / ".join(f"{s}: {fmt(tuned[s][field])} ({fmt(default[s][field])})" for s in tuned)


def _gains(design: dict) -> str:
    return "; ".join(f"{name} {', '.join(f'{v:.4g}' for v in values)}"
                     for name, values in design.items() if isinstance(values, list))  # fmt: skip


def section(data: dict) -> str:
    """This benchmark's part of docs/benchmarks.md."""
    sizes, v_max = data["sizes"], data["v_max"]
    lines = [
        "## Tuning over the uncertainty (`twr-symbolic tune`)",
        "",
        "The paper robot, every parameter but g and n uniform within ±20 %, one sample of "
        "delay, the Kalman filter on the default sensors, the balance and sine scenarios; "
        f"{sizes['robots']} tuning robots (seed 0), {sizes['generations']} CMA-ES "
        f"generations, then {sizes['held_out']} held-out robots (seed 1), on this "
        "process's threads. Shares on the held-out robots, the default's in brackets.",
        "",
        "| controller | candidates | wall [s] | tuned gains | upright | settled | "
        "peak |v| p95 [V] |",
        "|---|---|---|---|---|---|---|",
    ]
    goals = []
    for controller, run in data["controllers"].items():
        tuned, default = run["tuned"], run["default"]
        lines.append(
            f"| {controller} | {run['candidates']} | {run['seconds']:.0f} | "
            f"{_gains(run['design'])} | {_cells(tuned, default, 'upright', _share)} | "
            f"{_cells(tuned, default, 'settled', _share)} | "
            f"{_cells(tuned, default, 'peak_p95', _volts)} |"
        )
        if controller == "backstepping":
            low = min(row["upright"] for row in tuned.values())
            verdict = "met" if low >= UPRIGHT_GOAL else "MISSED"
            goals.append(f"tuned backstepping upright in at least {UPRIGHT_GOAL:.0%} of the "
                         f"held-out robots in every scenario: {verdict} (lowest "
                         f"{_share(low)})")  # fmt: skip
            saturated = [s for s, row in tuned.items() if (row["peak_p95"] or 0) >= v_max - 1e-9]
            if saturated:
                goals.append(
                    f"the tuned backstepping gains reach the {v_max:g} V limit in over 5 % of "
                    f"the upright runs ({', '.join(saturated)}): the score's weight on the peak "
                    "voltage does not hold them back"
                )
        else:
            for field in ("upright", "settled"):
                worse = [s for s in tuned if tuned[s][field] < default[s][field]]
                verdict = "met" if not worse else f"MISSED in {', '.join(worse)}"
                goals.append(f"tuned LQR no worse than the default in the share {field}: "
                             f"{verdict}")  # fmt: skip
    lines += ["", "Goals: " + "; ".join(goals) + "."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    return section_main(measure, section, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
