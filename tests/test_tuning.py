"""Tuning over the robot's uncertainty: the distribution as data, the search, its file."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twr_symbolic import cli, generated, layout, runtime
from twr_symbolic.studies import robustness, scenarios, uncertainty
from twr_symbolic.studies.tuning import report, search
from twr_symbolic.studies.uncertainty import Spread, Uncertainty, UncertaintyError

UNCERTAIN = [name for name in layout.PARAMETERS if name not in ("g", "n")]


def test_the_mismatch_draws_the_robustness_studys_robots():
    """Robot i: the i-th child of SeedSequence(seed), one uniform u per parameter but g
    and n in the layout's order, factor 1 + δ u, then the sensors' seed."""
    nominal = scenarios.design_parameters()
    drawn = Uncertainty.mismatch(0.2).draw(5, 11)
    for i, child in enumerate(np.random.SeedSequence(11).spawn(5)):
        rng = np.random.default_rng(child)
        u = rng.uniform(-1, 1, len(UNCERTAIN))
        expected = dict(nominal)
        for name, value in zip(UNCERTAIN, u):
            expected[name] = nominal[name] * (1 + 0.2 * value)
        np.testing.assert_array_equal(drawn.plants(nominal)[i], list(expected.values()))
        assert drawn.sensor_seeds[i] == int(rng.integers(2**63))
    plants, seeds = robustness.draw_samples(robustness.RobustnessSettings(runs=5, seed=11), nominal)
    np.testing.assert_array_equal(plants, drawn.plants(nominal))
    assert seeds == list(drawn.sensor_seeds)


def test_each_distribution_has_its_stated_spread():
    """Over 20 000 draws: uniform ±0.2 has std 0.2/√3; normal σ 0.1 cut at ±3σ has std
    0.1 × 0.98653 (the truncated normal's); log-normal σ 0.3 has log std 0.3."""
    n = 20_000
    u = np.random.default_rng(1).uniform(-1, 1, n)
    assert np.std(Spread("uniform", 0.2).factor(u)) == pytest.approx(0.2 / math.sqrt(3), rel=0.02)
    normal = Spread("normal", 0.1).factor(u)
    assert normal.min() >= 0.7 - 1e-12 and normal.max() <= 1.3 + 1e-12
    assert np.std(normal) == pytest.approx(0.1 * 0.98653, rel=0.03)
    assert np.std(np.log(Spread("lognormal", 0.3).factor(u))) == pytest.approx(0.3, rel=0.03)


def test_a_file_gives_each_parameter_its_spread_and_the_loop_its_ranges(tmp_path):
    fitted = tmp_path / "fitted.toml"
    fitted.write_text(
        'preset = "paper"\n[fit.estimates]\nK_t = { estimate = 0.3, interval = [0.29, 0.31] }\n'
    )
    path = tmp_path / "robots.toml"
    path.write_text(
        "[parameters]\nspread = 0.1\nexact = ['M', 'R']\nJ_psi = 0.3\n"
        "L = { distribution = 'normal', spread = 0.05 }\nfrom_fit = 'fitted.toml'\n"
        "[loop]\ndelay = [1, 3]\nv_max = [7.0, 8.0]\n"
    )
    robots = uncertainty.load(path)
    spreads = robots.parameters
    assert "M" not in spreads and "R" not in spreads
    assert spreads["m"] == Spread("uniform", 0.1) and spreads["J_psi"] == Spread("uniform", 0.3)
    assert spreads["L"] == Spread("normal", 0.05)
    assert spreads["K_t"] == Spread("lognormal", math.log(0.31 / 0.29) / (2 * 1.959963984540054))
    drawn = robots.draw(300, 2)
    assert set(drawn.delays) == {1, 2, 3}
    assert all(7.0 <= v <= 8.0 for v in drawn.v_max)
    column = UNCERTAIN.index("M")
    assert np.all(drawn.factors[:, column] == 1.0)


@pytest.mark.parametrize(
    ("text", "culprit"),
    [
        ("[parameters]\nspread = -0.1\n", "spread must be >= 0"),
        ("[parameters]\ndistribution = 'normal'\nspread = 0.4\n", "below 1/3"),
        ("[parameters]\nJ_psi = { spread = 0.1, shape = 2 }\n", "unknown key 'shape'"),
        ("[parameters]\ng = 0.1\n", "unknown key 'g'"),
        ("[robot]\n", "unknown table 'robot'"),
        ("[loop]\ndelay = [3, 1]\n", "low above high"),
        ("[loop]\ndelay = 1.5\n", "integer"),
        ("[parameters]\nfrom_fit = 'plain.toml'\n", "no [fit.estimates]"),
        ("[parameters\n", "not valid TOML"),
    ],
)
def test_a_bad_uncertainty_is_one_message_naming_it(tmp_path, text, culprit):
    (tmp_path / "plain.toml").write_text('preset = "paper"\n')
    path = tmp_path / "robots.toml"
    path.write_text(text)
    with pytest.raises(UncertaintyError) as caught:
        uncertainty.load(path)
    assert culprit in str(caught.value) and str(path) in str(caught.value)


def test_the_cli_refuses_a_bad_uncertainty_with_exit_2(tmp_path, capsys):
    path = tmp_path / "robots.toml"
    path.write_text("[parameters]\nspread = 1.5\n")
    out = tmp_path / "tuned.toml"
    assert cli.main(["tune", "--uncertainty", str(path), "--output", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "spread must be >= 0 and below 1" in err[0]
    assert not out.exists()


def test_the_lqr_candidate_at_the_start_is_the_recorded_design():
    """log q = 0 (Q = I, R = 1): the Riccati solve gives the K regeneration recorded."""
    candidates = search._candidates("lqr", None)
    (K, yaw), design = candidates.gains(candidates.default)
    recorded_K, recorded_yaw = runtime.controller_gains("lqr")
    np.testing.assert_array_equal(K, recorded_K)
    np.testing.assert_array_equal(yaw, recorded_yaw)
    assert design == {"lqr_q": [1.0] * 4, "lqr_r": 1.0}


def test_the_score_counts_falls_first_then_settling_then_the_peak():
    rows = [{"upright": 0.9, "settled": 0.5, "peak_voltage_p95": 4.0},
            {"upright": 1.0, "settled": 1.0, "peak_voltage_p95": None}]  # fmt: skip
    expected = ((0.1 + 0.05 + 0.01 * 0.5) + (0 + 0 + 0.01 * 1.0)) / 2
    assert search.score(rows, 8.0) == pytest.approx(expected, abs=1e-15)


def test_the_wilson_interval():
    """The 95 % Wilson interval of 990 of 1000: the shares p whose normal test accepts
    990, the roots of (0.99 − p)² = z² p (1 − p) / 1000."""
    z2, n, share = 1.959963984540054**2, 1000, 0.99
    roots = np.sort(np.roots([1 + z2 / n, -(2 * share + z2 / n), share**2]))
    np.testing.assert_allclose(search.wilson(share, n), roots, rtol=1e-12)


@pytest.fixture(scope="module")
def small_tuning():
    settings = search.TuneSettings(robots=20, held_out=40, generations=2, seed=3)
    return settings, search.tune(settings)


@pytest.mark.slow
def test_a_tuning_is_no_worse_than_the_default_and_reproducible(small_tuning):
    settings, result = small_tuning
    assert result.tuned.score <= result.default.score
    for tuned, default in zip(result.tuned.rows, result.default.rows):
        assert tuned["upright"] >= default["upright"]
    # The tuned gains on the tuning robots: the study of those gains, run on its own.
    again = robustness.run_study(settings.study(settings.robots, settings.seed, result.tuned.gains))
    assert tuple(robustness.summary_table(again)) == result.tuned.rows
    assert len(result.progress) == 2 and result.held_out_tuned.rows[0]["runs"] == 40


@pytest.mark.slow
def test_the_tuned_file_regenerates_with_the_tuned_gains(small_tuning, tmp_path):
    _, result = small_tuning
    path = tmp_path / "tuned.toml"
    path.write_text(report.robot_file(result))
    folder = tmp_path / "generated"
    assert cli.main(["regenerate", "--params", str(path), "--generated", str(folder)]) == 0
    pitch, yaw = runtime.controller_gains("backstepping", folder)
    np.testing.assert_allclose(pitch, result.tuned.gains[0], rtol=1e-15)
    np.testing.assert_allclose(yaw, result.tuned.gains[1], rtol=1e-15)
    assert generated.robot(folder).as_dict() == generated.robot().as_dict()
    assert "tuned" in report.text(result) and "held out (40)" in report.text(result)


def test_a_design_table_with_an_unknown_key_is_refused(tmp_path, capsys):
    path = tmp_path / "robot.toml"
    path.write_text('preset = "paper"\n[design]\npitch_gain = [1, 2, 3, 4]\n')
    folder = tmp_path / "generated"
    assert cli.main(["regenerate", "--params", str(path), "--generated", str(folder)]) == 2
    assert "[design] unknown key 'pitch_gain'" in capsys.readouterr().err
    assert not folder.exists()
