"""One sample, every engine: the CasADi loop (over serialized or compiled functions), the
plain-C loop, the controller library on the simulated board (``twr_sim.c``) and the MuJoCo
plant run the same scenario with the same noise, and agree: to 1e-9 where the plant is
the same, and on MuJoCo the controller's side gives the library's voltages to 1e-9 on
MuJoCo's own readings."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from helpers import MUJOCO_INSTALL, require

from twr_symbolic import generated, layout, runtime
from twr_symbolic.runtime import cloop
from twr_symbolic.studies import scenarios

_real_p = ctypes.POINTER(ctypes.c_double)
Settings = cloop.c_record("twr_loop_settings", layout.LOOP_SETTINGS)
Config = cloop.c_record("twr_controller_config", layout.CONTROLLER_CONFIG)
Measurement = cloop.c_record("twr_measurement", layout.MEASUREMENT_RECORD)
DURATION = 1.5


def _pointer(array: np.ndarray):
    return array.ctypes.data_as(_real_p)


def _board(x0, yd, phid, settings: runtime.LoopSettings, gains) -> dict:
    """The controller library on the simulated board (``twr_sim_run``) for the run the
    other engines take: the design robot's plant, the recorded design, the same noise."""
    lib = cloop.library()
    lib.twr_sim_run.restype = ctypes.c_long
    n = len(yd)
    p = generated.parameter_vector(generated.robot())
    sensors = settings.sensors
    estimated = settings.estimator != "none"
    if estimated:
        chosen, noise, mount, bias = runtime.estimated_inputs(settings, p, n)
        constants, counts = chosen.constants, sensors.estimated_counts()
    else:
        noise = sensors.noise_rows(n, settings.sample_period, "none")
        constants, counts = np.zeros(1), sensors.encoder_counts
        mount, bias = np.zeros(len(layout.MOUNT)), np.zeros(len(layout.SENSOR_BIAS))
    arrays = [np.ascontiguousarray(a, dtype=float) for a in (p, *gains, constants, mount, bias)]
    p, pitch, yaw, constants, mount, bias = arrays
    robot = Settings(
        plant=layout.PLANTS.index(settings.plant), sample_period=settings.sample_period,
        substeps=settings.substeps, p=_pointer(p), encoder_counts=counts, delay=sensors.delay,
        mount=_pointer(mount), sensor_bias=_pointer(bias),
    )  # fmt: skip
    config = Config(
        controller=layout.CONTROLLERS.index(settings.controller),
        estimator=layout.ESTIMATORS.index(settings.estimator), p=_pointer(p),
        pitch_gains=_pointer(pitch), yaw_gains=_pointer(yaw),
        estimator_constants=_pointer(constants) if estimated else None, encoder_counts=counts,
        v_max=settings.v_max,
    )  # fmt: skip
    states, voltages = np.zeros((n + 1, len(layout.LOOP_STATE))), np.zeros((n, 2))
    yd, phid, x0 = (np.ascontiguousarray(a, dtype=float) for a in (yd, phid, x0))
    statuses, fell = np.zeros(n, dtype=ctypes.c_int), ctypes.c_int(0)
    done = lib.twr_sim_run(
        ctypes.byref(robot), ctypes.byref(config), ctypes.c_long(n), _pointer(x0),
        _pointer(yd), _pointer(phid), _pointer(np.ascontiguousarray(noise)), _pointer(states),
        _pointer(voltages), statuses.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), None,
        ctypes.byref(fell),
    )  # fmt: skip
    assert done == n and not fell.value
    return {"x": states[:, :6], "v": voltages, "statuses": statuses}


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
    engines["simulated board"] = _board(x0, yd, phid, settings, gains)
    return engines


@pytest.mark.parametrize(
    ("controller", "estimator", "sensors"),
    [
        ("lqr", "none", runtime.Sensors(encoder_counts=360, gyro_noise=0.02, delay=2, seed=11)),
        ("backstepping", "kalman", runtime.Sensors(seed=11)),
        ("lqr", "ekf", runtime.Sensors(seed=12)),
    ],
    ids=["true state, delayed", "kalman", "ekf"],
)
def test_every_engine_runs_the_same_sample(controller, estimator, sensors):
    settings = runtime.LoopSettings(controller=controller, estimator=estimator, sensors=sensors)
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
    lib.twr_controller_start.argtypes = [ctypes.c_void_p, _real_p, ctypes.c_double,
                                         ctypes.c_double]  # fmt: skip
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
    assert lib.twr_controller_start(record, _pointer(start), 0.0, 0.0) == 0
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
