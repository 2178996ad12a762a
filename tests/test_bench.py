"""The benchmarks run, in a reduced form, so they cannot rot (timings are not asserted).

The assertions are on the benchmarks' own figures (``run_benchmarks.measure``), and
each section renders from them.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import MUJOCO_INSTALL, require

from twr_symbolic import parameters

BENCH = Path(__file__).resolve().parents[1] / "bench"


def _benchmarks():
    """``run_benchmarks``, with the benchmarks' folder on the path for the tests that use
    their helpers too."""
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    return importlib.import_module("run_benchmarks")


def _measured(name: str) -> dict:
    """One benchmark's ``measure(quick=True)`` (its figures), its section rendered from
    them: what ``run_benchmarks.measure(quick=True)`` gathers, module by module."""
    (module,) = [m for m in _benchmarks().BENCHMARKS if m.__name__ == name]
    data = module.measure(True)
    assert module.section(data).startswith("## ")
    return {name: data}


# One fixture a benchmark, so that the suite's workers share them out.
@pytest.fixture(scope="module")
def codegen():
    return _measured("bench_codegen")


@pytest.fixture(scope="module")
def closed_loop():
    return _measured("bench_closed_loop")


@pytest.fixture(scope="module")
def estimation():
    return _measured("bench_estimation")


@pytest.fixture(scope="module")
def designer():
    return _measured("bench_backstepping")


@pytest.fixture(scope="module")
def counts():
    return _measured("bench_firmware")


@pytest.fixture(scope="module")
def identification():
    return _measured("bench_identification")


@pytest.fixture(scope="module")
def campaigns():
    return _measured("bench_campaign")


@pytest.fixture(scope="module")
def tunings():
    return _measured("bench_tuning")


def test_every_benchmark_has_a_fixture():
    """Each benchmark of ``make bench`` runs here, in its reduced form."""
    run_benchmarks = _benchmarks()
    measured = {"bench_codegen", "bench_closed_loop", "bench_estimation", "bench_backstepping",
                "bench_firmware", "bench_identification", "bench_campaign",
                "bench_tuning"}  # fmt: skip
    assert {module.__name__ for module in run_benchmarks.BENCHMARKS} == measured


@pytest.mark.slow
def test_linear_laws_need_no_more_than_their_minimum(codegen):
    """2n − 1 for n inputs: 4 states + 5 reference terms for pitch, 2 + 3 for yaw."""
    rows = {name: (ops, minimum) for name, ops, minimum in codegen["bench_codegen"]["operations"]}
    for name, minimum in (
        ("twr_lqr_pitch", 17), ("twr_lqr_yaw", 9),
        ("twr_backstepping_pitch_lumped", 17), ("twr_backstepping_yaw_lumped", 9),
        ("twr_state_feedback_pitch_lumped", 17), ("twr_state_feedback_yaw_lumped", 9),
        ("twr_backstepping_pitch at the default gains", 17),
        ("twr_backstepping_yaw at the default gains", 9),
    ):  # fmt: skip
        operations, stated = rows[name]
        assert int(stated) == minimum and operations <= minimum, name


@pytest.mark.slow
def test_the_hand_written_plant_is_the_generated_one_and_costs_more_than_2_3(codegen):
    """The bar is the same plant; the generated one is within the 1.5× target of it."""
    from counting import arithmetic_operations
    from handwritten import handwritten_plant, plant_differences

    from twr_symbolic import generated
    from twr_symbolic.studies import scenarios

    hand, ours = handwritten_plant(), generated.load("twr_plant_exact")
    nominal = generated.parameter_vector(scenarios.design_parameters())
    normwise, _ = plant_differences(ours, hand, nominal, points=200)
    assert normwise < 1e-12
    ratio = arithmetic_operations(ours) / arithmetic_operations(hand)
    assert ratio <= 1.5
    plant = {label: ratio for label, _, ratio in codegen["bench_codegen"]["plant"]}
    assert plant["`twr_plant_exact` (generated, k(p) inlined)"] == pytest.approx(ratio)
    lumped = arithmetic_operations(generated.load("twr_plant_exact_lumped"))
    assert lumped < arithmetic_operations(hand)  # per call, once k is known


@pytest.mark.slow
def test_every_closed_loop_path_ends_in_the_same_state(closed_loop):
    paths = closed_loop["bench_closed_loop"]["paths"]
    assert {name[:3] for name in paths} == {"(a)", "(b)", "(c)", "(d)", "(e)"}
    assert all(entry["state_error"] < 1e-9 for entry in paths.values())


@pytest.mark.slow
def test_the_batch_and_the_floor_agree_run_by_run(closed_loop):
    """The same runs fall at the same sample, and the others end in the same state."""
    import bench_closed_loop as bench
    from handwritten import backstepping_coefficients, run_floor

    p = bench.random_parameters(24, seed=15)  # two of them fall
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


@pytest.mark.slow
def test_the_designer_scales_and_every_certificate_holds(designer):
    rows = designer["bench_backstepping"]["rows"]
    assert [row["n"] for row in rows] == [2, 3, 4, 5]
    assert all(row["residual"] == "0" for row in rows)
    # The CSE'd law grows with the order, but stays far below its expanded tree.
    operations = [row["operations"] for row in rows]
    assert operations == sorted(operations) and operations[0] > 0


@pytest.mark.slow
def test_every_estimator_is_benchmarked_on_a_full_run(estimation):
    """Each estimator's loop keeps the robot up for the whole run it is timed on, and the
    instruction counts are the generated steps'."""
    from twr_symbolic import generated, layout

    data = estimation["bench_estimation"]
    assert data["upright"] == {name: "ok" for name in layout.ESTIMATORS}
    functions = generated.manifest()["functions"]
    for name in layout.ESTIMATORS[1:]:
        step = layout.estimator_functions(name)[1]
        assert data["instructions"][name] == functions[step]["instructions"] > 0


def test_a_float_build_of_the_estimators_stays_near_the_double_build(estimation):
    """The replay of one run through float and double builds of the same C: the Kalman
    filter within rounding, the EKF within a few mrad of tilt (over the quick run's 1 s)."""
    from twr_symbolic import layout

    precision = estimation["bench_estimation"]["precision"]
    assert precision["state"] == list(layout.ESTIMATE)
    psi = layout.ESTIMATE.index("psi")
    kalman, ekf = (precision["distance"][name]["1"] for name in ("kalman", "ekf"))
    assert 0 < kalman[psi] < 1e-4
    assert kalman[psi] < ekf[psi] < 1e-2


@pytest.mark.slow
def test_the_firmware_counts_are_exact_and_add_up(counts):
    """The markers' own cost is their two instructions (bench_begin's return and the
    call of bench_end); the library's act costs more than the laws it calls, a step with
    an estimator more than act, and every sample of a branch-free law the same."""
    from bench_firmware import LEVELS
    from helpers import ARM_INSTALL, require_program

    require_program("arm-none-eabi-gcc", ARM_INSTALL)
    require_program("qemu-system-arm", ARM_INSTALL)
    data = counts["bench_firmware"]
    counts = data["counts"][LEVELS[0]]
    assert counts["overhead"] == 2
    regions = {name: r["instructions"] for name, r in counts["regions"].items()}
    for controller in ("lqr", "backstepping"):
        low, high = regions[f"{controller} laws lumped"]
        assert low == high > 0
        assert regions[f"{controller} step none"][0] > high
        act = regions[f"{controller} step none"][1]
        for estimator in ("complementary", "kalman", "ekf"):
            assert regions[f"{controller} step {estimator}"][0] > act
    assert "B of flash" in data["report"]


@pytest.mark.slow
def test_the_identification_benchmark_fits_its_logs(identification):
    """Even on 2 s, from a guess 30 % off, every fit converges on the toolkit's log, on
    MuJoCo's and on the C demo's, and what it reports as determined lies within 5 % of
    the truth."""
    data = identification["bench_identification"]
    assert [run["source"] for run in data["timed"]] == [
        "toolkit (C loop)",
        "MuJoCo",
        "twr_demo (C library)",
    ]
    for run in data["timed"]:
        assert run["status"] == "converged" and run["wall"] > 0 and run["iterations"] > 0
        # On the C demo's tilt recovery the unexcited wheel inertia widens J_psi's interval.
        wanted = {"K_t", "L"} | ({"J_psi"} if run["source"] != "twr_demo (C library)" else set())
        assert wanted <= set(run["determined"]) and run["worst"] < 0.05, run
    assert set(data["coverage"]) <= set(parameters.NAMES) and data["repetitions"] == 1


def test_every_estimator_is_timed_on_mujoco_against_the_run_without_one(estimation):
    """The MuJoCo loop's table: each estimator on each backend, its ratio taken against
    the run without an estimator on the same backend."""
    from twr_symbolic import layout

    require("mujoco", MUJOCO_INSTALL)
    rows = estimation["bench_estimation"]["mujoco"]["rows"]
    assert [(r["estimator"], r["backend"]) for r in rows] == [
        (name, backend) for backend in ("casadi", "c") for name in layout.ESTIMATORS
    ]
    for row in rows:
        assert row["seconds"][1] > 0
        assert (row["ratio"] is None) == (row["estimator"] == "none")


def test_the_campaign_benchmark_times_every_engine_on_the_same_batch(campaigns):
    """Each engine of the campaign table timed (each call's result checked against the
    batch's in the benchmark itself), and a task's overhead measured."""
    data = campaigns["bench_campaign"]
    for name in ("batch_1", "batch_2", "campaign_1", "campaign_2", "ratio_2", "task_overhead"):
        median, low, high = data[name]
        assert 0 < low <= median <= high, name


@pytest.mark.slow
def test_the_tuning_benchmark_checks_both_laws_on_their_held_out_robots(tunings):
    """Each law tuned and checked on the held-out robots (20 in the reduced form), the
    goals stated with their verdicts."""
    data = tunings["bench_tuning"]
    for run in data["controllers"].values():
        for rows in (run["default"], run["tuned"]):
            assert all(row["runs"] == data["sizes"]["held_out"] for row in rows.values())
        assert run["generations"] == data["sizes"]["generations"]
    text = sys.modules["bench_tuning"].section(data)
    assert "tuned backstepping upright in at least 99%" in text
    assert "tuned LQR no worse than the default in the share upright" in text
