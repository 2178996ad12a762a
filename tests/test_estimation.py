"""The generated sensors and estimators, and the loops that run them.

Each generated function against an independent reference built from the design's
SymPy objects (the sensor model with the exact form's accelerations, the complementary
filter's float expressions, the Kalman filter's matrices, an EKF written here with
central-difference Jacobians), on both backends; then the two loops with every
estimator, which must agree, and what the estimate costs.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from helpers import evaluate_many, random_inputs, worst_relative_error

from twr_symbolic import generated, layout, parameters, runtime
from twr_symbolic.design import estimators as E
from twr_symbolic.errors import SettingsError
from twr_symbolic.model import mechanics, sensors
from twr_symbolic.model.symbols import INPUTS, STATE, SYMBOLS
from twr_symbolic.runtime import cloop
from twr_symbolic.sensor_settings import SensorSettings

P_SYMBOLS = [SYMBOLS[name] for name in parameters.NAMES]
H = layout.DEFAULT_SAMPLE_PERIOD
INIT = {name: layout.estimator_functions(name)[0] for name in layout.ESTIMATORS[1:]}
STEP = {name: layout.estimator_functions(name)[1] for name in layout.ESTIMATORS[1:]}


@pytest.fixture(scope="module")
def params() -> parameters.Parameters:
    return parameters.load("paper")


@pytest.fixture(scope="module")
def recorded():
    return generated.manifest()["default_inputs"]


def constants(recorded, estimator: str) -> np.ndarray:
    return np.array(recorded[STEP[estimator]]["e"])


def test_the_recorded_constants_are_the_design_s(recorded, params):
    """What regeneration records is what the design module gives for the paper robot."""
    for estimator in layout.ESTIMATORS[1:]:
        np.testing.assert_array_equal(
            constants(recorded, estimator), E.design_constants(estimator, params)
        )
        assert recorded[INIT[estimator]] == recorded[STEP[estimator]]
    kf = E.kalman_filter(params)
    slices = E.constant_slices("kalman")
    F = constants(recorded, "kalman")[slices["F"][0]].reshape(7, 7, order="F")
    np.testing.assert_array_equal(F, kf.F)  # column-major, as CasADi reads it


@pytest.mark.parametrize("backend", generated.BACKENDS)
def test_the_generated_sensors_are_the_sensor_model_on_the_exact_plant(backend, params, rng):
    """twr_sensors(x, F(x, v, p), p, mount) = the SymPy readings with q̈ = M⁻¹ f."""
    eom = mechanics.derive("exact")
    y = sensors.measurement(eom).xreplace({sensors.gyro_bias: 0})
    reference = sp.lambdify(
        [list(STATE), list(INPUTS), P_SYMBOLS, list(sensors.MOUNT)], y, cse=True
    )
    read = generated.load(layout.SENSORS_FUNCTION, backend)
    plant = generated.load(layout.plant_function("exact"), backend)
    ours, theirs = [], []
    for _ in range(300):
        x, v = rng.uniform(-1.5, 1.5, 6), rng.uniform(-8, 8, 2)
        p = params.as_vector() * rng.uniform(0.7, 1.3, len(parameters.NAMES))
        mount = [rng.uniform(0, params.H), rng.uniform(-params.D / 2, params.D / 2)]
        ours.append(np.array(read(x, plant(x, v, p), p, mount)).ravel())
        theirs.append(np.asarray(reference(x, v, p, mount), dtype=float).ravel())
    assert worst_relative_error(np.array(ours), np.array(theirs)) < 1e-12


@pytest.mark.parametrize("backend", generated.BACKENDS)
def test_the_complementary_filter_is_the_designed_one(backend, recorded, params, rng):
    cf = E.complementary_filter()
    e = constants(recorded, "complementary")
    assert e.tolist() == [H, E.DEFAULT_CROSSOVER, E.DEFAULT_RATE_CUTOFF]
    step, init = (
        generated.load(f, backend) for f in (STEP["complementary"], INIT["complementary"])
    )
    p = params.as_vector()
    for _ in range(100):
        s, y = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 5) + np.array([0, 0, params.g, 0, 0])
        z, x_hat = (np.array(out).ravel() for out in step(s, y, rng.normal(size=2), p, e))
        expected_s, expected_x = cf.step(s, y, params)
        np.testing.assert_allclose(z, expected_s, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(x_hat, [*expected_x, expected_s[1]], rtol=1e-12, atol=1e-12)
        samples = y + rng.normal(0, 0.01, (20, 5))
        np.testing.assert_allclose(
            np.array(init(samples.mean(axis=0), p, e)).ravel(),
            cf.initial_state(samples, params),
            rtol=1e-12,
            atol=1e-14,
        )


@pytest.mark.parametrize("backend", generated.BACKENDS)
def test_the_kalman_filter_is_the_designed_one(backend, recorded, params, rng):
    kf = E.kalman_filter(params)
    e = constants(recorded, "kalman")
    step, init = (generated.load(f, backend) for f in (STEP["kalman"], INIT["kalman"]))
    p = params.as_vector()
    for _ in range(100):
        z, y, v = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 5), rng.uniform(-8, 8, 2)
        z_next, x_hat = (np.array(out).ravel() for out in step(z, y, v, p, e))
        np.testing.assert_allclose(z_next, kf.step(z, y, v), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(x_hat, z_next)
        samples = np.array([0.3, -0.5, params.g, 0.2, 0.1]) + rng.normal(0, 0.01, (50, 5))
        np.testing.assert_allclose(
            np.array(init(samples.mean(axis=0), p, e)).ravel(),
            E.initial_estimate(samples, params),
            rtol=1e-12,
            atol=1e-14,
        )


@pytest.fixture(scope="module")
def reference_ekf(params):
    """One EKF step written here: the design's SymPy model, central-difference Jacobians."""
    model = E.extended_kalman_model(params)
    z_symbols, p = list(E.ESTIMATOR_STATE), params.as_vector()
    f = sp.lambdify([z_symbols, list(INPUTS), P_SYMBOLS], model.transition_expanded(), cse=True)
    g = sp.lambdify(
        [z_symbols, list(INPUTS), P_SYMBOLS], model.measurement.xreplace(model.mount), cse=True
    )

    def transition(z, v):
        return np.asarray(f(z, v, p), dtype=float).ravel()

    def measure(z, v):
        return np.asarray(g(z, v, p), dtype=float).ravel()

    def jacobian(fun, z, v):
        steps = 1e-6 * np.maximum(1.0, np.abs(z))
        columns = [
            (fun(z + d * e, v) - fun(z - d * e, v)) / (2 * d) for d, e in zip(steps, np.eye(7))
        ]
        return np.column_stack(columns)

    def step(z, P, y, v):
        A = jacobian(transition, z, v)
        z, P = transition(z, v), A @ P @ A.T + model.Q
        C = jacobian(measure, z, v)
        S = C @ P @ C.T + model.R + C @ model.N + model.N.T @ C.T
        K = np.linalg.solve(S, (P @ C.T + model.N).T).T
        L = np.eye(7) - K @ C
        P = L @ P @ L.T + K @ model.R @ K.T - L @ model.N @ K.T - K @ model.N.T @ L.T
        return z + K @ (y - measure(z, v)), (P + P.T) / 2

    return model, step, measure


def _symmetric(lower: np.ndarray) -> np.ndarray:
    """The 7×7 symmetric matrix of its lower triangle, column by column (the EKF's z[7:])."""
    rows, columns = np.tril_indices(7)
    order = np.lexsort((rows, columns))  # column by column
    P = np.zeros((7, 7))
    P[rows[order], columns[order]] = lower
    return P + np.tril(P, -1).T


@pytest.mark.parametrize("backend", generated.BACKENDS)
def test_the_ekf_is_the_one_written_out_with_numerical_jacobians(
    backend, recorded, params, reference_ekf, rng
):
    model, reference, measure = reference_ekf
    e = constants(recorded, "ekf")
    step, init = (generated.load(f, backend) for f in (STEP["ekf"], INIT["ekf"]))
    p = params.as_vector()
    y0 = np.array([0.01, 0.0, params.g, 0.0, 0.0])
    z = np.array(init(y0, p, e)).ravel()
    np.testing.assert_allclose(z[:7], E.initial_estimate(y0[None, :], params), rtol=1e-13)
    np.testing.assert_array_equal(_symmetric(z[7:]), model.P0)
    z_ref, P_ref = z[:7], model.P0
    for k in range(20):  # a tilted, moving robot, readings near what it would give
        v = rng.uniform(-4, 4, 2)
        y = measure(z_ref + rng.normal(0, [0.01, 0.01, 0.1, 0.1, 0.01, 0.1, 1e-3]), v)
        out = step(z, y, v, p, e)
        z, x_hat = np.array(out[0]).ravel(), np.array(out[1]).ravel()
        z_ref, P_ref = reference(z_ref, P_ref, y, v)
        np.testing.assert_array_equal(x_hat, z[:7])
        # The differences' Jacobians are good to ~1e-9; P, near singular, carries them on.
        tolerance = 1e-8 if k == 0 else 1e-5
        np.testing.assert_allclose(z[:7], z_ref, rtol=tolerance, atol=1e-2 * tolerance)
        P = _symmetric(z[7:])
        np.testing.assert_allclose(P, P_ref, rtol=1e-5, atol=1e-6 * np.abs(P_ref).max())
        assert np.linalg.eigvalsh(P).min() > 0


def test_c_and_casadi_estimators_agree_to_1e_12(params, rng):
    for estimator in layout.ESTIMATORS[1:]:
        for name in layout.estimator_functions(estimator):
            f_ca, f_c = generated.load(name), generated.load(name, backend="c")
            inputs = random_inputs(f_ca, rng, params, 100)
            error = worst_relative_error(evaluate_many(f_c, inputs), evaluate_many(f_ca, inputs))
            assert error < 1e-12, name


# --- the loops with estimation -------------------------------------------------------------


def balance(n: int):
    return np.zeros((n, 5)), np.zeros((n, 3))


def sine(n: int, amplitude: float = 1.0, frequency: float = 0.5):
    """y_d = a sin(ω t) and its four derivatives."""
    w, t = 2 * np.pi * frequency, np.arange(n) * H
    s, c = np.sin(w * t), np.cos(w * t)
    derivatives = [s, w * c, -(w**2) * s, -(w**3) * c, w**4 * s]
    return amplitude * np.column_stack(derivatives), np.zeros((n, 3))


QUIET = SensorSettings(
    gyro_noise_density=0.0, gyro_bias_random_walk=0.0, accel_noise_density=0.0,
    accel_bias=0.0, gyro_initial_bias=0.0, encoder_counts=2**30,
)  # fmt: skip


@pytest.mark.parametrize("estimator", ["kalman", "ekf", "complementary"])
def test_on_noiseless_sensors_the_estimate_converges_to_the_true_state(estimator):
    yd, phid = balance(3000)
    settings = runtime.LoopSettings(
        controller="lqr", estimator=estimator, sensors=runtime.Sensors(imu=QUIET)
    )
    p = runtime.artefacts.robot()
    run = runtime.run([0, 0.05, 0, 0, 0, 0], yd, phid, settings, p, runtime.controller_gains("lqr"))
    assert run.status == "ok"
    error = run.estimate[:, :6] - run.x[:-1]
    assert abs(error[0, 1]) < 1e-4  # from the readings at rest, then released
    assert np.abs(error[-500:, 1]).max() < 2e-4
    # The complementary filter's wheel rate is low-passed (10 Hz): it lags any motion.
    assert np.abs(error[-500:]).max() < (1e-3 if estimator == "complementary" else 2e-4)
    assert abs(run.x[-1, 1]) < 1e-3


@pytest.mark.parametrize("estimator", layout.ESTIMATORS[1:])
@pytest.mark.parametrize("controller", layout.CONTROLLERS)
def test_the_c_and_python_loops_agree_with_estimation(estimator, controller):
    yd, phid = sine(1500)
    phid[:, 0] = np.linspace(0, 1, len(phid))
    phid[:, 1] = 1 / (len(phid) * H)
    sensors = runtime.Sensors(delay=2, seed=11, imu=SensorSettings(imu_height=0.1))
    settings = runtime.LoopSettings(controller=controller, estimator=estimator, sensors=sensors)
    plant = runtime.artefacts.robot().as_dict() | {"m": 0.035, "R": 0.021}  # mismatched
    gains = runtime.controller_gains(controller)
    x0 = [0.0, 0.05, 0.0, 0.0, 0.0, 0.0]
    python = runtime.run(x0, yd, phid, settings, plant, gains)
    c = cloop.run(x0, yd, phid, settings, plant, gains)
    assert python.status == c.status
    assert len(python.t) == len(c.t)
    np.testing.assert_allclose(c.x, python.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.estimate, python.estimate, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.v, python.v, rtol=0, atol=1e-7)


@pytest.mark.parametrize("engine", ["python", "c"])
def test_a_delayed_reading_reaches_the_estimator_with_its_own_voltage(engine):
    """With a delay d the estimate is of x_{k−d}: on noiseless sensors as close to it as
    without a delay (a reading paired with the newest voltage instead: θ̇ off by 2e-2)."""
    d, yd = 5, sine(3000)[0]
    settings = runtime.LoopSettings(
        controller="lqr", estimator="ekf", sensors=runtime.Sensors(imu=QUIET, delay=d)
    )
    run = (runtime.run if engine == "python" else cloop.run)(
        np.zeros(6), yd, np.zeros((3000, 3)), settings, runtime.artefacts.robot(),
        runtime.controller_gains("lqr"),
    )  # fmt: skip
    error = run.estimate[1000:, :6] - run.x[1000 - d : len(run.x) - 1 - d]
    assert np.abs(error[:, 2]).max() < 1e-3
    assert np.abs(error[:, :2]).max() < 1e-4


def test_kalman_constants_carry_their_sample_period():
    p = runtime.artefacts.robot()
    e = E.design_constants("kalman", p, sample_period=2e-3)
    settings = runtime.LoopSettings(estimator="kalman", sample_period=2e-3)
    np.testing.assert_array_equal(runtime.estimation(settings, constants=e).constants, e)
    with pytest.raises(SettingsError, match=r"designed for a sample period of 0\.002 s"):
        runtime.estimation(runtime.LoopSettings(estimator="kalman"), constants=e)


def test_the_estimator_runs_on_the_design_robot_and_the_sensors_on_the_plant():
    """A track 10 % wider than designed reaches the readings: the heading the encoders
    give through the design's W / R is 10 % too large."""
    p = runtime.artefacts.robot()
    settings = runtime.LoopSettings(
        controller="lqr", estimator="kalman", sensors=runtime.Sensors(imu=QUIET)
    )
    np.testing.assert_array_equal(runtime.estimation(settings).p, p.as_vector())
    yd, phid = balance(3000)
    phid[:, 0] = 0.5
    plant = p.as_dict() | {"W": p.W * 1.1}
    run = runtime.run(np.zeros(6), yd, phid, settings, plant, runtime.controller_gains("lqr"))
    assert run.x[-1, 4] > 0.2
    assert run.estimate[-1, 4] == pytest.approx(run.x[-1, 4] * 1.1, rel=2e-3)


def test_a_fall_is_judged_on_the_true_state():
    yd, phid = balance(3000)
    settings = runtime.LoopSettings(controller="backstepping", estimator="complementary",
                                    sensors=runtime.Sensors(delay=2, seed=3))  # fmt: skip
    p = runtime.artefacts.robot()
    run = runtime.run([0, 0.05, 0, 0, 0, 0], yd, phid, settings, p,
                      runtime.controller_gains("backstepping"))  # fmt: skip
    assert run.status == "fell"
    assert abs(run.x[-1, 1]) > layout.FALL_ANGLE >= abs(run.x[-2, 1])
    assert len(run.estimate) == len(run.x) - 1


def test_bad_sensor_settings_are_refused_with_a_clear_message():
    yd, phid = balance(5)
    p = runtime.artefacts.robot()
    gains = runtime.controller_gains("lqr")

    def run(**settings):
        return runtime.run(np.zeros(6), yd, phid, runtime.LoopSettings(**settings), p, gains)

    with pytest.raises(SettingsError, match="gyro_noise_density must be"):
        SensorSettings(gyro_noise_density=-1e-3)
    with pytest.raises(SettingsError, match=r"delay \(10 samples\) must be below the run's 5"):
        run(estimator="kalman", sensors=runtime.Sensors(delay=10))
    with pytest.raises(SettingsError, match=r"imu_height must be in \[0, H\]"):
        run(estimator="ekf", sensors=runtime.Sensors(imu=SensorSettings(imu_height=0.5)))
    with pytest.raises(SettingsError, match=r"imu_forward must be in \[-D/2, D/2\]"):
        run(estimator="kalman", sensors=runtime.Sensors(imu=SensorSettings(imu_forward=-0.2)))
    with pytest.raises(SettingsError, match="unknown estimator 'kalmann'"):
        runtime.LoopSettings(estimator="kalmann")
    with pytest.raises(SettingsError, match="gyro_noise is the noise on the true"):
        runtime.LoopSettings(estimator="kalman", sensors=runtime.Sensors(gyro_noise=0.01))
    with pytest.raises(SettingsError, match=r"designed for a sample period of 0\.001 s"):
        run(estimator="kalman", sample_period=2e-3)
    with pytest.raises(SettingsError, match="kalman constants must have shape"):
        runtime.estimation(runtime.LoopSettings(estimator="kalman"), constants=np.zeros(3))
