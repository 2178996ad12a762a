"""The benchmarks run, in a reduced form, so they cannot rot (timings are not asserted)."""

from __future__ import annotations

import importlib
import runpy
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"


@pytest.mark.slow
def test_codegen_benchmark_runs(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("TWR_SYMBOLIC_CACHE", str(tmp_path))
    module = runpy.run_path(str(BENCH / "bench_codegen.py"))
    assert module["main"](["--quick"]) == 0
    out = capsys.readouterr().out
    # The linear laws need no more than the minimum of a linear law in their inputs,
    # 2n − 1 (n = 4 states + 5 reference terms for pitch, 2 + 3 for yaw).
    rows = {
        cells[0].strip("` "): cells[1:]
        for cells in (line.strip("|").split("|") for line in out.splitlines())
        if len(cells) == 3 and cells[1].strip().isdigit()
    }
    for name, minimum in (
        ("twr_lqr_pitch", 17), ("twr_lqr_yaw", 9),
        ("twr_backstepping_pitch at the default gains", 17),
        ("twr_backstepping_yaw at the default gains", 9),
    ):  # fmt: skip
        operations, stated = (int(c) for c in rows[name])
        assert stated == minimum and operations <= minimum, name


@pytest.mark.slow
def test_closed_loop_benchmark_runs(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("TWR_SYMBOLIC_CACHE", str(tmp_path))
    # Imported as a module, so the batch's worker processes can find its functions.
    monkeypatch.syspath_prepend(str(BENCH))
    module = importlib.import_module("bench_closed_loop")
    assert module.main(["--quick"]) == 0
    out = capsys.readouterr().out
    # Every path ends in the same state as our C loop (the last column).
    rows = [line for line in out.splitlines() if line.startswith("| (")]
    assert len(rows) == 4
    assert all(float(row.rstrip(" |").rsplit("|", 1)[1]) < 1e-9 for row in rows)
