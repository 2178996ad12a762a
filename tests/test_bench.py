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
    # The fixed-gain backstepping laws reach the minimum of a linear law (2n − 1).
    assert "| `twr_backstepping_pitch at the default gains` | 17 | 17 |" in out
    assert "| `twr_lqr_pitch` | 16 | 17 |" in out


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
