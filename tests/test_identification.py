"""Identification: a robot's log, what it determines, and the fit from a guess to the truth.

The "real" robot is ``table-i`` (another J_phi, a floor friction), simulated with the
default sensors under the excitation; the fit starts from ``paper`` with the truth's g
(what a builder measures is held, and the two presets' g differ: 9.81 and 9.8). Independent
references: the lumped plant's own scaling symmetry (SymPy), the truth's lumped
parameters (the generated k(p)), and the noise the log was simulated with.
"""

from __future__ import annotations

import dataclasses
import hashlib
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from helpers import MUJOCO_INSTALL, c_demo_settings, interruptible, require

from twr_symbolic import cli, generated, parameters, runtime
from twr_symbolic.identification import fit, identify
from twr_symbolic.model.identifiability import identifiability
from twr_symbolic.model.lumped import lumped_plant
from twr_symbolic.runtime import cloop
from twr_symbolic.runtime import log as logs
from twr_symbolic.sensor_settings import SensorSettings
from twr_symbolic.studies import scenarios

TRUTH, GUESS = "table-i", "paper"
ROOT = Path(__file__).resolve().parents[1]


def _log(duration: float, scenario: str = "excitation", seed: int = 3, robot=None) -> logs.Log:
    truth = parameters.load(TRUTH) if robot is None else robot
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
    logs.write(path, _log(6.0))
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
        "the time goes backwards (or stands still) from sample 4 to 5": lambda lines: [
            *lines[:header + 5], "0.001" + lines[header + 5][lines[header + 5].index(","):],
            *lines[header + 6:]],
        "encoder counts must be whole": lambda lines: [
            *lines[:header + 1], lines[header + 1].replace(",", ",", 2).split(",")[0] + ","
            + ",".join([*lines[header + 1].split(",")[1:3], "0.5",
                        *lines[header + 1].split(",")[4:]]), *lines[header + 2:]],
    }  # fmt: skip
    for expected, edit in cases.items():
        assert expected in _bad(tmp_path, edit), expected


def test_a_log_that_does_not_excite_is_refused(tmp_path):
    log = _log(1.0, "sine")
    cases = {
        "the voltages never change (v_l 0 V, v_r 0 V throughout)": {
            "v": np.zeros_like(log.v), "counts": np.zeros_like(log.counts)},
        # Pushed by hand, the motors held at a constant voltage:
        "the voltages never change (v_l 1.5 V, v_r 1.5 V throughout)": {
            "v": np.full_like(log.v, 1.5)},
        "the robot does not move (the encoders span 0 counts)": {
            "counts": np.zeros_like(log.counts)},
        "at ±v_max in 100% of the samples": {"v": np.full_like(log.v, log.v_max)},
        # On its side: gravity along the body's x axis, the wheels turning freely.
        "the robot lies on the floor (tilted over 69° by its accelerometer in 100% of the "
        "samples)": {"imu": np.column_stack([log.imu[:, 0], np.full(log.n, -9.81),
                                             np.full(log.n, 0.3)])},
    }  # fmt: skip
    for expected, edits in cases.items():
        logs.write(tmp_path / "bad.csv", logs.Log(**{**log.__dict__, **edits}))
        with pytest.raises(identify.InputError) as caught:
            identify.identify(tmp_path / "bad.csv", parameters.load(GUESS))
        assert expected in str(caught.value), (expected, str(caught.value))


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


def _guess() -> parameters.Parameters:
    """The paper preset with the measured g: the truth's."""
    return parameters.load(GUESS).replace(g=parameters.load(TRUTH).g)


@pytest.fixture(scope="module")
def fitted(excitation_log):
    analysis, result, log = identify.identify(excitation_log, _guess())
    return analysis, result, log


@pytest.mark.slow
def test_the_fit_recovers_the_combinations_the_log_determines(fitted):
    """From paper to table-i on 6 s of the excitation: every combination but the motor
    inertia's lies within 2 % of the truth; that one (2 J_m n², seen only as 1 % of the
    pitch-wheel coupling) is the least determined; the 95 % intervals cover the truth
    (all but one at most), and the residuals are the sensors' own noise."""
    _, result, _ = fitted
    p_true = generated.parameter_vector(parameters.load(TRUTH))
    k_true = np.array(generated.load("twr_lumped_parameters_exact")(p_true)).ravel()
    truth = k_true[result.ratio_indices] / k_true[result.reference]
    interval = result.ratio_interval()
    width = (interval[:, 1] - interval[:, 0]) / 2 / result.ratios()
    weakest = int(np.argmax(width))
    assert result.k_names[result.ratio_indices[weakest]] == "k_3"
    others = np.arange(len(truth)) != weakest
    np.testing.assert_array_less(np.abs(result.ratios() / truth - 1)[others], 0.02)
    covered = (interval[:, 0] <= truth * (1 + 1e-12)) & (truth <= interval[:, 1] * (1 + 1e-12))
    assert covered.sum() >= len(truth) - 1  # 95 % intervals: one miss in ten is chance
    np.testing.assert_allclose(result.residual_rms, 1.0, atol=0.05)
    analysis, _, log = fitted
    assert "Warning" not in identify.report(analysis, result, log, "run.csv")
    poor = dataclasses.replace(result, residual_rms=np.array([2.5, 1.0, 1.0, 1.0, 1.0]))
    assert (
        "Warning: the residuals are over 2 times the noise in gyro_y: the model does not "
        "explain this log" in identify.report(analysis, poor, log, "run.csv")
    )
    # The yaw inertia, 6x the guess's: found within 2 %.
    j_phi = result.estimate[result.names.index("J_phi")]
    assert abs(j_phi / parameters.load(TRUTH).J_phi - 1) < 0.02


@pytest.mark.slow
def test_the_motor_inertias_ratio_is_not_biased_over_seeds():
    """The motor inertia's combination k_3 / k_9 (2 J_m n², about 1 % of the pitch-wheel
    coupling) once came out 7-16 % low on the toolkit's own logs. Over 8 seeded 3 s logs
    from the paper guess its mean error is within 2.5 standard errors of 0 (no bias
    beyond the noise: each fit's own 95 % half-width is about 12 %), and its interval
    holds the truth in at least 6 of the 8."""
    lumped = generated.load("twr_lumped_parameters_exact")
    k_true = np.array(lumped(generated.parameter_vector(parameters.load(TRUTH)))).ravel()
    errors, covered = [], []
    with tempfile.TemporaryDirectory() as folder:
        for seed in range(8):
            path = logs.write(Path(folder) / f"{seed}.csv", _log(3.0, seed=1000 + seed))
            _, result, _ = identify.identify(path, _guess())
            j = result.ratio_indices.index(result.k_names.index("k_3"))
            truth = k_true[2] / k_true[result.reference]
            errors.append(result.ratios()[j] / truth - 1)
            low, high = result.ratio_interval()[j]
            covered.append(low <= truth <= high)
    assert abs(np.mean(errors)) < 2.5 * np.std(errors, ddof=1) / np.sqrt(len(errors)), errors
    assert sum(covered) >= 6, errors


@pytest.mark.slow
def test_a_parameter_the_log_does_not_excite_keeps_the_guess(tmp_path):
    """On the pitch-only sine nothing turns the robot: the yaw inertia is not excited,
    so it is held at the guess and the pitch inertia and the floor friction fitted
    again; the report says so, and the parameter file has the guess's yaw inertia and
    the fitted pitch inertia."""
    path = logs.write(tmp_path / "sine.csv", _log(1.0, "sine"))
    analysis, result, log = identify.identify(path, _guess(), free=("J_psi", "J_phi", "f_w"))
    assert result.held == ("J_phi",) and result.names == ("J_psi", "f_w")
    assert abs(result.estimate[0] / parameters.load(TRUTH).J_psi - 1) < 0.02
    shown = identify.report(analysis, result, log, path)
    assert "Not excited by this log: J_phi" in shown and "the others fitted again" in shown
    text = identify.parameter_file(result, path)
    written = parameters.load(identify.write(tmp_path / "fitted.toml", text))
    assert written.J_phi == _guess().J_phi and written.J_psi == result.estimate[0]
    assert "not excited by the log: J_phi" in text


@pytest.mark.slow
def test_an_unexcited_parameter_brings_its_uncertainty_into_the_others_intervals(tmp_path):
    """On 2 s of the pitch-only sine neither the yaw inertia nor the wheels' are excited:
    both are held at the guess; the wheels' moves the pitch parameters, so its first
    fit's uncertainty (capped at 100 %) widens their intervals, and the report says so.
    The yaw inertia moves nothing here (nothing turns) and brings nothing."""
    path = logs.write(tmp_path / "sine.csv", _log(2.0, "sine"))
    analysis, result, log = identify.identify(path, _guess())
    assert set(result.held) == {"J_phi", "J_w"}
    assert result.held_std == {"J_w": identify.UNEXCITED_STD}
    assert "J_w ±100 % (not excited: the first fit's)" in identify.report(
        analysis, result, log, path)  # fmt: skip
    plain = fit.fit(logs.read(path), _guess(), result.names, start=result.values)
    widened = result.std / plain.std
    assert np.all(widened >= 1 - 1e-6) and widened.max() > 1.5, dict(zip(result.names, widened))


USER_ROBOT = """# A user's robot: the paper's, with its own roll and diametral inertias and L
preset = "paper"

[parameters]
g = 9.8
L = 0.075
J_roll = 0.00117
J_wd = 1.3e-05

[timing]
sample_period = 0.001
"""


@pytest.mark.slow
def test_identify_writes_a_file_that_keeps_the_users_values_and_regenerates(tmp_path, capsys):
    """The command on 2 s of the excitation from a user's file, fitting the yaw inertia
    and the floor's friction: the written file gives every value, the user's J_roll,
    J_wd and L exactly as given (no preset's rule derives them again), the fitted J_phi,
    the fit's statistics in ``[fit]`` (the estimates with their intervals, the log's
    SHA-256, the sensors it was read with); it regenerates with the fitted J_phi."""
    log = logs.write(tmp_path / "run.csv", _log(2.0))
    guess_file = tmp_path / "mine.toml"
    guess_file.write_text(USER_ROBOT)
    out = tmp_path / "fitted.toml"
    argv = ["identify", "--log", str(log), "--params", str(guess_file), "--output", str(out),
            "--free", "J_phi,f_w"]  # fmt: skip
    assert cli.main(argv) == 0
    printed = capsys.readouterr()
    assert "| J_phi | 0.00106 |" in printed.out and "iteration" in printed.err
    fitted_robot = parameters.load(out)
    assert (fitted_robot.J_roll, fitted_robot.J_wd, fitted_robot.L) == (0.00117, 1.3e-05, 0.075)
    # Held at the user's values, L and J_roll (the truth's are 0.072 and 0.00636) are
    # absorbed by the fitted yaw inertia: 5.5 % off the truth's.
    assert abs(fitted_robot.J_phi / parameters.load(TRUTH).J_phi - 1) < 0.1
    mine = parameters.load(guess_file)
    assert [getattr(fitted_robot, n) for n in parameters.NAMES if n not in ("J_phi", "f_w")] == [
        getattr(mine, n) for n in parameters.NAMES if n not in ("J_phi", "f_w")]  # fmt: skip
    statistics = identify.read_fit(out)
    assert statistics["log_sha256"] == hashlib.sha256(log.read_bytes()).hexdigest()
    assert statistics["status"] == "converged" and statistics["fitted"] == ["J_phi", "f_w"]
    low, high = statistics["estimates"]["J_phi"]["interval"]
    assert low < fitted_robot.J_phi < high
    assert statistics["log_sensors"]["encoder_counts"] == logs.read(log).encoder_counts
    folder = tmp_path / "generated"
    assert cli.main(["regenerate", "--params", str(out), "--generated", str(folder)]) == 0
    assert generated.robot(folder).J_phi == fitted_robot.J_phi
    assert generated.robot(folder).J_roll == 0.00117


@pytest.fixture(scope="module")
def long_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("long") / "long.csv"
    logs.write(path, _log(12.0))
    return path


def _running_identify(log, out, *extra):
    """``identify`` in its own process, once it has started iterating."""
    process = interruptible(
        [sys.executable, "-m", "twr_symbolic", "identify", "--log", str(log), "--output",
         str(out), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    lines = []
    for line in process.stderr:
        lines.append(line)
        if "iteration" in line:
            return process, lines
    raise AssertionError("identify never iterated: " + "".join(lines))


@pytest.mark.slow
@pytest.mark.parametrize("signal_number", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_fit_writes_nothing_and_exits_130_or_143(long_log, tmp_path,
                                                                signal_number):  # fmt: skip
    """Ctrl-C or SIGTERM in the middle of the iterations: the fit stops, the command
    says so in one line, writes nothing and exits 130 (143)."""
    out = tmp_path / "fitted.toml"
    process, _ = _running_identify(long_log, out)
    process.send_signal(signal_number)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 128 + signal_number, err
    last = err.strip().splitlines()[-1]
    assert last in (
        "twr-symbolic: interrupted",
        f"twr-symbolic: terminated (signal {signal_number})",
    )
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_fit_stopped_by_its_time_limit_writes_nothing_unless_asked_and_exits_3(
    long_log, tmp_path
):
    out = tmp_path / "fitted.toml"
    argv = [sys.executable, "-m", "twr_symbolic", "identify", "--log", str(long_log),
            "--output", str(out), "--max-time", "2"]  # fmt: skip
    stopped = subprocess.run(argv, capture_output=True, text=True)
    assert stopped.returncode == 3, stopped.stderr
    assert "the fit did not converge (time limit reached" in stopped.stderr
    assert "wrote nothing (--write-anyway writes where it stopped)" in stopped.stderr
    assert "Warning: the fit did not converge" in stopped.stdout and not out.exists()
    anyway = subprocess.run([*argv, "--write-anyway"], capture_output=True, text=True)
    assert anyway.returncode == 3 and f"wrote {out} anyway" in anyway.stderr
    assert identify.read_fit(out)["status"] == "time limit reached"


@pytest.mark.slow
def test_a_held_value_off_by_half_is_named_and_its_stated_uncertainty_covers_the_truth(tmp_path):
    """The log's robot has 1.5 times the guess's motor friction f_m, which a log cannot
    tell from the back-EMF constant (only n K_t K_b / R_m + f_m is determined): held at
    the guess, it makes K_b about 5 % high. The report says K_b is known only given f_m,
    and its interval then misses the truth; with f_m's uncertainty stated (30 %) the
    interval holds the truth."""
    base = parameters.load(TRUTH)
    truth = base.replace(f_m=1.5 * base.f_m)
    path = logs.write(tmp_path / "run.csv", _log(6.0, robot=truth, seed=4))
    analysis, given, log = identify.identify(path, base)
    shown = identify.report(analysis, given, log, path)
    assert "K_b is known only given f_m = 0.0022" in shown
    i = given.names.index("K_b")
    # n K_t K_b / R_m + f_m is what the log sees: held 0.0011 low, f_m moves into K_b.
    expected = (truth.f_m - base.f_m) / (base.n * base.K_t * base.K_b / base.R_m)
    assert given.estimate[i] / truth.K_b - 1 == pytest.approx(expected, abs=0.01)
    assert not given.interval()[i, 0] <= truth.K_b <= given.interval()[i, 1]
    _, stated, _ = identify.identify(path, base, held_std={"f_m": 0.3})
    assert stated.interval()[i, 0] <= truth.K_b <= stated.interval()[i, 1]
    assert "known only given" not in identify.report(analysis, stated, log, path)
    # The combination the log does determine (it holds n K_t K_b / R_m + f_m) is the
    # truth's, inside its interval, with f_m held wrong and nothing stated.
    lumped = generated.load("twr_lumped_parameters_exact")
    p_true = generated.parameter_vector(truth)
    k_true = np.array(lumped(p_true)).ravel()
    nudged = np.array(lumped(generated.parameter_vector(truth.replace(f_m=2 * truth.f_m)))).ravel()
    j = given.ratio_indices.index(int(np.argmax(np.abs(nudged / k_true - 1))))
    low, high = given.ratio_interval()[j]
    assert low <= k_true[given.ratio_indices[j]] / k_true[given.reference] <= high


@pytest.mark.slow
def test_a_fit_whose_residuals_stay_poor_is_started_again(tmp_path, monkeypatch):
    """Residuals over the bound (here: a bound no fit meets) start the fit again from the
    other points; the best is kept and the report says which won and by how much."""
    path = logs.write(tmp_path / "run.csv", _log(1.0))
    monkeypatch.setattr(identify, "POOR", 0.5)
    analysis, result, log = identify.identify(path, _guess(), free=("J_psi", "J_phi"))
    assert result.starts[0][0] in [label for label, _ in identify.STARTS] + ["the guess"]
    assert len(result.starts) == len(identify.STARTS) + 1
    objectives = [objective for _, objective in result.starts]
    assert objectives == sorted(objectives) and result.objective == objectives[0]
    # Every start's stages are reported, and their iterations add up.
    stages = [what for what, _, _ in result.stages]
    assert stages[:2] == ["the states to the guess", "2 parameters"]
    assert "2 parameters (from the guess × 0.5)" in stages
    assert sum(iterations for _, iterations, _ in result.stages) == result.iterations
    shown = identify.report(analysis, result, log, path)
    winner = result.starts[0][0]
    assert (f"started again (5 starts, the residuals from the guess over 0.5 times the noise): "
            f"{winner} won" if winner != "the guess" else "started again from 4 other points: "
            "none did better than the guess") in shown  # fmt: skip


@pytest.mark.slow
def test_the_c_demo_writes_the_log_python_writes_and_identify_fits_it(tmp_path):
    """``twr_demo --write-log`` (the controller library on the simulated robot, ideal
    sensors, from a 0.2 rad tilt): its log holds the Python loop's readings and voltages
    (the encoders exactly, the rest to its 6 decimals), and the fit from a guess with
    the pitch inertia 30 % and the back-EMF constant 20 % off finds both again."""
    subprocess.run(["make", "-s", "c-demo", f"BUILD={tmp_path}"], cwd=ROOT, check=True,
                   capture_output=True)  # fmt: skip
    path = tmp_path / "demo.csv"
    subprocess.run([tmp_path / "c-demo" / "twr_demo", "--write-log", path, "0.2", "3",
                    "backstepping", "kalman"], check=True, capture_output=True)  # fmt: skip
    log = logs.read(path)
    settings = c_demo_settings()
    robot, n = generated.robot(), 3000
    run = cloop.run([0, 0.2, 0, 0, 0, 0], np.zeros((n, 5)), np.zeros((n, 3)), settings, robot,
                    runtime.controller_gains("backstepping"))  # fmt: skip
    python = logs.from_run(run, settings, generated.parameter_vector(robot))
    np.testing.assert_array_equal(log.counts, python.counts)
    np.testing.assert_allclose(log.imu, python.imu, rtol=0, atol=5e-7)
    np.testing.assert_allclose(log.v, python.v, rtol=0, atol=5e-7)
    assert log.sensors.mount(robot) == python.sensors.mount(robot)
    guess = robot.replace(J_psi=1.3 * robot.J_psi, K_b=0.8 * robot.K_b)
    _, result, _ = identify.identify(path, guess, free=("J_psi", "K_b"))
    found = result.estimate / np.array([robot.J_psi, robot.K_b])
    np.testing.assert_allclose(found, 1.0, atol=0.005)


@pytest.mark.slow
def test_a_mujoco_log_fits_to_its_noise_with_mujocos_parameters_inside_the_intervals(
    tmp_path, capsys
):
    """``simulate --plant mujoco --write-log``, then ``identify`` from a guess 30 % off in
    every fitted parameter of the MuJoCo model: at the default sensors the model
    explains the engine's log (soft contacts, MuJoCo's own sensors) to the noise, and
    the intervals hold the parameters the engine's model was built from."""
    require("mujoco", MUJOCO_INSTALL)
    path = tmp_path / "mujoco.csv"
    argv = ["simulate", "--plant", "mujoco", "--scenario", "excitation", "--duration", "6",
            "--controller", "lqr", "--estimator", "kalman", "--write-log", str(path)]  # fmt: skip
    assert cli.main(argv) == 0
    capsys.readouterr()
    log = logs.read(path)
    assert "mujoco plant" in log.source and log.n == 6000
    robot = generated.robot()
    fitted = identifiability(robot.as_dict()).fitted
    guess = robot.replace(**{name: getattr(robot, name) * (1.3 if i % 2 == 0 else 0.7)
                             for i, name in enumerate(fitted)})  # fmt: skip
    _, result, _ = identify.identify(path, guess)
    assert result.converged and {*result.names, *result.held} == set(fitted)
    np.testing.assert_allclose(result.residual_rms, 1.0, atol=0.05)
    built = np.array([getattr(robot, name) for name in result.names])
    interval = result.interval()
    inside = (interval[:, 0] <= built) & (built <= interval[:, 1])
    assert inside[built > 0].all(), dict(zip(result.names, result.estimate))


def test_identify_refuses_bad_input_in_one_line(tmp_path, capsys):
    log = tmp_path / "short.csv"
    logs.write(log, _log(0.3, "sine"))
    assert cli.main(["identify", "--log", str(log), "--output", str(tmp_path / "f.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a fit needs at least 500" in err
    assert not (tmp_path / "f.toml").exists()
    assert cli.main(["simulate", "--write-log", str(tmp_path / "x.csv")]) == 2
    assert "--write-log needs --estimator" in capsys.readouterr().err
    silent = dataclasses.replace(_log(1.0, "sine"), sensors=SensorSettings(gyro_noise_density=0))
    logs.write(log, silent)
    assert cli.main(["identify", "--log", str(log), "--output", str(tmp_path / "f.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "give gyro_y no noise" in err
