"""The benchmarks run, in a reduced form, so they cannot rot (timings are not asserted)."""

from __future__ import annotations

import contextlib
import importlib
import io
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """``bench/run_benchmarks.py --quick``: its printed report."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TWR_SYMBOLIC_CACHE", str(tmp_path_factory.mktemp("cache")))
        mp.syspath_prepend(str(BENCH))
        module = importlib.import_module("run_benchmarks")
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert module.main(["--quick"]) == 0
    return out.getvalue()


def _table(text: str, columns: int) -> dict[str, list[str]]:
    """Rows of the markdown tables with ``columns`` cells, by their first cell."""
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and len(cells) == columns:
            rows[cells[0].replace("`", "")] = cells[1:]
    return rows


@pytest.mark.slow
def test_linear_laws_need_no_more_than_their_minimum(quick_run):
    """2n − 1 for n inputs: 4 states + 5 reference terms for pitch, 2 + 3 for yaw."""
    rows = _table(quick_run, 3)
    for name, minimum in (
        ("twr_lqr_pitch", 17), ("twr_lqr_yaw", 9),
        ("twr_backstepping_pitch_lumped", 17), ("twr_backstepping_yaw_lumped", 9),
        ("twr_state_feedback_pitch_lumped", 17), ("twr_state_feedback_yaw_lumped", 9),
        ("twr_backstepping_pitch at the default gains", 17),
        ("twr_backstepping_yaw at the default gains", 9),
    ):  # fmt: skip
        operations, stated = (int(c) for c in rows[name])
        assert stated == minimum and operations <= minimum, name


@pytest.mark.slow
def test_generated_plant_against_the_hand_written_one(quick_run):
    rows = _table(quick_run, 3)
    hand = int(rows["hand-written CasADi (bench/handwritten.py)"][0])
    generated = int(rows["twr_plant_exact (generated, k(p) inlined)"][0])
    per_call = int(rows["twr_plant_exact_lumped (per call, k given)"][0])
    assert float(rows["twr_plant_exact (generated, k(p) inlined)"][1]) == pytest.approx(
        generated / hand, abs=0.005
    )
    assert per_call < generated


@pytest.mark.slow
def test_every_closed_loop_path_ends_in_the_same_state(quick_run):
    rows = {name: cells for name, cells in _table(quick_run, 5).items() if name.startswith("(")}
    assert {name[:3] for name in rows} == {"(a)", "(b)", "(c)", "(d)", "(e)"}
    assert all(float(cells[-1]) < 1e-9 for cells in rows.values())


@pytest.mark.slow
def test_batch_paths_agree_on_who_stays_upright(quick_run):
    rows = _table(quick_run, 3)
    upright = {rows[name][1] for name in rows if "thread" in name}
    assert len(upright) == 1  # "k/runs", the same for ours and the floor
