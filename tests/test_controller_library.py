"""The controller library (``runtime/c/twr_controller.c``): the firmware's one call per sample.

Driven with the readings the C loop's simulated sensors gave (rebuilt here from its
trajectory, its recorded true gyro bias and its noise), the library's voltages are the
loop's, bit for bit; and every fault gives motors off with its status.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from helpers import loop_readings

from twr_symbolic import generated, layout, runtime
from twr_symbolic.hardware import Driver
from twr_symbolic.runtime import cloop, sample

H = layout.DEFAULT_SAMPLE_PERIOD
STATUS = {"ok": 0, "saturated": 1, "fallen": 2, "bad_measurement": 3, "not_started": 4,
          "bad_config": -1, "bad_period": -3, "bad_supply": -4, "bad_encoders": -5}  # fmt: skip
_real_p = ctypes.POINTER(ctypes.c_double)


# The library's records, from the layout as the generated header writes them.
Measurement = cloop.c_record("twr_measurement", layout.MEASUREMENT_RECORD)
Config = cloop.c_record("twr_controller_config", layout.CONTROLLER_CONFIG)


@pytest.fixture(scope="module")
def library():
    lib = cloop.library()  # the runtime's library holds the controller library
    lib.twr_controller_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(Config)]
    lib.twr_controller_start.argtypes = [ctypes.c_void_p, _real_p, ctypes.c_long,
                                         ctypes.c_long]  # fmt: skip
    lib.twr_controller_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(Measurement), _real_p,
                                        _real_p, _real_p]  # fmt: skip
    lib.twr_controller_act.argtypes = [ctypes.c_void_p, _real_p, _real_p, _real_p, _real_p]
    return lib


def pointer(array: np.ndarray):
    return array.ctypes.data_as(_real_p)


NAN_GAINS = np.array([15.0, math.nan, 15.0, 15.0])


class Controller:
    """A twr_controller record (a generous buffer) and the arrays its configuration names."""

    def __init__(self, library, estimator="kalman", controller="backstepping", changed=None):
        self.lib = library
        self.record = ctypes.create_string_buffer(1 << 16)
        manifest = generated.manifest()
        self.arrays = {
            "p": generated.parameter_vector(generated.robot()),
            "pitch_gains": np.array(runtime.controller_gains(controller)[0]),
            "yaw_gains": np.array(runtime.controller_gains(controller)[1]),
        }
        if estimator != "none":
            step = layout.estimator_functions(estimator)[1]
            self.arrays["estimator_constants"] = np.array(manifest["default_inputs"][step]["e"])
        fields = {
            "controller": layout.CONTROLLERS.index(controller),
            "estimator": layout.ESTIMATORS.index(estimator),
            "sample_period": generated.hardware().sample_period,
            "encoder_counts": generated.hardware().sensors.encoder_counts,
            "v_max": generated.hardware().v_max,
            **{name: pointer(array) for name, array in self.arrays.items()},
        }
        fields.update(changed or {})
        self.config = Config(**fields)
        self.status = library.twr_controller_init(self.record, ctypes.byref(self.config))

    def start(self, imu, enc_l, enc_r) -> int:
        imu = np.ascontiguousarray(imu, dtype=float)
        return self.lib.twr_controller_start(self.record, pointer(imu), enc_l, enc_r)

    def step(self, counts, imu, yd=None, phid=None) -> tuple[int, np.ndarray]:
        m = Measurement(int(counts[0]), int(counts[1]), *map(float, imu))
        yd = np.zeros(5) if yd is None else np.ascontiguousarray(yd, dtype=float)
        phid = np.zeros(3) if phid is None else np.ascontiguousarray(phid, dtype=float)
        v = np.full(2, np.nan)
        status = self.lib.twr_controller_step(
            self.record, ctypes.byref(m), pointer(yd), pointer(phid), pointer(v)
        )
        return status, v

    def act(self, x, yd, phid) -> tuple[int, np.ndarray]:
        x, yd, phid = (np.ascontiguousarray(a, dtype=float) for a in (x, yd, phid))
        v = np.full(2, np.nan)
        status = self.lib.twr_controller_act(
            self.record, pointer(x), pointer(yd), pointer(phid), pointer(v)
        )
        return status, v


@pytest.mark.parametrize("estimator", ["kalman", "ekf", "complementary"])
def test_the_library_gives_the_c_loops_voltages_bit_for_bit(library, estimator):
    n = 1500
    controller = "lqr" if estimator == "complementary" else "backstepping"
    settings = runtime.LoopSettings(
        controller=controller, estimator=estimator, sensors=runtime.Sensors(seed=5)
    )
    x0 = np.array([0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    run = cloop.run(x0, np.zeros((n, 5)), np.zeros((n, 3)), settings,
                    generated.robot(), runtime.controller_gains(controller))  # fmt: skip
    assert run.status == "ok"
    start, rows = loop_readings(run, settings, n)
    c = Controller(library, estimator, controller)
    assert c.status == 0
    assert c.start(*start) == 0
    statuses = []
    for i, (counts, imu) in enumerate(rows):
        status, v = c.step(counts, imu)
        statuses.append(status)
        np.testing.assert_array_equal(v, run.v[i], err_msg=f"sample {i}")
    assert set(statuses) <= {STATUS["ok"], STATUS["saturated"]}


def test_faults_turn_the_motors_off_with_their_status(library):
    c = Controller(library)
    upright = [0.0, 0.0, 9.81]
    assert c.step((0, 0), upright)[0] == STATUS["not_started"]
    assert c.start(upright, 0, 0) == 0
    status, v = c.step((0, 0), upright)
    assert status == STATUS["ok"] and np.abs(v).max() < 0.1  # upright at rest: nearly nothing
    for bad in ([math.nan, 0.0, 9.81], [0.0, math.inf, 9.81], [0.0, 0.0, 1e3], [50.0, 0.0, 9.81]):
        status, v = c.step((0, 0), bad)
        assert status == STATUS["bad_measurement"] and v.tolist() == [0.0, 0.0]
        assert c.step((0, 0), upright)[0] == STATUS["not_started"]  # restart after a fault
        assert c.start(upright, 0, 0) == 0
    # A robot lying on its side: the estimate passes the fall angle, the motors stop.
    on_its_side = [0.0, -9.81, -0.5]  # [gyro_y, acc_x, acc_z]: a tilt of 1.62 rad
    assert c.start(on_its_side, 0, 0) == 0
    status, v = c.step((0, 0), on_its_side)
    assert status == STATUS["fallen"] and v.tolist() == [0.0, 0.0]
    # A large tilt saturates the voltages.
    tilted = [0.0, -9.81 * math.sin(0.6), 9.81 * math.cos(0.6)]
    assert c.start(tilted, 0, 0) == 0
    status, v = c.step((0, 0), tilted)
    assert status == STATUS["saturated"] and np.abs(v).max() == layout.DEFAULT_V_MAX


@pytest.mark.parametrize(
    "changed",
    [{"controller": 7}, {"estimator": 9}, {"v_max": math.nan}, {"sample_period": math.inf},
     {"p": None}, {"estimator_constants": None}, {"pitch_gains": pointer(NAN_GAINS)}],
)  # fmt: skip
def test_a_bad_configuration_is_refused(library, changed):
    assert Controller(library, changed=changed).status == STATUS["bad_config"]


E_2MS = np.array(generated.manifest()["default_inputs"]["twr_kalman_step"]["e"])
E_2MS[layout.ESTIMATOR_PERIOD_SLOT] = 2e-3  # constants that say they were designed for 2 ms


@pytest.mark.parametrize(
    "changed, status",
    [
        ({"sample_period": 2e-3}, "bad_period"),  # the timer at 500 Hz, a 1 kHz design
        ({"sample_period": 1e-3 * (1 + 1e-5)}, "bad_period"),
        ({"estimator_constants": pointer(E_2MS)}, "bad_period"),  # constants for another
        ({"v_max": 7.4}, "bad_supply"),  # a 2S battery, an 8 V design
        ({"v_max": -1.0}, "bad_supply"),
        ({"encoder_counts": 720}, "bad_encoders"),
        ({"encoder_counts": 0}, "bad_encoders"),
    ],
)
def test_the_library_refuses_a_configuration_for_other_hardware(library, changed, status):
    """The paper robot's design is for 1 ms, ±8 V and 360 counts (its twr_defaults.h)."""
    c = Controller(library, changed=changed)
    assert c.status == STATUS[status]
    # A refused record never drives the motors, not even through the laws alone.
    assert c.start([0.0, 0.0, 9.81], 0, 0) == STATUS["bad_config"]
    status_act, v = c.act(np.zeros(6), np.zeros(5), np.zeros(3))
    assert status_act == STATUS["bad_config"] and v.tolist() == [0.0, 0.0]
    status_step, v = c.step((0, 0), [0.0, 0.0, 9.81])
    assert status_step == STATUS["bad_config"] and v.tolist() == [0.0, 0.0]


def test_within_a_millionth_the_period_and_supply_are_the_designs(library):
    c = Controller(library, changed={"sample_period": 1e-3 * (1 + 5e-7), "v_max": 8 * (1 - 5e-7)})
    assert c.status == STATUS["ok"]


def test_without_an_estimator_the_laws_act_on_a_given_state_as_in_the_c_loop(library):
    """Estimator none: twr_controller_act on the C loop's own (exact) states gives its
    voltages bit for bit, along a moving reference; start refuses to run."""
    n = 800
    t = np.arange(n) * H
    yd = np.zeros((n, 5))
    yd[:, 0], yd[:, 1] = 0.2 * np.sin(2 * t), 0.4 * np.cos(2 * t)
    phid = np.zeros((n, 3))
    phid[:, 0], phid[:, 1] = 0.3 * t, 0.3
    settings = runtime.LoopSettings(controller="backstepping")
    run = cloop.run([0, 0.12, 0, 0, 0, 0], yd, phid, settings, generated.robot(),
                    runtime.controller_gains("backstepping"))  # fmt: skip
    c = Controller(library, estimator="none")
    assert c.status == 0
    assert c.start([0.0, 0.0, 9.81], 0, 0) == -1
    assert c.step((0, 0), [0.0, 0.0, 9.81])[0] == STATUS["not_started"]
    for k in range(n):
        status, v = c.act(run.x[k, :6], yd[k], phid[k])
        assert status in (STATUS["ok"], STATUS["saturated"])
        np.testing.assert_array_equal(v, run.v[k], err_msg=f"sample {k}")
    status, v = c.act([0, 1.7, 0, 0, 0, 0], yd[0], phid[0])
    assert status == STATUS["fallen"] and v.tolist() == [0.0, 0.0]
    status, v = c.act([0, math.nan, 0, 0, 0, 0], yd[0], phid[0])
    assert status == -2 and v.tolist() == [0.0, 0.0]  # failed: a tilt that is not a number


def test_the_deadband_compensation_gives_the_driver_what_makes_it_apply_the_laws_voltage(library):
    """With the configuration's deadband d, act moves a nonzero voltage out by d v_max (and
    clips it): through a driver that loses d of the duty (the loops' formula), the motors
    get what the laws asked, except where the compensation clips."""
    x = np.array([0.0, 0.02, 0.0, 0.1, 0.0, 0.0])
    yd, phid = np.zeros(5), np.zeros(3)
    d, v_max = 0.05, generated.hardware().v_max
    plain, made_up = (Controller(library, "none", "lqr", changed={"deadband": b}) for b in (0, d))
    status, asked = plain.act(x, yd, phid)
    status_made_up, commanded = made_up.act(x, yd, phid)
    assert status == status_made_up == STATUS["ok"] and np.all(np.abs(asked) > 0.1)
    np.testing.assert_allclose(commanded, asked + np.sign(asked) * d * v_max, rtol=0, atol=1e-15)
    applied = np.array(sample.driven(commanded, Driver(deadband=d), v_max)).ravel()
    np.testing.assert_allclose(applied, asked, rtol=0, atol=1e-12)
    # A voltage within d v_max of the limit is clipped to it.
    status, v = made_up.act(np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0]), yd, phid)
    assert status == STATUS["saturated"] and np.abs(v).max() == v_max
    assert Controller(library, changed={"deadband": 1.0}).status == STATUS["bad_config"]


def test_the_librarys_driving_commands_are_the_generated_ones_and_refuse_what_is_not(library):
    """twr_drive_step gives runtime.drive.references' yd and phid bit for bit (the same
    generated function, double build); settings that are not numbers, or a limit of 0,
    are a bad configuration, a command that is not a number a bad measurement."""
    lib = library
    lib.twr_drive_init.argtypes = [ctypes.c_void_p, _real_p]
    lib.twr_drive_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                   _real_p, _real_p]  # fmt: skip
    record = ctypes.create_string_buffer(1 << 12)
    settings = runtime.drive.settings()
    for bad in (math.nan, 0.0):
        wrong = settings.copy()
        wrong[layout.DRIVE_SETTINGS.index("acceleration")] = bad
        assert lib.twr_drive_init(record, pointer(wrong)) == STATUS["bad_config"]
    assert lib.twr_drive_init(record, pointer(settings)) == STATUS["ok"]
    n = 500
    commands = np.column_stack([np.linspace(0, 0.4, n), np.full(n, -0.3)])
    yd, phid = runtime.drive.references(commands, settings)
    row, yaw = np.zeros(len(layout.PITCH_REFERENCE)), np.zeros(len(layout.YAW_REFERENCE))
    for k, (speed, yaw_rate) in enumerate(commands):
        assert lib.twr_drive_step(record, speed, yaw_rate, pointer(row), pointer(yaw)) == 0
        np.testing.assert_array_equal(row, yd[k])
        np.testing.assert_array_equal(yaw, phid[k])
    assert (
        lib.twr_drive_step(record, math.nan, 0.0, pointer(row), pointer(yaw))
        == (STATUS["bad_measurement"])
    )


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["kalman", "ekf", "complementary"])
def test_a_rebase_moves_the_origin_by_whole_turns_and_leaves_the_voltages(library, estimator):
    """Driving at 0.4 m/s for 6 s (about 10 wheel turns), turning: the library rebased
    every sample (twr_drive_rebase, the references from its own drive) gives the
    voltages of the library never rebased (the generated references), to 1e-9 V; its
    origin moved by whole turns, each once the wheels were TWR_REBASE_TURNS from it."""
    lib = library
    lib.twr_drive_init.argtypes = [ctypes.c_void_p, _real_p]
    lib.twr_drive_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                   _real_p, _real_p]  # fmt: skip
    lib.twr_drive_rebase.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.twr_drive_rebase.restype = ctypes.c_long
    n = 6000
    controller = "lqr" if estimator == "complementary" else "backstepping"
    commands = np.column_stack([np.full(n, 0.4), np.full(n, 0.3)])
    yd, phid = runtime.drive.references(commands)
    settings = runtime.LoopSettings(
        controller=controller, estimator=estimator, sensors=runtime.Sensors(seed=3)
    )
    run = cloop.run(np.zeros(6), yd, phid, settings, generated.robot(),
                    runtime.controller_gains(controller))  # fmt: skip
    assert run.status == "ok"
    start, rows = loop_readings(run, settings, n)
    plain, moved = Controller(library, estimator, controller), Controller(library, estimator,
                                                                           controller)  # fmt: skip
    assert plain.start(*start) == 0 and moved.start(*start) == 0
    drive = ctypes.create_string_buffer(1 << 12)
    assert lib.twr_drive_init(drive, pointer(runtime.drive.settings())) == 0
    row, yaw = np.zeros(len(layout.PITCH_REFERENCE)), np.zeros(len(layout.YAW_REFERENCE))
    turns, apart = [], []
    for i, (counts, imu) in enumerate(rows):
        _, v = plain.step(counts, imu, yd[i], phid[i])
        turns.append(lib.twr_drive_rebase(drive, moved.record))
        assert lib.twr_drive_step(drive, *commands[i], pointer(row), pointer(yaw)) == 0
        _, w = moved.step(counts, imu, row, yaw)
        apart.append(np.abs(v - w).max())
    moves = [(i, k) for i, k in enumerate(turns) if k]
    assert len(moves) >= 4 and all(k == layout.REBASE_TURNS for _, k in moves), moves
    # The wheels roll about 0.4 / R rad/s: a move every REBASE_TURNS turns.
    period = layout.REBASE_TURNS * 2 * np.pi * generated.robot().R / 0.4 / H
    assert np.diff([i for i, _ in moves]).mean() == pytest.approx(period, rel=0.1)
    assert max(apart) < 1e-9, max(apart)
