"""Code-generation benchmark: cold regeneration, per-call cost, operation counts.

Run with ``make bench`` (writes docs/benchmarks/codegen.md) or
``python bench/bench_codegen.py --quick`` (few repetitions, prints only; the tests
run this so it cannot rot). Timings are medians over repeated runs with min-max,
because the machine is shared and noisy.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import casadi as ca
import numpy as np
import sympy as sp

from twr_symbolic import design, export, generated, parameters
from twr_symbolic.linearization import PITCH_STATE, YAW_STATE

ROOT = Path(__file__).resolve().parents[1]
_ARITHMETIC_EXCLUDED = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}


def machine() -> str:
    cpu = "unknown CPU"
    if Path("/proc/cpuinfo").exists():
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return (
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"CasADi {ca.__version__}, SymPy {sp.__version__}, {platform.platform()}"
    )


def spread(samples: list[float]) -> tuple[float, float, float]:
    return statistics.median(samples), min(samples), max(samples)


def cold_regeneration(repeats: int) -> tuple[list[float], dict[str, list[float]]]:
    """Wall time of `twr-symbolic regenerate` in a new process with an empty cache."""
    walls, stages = [], {}
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            run = subprocess.run(
                [sys.executable, "-m", "twr_symbolic", "regenerate", "--out", f"{tmp}/generated"],
                env={**os.environ, "TWR_SYMBOLIC_CACHE": f"{tmp}/cache"},
                capture_output=True, text=True, check=True,
            )  # fmt: skip
            walls.append(time.perf_counter() - start)
        for line in run.stderr.splitlines():
            name, _, rest = line.removeprefix("regenerate: ").rpartition("  ")
            if rest.endswith(" s") and name.strip():
                stages.setdefault(name.strip(), []).append(float(rest.split()[0]))
    return walls, stages


def per_call(name: str, calls: int, repeats: int) -> dict[str, tuple[float, float, float]]:
    """Seconds per call from Python, serialized CasADi vs the generated C (casadi.external)."""
    result = {}
    for backend in generated.BACKENDS:
        f = generated.load(name, backend)
        rng = np.random.default_rng(1)
        args = [rng.uniform(0.5, 1.0, f.size1_in(i)) for i in range(f.n_in())]
        samples = []
        for _ in range(repeats):
            start = time.perf_counter()
            for _ in range(calls):
                f(*args)
            samples.append((time.perf_counter() - start) / calls)
        result[backend] = spread(samples)
    return result


def arithmetic_operations(f: ca.Function) -> int:
    """Instructions that compute: all but reading inputs, writing outputs and constants."""
    counts = Counter(f.instruction_id(k) for k in range(f.n_instructions()))
    return sum(n for op, n in counts.items() if op not in _ARITHMETIC_EXCLUDED)


def operation_counts() -> list[tuple[str, int, str]]:
    """Each generated function's operations, and the backstepping laws at fixed gains.

    A linear law u = k·x + l·r in n states and m reference terms needs at least
    n + m − 1 additions and (n + m) multiplications, less one per unit coefficient.
    """
    rows = [(name, arithmetic_operations(generated.load(name)), "") for name in generated.names()]
    d = design.design_controllers(parameters.load("paper"))
    fixed = {
        "twr_backstepping_pitch": (d.pitch_law(), d.pitch.gains, d.pitch_gains, 4 + 5),
        "twr_backstepping_yaw": (d.yaw.law, d.yaw.gains, d.yaw_gains, 2 + 3),
    }
    x = {"twr_backstepping_pitch": PITCH_STATE, "twr_backstepping_yaw": YAW_STATE}
    ref = {
        "twr_backstepping_pitch": design.PITCH_REFERENCE,
        "twr_backstepping_yaw": design.YAW_REFERENCE,
    }
    for name, (law, gains, values, terms) in fixed.items():
        at_gains = sp.expand(law.xreplace(dict(zip(gains, map(sp.Float, values)))))
        f = export.to_casadi(
            name + "_fixed",
            [export.Argument("x", tuple(x[name])), export.Argument("r", ref[name])],
            [export.Argument("u", (at_gains,))],
        )
        rows.append((name + " at the default gains", arithmetic_operations(f), f"{2 * terms - 1}"))
    minimum = {"twr_lqr_pitch": 2 * 9 - 1, "twr_lqr_yaw": 2 * 5 - 1}
    return [(n, ops, note or str(minimum.get(n, ""))) for n, ops, note in rows]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few repetitions, print only")
    parser.add_argument("--output", type=Path, default=ROOT / "docs" / "benchmarks" / "codegen.md")
    args = parser.parse_args(argv)
    repeats, calls = (1, 200) if args.quick else (5, 20000)

    walls, stages = cold_regeneration(1 if args.quick else 5)
    lines = [
        "# Benchmark: code generation",
        "",
        f"Machine: {machine()}.",
        f"Command: `make bench` (`python bench/bench_codegen.py`), {time.strftime('%Y-%m-%d')}.",
        "Times are medians over repeated runs, min-max in brackets.",
        "",
        "## Cold regeneration (`twr-symbolic regenerate`, new process, empty compile cache)",
        "",
        "| stage | median [s] | min-max [s] |",
        "|---|---|---|",
    ]
    for name, samples in [*stages.items(), ("total wall time", walls)]:
        med, lo, hi = spread(samples)
        lines.append(f"| {name} | {med:.2f} | {lo:.2f}-{hi:.2f} |")
    lines += [
        "",
        "## Per-call cost from Python",
        "",
        "Each call passes numpy arrays and returns `casadi.DM`: this is dominated by the",
        "Python-CasADi call overhead, not by the arithmetic.",
        "",
        "| function | CasADi serialized [µs] | C via casadi.external [µs] |",
        "|---|---|---|",
    ]
    for name in generated.names():
        cost = per_call(name, calls, repeats)
        cells = [
            f"{1e6 * cost[b][0]:.2f} ({1e6 * cost[b][1]:.2f}-{1e6 * cost[b][2]:.2f})"
            for b in generated.BACKENDS
        ]
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Operations per evaluation",
        "",
        "Arithmetic instructions of the CasADi function (inputs, outputs and constants",
        "not counted). The minimum of a linear law in n inputs with generic coefficients",
        "is 2n − 1 (n multiplications, n − 1 additions).",
        "",
        "| function | operations | minimum of its law |",
        "|---|---|---|",
    ]
    lines += [f"| `{name}` | {ops} | {minimum} |" for name, ops, minimum in operation_counts()]
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.quick:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
