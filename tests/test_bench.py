"""The benchmarks run, in a reduced form, so they cannot rot (timings are not asserted)."""

from __future__ import annotations

import contextlib
import importlib
import io
from pathlib import Path

import numpy as np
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
def test_the_hand_written_plant_is_the_generated_one_and_costs_more_than_2_3(quick_run):
    """The bar is the same plant; the generated one is within the 1.5× target of it."""
    from bench_codegen import arithmetic_operations
    from handwritten import handwritten_plant, plant_differences

    from twr_symbolic import generated, scenarios

    hand, ours = handwritten_plant(), generated.load("twr_plant_exact")
    normwise, _ = plant_differences(ours, hand, scenarios.design_parameters(), points=200)
    assert normwise < 1e-12
    ratio = arithmetic_operations(ours) / arithmetic_operations(hand)
    assert ratio <= 1.5
    rows = _table(quick_run, 3)
    assert float(rows["twr_plant_exact (generated, k(p) inlined)"][1]) == pytest.approx(
        ratio, abs=0.005
    )
    lumped = arithmetic_operations(generated.load("twr_plant_exact_lumped"))
    assert lumped < arithmetic_operations(hand)  # per call, once k is known


@pytest.mark.slow
def test_every_closed_loop_path_ends_in_the_same_state(quick_run):
    rows = {name: cells for name, cells in _table(quick_run, 5).items() if name.startswith("(")}
    assert {name[:3] for name in rows} == {"(a)", "(b)", "(c)", "(d)", "(e)"}
    assert all(float(cells[-1]) < 1e-9 for cells in rows.values())


@pytest.mark.slow
def test_the_batch_and_the_floor_agree_run_by_run(quick_run):
    """The same runs fall at the same sample, and the others end in the same state."""
    import bench_closed_loop as bench
    from handwritten import backstepping_coefficients, run_floor

    p = bench.random_parameters(24, seed=5)
    ours = bench.batch_ours(p, 1.0, threads=2)
    kp, ky = backstepping_coefficients()
    floor = [run_floor(q, kp, ky, bench.X0, bench.samples(1.0)) for q in p]
    assert [(int(d), bool(f)) for d, f in zip(ours.done, ours.fell)] == [
        (done, fell) for _, done, fell in floor
    ]
    assert 0 < ours.fell.sum() < len(p)
    for final, (floor_final, _, fell) in zip(ours.final_states, floor):
        if not fell:
            np.testing.assert_allclose(final, floor_final, rtol=1e-10, atol=1e-12)
