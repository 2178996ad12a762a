"""The Monte Carlo robustness study: reproducible, paired, and the nominal runs' metrics."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from helpers import MUJOCO_INSTALL, require

from twr_symbolic import cli, parameters, runtime
from twr_symbolic.studies import metrics, robustness, scenarios
from twr_symbolic.studies.robustness import RobustnessSettings

SMALL = RobustnessSettings(runs=8)
CLEAN = dict(mismatch=0.0, gyro_noise=0.0, encoder_counts=None, delay=0)


@pytest.fixture(scope="module")
def small():
    return robustness.run_study(SMALL)


def test_the_same_seed_gives_the_same_table(small):
    again = robustness.run_study(SMALL)
    assert robustness.markdown(again) == robustness.markdown(small)
    assert again.records == small.records
    np.testing.assert_array_equal(again.plants, small.plants)
    assert again.sensor_seeds == small.sensor_seeds


def test_another_seed_gives_another_table(small):
    other = robustness.run_study(dataclasses.replace(SMALL, seed=1))
    assert robustness.markdown(other) != robustness.markdown(small)
    perturbed = [j for j, name in enumerate(parameters.NAMES) if name in robustness.UNCERTAIN]
    perturbed = [j for j in perturbed if small.nominal[j] != 0]
    assert np.all(other.plants[:, perturbed] != small.plants[:, perturbed])
    assert set(other.sensor_seeds).isdisjoint(small.sensor_seeds)


def test_the_threads_do_not_change_the_result(small):
    one = robustness.run_study(SMALL, threads=1)
    two = robustness.run_study(SMALL, threads=2)
    assert one.records == two.records == small.records


def test_a_sample_does_not_depend_on_the_study_around_it(small):
    """Sample i comes from the i-th child seed: the same in a longer study, and the
    same plant and noise for every controller (the paired comparison)."""
    longer = robustness.run_study(dataclasses.replace(SMALL, runs=12))
    np.testing.assert_array_equal(longer.plants[:8], small.plants)
    assert [r for r in longer.records if r.sample < 8] == list(small.records)
    lqr_only = robustness.run_study(dataclasses.replace(SMALL, controllers=("lqr",)))
    assert list(lqr_only.records) == [r for r in small.records if r.controller == "lqr"]


def test_the_mismatch_perturbs_all_but_g_and_n_within_its_bounds(small):
    nominal, delta = small.nominal, SMALL.mismatch
    assert nominal.tolist() == list(scenarios.design_parameters().values())
    for j, name in enumerate(parameters.NAMES):
        column = small.plants[:, j]
        if name in robustness.UNCERTAIN and nominal[j] != 0:
            ratio = column / nominal[j]
            assert np.all((1 - delta <= ratio) & (ratio <= 1 + delta)), name
            assert len(set(ratio)) == SMALL.runs, name  # each sample draws its own
        else:  # g, n, and f_w = 0, which no relative mismatch changes
            assert np.all(column == nominal[j]), name
    assert set(parameters.NAMES) - set(robustness.UNCERTAIN) == {"g", "n"}


@pytest.mark.parametrize("scenario", robustness.STUDY_SCENARIOS)
def test_without_mismatch_and_sensor_errors_every_sample_is_the_nominal_run(scenario):
    study = robustness.run_study(RobustnessSettings(runs=3, scenarios=(scenario,), **CLEAN))
    np.testing.assert_array_equal(study.plants, np.tile(study.nominal, (3, 1)))
    for controller in runtime.CONTROLLERS:
        nominal = scenarios.simulate(scenario, controller, "exact", engine="c")
        m = nominal.metrics
        records = study.select(controller, scenario)
        assert [r.sample for r in records] == [0, 1, 2]
        for r in records:
            assert r.upright and r.fell_at is None
            assert r.settling_time == m["settling_time"]
            assert r.steady_state_error == m["steady_state_error"]
            assert r.peak_voltage == m["peak_voltage"]
            assert r.rms_error == metrics.rms(nominal.tracked)


def test_the_sensors_change_the_runs_but_the_plant_only_with_mismatch(small):
    sensors_only = robustness.run_study(dataclasses.replace(SMALL, mismatch=0.0))
    np.testing.assert_array_equal(sensors_only.plants, np.tile(small.nominal, (8, 1)))
    peaks = {r.peak_voltage for r in sensors_only.records if r.scenario == "balance"}
    assert len(peaks) > 2  # the noise differs from sample to sample
    assert sensors_only.sensor_seeds == small.sensor_seeds  # same noise, other plants


def test_the_summary_is_counted_from_the_records(small):
    rows = robustness.summary_table(small)
    assert [(r["scenario"], r["controller"]) for r in rows] == [
        (s, c) for s in SMALL.scenarios for c in SMALL.controllers
    ]
    for row in rows:
        runs = small.select(row["controller"], row["scenario"])
        assert row["runs"] == len(runs) == SMALL.runs
        assert row["upright"] == sum(r.upright for r in runs) / SMALL.runs
        assert row["settled"] == sum(r.settled for r in runs) / SMALL.runs
        peaks = [r.peak_voltage for r in runs if r.upright]
        assert row["peak_voltage_p100"] == max(peaks)
        assert row["peak_voltage_p50"] == np.median(peaks)
        settled = [r.settling_time for r in runs if r.settled]
        if settled:
            assert min(settled) <= row["settling_time_p5"] <= row["settling_time_p50"]
            assert row["settling_time_p95"] <= max(settled)
    # settled: upright, and in the band before the steady-state window (last 10 %)
    for r in small.records:
        window = 0.9 * (scenarios.DURATION[r.scenario] - runtime.DEFAULT_SAMPLE_PERIOD)
        assert r.settled == (
            r.upright and r.settling_time is not None and r.settling_time <= window
        )


def test_a_fall_has_no_settling_time_or_errors():
    settings = RobustnessSettings(runs=12, mismatch=0.6, controllers=("backstepping",))
    study = robustness.run_study(settings)
    fallen = [r for r in study.records if not r.upright]
    assert fallen  # ±60 % is more than the backstepping law survives in every sample
    for r in fallen:
        assert 0 < r.fell_at < scenarios.DURATION[r.scenario]
        assert not r.settled and r.settling_time is None
        assert r.steady_state_error is None and r.rms_error is None
        assert r.peak_voltage > 0


def test_the_figures_count_whole_runs_and_say_when_a_panel_is_empty(tall_generated):
    # On the tall robot the backstepping law falls on every sine run and LQR never settles.
    settings = RobustnessSettings(runs=20, scenarios=("sine",))
    study = robustness.run_study(settings, directory=tall_generated)
    fig = robustness.figure(study, "sine")
    settling, error, peak = fig.axes
    assert [t.get_text() for t in settling.texts] == ["no data: no run settled"]
    assert list(settling.get_xticks()) == [] and list(settling.get_yticks()) == []
    upright = sum(r.upright for r in study.records)
    for ax in (error, peak):
        assert len(ax.texts) == 0
        ticks = ax.get_yticks()
        assert np.array_equal(ticks, np.round(ticks))  # counts of runs
        heights = sum(bar.get_height() for bar in ax.patches)
        assert heights == upright
    fig.canvas.draw()
    for ax in fig.axes:  # readable: the tick labels of an axis do not overlap
        for which in ("x", "y"):
            ticks = getattr(ax, f"get_{which}ticklabels")(minor=False)
            boxes = [t.get_window_extent() for t in ticks if t.get_text() and t.get_visible()]
            minor = getattr(ax, f"get_{which}ticklabels")(minor=True)
            boxes += [t.get_window_extent() for t in minor if t.get_text() and t.get_visible()]
            overlapping = [(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1 :]
                           if a.overlaps(b)]  # fmt: skip
            assert overlapping == [], (ax.get_xlabel(), which)


@pytest.mark.parametrize(
    "change, field",
    [
        ({"runs": 0}, "runs"),
        ({"runs": 2.5}, "runs"),
        ({"seed": -1}, "seed"),
        ({"mismatch": 1.0}, "mismatch"),
        ({"mismatch": -0.1}, "mismatch"),
        ({"mismatch": float("nan")}, "mismatch"),
        ({"gyro_noise": -0.01}, "gyro_noise"),
        ({"encoder_counts": 0}, "encoder_counts"),
        ({"delay": -1}, "delay"),
        ({"controllers": ("pid",)}, "controllers"),
        ({"controllers": ()}, "controllers"),
        ({"scenarios": ("xy",)}, "scenarios"),
        ({"plant": "toy"}, "plant"),
        ({"gains": {"pid": ([1.0] * 4, [1.0] * 2)}}, "gains"),
    ],
)
def test_invalid_settings_name_the_field(change, field):
    with pytest.raises(ValueError, match=field):
        RobustnessSettings(**change)


def test_threads_must_be_positive():
    with pytest.raises(ValueError, match="threads"):
        robustness.run_study(SMALL, threads=0)


def test_the_cli_prints_the_table_and_json(capsys, tmp_path):
    argv = ["robustness", "--runs", "4", "--seed", "3", "--threads", "2"]
    assert cli.main([*argv, "--plot", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    table = [line for line in out.splitlines() if line.startswith("| ")]
    assert len(table) == 1 + len(runtime.CONTROLLERS) * len(robustness.STUDY_SCENARIOS)
    expected = robustness.run_study(RobustnessSettings(runs=4, seed=3))
    assert out == robustness.markdown(expected)
    for scenario in robustness.STUDY_SCENARIOS:
        (written,) = tmp_path.glob(f"robustness_{scenario}_*.png")
        assert written.stat().st_size > 10_000
    # Another study's figures go beside these, not over them.
    assert cli.main([*argv, "--mismatch", "0.1", "--plot", str(tmp_path)]) == 0
    capsys.readouterr()
    assert len(list(tmp_path.glob("robustness_balance_*.png"))) == 2

    assert cli.main([*argv, "--json", "--encoder-counts", "0"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["settings"]["encoder_counts"] is None and data["settings"]["runs"] == 4
    assert len(data["runs"]) == 4 * 2 * 2 and len(data["summary"]) == 4
    clean = robustness.run_study(RobustnessSettings(runs=4, seed=3, encoder_counts=None))
    assert data["summary"] == robustness.summary_table(clean)


@pytest.mark.parametrize(
    "argv, culprit",
    [
        (["--runs", "0"], "runs"),
        (["--mismatch", "1.5"], "mismatch"),
        (["--gyro-noise", "-1"], "gyro_noise"),
        (["--delay", "-1"], "delay"),
        (["--threads", "0"], "threads"),
    ],
)
def test_the_cli_rejects_bad_input(argv, culprit, capsys):
    assert cli.main(["robustness", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and culprit in err


@pytest.mark.slow
def test_a_sample_mujoco_cannot_model_is_left_out_and_counted(tmp_path):
    """Perturbed independently, a box's three inertias are mostly no rigid body's."""
    require("mujoco", MUJOCO_INSTALL)
    from twr_symbolic.codegen.regenerate import regenerate
    from twr_symbolic.physics import mjcf

    folder = tmp_path / "generated"
    regenerate(parameters.load("box"), folder, log=lambda line: None)
    settings = RobustnessSettings(runs=6, plant="mujoco", scenarios=("balance",))
    study = robustness.run_study(settings, directory=folder)
    names = study.parameter_order
    rigid = []
    for plant in study.plants:  # which samples are rigid bodies, asked of the model itself
        try:
            mjcf.inertias(parameters.from_mapping(dict(zip(names, plant))))
            rigid.append(True)
        except mjcf.ModelError:
            rigid.append(False)
    assert 0 < rigid.count(False) < len(rigid)
    assert study.left_out == tuple(i for i, ok in enumerate(rigid) if not ok)
    assert {r.sample for r in study.records} == {i for i, ok in enumerate(rigid) if ok}
    row = robustness.summary_table(study)[0]
    assert row["runs"] == rigid.count(True)
    assert f"{rigid.count(False)} of 6 samples are left out" in robustness.markdown(study)
    assert study.to_json()["left_out"] == list(study.left_out)
