"""The backstepping designer at scale: design, exported law and certificate, n = 2 … 8.

On the nonlinear strict-feedback chain

    ẋ_i = x_i² sin x_1 + (1 + x_1²) x_{i+1}   (i < n),   ẋ_n = x_1 sin x_n + (1 + x_1²) u,

for each order n: the wall time of :func:`twr_symbolic.design.backstepping.design`, the
arithmetic operations of the law as a CasADi function after CSE, the wall time of the
export, of the certificate V̇ + Σ cᵢeᵢ² = 0 in the error coordinates (the default
check), and for small n that of the expanded check.

Part of ``make bench``; ``python bench/bench_backstepping.py [--quick]`` prints this
section alone (``--quick``: n = 2 … 5).
"""

from __future__ import annotations

import time

import casadi as ca
import sympy as sp
from bench_codegen import section_main
from counting import arithmetic_operations

from twr_symbolic.codegen import export, sx
from twr_symbolic.design import backstepping

#: The expanded check takes minutes from n = 4 on this chain: measured up to here.
EXPANDED_UP_TO = 3
#: SymPy's cse in the export takes minutes from n = 8: the export is timed up to here.
EXPORTED_UP_TO = 7


def chain(n: int) -> backstepping.StrictFeedbackSystem:
    x, u = sp.symbols(f"x1:{n + 1}", real=True), sp.Symbol("u", real=True)
    drift = [x[i] ** 2 * sp.sin(x[0]) for i in range(n - 1)] + [x[0] * sp.sin(x[n - 1])]
    return backstepping.StrictFeedbackSystem(x, tuple(drift), (1 + x[0] ** 2,) * n, u)


def one(n: int, expanded_up_to: int = EXPANDED_UP_TO) -> dict:
    """Design, export and certificate of order n, each timed in this process."""
    system = chain(n)
    start = time.perf_counter()
    result = backstepping.design(system)
    designed = time.perf_counter()
    inputs = [ca.SX.sym(str(s)) for s in (*system.states, *result.reference, *result.gains)]
    env = dict(zip((*system.states, *result.reference, *result.gains), inputs))
    law = ca.Function("law", inputs, [ca.cse(sx.convert(result.law, env))])
    converted = time.perf_counter()
    residual = result.certificate_residual()
    certified = time.perf_counter()
    row = {
        "n": n,
        "design": designed - start,
        "convert": converted - designed,
        "operations": arithmetic_operations(law),
        "certificate": certified - converted,
        "residual": str(residual),
        "expanded": None,
        "export": None,
    }
    if n <= EXPORTED_UP_TO:  # the export proper: SymPy's cse, then CasADi
        start = time.perf_counter()
        arguments = [
            export.Argument("x", system.states),
            export.Argument("r", result.reference),
            export.Argument("c", result.gains),
        ]
        exported = export.to_casadi("law", arguments, [export.Argument("u", (result.law,))])
        row["export"] = time.perf_counter() - start
        row["exported_operations"] = arithmetic_operations(exported)
    if n <= expanded_up_to:
        start = time.perf_counter()
        assert result.certificate_residual("expanded") == 0
        row["expanded"] = time.perf_counter() - start
    return row


def measure(quick: bool) -> dict:
    """One row per order (n = 2 … 8; ``quick``: … 5, the expanded check at n = 2 only)."""
    expanded = 2 if quick else EXPANDED_UP_TO
    return {"rows": [one(n, expanded) for n in range(2, (5 if quick else 8) + 1)]}


def section(data: dict) -> str:
    """This benchmark's part of docs/benchmarks.md."""
    lines = [
        "## The backstepping designer at scale",
        "",
        "The nonlinear strict-feedback chain ẋᵢ = xᵢ² sin x₁ + (1 + x₁²) xᵢ₊₁,",
        "ẋₙ = x₁ sin xₙ + (1 + x₁²) u, symbolic gains c and reference y_d … y_d⁽ⁿ⁾; one run",
        "each, in one process. Operations: the law as a CasADi function, converted node by",
        "node and reduced by CasADi's `cse`; export: `to_casadi` as the code generation",
        f"runs it (SymPy's cse first), timed up to n = {EXPORTED_UP_TO} with its operations in",
        "brackets. Certificate: V̇ + Σ cᵢeᵢ² = 0 checked in the error coordinates (the",
        f"default); the expanded check in the original coordinates up to n = {EXPANDED_UP_TO}.",
        "",
        "| n | design [s] | operations | export [s] (operations) | certificate [s] | residual "
        "| expanded check [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in data["rows"]:
        expanded = "—" if row["expanded"] is None else f"{row['expanded']:.2f}"
        export_cell = (
            "—" if row["export"] is None else f"{row['export']:.2f} ({row['exported_operations']})"
        )
        lines.append(
            f"| {row['n']} | {row['design']:.2f} | {row['operations']} | {export_cell} | "
            f"{row['certificate']:.2f} | {row['residual']} | {expanded} |"
        )
    six = [row for row in data["rows"] if row["n"] == 6]
    if six:
        verdict = "holds" if six[0]["certificate"] < 10 else "MISSED"
        lines += ["", f"Target: certificate for n = 6 under 10 s: {verdict} "
                  f"({six[0]['certificate']:.2f} s)."]  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    return section_main(measure, section, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
