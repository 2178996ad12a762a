"""The robot's electronics and timing as design inputs: its file's [timing], [supply] and
[sensors] tables, checked, hashed, designed for and run with.

The robot is ``examples/hobby.toml``: a 1.1 kg body on 30:1 gear motors, an MPU-6050
0.12 m above the axle, 360-count encoders, a 7.4 V battery and a 500 Hz loop.
"""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import HOBBY_ROBOT, MUJOCO_INSTALL, require, shared_folder, simulated_board
from scipy.linalg import expm

from twr_symbolic import hardware, layout, parameters, report, runtime
from twr_symbolic.codegen import request
from twr_symbolic.design.estimators import constant_slices
from twr_symbolic.runtime import artefacts, cloop
from twr_symbolic.studies import robustness, scenarios

ROOT = Path(__file__).resolve().parents[1]
HOBBY = HOBBY_ROBOT


#: A second robot: the paper's mechanics at 200 Hz with a Bosch BMI088 IMU (gyro 0.014
#: °/s/√Hz, accelerometer 175 µg/√Hz: BMI088 data sheet, BST-BMI088-DS001 rev. 1.9, §1)
#: on 1024-count encoders and a 12 V supply.
SECOND = """preset = "paper"
[timing]
sample_period = 0.005
[supply]
v_max = 12.0
[sensors]
gyro_noise_density = 2.443460952792061e-04
accel_noise_density = 1.7161637500000002e-03
encoder_counts = 1024
"""


@pytest.fixture(scope="session")
def second_generated(tmp_path_factory) -> Path:
    """The 200 Hz BMI088 robot's generated folder (regenerated once for all workers)."""
    from twr_symbolic.codegen.regenerate import regenerate

    def build(folder: Path) -> None:
        (folder / "bmi088.toml").write_text(SECOND)
        regenerate(folder / "bmi088.toml", folder / "generated", log=lambda line: None)

    return shared_folder(tmp_path_factory, "second", build) / "generated"


def test_the_robot_file_holds_the_hardware():
    params, robot = hardware.load(HOBBY)
    assert (robot.sample_period, robot.v_max) == (0.002, 7.4)
    assert (robot.sensors.imu_height, robot.sensors.encoder_counts) == (0.12, 360)
    assert params.n == 30.0
    assert (robot.driver.pwm_steps, robot.driver.internal_resistance) == (255, 0.15)
    # A preset's hardware, and a file without the tables: today's defaults.
    assert hardware.load("paper")[1] == hardware.Hardware()
    assert (hardware.Hardware().sample_period, hardware.Hardware().v_max) == (1e-3, 8.0)


@pytest.mark.parametrize(
    "text, named",
    [
        ("[timing]\nsample_period = 0\n", r"\[timing\] sample_period must be in \(0, 0.1\]"),
        ("[timing]\nsample_period = 0.5\n", r"\[timing\] sample_period"),
        ("[timing]\nperiod = 0.002\n", r"\[timing\] has no field 'period'"),
        ("[supply]\nv_max = -7.4\n", r"\[supply\] v_max must be"),
        ("[supply]\nv_max = '7.4'\n", r"\[supply\] v_max must be a number"),
        ("[driver]\ninternal_resistance = -0.1\n", r"\[driver\] internal_resistance must be"),
        ("[driver]\ninternal_resistance = 1e3\n", r"\[driver\] internal_resistance must be"),
        ("[sensors]\nencoder_counts = 0\n", r"\[sensors\] encoder_counts must be in"),
        ("[sensors]\nencoder_counts = 360.5\n", r"\[sensors\] encoder_counts must be an integer"),
        ("[sensors]\nimu_height = 0.5\n", r"\[sensors\] imu_height must be in \[0, H\]"),
        ("timing = 2\n", r"'timing' must be a table"),
        ("[wiring]\nx = 1\n", r"unknown top-level key 'wiring'"),
    ],
)
def test_a_bad_table_is_one_message_naming_file_and_field(tmp_path, text, named):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    with pytest.raises(parameters.ParameterError, match=named) as caught:
        hardware.load(path)
    assert str(path) in str(caught.value)


def test_the_command_line_refuses_a_bad_table_with_status_2_and_writes_nothing(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text("[timing]\nsample_period = -1\n")
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "twr_symbolic", "regenerate", "--params", str(path),
         "--generated", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 2
    assert "Traceback" not in run.stderr and "[timing] sample_period" in run.stderr
    assert not out.exists()


def test_the_hardware_is_hashed_into_the_request(tmp_path):
    params, robot = hardware.load(HOBBY)
    with_file = request.request(HOBBY, out=tmp_path / "none")
    assert with_file.hardware == robot
    defaults = request.Request(params, params.label, request.DesignOptions())
    assert with_file.inputs()["hardware"]["sample_period"] == 0.002
    assert with_file.input_hash() != defaults.input_hash()


def test_regeneration_designs_for_the_robots_period_sensors_and_supply(hobby_generated):
    manifest = json.loads((hobby_generated / "manifest.json").read_text())
    assert manifest["hardware"]["sample_period"] == 0.002
    assert manifest["hardware"]["v_max"] == 7.4
    assert manifest["sensors"]["mount"] == [0.12, 0.0]
    assert artefacts.hardware(hobby_generated) == hardware.load(HOBBY)[1]
    defaults = manifest["default_inputs"]
    for estimator in ("complementary", "kalman", "ekf"):
        e = defaults[layout.estimator_functions(estimator)[1]]["e"]
        assert e[0] == 0.002, estimator
    ekf = np.array(defaults["twr_ekf_step"]["e"])
    mount = constant_slices("ekf")["mount"][0]
    np.testing.assert_array_equal(ekf[mount], [0.12, 0.0])
    header = (hobby_generated / "c" / "twr_defaults.h").read_text()
    assert "#define TWR_SAMPLE_PERIOD ((casadi_real)0.002)" in header
    assert "#define TWR_V_MAX ((casadi_real)7.4)" in header
    assert "#define TWR_ENCODER_COUNTS 360L" in header


def test_the_sampled_lqr_is_designed_at_the_robots_period(hobby_generated):
    """The sampled LQR's closed loop, A_d − B_d K_d, from an independent zero-order hold
    at 2 ms: stable, and not the 1 ms one."""
    run = subprocess.run(
        [sys.executable, "-m", "twr_symbolic", "report", "--json", "--generated",
         str(hobby_generated)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    report = json.loads(run.stdout)
    assert report["hardware"]["sample_period"] == 0.002
    sampled = report["lqr"]["sampled"]
    assert sampled["sample_period"] == 0.002
    A, B = np.array(report["pitch"]["A"]), np.array(report["pitch"]["B"])
    block = np.zeros((5, 5))
    block[:4, :4], block[:4, 4:] = A, B
    phi = expm(block * 0.002)
    closed = phi[:4, :4] - phi[:4, 4:] @ np.array(sampled["K"])
    poles = np.sort(np.abs(np.linalg.eigvals(closed)))
    reported = np.array(sampled["poles"])
    assert poles.max() < 1
    np.testing.assert_allclose(poles, np.sort(np.hypot(reported[:, 0], reported[:, 1])), rtol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["exact", "mujoco"])
@pytest.mark.parametrize("robot", ["hobby", "second"])
@pytest.mark.parametrize("controller", layout.CONTROLLERS)
def test_each_robot_balances_and_tracks_on_its_kalman_filter(request, robot, controller, plant):
    """From 0.15 rad, and the sine, at the robot's period and supply, through its driver
    (the hobby robot's 8-bit PWM and deadband), on the exact plant and on MuJoCo."""
    if plant == "mujoco":
        require("mujoco", MUJOCO_INSTALL)
    folder = request.getfixturevalue(f"{robot}_generated")
    designed = artefacts.hardware(folder)
    balance = scenarios.simulate(
        "balance", controller, plant, psi0=0.15, engine="c", estimator="kalman",
        directory=folder,
    )  # fmt: skip
    sine = scenarios.simulate("sine", controller, plant, estimator="kalman", directory=folder)
    for result in (balance, sine):
        settings = result.settings
        assert (settings.sample_period, settings.v_max) == (designed.sample_period, designed.v_max)
        assert settings.driver == designed.driver
        assert settings.sensors.estimated_counts() == designed.sensors.encoder_counts
        assert result.trajectory.status == "ok"
        assert np.max(np.abs(result.trajectory.v)) <= designed.v_max
        assert result.summary()["warnings"] == []
    assert abs(balance.trajectory.x[-1, 1]) < 0.01  # upright again
    assert (designed.sample_period, designed.driver.pwm_steps) == {
        "hobby": (0.002, 255),
        "second": (0.005, 0),
    }[robot]


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["hobby", "second"])
def test_the_controller_library_on_the_simulated_board_is_the_c_loop(request, robot):
    """The library (as a firmware calls it, on the simulated board) gives the C loop's
    voltages on each robot's hardware: its period, supply, encoders and driver."""
    folder = request.getfixturevalue(f"{robot}_generated")
    designed = artefacts.hardware(folder)
    settings = runtime.LoopSettings(
        controller="backstepping", estimator="kalman", sample_period=designed.sample_period,
        v_max=designed.v_max, driver=designed.driver,
        sensors=runtime.Sensors(seed=4, imu=designed.sensors),
    )  # fmt: skip
    x0 = np.array([0.0, 0.15, 0.0, 0.0, 0.0, 0.0])
    n = round(2.0 / designed.sample_period)
    gains = runtime.controller_gains("backstepping", folder)
    robot_p = artefacts.robot(folder)
    yd, phid = np.zeros((n, 5)), np.zeros((n, 3))
    loop = cloop.run(x0, yd, phid, settings, robot_p, gains, directory=folder)
    board = simulated_board(x0, yd, phid, settings, gains, folder)
    assert loop.status == "ok"
    np.testing.assert_allclose(board["v"], loop.v, rtol=0, atol=1e-9)
    assert set(board["statuses"]) <= {0, 1}  # ok or saturated


def test_a_run_on_other_hardware_than_the_designs_says_so(hobby_generated):
    result = scenarios.simulate("balance", "lqr", v_max=8.0, directory=hobby_generated)
    (warning,) = result.summary()["warnings"]
    assert "±8 V (designed for ±7.4 V)" in warning and "mismatch" in warning
    with pytest.raises(parameters.InputError, match=r"designed for a sample period of 0\.002 s"):
        scenarios.simulate(
            "balance", "lqr", sample_period=1e-3, estimator="kalman", directory=hobby_generated
        )


def test_the_robustness_study_runs_at_the_robots_period_and_supply(hobby_generated):
    settings = robustness.RobustnessSettings(runs=2, controllers=("lqr",), scenarios=("balance",))
    result = robustness.run_study(settings, threads=1, directory=hobby_generated)
    assert (result.settings.sample_period, result.settings.v_max) == (0.002, 7.4)
    assert result.settings.imu.imu_height == 0.12
    title = robustness.markdown(result).splitlines()[0]
    assert re.search(r"h = 2 ms, ±7\.4 V$", title), title
    assert max(r.peak_voltage for r in result.records) <= 7.4


def _pitch_a_by_hand(p, beta: float, rotors: np.ndarray | None = None) -> np.ndarray:
    """The pitch A of the paper's eqs. (13)-(17) written out: E q̈ + F q̇ + G q = H v, with
    the wheel's damping β relative to the body and the rotors' mass matrix in (θ̇, ψ̇)
    (default the paper's: ½ n² J_m (θ̇ − ψ̇)² each)."""
    if rotors is None:
        rotors = 2 * p.n**2 * p.J_m * np.array([[1.0, -1.0], [-1.0, 1.0]])
    E = rotors + np.array([
        [(2 * p.m + p.M) * p.R**2 + 2 * p.J_w, p.M * p.L * p.R],
        [p.M * p.L * p.R, p.M * p.L**2 + p.J_psi],
    ])  # fmt: skip
    F = 2 * np.array([[beta + p.f_w, -beta], [-beta, beta]])
    G = np.array([[0.0, 0.0], [0.0, -p.M * p.g * p.L]])
    lower = np.hstack([-np.linalg.solve(E, G), -np.linalg.solve(E, F)])
    return np.vstack([np.hstack([np.zeros((2, 2)), np.eye(2)]), lower])


def test_motor_constants_from_a_data_sheet_are_the_models_at_n_squared(tmp_path):
    """[motor] constants = "motor": the wheel's back-EMF damping is n² K_t K_b / R_m with
    the data sheet's K_t = K_b = 0.0085 at the motor (n = 30, R_m = 2.5)."""
    params, robot = hardware.load(HOBBY)
    assert robot.motor_constants == "motor" and params.K_b == pytest.approx(30 * 0.0085)
    beta = 30**2 * 0.0085 * 0.0085 / 2.5 + params.f_m  # by hand
    run = subprocess.run(
        [sys.executable, "-m", "twr_symbolic", "report", "--json", "--params", str(HOBBY),
         "--generated", str(tmp_path / "g")],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    report = json.loads(run.stdout)
    np.testing.assert_allclose(report["pitch"]["A"], _pitch_a_by_hand(params, beta), rtol=1e-9)
    # The data sheet's K_b taken as the model's: the damping n times too small.
    wrong = _pitch_a_by_hand(params, 30 * 0.0085 * 0.0085 / 2.5 + params.f_m)
    assert report["pitch"]["A"][2][2] < 5 * wrong[2, 2] < 0
    assert report["motor"]["back_emf_damping"] == pytest.approx(beta - params.f_m, rel=1e-12)
    assert report["motor"]["reflected_rotor_inertia"] == pytest.approx(900 * params.J_m)
    # A data sheet at the output shaft: K_t / n and J_m / n² are the model's.
    wheel = tmp_path / "wheel.toml"
    wheel.write_text(
        "[parameters]\nn = 30\nK_t = 0.255\nJ_m = 9e-4\n[motor]\nconstants = 'wheel'\n"
    )
    at_wheel = parameters.load(wheel)
    assert (at_wheel.K_t, at_wheel.J_m) == pytest.approx((0.0085, 1e-6))
    assert parameters.load("paper").K_b == at_wheel.K_b  # not given: the preset's, as it is


@pytest.mark.parametrize(("n", "change"), [(1.0, 0.067), (30.0, None)])
def test_rotors_spinning_in_space_give_the_pitch_written_out_by_hand(tmp_path, n, change):
    """[motor] rotor_spin = "absolute": each rotor's energy ½ J_m (n θ̇ + (1 − n) ψ̇)²
    (at n = 1 it turns with the wheel), against the paper's ½ n² J_m (θ̇ − ψ̇)²."""
    path = tmp_path / "spin.toml"
    path.write_text(f"[parameters]\nn = {n}\nJ_m = 1e-5\n[motor]\nrotor_spin = 'absolute'\n")
    params, robot = hardware.load(path)
    assert robot.rotor_spin == "absolute" and robot.recorded()["rotor_spin"] == "absolute"
    given = parameters.from_mapping({"n": n, "J_m": 1e-5})  # the file's values, as given
    J_m = given.J_m
    spin = np.array([n, 1 - n])
    by_hand = _pitch_a_by_hand(given, given.n * given.K_t * given.K_b / given.R_m + given.f_m,
                               rotors=2 * J_m * np.outer(spin, spin))  # fmt: skip
    report_ = report.build(params, robot_hardware=robot)
    np.testing.assert_allclose(report_["pitch"]["A"], by_hand, rtol=1e-9, atol=1e-12)
    assert "in space" in report.to_text(report_)
    if change is not None:  # the issue's measure: how much eq. (21)'s numbers move
        paper = _pitch_a_by_hand(given, given.n * given.K_t * given.K_b / given.R_m + given.f_m)
        entries = paper[2:] != 0
        moved = np.abs(by_hand - paper)[2:][entries] / np.abs(paper[2:][entries])
        assert moved.max() == pytest.approx(change, abs=5e-4)


BAD_MOTOR_TABLES = {
    "[motor]\nconstants = 'rotor'\n": r"\[motor\] constants must be one of",
    "[motor]\nside = 'motor'\n": r"\[motor\] has no field 'side'",
    "[motor]\nrotor_spin = 'free'\n": r"\[motor\] rotor_spin must be one of",
    "[parameters]\nn = 0.5\n[motor]\nrotor_spin = 'absolute'\n": r"needs a gear ratio n >= 1",
}


@pytest.mark.parametrize(("text", "named"), BAD_MOTOR_TABLES.items())
def test_a_bad_motor_table_is_refused(tmp_path, text, named):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    with pytest.raises(parameters.ParameterError, match=named):
        parameters.load(path)


@pytest.mark.parametrize("robot", [HOBBY, "paper"])
def test_the_hardware_tables_read_back_as_the_same_hardware(robot):
    """What identify writes after the fitted parameters: the guess's tables, read back."""
    import tomllib

    _, original = hardware.load(robot)
    text = original.tables()
    assert (text == "") == (robot == "paper")
    again = hardware.from_document(tomllib.loads(text), "written")
    assert again == dataclasses.replace(original, motor_constants="paper")
