"""The sensor models: closed forms of the IMU and encoder readings, an independent
kinematic derivation of the accelerometer, and the settings' defaults and validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from twr_symbolic import parameters
from twr_symbolic.errors import SettingsError
from twr_symbolic.model import mechanics, sensors
from twr_symbolic.model.sensors import SensorSettings, imu_forward, imu_height
from twr_symbolic.model.symbols import (
    SYMBOLS,
    phi,
    phi_ddot,
    phi_dot,
    psi,
    psi_ddot,
    psi_dot,
    theta,
    theta_ddot,
    theta_dot,
)

g, R, W = SYMBOLS["g"], SYMBOLS["R"], SYMBOLS["W"]
RATES = (theta_dot, psi_dot, phi_dot, theta_ddot, psi_ddot, phi_ddot)


def zero(expr) -> bool:
    return sp.simplify(sp.expand(expr)) == 0


@pytest.fixture(scope="module")
def model() -> sensors.SensorModel:
    return sensors.sensor_model()


def test_at_rest_upright_the_accelerometer_reads_plus_g_along_the_body(model):
    rest = {s: 0 for s in (*RATES, psi)}
    reading = model.accelerometer.xreplace(rest)
    assert reading == sp.Matrix([0, 0, g])  # any mount, any θ, φ


def test_tilted_at_rest_it_reads_the_components_of_g(model):
    # ψ > 0 leans forward: gravity's reaction +g N.z has −g sin ψ along B.x.
    reading = model.accelerometer.xreplace({s: 0 for s in RATES})
    assert all(zero(e) for e in reading - sp.Matrix([-g * sp.sin(psi), 0, g * sp.cos(psi)]))
    tilt = sensors.tilt_from_accelerometer(reading[0], reading[2])
    value = {psi: 0.3, g: 9.81, imu_height: 0.07, imu_forward: 0.01}
    assert float(tilt.xreplace(value)) == pytest.approx(0.3, abs=1e-15)


def test_a_pure_pitch_about_the_still_axle_gives_centripetal_and_tangential_terms(model):
    # θ̇ = θ̈ = 0: the axle stands still; no yaw. The mount at (f, 0, h) in B turns about
    # B.y: tangential ψ̈ × r = (h ψ̈, 0, −f ψ̈), centripetal −ψ̇² r = (−f ψ̇², 0, −h ψ̇²).
    pitch_only = {theta_dot: 0, theta_ddot: 0, phi_dot: 0, phi_ddot: 0}
    reading = model.accelerometer.xreplace(pitch_only)
    h, f = imu_height, imu_forward
    expected = sp.Matrix(
        [
            h * psi_ddot - f * psi_dot**2 - g * sp.sin(psi),
            0,
            -h * psi_dot**2 - f * psi_ddot + g * sp.cos(psi),
        ]
    )
    assert all(zero(e) for e in reading - expected)


def test_turning_on_the_spot_upright_gives_the_yaw_terms(model):
    # ψ = 0, θ̇ = 0: the mount at (f, 0, h) circles the vertical axle at radius f.
    spin = {psi: 0, psi_dot: 0, psi_ddot: 0, theta_dot: 0, theta_ddot: 0}
    reading = model.accelerometer.xreplace(spin)
    expected = sp.Matrix([-imu_forward * phi_dot**2, imu_forward * phi_ddot, g])
    assert all(zero(e) for e in reading - expected)


def test_the_gyro_reads_the_body_rate_in_body_axes(model):
    expected = sp.Matrix([-phi_dot * sp.sin(psi), psi_dot, phi_dot * sp.cos(psi)])
    assert all(zero(e) for e in model.gyro - expected)


def test_the_encoders_read_the_wheels_relative_to_the_body(model):
    expected = sp.Matrix([theta - W / (2 * R) * phi - psi, theta + W / (2 * R) * phi - psi])
    assert all(zero(e) for e in model.encoders - expected)
    back = sensors.encoder_inverse(model.encoders[0], model.encoders[1], psi)
    assert zero(back[0] - theta) and zero(back[1] - phi)


def test_the_accelerometer_matches_an_independent_kinematic_derivation(model):
    # Positions as functions of time, differentiated twice: the axle's acceleration from
    # its rolling velocity R θ̇ (cos φ, sin φ, 0), the mount's offset turned by Rz(φ) Ry(ψ).
    t = sp.Symbol("t")
    th, ps, ph = (sp.Function(name)(t) for name in ("th", "ps", "ph"))
    rz = sp.Matrix(
        [[sp.cos(ph), -sp.sin(ph), 0], [sp.sin(ph), sp.cos(ph), 0], [0, 0, 1]]
    )  # fmt: skip
    ry = sp.Matrix(
        [[sp.cos(ps), 0, sp.sin(ps)], [0, 1, 0], [-sp.sin(ps), 0, sp.cos(ps)]]
    )  # fmt: skip
    body = rz * ry  # columns: B.x, B.y, B.z in N
    axle_velocity = R * th.diff(t) * sp.Matrix([sp.cos(ph), sp.sin(ph), 0])
    offset = body * sp.Matrix([imu_forward, 0, imu_height])
    acceleration = axle_velocity.diff(t) + offset.diff(t, 2)
    reading = body.T * (acceleration + sp.Matrix([0, 0, g]))
    functions = ((th, theta, theta_dot, theta_ddot), (ps, psi, psi_dot, psi_ddot),
                 (ph, phi, phi_dot, phi_ddot))  # fmt: skip
    for order in (2, 1, 0):  # the second derivatives first: they contain the first
        reading = reading.xreplace(
            {f.diff(t, order) if order else f: s[order] for f, *s in functions}
        )
    # Compared at random points: the two forms differ by trigonometric identities.
    rng = np.random.default_rng(7)
    symbols = (psi, phi, *RATES, g, R, imu_height, imu_forward)
    for _ in range(5):
        point = dict(zip(symbols, rng.uniform(-2, 2, len(symbols))))
        mine = np.array(model.accelerometer.xreplace(point).evalf(30), dtype=float)
        independent = np.array(reading.xreplace(point).evalf(30), dtype=float)
        np.testing.assert_allclose(mine, independent, rtol=1e-13, atol=1e-13)


def test_the_accelerations_of_a_form_make_the_readings_functions_of_x_v_p():
    eom = mechanics.derive("exact")
    y = sensors.measurement(eom)
    free = set().union(*(e.free_symbols for e in y))
    assert not free & {theta_ddot, psi_ddot, phi_ddot}
    assert free <= {
        *mechanics.STATE, *mechanics.INPUTS, *SYMBOLS.values(), *sensors.MOUNT, sensors.gyro_bias
    }  # fmt: skip
    # Upright at rest without voltage: the reading is gravity's reaction and the bias.
    rest = {s: 0 for s in (*mechanics.STATE, *mechanics.INPUTS)}
    assert y.xreplace(rest) == sp.Matrix([sensors.gyro_bias, 0, g, 0, 0])
    # At a state, acc_x is the q̈-form with q̈ = M⁻¹ f evaluated separately.
    p = parameters.load("paper")
    values = {SYMBOLS[k]: v for k, v in p.as_dict().items()}
    point = dict(zip(mechanics.STATE, (0.3, 0.1, 2.0, -1.0, 0.4, 0.5)))
    point.update({mechanics.v_l: 1.5, mechanics.v_r: -0.5, imu_height: 0.1, imu_forward: 0.01})
    point.update(values)
    q_ddot = np.array(eom.accelerations.xreplace(point).evalf(20), dtype=float).ravel()
    accel = dict(zip((theta_ddot, psi_ddot, phi_ddot), q_ddot))
    direct = float(sensors.measurement()[1].xreplace(point).xreplace(accel))
    assert float(y[1].xreplace(point)) == pytest.approx(direct, rel=1e-12)


def test_the_measurement_vector_order():
    assert sensors.MEASUREMENTS == ("gyro_y", "acc_x", "acc_z", "enc_l", "enc_r")
    y = sensors.measurement()
    m = sensors.sensor_model()
    assert y[0] == m.gyro[1] + sensors.gyro_bias
    assert (y[1], y[2], y[3], y[4]) == (m.accelerometer[0], m.accelerometer[2], *m.encoders)


def test_default_settings_are_the_datasheet_numbers_per_sample():
    s = SensorSettings()
    deg = math.pi / 180
    assert s.gyro_noise_density == pytest.approx(0.005 * deg)  # MPU-6050 §6.1
    assert s.accel_noise_density == pytest.approx(400e-6 * 9.80665)  # MPU-6050 §6.2
    assert s.accel_bias == pytest.approx(0.001 * 9.80665)  # calibrated (50 mg raw, §6.2)
    assert s.gyro_initial_bias == pytest.approx(20 * deg)
    assert s.encoder_counts == 360
    std = s.measurement_std(1e-3)
    # density · √(500 Hz); a count of 1° over √12
    np.testing.assert_allclose(
        std,
        [8.7266e-5 * math.sqrt(500), 3.9227e-3 * math.sqrt(500), 3.9227e-3 * math.sqrt(500),
         math.radians(1) / math.sqrt(12), math.radians(1) / math.sqrt(12)],
        rtol=1e-4,
    )  # fmt: skip
    # The datasheet's own check: 0.005 °/s/√Hz over its 100 Hz filter is 0.05 °/s rms.
    assert s.gyro_noise_density * math.sqrt(100) / deg == pytest.approx(0.05)
    assert np.allclose(s.measurement_covariance(1e-3), np.diag(std**2))


def test_the_mount_defaults_to_the_centre_of_mass_and_must_lie_in_the_body():
    p = parameters.load("paper")
    assert SensorSettings().mount(p) == (p.L, 0.0)
    assert SensorSettings(imu_height=p.H, imu_forward=-p.D / 2).mount(p) == (p.H, -p.D / 2)
    with pytest.raises(SettingsError, match=r"imu_height must be in \[0, H\]"):
        SensorSettings(imu_height=0.2).mount(p)
    with pytest.raises(SettingsError, match=r"imu_forward must be in \[-D/2, D/2\]"):
        SensorSettings(imu_forward=0.03).mount(p)
    subs = sensors.mount_substitutions(SensorSettings(imu_height=0.1), p)
    assert subs == {imu_height: 0.1, imu_forward: 0.0}


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("gyro_noise_density", -1e-4, "gyro_noise_density must be in"),
        ("accel_noise_density", float("nan"), "accel_noise_density must be a finite number"),
        ("gyro_bias_random_walk", -1.0, "rad/s/sqrt"),
        ("accel_bias", "0.1", "accel_bias must be a number"),
        ("encoder_counts", 0, "encoder_counts must be in"),
        ("encoder_counts", 360.0, "encoder_counts must be an integer"),
        ("imu_height", -0.01, "imu_height must be in"),
    ],
)
def test_bad_settings_are_refused_with_their_name(field, value, message):
    with pytest.raises(SettingsError, match=message):
        SensorSettings(**{field: value})


def test_a_bad_sample_period_is_refused():
    with pytest.raises(SettingsError, match="sample_period"):
        SensorSettings().measurement_std(0.0)
