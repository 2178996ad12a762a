"""One sample, every engine: the CasADi loop (over serialized or compiled functions), the
plain-C loop, the controller library on the simulated board (``twr_sim.c``) and the MuJoCo
plant run the same scenario with the same noise, and agree: to 1e-9 where the plant is
the same, and on MuJoCo the controller's side gives the library's voltages to 1e-9 on
MuJoCo's own readings."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from helpers import MUJOCO_INSTALL, require, simulated_board

from twr_symbolic import generated, layout, runtime
from twr_symbolic.hardware import Driver
from twr_symbolic.runtime import cloop, sample
from twr_symbolic.studies import scenarios

_real_p = ctypes.POINTER(ctypes.c_double)
Settings = cloop.c_record("twr_loop_settings", layout.LOOP_SETTINGS)
Config = cloop.c_record("twr_controller_config", layout.CONTROLLER_CONFIG)
Measurement = cloop.c_record("twr_measurement", layout.MEASUREMENT_RECORD)
DURATION = 1.5


def _pointer(array: np.ndarray):
    return array.ctypes.data_as(_real_p)


def _engines(settings: runtime.LoopSettings, controller: str) -> dict[str, dict]:
    n = round(DURATION / settings.sample_period)
    yd, phid = scenarios.references("sine", np.arange(n) * settings.sample_period,
                                    scenarios.design_parameters())  # fmt: skip
    x0 = np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0])
    gains = runtime.controller_gains(controller)
    robot = generated.robot()
    runs = {
        "casadi": runtime.run(x0, yd, phid, settings, robot, gains),
        "casadi over C": runtime.run(x0, yd, phid, settings, robot, gains, backend="c"),
        "C loop": cloop.run(x0, yd, phid, settings, robot, gains),
    }
    engines = {name: {"x": run.x, "v": run.v} for name, run in runs.items()}
    engines["simulated board"] = simulated_board(x0, yd, phid, settings, gains)
    return engines


DRIVER = Driver(pwm_steps=255, deadband=0.05)  # an 8-bit PWM; 5 % of the duty turns nothing
SAGGING = Driver(pwm_steps=255, deadband=0.05, internal_resistance=0.5)  # and a soft supply


@pytest.mark.parametrize(
    ("controller", "estimator", "sensors", "driver"),
    [
        ("lqr", "none", runtime.Sensors(encoder_counts=360, gyro_noise=0.02, delay=2, seed=11),
         Driver()),
        ("backstepping", "kalman", runtime.Sensors(seed=11), Driver()),
        ("lqr", "ekf", runtime.Sensors(seed=12), Driver()),
        ("backstepping", "kalman", runtime.Sensors(seed=13), DRIVER),
        ("lqr", "none", runtime.Sensors(encoder_counts=360, delay=1, seed=13), DRIVER),
        ("backstepping", "kalman", runtime.Sensors(seed=14), SAGGING),
    ],
    ids=["true state, delayed", "kalman", "ekf", "kalman, PWM and deadband",
         "true state, PWM and deadband", "kalman, a sagging supply"],
)  # fmt: skip
def test_every_engine_runs_the_same_sample(controller, estimator, sensors, driver):
    settings = runtime.LoopSettings(
        controller=controller, estimator=estimator, sensors=sensors, driver=driver
    )
    engines = _engines(settings, controller)
    reference = engines.pop("casadi")
    for name, run in engines.items():
        np.testing.assert_allclose(run["x"], reference["x"], rtol=0, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(run["v"], reference["v"], rtol=0, atol=1e-9, err_msg=name)
    assert set(engines["simulated board"]["statuses"]) <= {0, 1}  # ok or saturated
    # The noise and the sensors matter: a run on the exact state is another run.
    clean = runtime.run(np.array([0.0, 0.05, 0, 0, 0, 0]), *scenarios.references(
        "sine", np.arange(len(reference["v"])) * settings.sample_period,
        scenarios.design_parameters()), runtime.LoopSettings(controller=controller),
        generated.robot(), runtime.controller_gains(controller))  # fmt: skip
    assert np.abs(clean.v - reference["v"]).max() > 1e-3


def test_the_driver_applies_the_duty_rounded_to_its_steps_less_its_deadband():
    """By hand, on an 8 V supply: 1 V is a duty of 0.125, 31.875 of 255 steps, rounded to
    32; less the deadband 0.05 that is 0.0754902, 0.603922 V. 0.3 V (0.0375, 9.5625 → 10
    steps, 0.0392) is inside the deadband: nothing."""
    p = generated.parameter_vector(generated.robot())
    driver = sample.driver_function(DRIVER, 8.0, None)
    applied = np.array(driver([1.0, -0.3], np.zeros(6), p)).ravel()
    np.testing.assert_allclose(applied, [(32 / 255 - 0.05) * 8, 0.0], rtol=1e-15, atol=1e-15)
    assert sample.driven(np.array([1.0, -0.3]), Driver(), 8.0).tolist() == [1.0, -0.3]


def test_a_supply_with_internal_resistance_sags_by_the_current_the_motors_draw():
    """The circuit solved by hand at a moving state: unknowns V_s, i_l, i_r with
    V_s = V − r (d_l i_l + d_r i_r) (the bridge draws d i from the supply) and
    R_m i_j = d_j V_s + K_b (ψ̇ − θ̇_j) (the model's motor), θ̇_l,r = θ̇ ∓ W/(2R) φ̇; the
    driver gives each motor d_j V_s. Driving forward loads the supply (it sags); wheels
    that overrun a small duty (rolling back downhill) return current (it rises)."""
    robot = generated.robot()
    p = generated.parameter_vector(robot)
    r, v_max = 0.5, 8.0
    driver = sample.driver_function(Driver(internal_resistance=r), v_max, None)
    half = robot.W / (2 * robot.R)
    for x, v in (([0, 0, 4.0, 0.5, 0, 1.0], [6.0, 3.0]), ([0, 0, -40.0, 0, 0, 0], [-2.0, -2.0])):
        d = np.array(v) / v_max
        wheels = [x[2] - half * x[5], x[2] + half * x[5]]
        circuit = np.array([[1, r * d[0], r * d[1]], [-d[0], robot.R_m, 0], [-d[1], 0, robot.R_m]])
        rhs = [v_max, robot.K_b * (x[3] - wheels[0]), robot.K_b * (x[3] - wheels[1])]
        supply = np.linalg.solve(circuit, rhs)[0]
        applied = np.array(driver(v, x, p)).ravel()
        np.testing.assert_allclose(applied, d * supply, rtol=1e-13, atol=0)
    assert supply > v_max  # the second case: the motors brake, and current returns
    applied = np.array(driver([6.0, 3.0], [0, 0, 4.0, 0.5, 0, 1.0], p)).ravel()
    assert np.all(applied < [6.0, 3.0])


def test_the_deadband_costs_the_loop_and_the_steps_show_in_the_applied_voltage():
    """Through the driver the plant gets less than commanded: the same balance, on the same
    noise, ends elsewhere than on an ideal driver; without a deadband, an 8-bit PWM only
    rounds (the run stays within a few millivolts of the ideal one)."""
    x0 = np.array([0.0, 0.1, 0, 0, 0, 0])
    n = 1500
    yd, phid = np.zeros((n, 5)), np.zeros((n, 3))
    robot, gains = generated.robot(), runtime.controller_gains("lqr")

    def run(driver):
        return cloop.run(x0, yd, phid, runtime.LoopSettings(controller="lqr", driver=driver),
                         robot, gains)  # fmt: skip

    ideal, stepped, dead = run(Driver()), run(Driver(pwm_steps=255)), run(DRIVER)
    assert all(r.status == "ok" for r in (ideal, stepped, dead))
    assert 0 < np.abs(stepped.v - ideal.v).max() < 0.1
    assert np.abs(dead.x[-1] - ideal.x[-1]).max() > 1e-3


def test_a_late_reading_reaches_the_library_as_it_would_a_firmware():
    """With a delay, the generated loops step the estimator with the voltage held while
    the late reading was taken; the library, as a firmware, with the one it applied last.
    Both balance, and differ by that alone."""
    settings = runtime.LoopSettings(estimator="kalman", sensors=runtime.Sensors(delay=1, seed=5))
    engines = _engines(settings, "backstepping")
    board, loop = engines["simulated board"], engines["C loop"]
    np.testing.assert_allclose(loop["v"], engines["casadi"]["v"], rtol=0, atol=1e-9)
    assert np.abs(board["v"] - loop["v"]).max() > 1e-6
    assert np.abs(board["x"][:, 1] - loop["x"][:, 1]).max() < 0.01  # both track alike


def test_mujocos_sample_is_the_librarys_on_its_own_readings():
    """The MuJoCo engine's controller side (the Python sample) on MuJoCo's readings gives
    the voltages of the controller library fed the same readings; and MuJoCo's robot
    moves as the generated rigid plant's does."""
    require("mujoco", MUJOCO_INSTALL)
    settings = runtime.LoopSettings(estimator="kalman", sensors=runtime.Sensors(seed=9))
    result = scenarios.simulate("sine", "backstepping", "mujoco", duration=DURATION,
                                sensors=settings.sensors, estimator="kalman")  # fmt: skip
    tr = result.trajectory
    assert tr.status == "ok" and tr.readings is not None
    lib = cloop.library()
    lib.twr_controller_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(Config)]
    lib.twr_controller_start.argtypes = [ctypes.c_void_p, _real_p, ctypes.c_long,
                                         ctypes.c_long]  # fmt: skip
    lib.twr_controller_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(Measurement), _real_p,
                                        _real_p, _real_p]  # fmt: skip
    p = generated.parameter_vector(generated.robot())
    chosen, noise, mount, bias = runtime.estimated_inputs(settings, p, len(tr.v))
    pitch, yaw = (np.ascontiguousarray(g) for g in runtime.controller_gains("backstepping"))
    e = np.ascontiguousarray(chosen.constants)
    counts = settings.sensors.estimated_counts()
    config = Config(controller=layout.CONTROLLERS.index("backstepping"),
                    estimator=layout.ESTIMATORS.index("kalman"), p=_pointer(p),
                    pitch_gains=_pointer(pitch), yaw_gains=_pointer(yaw),
                    estimator_constants=_pointer(e), encoder_counts=counts,
                    sample_period=settings.sample_period,
                    v_max=settings.v_max)  # fmt: skip
    record = ctypes.create_string_buffer(1 << 16)
    assert lib.twr_controller_init(record, ctypes.byref(config)) == 0
    # The start: the generated sensors of the robot held still (upright), with the errors.
    at_rest = np.array(generated.load(layout.SENSORS_FUNCTION, "c")(
        np.zeros(6), np.zeros(6), p, mount)).ravel()  # fmt: skip
    imu = {name: at_rest[layout.MEASUREMENTS.index(name)] for name in layout.IMU}
    imu["gyro_y"] += bias[0] + noise[0, layout.NOISE.index("gyro_y")]
    for name in ("acc_x", "acc_z"):
        imu[name] += bias[layout.IMU.index(name)] + noise[0, layout.NOISE.index(name)]
    start = np.array([imu[name] for name in layout.IMU])
    assert lib.twr_controller_start(record, _pointer(start), 0, 0) == 0
    q = 2 * np.pi / counts
    yd, phid = (np.ascontiguousarray(a) for a in (tr.yd, tr.phid))
    y = {name: tr.readings[:, i] for i, name in enumerate(layout.MEASUREMENTS)}
    for k in range(len(tr.v)):
        m = Measurement(enc_l=round(y["enc_l"][k] / q), enc_r=round(y["enc_r"][k] / q),
                        **{name: y[name][k] for name in layout.IMU})  # fmt: skip
        v = np.zeros(2)
        status = lib.twr_controller_step(record, ctypes.byref(m), _pointer(yd[k]),
                                         _pointer(phid[k]), _pointer(v))  # fmt: skip
        assert status in (0, 1)
        np.testing.assert_allclose(v, tr.v[k], rtol=0, atol=1e-9, err_msg=f"sample {k}")
    rigid = scenarios.simulate("sine", "backstepping", "rigid", duration=DURATION,
                               sensors=settings.sensors, estimator="kalman")  # fmt: skip
    assert np.abs(rigid.trajectory.x[:, 1] - tr.x[:, 1]).max() < 1e-3  # 2e-4 rad measured
