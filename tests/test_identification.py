"""Identification: a robot's log, what it determines, and the fit from a guess to the truth.

The "real" robot is ``table-i`` (another J_phi, a floor friction), simulated with the
default sensors under the excitation; the fit starts from ``paper``. Independent
references: the lumped plant's own scaling symmetry (SymPy), the truth's lumped
parameters (the generated k(p)), and the noise the log was simulated with.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from twr_symbolic import cli, generated, parameters, runtime
from twr_symbolic.identification import identify
from twr_symbolic.model.identifiability import identifiability
from twr_symbolic.model.lumped import lumped_plant
from twr_symbolic.runtime import cloop
from twr_symbolic.runtime import log as logs
from twr_symbolic.studies import scenarios

TRUTH, GUESS = "table-i", "paper"


def _log(duration: float, scenario: str = "excitation", seed: int = 3) -> logs.Log:
    truth = parameters.load(TRUTH)
    settings = runtime.LoopSettings(
        controller="lqr", estimator="kalman", sensors=runtime.Sensors(seed=seed)
    )
    n = round(duration / settings.sample_period)
    t = np.arange(n) * settings.sample_period
    yd, phid = scenarios.references(scenario, t, generated.robot().as_dict())
    run = cloop.run(np.zeros(6), yd, phid, settings, truth, runtime.controller_gains("lqr"))
    assert run.status == "ok"
    return logs.from_run(run, settings, generated.parameter_vector(truth), parameters=GUESS)


@pytest.fixture(scope="module")
def excitation_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "excitation.csv"
    logs.write(path, _log(8.0))
    return path


# --- the log -------------------------------------------------------------------------


def test_a_log_reads_back_as_it_was_written(tmp_path):
    log = _log(1.0, "sine")
    back = logs.read(logs.write(tmp_path / "run.csv", log))
    np.testing.assert_array_equal(back.counts, log.counts)
    np.testing.assert_array_equal(back.imu, log.imu)  # repr: every bit
    np.testing.assert_array_equal(back.v, log.v)
    assert back.sensors == log.sensors and back.sample_period == 0.001
    # The readings are the sensors' model: at rest upright the accelerometer reads +g.
    assert abs(np.median(back.imu[:20, 2]) - 9.81) < 0.05


def _bad(tmp_path, edit) -> str:
    good = (tmp_path / "good.csv").read_text().splitlines()
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(edit(good)) + "\n")
    with pytest.raises(logs.LogError) as caught:
        logs.read(path)
    return str(caught.value)


def test_bad_logs_get_one_clear_message(tmp_path):
    logs.write(tmp_path / "good.csv", _log(1.0, "sine"))
    header = 7  # the line of the column names
    cases = {
        "not a twr-symbolic log": lambda lines: lines[1:],
        "the metadata lack sample_period": lambda lines: [line for line in lines
                                                          if "sample_period" not in line],
        "missing gyro_y [rad/s]": lambda lines: [
            *lines[:header], lines[header].replace("gyro_y [rad/s]", "gyro [rad/s]"),
            *lines[header + 1:]],
        "sample 3 (t = 0.002000): acc_x not finite": lambda lines: [
            *lines[:header + 3], ",".join([*lines[header + 3].split(",")[:6], "nan",
                                           lines[header + 3].split(",")[7]]),
            *lines[header + 4:]],
        "a fit needs at least 500": lambda lines: lines[:header + 100],
        "the times must step by the sample period 0.002 s": lambda lines: [
            line.replace("0.001", "0.002") if line.startswith("# sample_period") else line
            for line in lines],
        "encoder counts must be whole": lambda lines: [
            *lines[:header + 1], lines[header + 1].replace(",", ",", 2).split(",")[0] + ","
            + ",".join([*lines[header + 1].split(",")[1:3], "0.5",
                        *lines[header + 1].split(",")[4:]]), *lines[header + 2:]],
    }  # fmt: skip
    for expected, edit in cases.items():
        assert expected in _bad(tmp_path, edit), expected


def test_a_log_that_does_not_excite_is_refused(tmp_path):
    log = _log(1.0, "sine")
    still = logs.Log(**{**log.__dict__, "v": np.zeros_like(log.v),
                        "counts": np.zeros_like(log.counts)})  # fmt: skip
    logs.write(tmp_path / "still.csv", still)
    with pytest.raises(identify.InputError, match="does not excite"):
        identify.identify(tmp_path / "still.csv", parameters.load(GUESS))
    stuck = logs.Log(**{**log.__dict__, "v": np.full_like(log.v, log.v_max)})
    logs.write(tmp_path / "stuck.csv", stuck)
    with pytest.raises(identify.InputError, match="at ±v_max in 100% of the samples"):
        identify.identify(tmp_path / "stuck.csv", parameters.load(GUESS))


# --- what a log determines ------------------------------------------------------------


def test_the_exact_plant_is_blind_to_its_lumped_parameters_scaled_together():
    """Symbolically: every k times 2 gives the same ẋ (the rank analysis's null space)."""
    model = lumped_plant("exact")
    scaled = model.state_derivative.xreplace({k: 2 * k for k in model.symbols})
    assert sp.simplify(scaled - model.state_derivative) == sp.zeros(6, 1)
    result = identifiability(parameters.load(GUESS).as_dict())
    assert result.lumped_rank == len(model.symbols) - 1
    np.testing.assert_allclose(np.abs(result.lumped_null), 1.0)  # all of k, together


def test_the_analysis_fits_what_a_log_can_tell_apart_and_says_why_not_the_rest(excitation_log):
    result = identifiability(parameters.load(GUESS).as_dict())
    assert set(result.fitted) == {"K_t", "K_b", "L", "J_psi", "J_phi", "J_w", "f_w", "J_m"}
    reasons = dict(result.fixed)
    # f_m enters only as K_b K_t n / R_m + f_m: it moves the robot as K_b does.
    assert reasons["f_m"] == "it changes the motion only as K_b does"
    assert reasons["M"] == "measured"
    with pytest.raises(identify.InputError, match=r"cannot fit f_m from a log \(f_m: it changes"):
        identify.identify(excitation_log, parameters.load(GUESS), free=["J_phi", "f_m"])


# --- the fit --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fitted(excitation_log):
    analysis, result, log = identify.identify(excitation_log, parameters.load(GUESS))
    return analysis, result, log


@pytest.mark.slow
def test_the_fit_recovers_the_combinations_the_log_determines(fitted):
    """From paper to table-i on 8 s of the excitation: every combination determined to
    better than ±10 % lies within 2 % of the truth, the 95 % intervals cover it (all
    but one at most), and the residuals are the sensors' own noise."""
    _, result, _ = fitted
    p_true = generated.parameter_vector(parameters.load(TRUTH))
    k_true = np.array(generated.load("twr_lumped_parameters_exact")(p_true)).ravel()
    truth = k_true[result.ratio_indices] / k_true[result.reference]
    interval = result.ratio_interval()
    width = (interval[:, 1] - interval[:, 0]) / 2 / result.ratios()
    determined = width < identify.WEAK
    assert determined.sum() >= 9
    np.testing.assert_array_less(np.abs(result.ratios() / truth - 1)[determined], 0.02)
    covered = (interval[:, 0] <= truth * (1 + 1e-12)) & (truth <= interval[:, 1] * (1 + 1e-12))
    assert covered.sum() >= len(truth) - 1  # 95 % intervals: one miss in ten is chance
    np.testing.assert_allclose(result.residual_rms, 1.0, atol=0.05)
    # The yaw inertia, 6x the guess's: found within 2 %.
    j_phi = result.estimate[result.names.index("J_phi")]
    assert abs(j_phi / parameters.load(TRUTH).J_phi - 1) < 0.02


@pytest.mark.slow
def test_identify_writes_a_file_that_regenerates(tmp_path, capsys):
    """The command on 2 s of the excitation, fitting the yaw inertia and the floor's
    friction (what the guess gets wrong in yaw): the report, the progress,
    and a parameter file that regenerates with the fitted J_phi."""
    log = logs.write(tmp_path / "run.csv", _log(2.0))
    out = tmp_path / "fitted.toml"
    argv = ["identify", "--log", str(log), "--output", str(out), "--free", "J_phi,f_w"]
    assert cli.main(argv) == 0
    printed = capsys.readouterr()
    assert "| J_phi | 0.00106 |" in printed.out and "iteration" in printed.err
    fitted_robot = parameters.load(out)
    assert abs(fitted_robot.J_phi / parameters.load(TRUTH).J_phi - 1) < 0.05
    assert fitted_robot.K_t == parameters.load(GUESS).K_t  # not fitted: the guess's
    folder = tmp_path / "generated"
    regenerate = subprocess.run(
        [sys.executable, "-m", "twr_symbolic", "regenerate", "--params", str(out),
         "--generated", str(folder)], capture_output=True, text=True,
    )  # fmt: skip
    assert regenerate.returncode == 0, regenerate.stderr
    assert generated.robot(folder).J_phi == fitted_robot.J_phi


def test_identify_refuses_bad_input_in_one_line(tmp_path, capsys):
    log = tmp_path / "short.csv"
    logs.write(log, _log(0.3, "sine"))
    assert cli.main(["identify", "--log", str(log), "--output", str(tmp_path / "f.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a fit needs at least 500" in err
    assert not (tmp_path / "f.toml").exists()
    assert cli.main(["simulate", "--write-log", str(tmp_path / "x.csv")]) == 2
    assert "--write-log needs --estimator" in capsys.readouterr().err
