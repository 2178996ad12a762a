"""Code-generation benchmark: cold regeneration, per-call cost, operation counts.

Part of ``make bench`` (bench/run_benchmarks.py writes docs/benchmarks.md);
``python bench/bench_codegen.py [--quick]`` prints this section alone (the tests run
it with ``--quick`` so it cannot rot). Timings are medians over repeated runs with
min-max, because the machine is shared and noisy.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
import sympy as sp
from counting import arithmetic_operations

from twr_symbolic import compiler, generated, parameters
from twr_symbolic.codegen import export, sx
from twr_symbolic.design import controllers as design
from twr_symbolic.model import mechanics, symbols
from twr_symbolic.model.symbols import PITCH_STATE, YAW_STATE

ROOT = Path(__file__).resolve().parents[1]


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
            command = ["regenerate", "--generated", f"{tmp}/generated"]
            run = subprocess.run(
                [sys.executable, "-m", "twr_symbolic", *command],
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
    pitch, yaw = 2 * 9 - 1, 2 * 5 - 1  # 4 states + 5 reference terms; 2 + 3
    minimum = {
        "twr_lqr_pitch": pitch,
        "twr_lqr_yaw": yaw,
        "twr_state_feedback_pitch_lumped": pitch,
        "twr_state_feedback_yaw_lumped": yaw,
        "twr_backstepping_pitch_lumped": pitch,
        "twr_backstepping_yaw_lumped": yaw,
    }
    return [(n, ops, note or str(minimum.get(n, ""))) for n, ops, note in rows]


def _inputs(name: str, rng: np.random.Generator) -> list[np.ndarray]:
    """Plausible inputs: nominal parameters, the lumped k of them, states in (0.5, 1)."""
    f = generated.load(name)
    p = np.array(list(generated.manifest()["parameters"].values()))
    values = []
    for i in range(f.n_in()):
        slot, size = f.name_in(i), f.size1_in(i)
        if slot == "p":
            values.append(p)
        elif slot == "k":
            source = generated.load(generated.lumped_source(name))
            inputs = p if name.startswith("twr_plant_") else rng.uniform(5, 20, source.size1_in(0))
            values.append(np.array(source(inputs)).ravel())
        else:
            values.append(rng.uniform(0.5, 1.0, size))
    return values


def inside_c(calls: int, repeats: int) -> dict[str, tuple[float, float, float]]:
    """ns per call of each generated function inside C (tests/c/evaluate.c --time)."""
    names = generated.names()
    with tempfile.TemporaryDirectory() as tmp:
        build = Path(tmp)
        for source in ("twr_generated.c", "twr_generated.h"):
            shutil.copy(generated.artefacts() / "c" / source, build / source)
        shutil.copy(ROOT / "tests" / "c" / "evaluate.c", build / "evaluate.c")
        (build / "functions.inc").write_text("".join(f"F({n})\n" for n in names))
        driver = compiler.compile_c(
            [build / "evaluate.c", build / "twr_generated.c"], build / "evaluate",
            shared=False, extra_flags=[f"-I{build}", "-lm"],
        )  # fmt: skip
        rng = np.random.default_rng(1)
        lines = [
            f"{i} " + " ".join(repr(float(v)) for v in np.concatenate(_inputs(n, rng)))
            for i, n in enumerate(names)
        ]
        samples = {n: [] for n in names}
        for _ in range(repeats):
            out = subprocess.run(
                [str(driver), "--time", str(calls)], input="\n".join(lines) + "\n",
                capture_output=True, text=True, check=True,
            )  # fmt: skip
            for name, value in zip(names, out.stdout.split()):
                samples[name].append(float(value))
    return {name: spread(values) for name, values in samples.items()}


def straight_from_sympy(form: str) -> ca.Function:
    """The plant as SymPy's explicit ẋ straight into CasADi: no CSE, no lumping.

    Identical SymPy subtrees still become one node (CasADi SX is built from a cache).
    """
    env: dict = {}
    x, v, p = ca.SX.sym("x", 6), ca.SX.sym("v", 2), ca.SX.sym("p", 18)
    arguments = [
        *mechanics.STATE,
        *mechanics.INPUTS,
        *(symbols.SYMBOLS[k] for k in parameters.NAMES),
    ]
    env.update(zip(arguments, ca.vertsplit(ca.vertcat(x, v, p))))
    xdot = [sx.convert(e, env) for e in mechanics.derive(form).state_derivative]
    return ca.Function("straight", [x, v, p], [ca.vertcat(*xdot)])


def plant_operations() -> list[tuple[str, int, float]]:
    """The exact plant's operations: generated, straight from SymPy, hand-written."""
    from handwritten import handwritten_plant

    hand = arithmetic_operations(handwritten_plant())
    rows = [
        ("`twr_plant_exact` (generated, k(p) inlined)", generated.load("twr_plant_exact")),
        ("`twr_plant_exact_lumped` (per call, k given)", generated.load("twr_plant_exact_lumped")),
        (
            "`twr_lumped_parameters_exact` (once per p)",
            generated.load("twr_lumped_parameters_exact"),
        ),
        ("SymPy ẋ straight into CasADi (no CSE, no lumping)", straight_from_sympy("exact")),
    ]
    counted = [(label, arithmetic_operations(f)) for label, f in rows]
    return [("hand-written CasADi (bench/handwritten.py)", hand, 1.0)] + [
        (label, ops, ops / hand) for label, ops in counted
    ]


def measure(quick: bool) -> dict:
    """This benchmark's figures (``quick``: few repetitions)."""
    repeats, calls, c_calls = (1, 200, 20000) if quick else (5, 20000, 2000000)
    walls, stages = cold_regeneration(1 if quick else 5)
    native = inside_c(c_calls, repeats)
    return {
        "regeneration": {**stages, "total wall time": walls},
        "per_call": {
            name: {**per_call(name, calls, repeats), "inside C": native[name]}
            for name in generated.names()
        },
        "plant": plant_operations(),
        "operations": operation_counts(),
    }


def section(data: dict) -> str:
    """This benchmark's part of docs/benchmarks.md."""
    lines = [
        "## Code generation",
        "",
        "### Cold regeneration (`twr-symbolic regenerate`, new process, empty compile cache)",
        "",
        "| stage | median [s] | min-max [s] |",
        "|---|---|---|",
    ]
    for name, samples in data["regeneration"].items():
        med, lo, hi = spread(samples)
        lines.append(f"| {name} | {med:.2f} | {lo:.2f}-{hi:.2f} |")
    total = spread(data["regeneration"]["total wall time"])[0]
    lines += ["", f"Target < 3 s: {'holds' if total < 3 else 'MISSED'} ({total:.2f} s).", ""]
    lines += [
        "### Per-call cost",
        "",
        "From Python, each call passes numpy arrays and returns `casadi.DM`: the",
        "Python-CasADi call overhead, not the arithmetic. Inside C: the generated",
        "function called in a loop by `tests/c/evaluate.c --time` (-O2, nominal inputs).",
        "",
        "| function | CasADi serialized [µs] | C via casadi.external [µs] | inside C [ns] |",
        "|---|---|---|---|",
    ]
    for name, cost in data["per_call"].items():
        cells = [
            f"{1e6 * cost[b][0]:.2f} ({1e6 * cost[b][1]:.2f}-{1e6 * cost[b][2]:.2f})"
            for b in generated.BACKENDS
        ]
        med, lo, hi = cost["inside C"]
        cells.append(f"{med:.1f} ({lo:.1f}-{hi:.1f})")
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    plant = data["plant"]
    generated_ratio = plant[1][2]
    lines += [
        "",
        "### Operations per evaluation",
        "",
        "Arithmetic instructions of the CasADi function (inputs, outputs and constants",
        "not counted). The exact plant against a hand-written CasADi expression of it",
        "(parameters are inputs, so their products count):",
        "",
        "| exact plant | operations | × hand-written |",
        "|---|---|---|",
        *(f"| {label} | {ops} | {ratio:.2f} |" for label, ops, ratio in plant),
        "",
        f"Target ≤ 1.5× hand-written: {'holds' if generated_ratio <= 1.5 else 'MISSED'} "
        f"({generated_ratio:.2f}×).",
        "",
        "Every generated function, and the minimum of each linear law: n multiplications",
        "and n − 1 additions in n inputs with generic coefficients, 2n − 1 (one less for",
        "each coefficient that is exactly 1, as one of `twr_lqr_pitch`'s is).",
        "",
        "| function | operations | minimum of its law |",
        "|---|---|---|",
    ]
    lines += [f"| `{name}` | {ops} | {minimum} |" for name, ops, minimum in data["operations"]]
    return "\n".join(lines) + "\n"


def section_main(measure, section, description: str, argv: list[str] | None) -> int:
    """A benchmark module's command line: print its section (``--quick``: reduced)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--quick", action="store_true", help="few repetitions")
    print(section(measure(parser.parse_args(argv).quick)))
    return 0


def main(argv: list[str] | None = None) -> int:
    return section_main(measure, section, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
