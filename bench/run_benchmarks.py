"""``make bench``: every benchmark, written to docs/benchmarks.md with the machine.

``python bench/run_benchmarks.py --quick`` runs them in a reduced form and prints
only (the tests do this so that the benchmarks cannot rot; they assert no timing).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import bench_backstepping
import bench_campaign
import bench_closed_loop
import bench_codegen
import bench_estimation
import bench_firmware
import bench_identification
import bench_tuning

ROOT = Path(__file__).resolve().parents[1]


BENCHMARKS = (
    bench_codegen,
    bench_closed_loop,
    bench_campaign,
    bench_estimation,
    bench_backstepping,
    bench_firmware,
    bench_identification,
    bench_tuning,
)


def measure(quick: bool) -> dict:
    """Every benchmark's figures, by module name (what the tests assert on)."""
    return {module.__name__: module.measure(quick) for module in BENCHMARKS}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few repetitions, print only")
    parser.add_argument("--output", type=Path, default=ROOT / "docs" / "benchmarks.md")
    args = parser.parse_args(argv)
    data = measure(args.quick)
    header = [
        "# Benchmarks",
        "",
        f"Machine: {bench_codegen.machine()}.",
        f"Command: `make bench` (bench/run_benchmarks.py), {time.strftime('%Y-%m-%d')}.",
        "The machine is shared and drifts: times are medians over repeated runs, min-max in",
        "brackets, ratios from runs of the alternatives in the same process. Each target",
        "is stated with whether it holds on this run.",
        "",
    ]
    sections = [module.section(data[module.__name__]) for module in BENCHMARKS]
    text = "\n".join(header) + "\n" + "\n".join(sections)
    print(text)
    if not args.quick:
        args.output.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
