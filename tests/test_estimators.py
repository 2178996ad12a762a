"""The estimators against independent numbers: the Kalman gain against the Riccati
recursion iterated to convergence, the linearized sensors against the linear model,
each filter on measurements simulated from the ``exact`` form (lambdified here, a
stabilising state feedback written here), the complementary filter's closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from twr_symbolic import layout, parameters
from twr_symbolic.design import estimators as E
from twr_symbolic.design import lqr
from twr_symbolic.errors import DesignError, SettingsError
from twr_symbolic.model import linearization, mechanics, sensors
from twr_symbolic.model.sensors import SensorSettings
from twr_symbolic.model.symbols import INPUTS, STATE, SYMBOLS

H = layout.DEFAULT_SAMPLE_PERIOD
P_SYMBOLS = [SYMBOLS[name] for name in parameters.NAMES]


@pytest.fixture(scope="module")
def params() -> parameters.Parameters:
    return parameters.load("paper")


@pytest.fixture(scope="module")
def kf(params) -> E.KalmanFilter:
    """The filter of the noise model the tests simulate: the model trusted (no model noise)."""
    assert E.DEFAULT_MODEL_NOISE == 0.0
    return E.kalman_filter(params)


@pytest.fixture(scope="module")
def plant(params):
    """(ẋ(x, v), y(x, v, bias)) of the exact form at the paper robot, default mount."""
    eom = mechanics.derive("exact")
    mount = sensors.mount_substitutions(SensorSettings(), params)
    f = sp.lambdify([list(STATE), list(INPUTS), P_SYMBOLS], eom.state_derivative, cse=True)
    y = sensors.measurement(eom).xreplace(mount)
    g = sp.lambdify([list(STATE), list(INPUTS), P_SYMBOLS, sensors.gyro_bias], y, cse=True)
    p = params.as_vector()
    return (
        lambda x, v: np.asarray(f(x, v, p), dtype=float).ravel(),
        lambda x, v, b: np.asarray(g(x, v, p, b), dtype=float).ravel(),
    )


@pytest.fixture(scope="module")
def feedback(params):
    """v(x, reference): sampled LQR on the true state (pitch and yaw), the test's driver."""
    linear = linearization.evaluate(linearization.linearize(mechanics.derive("exact")), params)
    K_p = lqr.dlqr(linear.pitch_A, linear.pitch_B, np.diag([1, 1, 0.1, 0.1])).K[0]
    K_y = lqr.dlqr(linear.yaw_A, linear.yaw_B).K[0]

    def law(x, ref):
        u1 = -K_p @ (x[:4] - ref[:4])
        u2 = -K_y @ (x[4:] - ref[4:])
        return np.array([(u1 - u2) / 2, (u1 + u2) / 2])

    return law


def simulate(plant, feedback, n, *, bias=0.02, step_at=0.3, rng=None, kf=None, q_v=0.0):
    """n samples: true states x_k, measurements y_k (with v_{k−1}) and commands v_k.

    θ_ref steps to 3 rad and φ_ref to 0.5 rad at ``step_at``. With ``rng``: the noise
    of the filter's model (voltage held over each sample, the bias's random walk, the
    sensors' white noise of ``kf.R_sensors``).
    """
    f, measure = plant
    x, v_prev, b = np.zeros(6), np.zeros(2), bias
    xs, ys, vs, bs = [], [], [], []
    sigma_w = q_v / math.sqrt(H)
    walk = SensorSettings().gyro_bias_random_walk * math.sqrt(H)
    for k in range(n):
        y = measure(x, v_prev, b)
        if rng is not None:
            y = y + rng.normal(0.0, np.sqrt(np.diag(kf.R_sensors)))
        ref = np.array([3.0, 0, 0, 0, 0.5, 0]) if k * H >= step_at else np.zeros(6)
        v = feedback(x, ref)
        xs.append(x), ys.append(y), vs.append(v), bs.append(b)
        acting = v + (rng.normal(0.0, sigma_w, 2) if rng is not None else 0.0)
        dt = H / 4
        for _ in range(4):  # RK4, the voltage held
            k1 = f(x, acting)
            k2 = f(x + dt / 2 * k1, acting)
            k3 = f(x + dt / 2 * k2, acting)
            k4 = f(x + dt * k3, acting)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        v_prev = acting
        if rng is not None:
            b = b + rng.normal(0.0, walk)
    return np.array(xs), np.array(ys), np.array(vs), np.array(bs)


def run_kf(kf, ys, vs, z0, start):
    """ẑ_k for k ≥ start (ẑ_{start−1} = z0), each step with y_k and v_{k−1}."""
    z, out = np.asarray(z0, dtype=float), []
    for k in range(start, len(ys)):
        z = kf.step(z, ys[k], vs[k - 1])
        out.append(z)
    return np.array(out)


# --- the linear model of the filter -------------------------------------------------------


def test_the_linearized_sensors_are_the_linear_model_seen_at_the_mount(params):
    settings = SensorSettings(imu_height=0.1, imu_forward=0.01)
    kf = E.kalman_filter(params, settings)
    lin = linearization.evaluate(linearization.linearize(mechanics.derive("exact")), params)
    A, B = lin.A, lin.B
    h, f = 0.1, 0.01
    psi_row = np.eye(6)[1]
    # acc_x = R θ̈ + h ψ̈ − g ψ, acc_z = g − f ψ̈ at first order (q̈ = A x + B v).
    C = np.zeros((5, 7))
    C[0, 3], C[0, 6] = 1.0, 1.0
    C[1, :6] = params.R * A[2] + h * A[3] - params.g * psi_row
    C[2, :6] = -f * A[3]
    half = params.W / (2 * params.R)
    C[3, :6] = [1, -1, 0, 0, -half, 0]
    C[4, :6] = [1, -1, 0, 0, half, 0]
    D = np.vstack([np.zeros(2), params.R * B[2] + h * B[3], -f * B[3], np.zeros(2), np.zeros(2)])
    np.testing.assert_allclose(kf.C, C, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(kf.D, D, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(kf.y0, [0, 0, params.g, 0, 0], atol=0)


def test_the_discrete_model_and_its_noise(kf, params):
    lin = linearization.evaluate(linearization.linearize(mechanics.derive("exact")), params)
    Ad, Bd = lqr.zoh_discretize(lin.A, lin.B, H)
    np.testing.assert_allclose(kf.Ad[:6, :6], Ad, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(kf.Bd[:6], Bd, rtol=1e-12, atol=1e-14)
    assert kf.Ad[6, 6] == 1 and not kf.Ad[6, :6].any() and not kf.Bd[6].any()
    sigma = E.DEFAULT_VOLTAGE_NOISE**2 / H
    tiny = 1e-14 * np.abs(kf.Q).max()  # structural zeros (pitch × yaw) up to rounding
    np.testing.assert_allclose(kf.Q[:6, :6], sigma * Bd @ Bd.T, rtol=1e-12, atol=tiny)
    assert kf.Q[6, 6] == pytest.approx(SensorSettings().gyro_bias_random_walk ** 2 * H)
    R_sensors = np.diag(SensorSettings().measurement_std(H) ** 2)
    np.testing.assert_allclose(kf.R, R_sensors + sigma * kf.D @ kf.D.T, rtol=1e-12)
    np.testing.assert_allclose(kf.N, sigma * kf.Bd @ kf.D.T, rtol=1e-12, atol=1e-14)
    # Model noise: σ_m² h on θ̇ and ψ̇ only, the rest unchanged.
    tuned = E.kalman_filter(params, model_noise_density=3.0)
    added = np.diag([0, 0, 1, 1, 0, 0, 0]) * 3.0**2 * H
    np.testing.assert_allclose(tuned.Q - kf.Q, added, rtol=1e-12, atol=1e-18)
    np.testing.assert_array_equal(tuned.R, kf.R)


def test_the_steady_gain_is_the_riccati_recursion_iterated_to_convergence(kf):
    # The filter's own covariance recursion with the cross-covariance N, from an exact
    # start (P_post = 0 a sample before, so that the prediction holds the noise N comes from).
    A, C, Q, R, N = kf.Ad, kf.C, kf.Q, kf.R, kf.N
    P = Q.copy()
    for _ in range(20_000):
        S = C @ P @ C.T + R + C @ N + N.T @ C.T
        K = np.linalg.solve(S, (P @ C.T + N).T).T
        L = np.eye(7) - K @ C  # Joseph's form: the short one loses symmetry and sign
        posterior = L @ P @ L.T + K @ R @ K.T - L @ N @ K.T - K @ N.T @ L.T
        P_next = A @ posterior @ A.T + Q
        P_next = (P_next + P_next.T) / 2
        if np.allclose(P_next, P, rtol=1e-14, atol=1e-22):
            break
        P = P_next
    else:
        pytest.fail("the Riccati recursion did not converge")
    np.testing.assert_allclose(kf.P, P, rtol=1e-9, atol=1e-12 * np.abs(P).max())
    np.testing.assert_allclose(kf.K, K, rtol=1e-9, atol=1e-11 * np.abs(K).max())
    np.testing.assert_allclose(kf.P_post, posterior, rtol=1e-8, atol=1e-12 * np.abs(P).max())


def test_the_error_covariances_are_positive_definite_and_the_filter_stable(kf):
    assert np.linalg.eigvalsh(kf.P).min() > 0
    assert np.linalg.eigvalsh(kf.P_post).min() > 0
    gain = np.linalg.eigvalsh(kf.P - kf.P_post)  # a correction never hurts
    assert gain.min() > -1e-12 * gain.max()
    assert np.abs(np.linalg.eigvals(kf.F)).max() < 0.999
    # The step's matrices are the prediction and the correction.
    z, y, v = np.linspace(-1, 1, 7), np.array([0.1, 0.2, 9.7, 0.3, 0.5]), np.array([1.0, -2.0])
    prediction = kf.Ad @ z + kf.Bd @ v
    corrected = prediction + kf.K @ (y - kf.C @ prediction - kf.D @ v - kf.y0)
    np.testing.assert_allclose(kf.step(z, y, v), corrected, rtol=1e-12, atol=1e-12)
    expression = kf.expression()
    values = dict(zip(E.ESTIMATOR_STATE, z)) | dict(zip(sensors.MEASUREMENT_SYMBOLS, y))
    values |= dict(zip(INPUTS, v))
    np.testing.assert_allclose(
        np.array(expression.xreplace(values), dtype=float).ravel(), corrected, rtol=1e-12
    )


def test_the_default_filter_improves_on_each_raw_sensor(kf, params):
    # Bounds from the sensors alone (the filter's own numbers are checked against a
    # simulation under its noise below): ψ̇ no worse than one gyro sample, the bias
    # better than one gyro sample (it averages), ψ far better than one accelerometer
    # sample's tilt (σ_acc / g), which the gyro's integral smooths.
    gyro, acc = SensorSettings().measurement_std(H)[:2]
    std = kf.std
    assert std[3] < gyro
    assert std[6] < gyro / 10
    assert std[1] < acc / params.g / 10


def test_bad_filter_settings_are_refused(params):
    with pytest.raises(SettingsError, match="voltage_noise_density"):
        E.kalman_filter(params, voltage_noise_density=0.0)
    with pytest.raises(SettingsError, match="imu_forward"):
        E.kalman_filter(params, SensorSettings(imu_forward=1.0))
    with pytest.raises(SettingsError, match="form"):
        E.kalman_filter(params, form="linear")
    with pytest.raises(SettingsError, match="sample_period"):
        E.kalman_filter(params, sample_period=-1e-3)


# --- the Kalman filter on simulated measurements ------------------------------------------


def test_initial_estimate_from_samples_at_rest(params, rng):
    # Held still, tilted: no acceleration (a hand holds it, not the model).
    held = dict(zip(STATE, (0.3, 0.1, 0, 0, 0.2, 0))) | {sensors.gyro_bias: 0.02}
    held |= dict(zip(mechanics.q_ddot, (0, 0, 0)))
    held |= sensors.mount_substitutions(SensorSettings(), params)
    held |= {SYMBOLS[k]: value for k, value in params.as_dict().items()}
    y = np.array(sensors.measurement().xreplace(held), dtype=float).ravel()
    z0 = E.initial_estimate(np.tile(y, (50, 1)), params)
    np.testing.assert_allclose(z0, [0.3, 0.1, 0, 0, 0.2, 0, 0.02], atol=1e-14)
    # With noise: the bias is the gyro's mean, its error the noise over √N.
    std = SensorSettings().measurement_std(H)
    trials = np.array(
        [
            E.initial_estimate(np.tile(y, (200, 1)) + rng.normal(0, std, (200, 5)), params)
            for _ in range(400)
        ]
    )
    assert np.std(trials[:, 6]) == pytest.approx(std[0] / math.sqrt(200), rel=0.15)
    assert np.std(trials[:, 1]) == pytest.approx(
        std[1] / math.sqrt(200) / params.g, rel=0.15
    )  # tilt noise ≈ acc noise / g
    with pytest.raises(SettingsError, match="samples must be N×5"):
        E.initial_estimate(np.zeros((3, 4)), params)


def test_the_kalman_filter_follows_the_robot_on_noiseless_measurements(kf, params, plant, feedback):
    xs, ys, vs, bs = simulate(plant, feedback, 2500)
    start = 200  # 0.2 s at rest: the initialisation's samples
    z0 = E.initial_estimate(ys[:start], params)
    assert z0[6] == pytest.approx(0.02, abs=1e-12)
    zs = run_kf(kf, ys, vs, z0, start)
    truth = np.column_stack([xs[start:], bs[start:]])
    error = np.abs(zs - truth).max(axis=0)
    moved = np.abs(truth).max(axis=0)
    assert moved[1] > 0.04 and moved[0] > 2.4  # the robot drove towards 3 rad, leaning 2.5°
    # Only the nonlinearity is left: ψ within 0.1 % of its swing.
    assert error[1] < 1e-3 * moved[1]
    assert error[0] < 1e-3 * moved[0]
    assert error[6] < 1e-3


def test_the_kalman_filter_converges_from_a_wrong_start(kf, params, plant, feedback):
    xs, ys, vs, bs = simulate(plant, feedback, 4000, step_at=0.0)
    offset = np.array([0.1, 0.05, 0.5, -0.3, 0.1, 0.2, 0.01])
    zs = run_kf(kf, ys, vs, offset, 1)
    error = np.linalg.norm(zs - np.column_stack([xs[1:], bs[1:]]), axis=1)
    # The slowest mode of F decays as ρ^k: 650× in 4 s (ρ = 0.99838).
    rho = np.abs(np.linalg.eigvals(kf.F)).max()
    assert rho**4000 < 2e-3
    assert error[-1] < error[:10].max() / 300


@pytest.mark.slow
def test_the_kalman_filter_s_error_is_the_predicted_one_under_its_noise(kf, plant, feedback):
    # Balancing under the filter's own noise (the voltage disturbance shakes the robot,
    # so it is not at rest for an initialisation: the filter starts from the truth).
    rng = np.random.default_rng(5)
    xs, ys, vs, bs = simulate(
        plant, feedback, 15_000, rng=rng, kf=kf, q_v=E.DEFAULT_VOLTAGE_NOISE, step_at=1e9
    )
    zs = run_kf(kf, ys, vs, np.append(xs[0], bs[0]), 1)
    error = zs - np.column_stack([xs[1:], bs[1:]])
    measured = error[3000:].std(axis=0)  # after 3 s: the start's transient gone
    assert measured[3] == pytest.approx(kf.std[3], rel=0.05)  # ψ̇: fast, well sampled
    for i in (0, 1, 2, 5, 6):  # slower errors: 12 s hold a few dozen of their times
        assert measured[i] == pytest.approx(kf.std[i], rel=0.3), (i, measured / kf.std)


# --- the complementary filter -------------------------------------------------------------


def run_cf(cf, params, s0, ys):
    s, out = np.asarray(s0, dtype=float), []
    for y in ys:
        s, x = cf.step(s, y, params)
        out.append(x)
    return np.array(out)


def accelerometer_at(tilt, g):
    return -g * np.sin(tilt), g * np.cos(tilt)


def test_complementary_filter_coefficients_and_refusals():
    cf = E.complementary_filter()
    assert cf.crossover == E.DEFAULT_CROSSOVER == 0.5
    assert cf.alpha == pytest.approx(math.exp(-2 * math.pi * 0.5 * 1e-3))
    assert cf.beta == pytest.approx(math.exp(-2 * math.pi * 10 * 1e-3))
    with pytest.raises(SettingsError, match="crossover"):
        E.complementary_filter(crossover=0.0)
    with pytest.raises(SettingsError, match="crossover"):
        E.complementary_filter(crossover=600.0)  # above Nyquist at 1 kHz


def test_at_dc_the_complementary_filter_is_the_accelerometer(params):
    cf = E.complementary_filter()
    ax, az = accelerometer_at(0.1, params.g)
    n = 3000
    ys = np.tile([0.02, ax, az, 0.0, 0.0], (n, 1))  # gyro: only its bias 0.02
    s0 = [0.0, 0.02, 0, 0, 0, 0]
    xs = run_cf(cf, params, s0, ys)
    # e_k = α^k e_0 (no rate): at 3 s, 0.1 · α³⁰⁰⁰ = 0.1 · e^{-3π}.
    assert xs[-1, 1] - 0.1 == pytest.approx(-0.1 * cf.alpha**n, rel=1e-9)
    # A bias error δb leaves α h δb / (1 − α) ≈ δb / (2π f_c).
    xs = run_cf(cf, params, [0.1, 0.0, 0, 0, 0, 0], np.tile([0.02, ax, az, 0, 0], (20_000, 1)))
    steady = cf.alpha * H * 0.02 / (1 - cf.alpha)
    assert xs[-1, 1] - 0.1 == pytest.approx(steady, rel=1e-6)
    # (h / (e^{2π f_c h} − 1): the continuous filter's τ δb to within π f_c h)
    assert steady == pytest.approx(0.02 / (2 * math.pi * 0.5), rel=2e-3)


def test_with_an_exact_gyro_the_error_decays_whatever_the_motion(params):
    cf = E.complementary_filter()
    t = np.arange(1, 1501) * H
    tilt = 0.2 * np.sin(2 * math.pi * 3 * t) + 0.1 * np.sin(2 * math.pi * 0.2 * t)
    rate = np.diff(np.concatenate([[0.0], tilt])) / H  # the mean rate over each sample
    ax, az = accelerometer_at(tilt, params.g)
    ys = np.column_stack([rate + 0.01, ax, az, np.zeros_like(t), np.zeros_like(t)])
    xs = run_cf(cf, params, [0.05, 0.01, 0, 0, 0, 0], ys)
    expected = 0.05 * cf.alpha ** np.arange(1, len(t) + 1)
    np.testing.assert_allclose(xs[:, 1] - tilt, expected, rtol=1e-8, atol=1e-13)


@pytest.mark.parametrize("frequency", [0.05, 0.5, 5.0, 50.0])
def test_the_accelerometer_passes_below_the_crossover_only(params, frequency):
    # A horizontal acceleration a sin(ωt) on acc_x, no rotation: the tilt error follows
    # the discrete low-pass (1 − α) / (1 − α e^{−jωh}), of amplitude a / g at DC.
    cf = E.complementary_filter()
    a, g = 1e-3, params.g
    n = round(8 / min(frequency, 0.5) / H)
    t = np.arange(n) * H
    ys = np.column_stack(
        [np.zeros(n), a * np.sin(2 * math.pi * frequency * t), np.full(n, g), np.zeros((n, 2))]
    )
    xs = run_cf(cf, params, np.zeros(6), ys)
    tail = slice(n // 2, n)  # the steady state
    w = 2 * math.pi * frequency
    basis = np.column_stack([np.sin(w * t[tail]), np.cos(w * t[tail])])
    amplitude = np.hypot(*np.linalg.lstsq(basis, xs[tail, 1], rcond=None)[0])
    gain = abs((1 - cf.alpha) / (1 - cf.alpha * np.exp(-1j * w * H)))
    assert amplitude == pytest.approx(gain * a / g, rel=1e-4)
    if frequency <= 0.05:
        assert gain > 0.99
    if frequency >= 5.0:
        assert gain < 0.11


def test_the_encoders_give_the_angles_and_the_rates(params):
    cf = E.complementary_filter(rate_cutoff=20.0)
    n, wheel_rate, yaw_rate = 2000, 2.0, 0.5
    t = np.arange(1, n + 1) * H
    half = params.W / (2 * params.R)
    # θ − ψ at 2 rad/s, ψ = 0, φ at 0.5 rad/s (no quantization).
    enc_l, enc_r = wheel_rate * t - half * yaw_rate * t, wheel_rate * t + half * yaw_rate * t
    ys = np.column_stack([np.zeros(n), np.zeros(n), np.full(n, params.g), enc_l, enc_r])
    xs = run_cf(cf, params, np.zeros(6), ys)
    np.testing.assert_allclose(xs[:, 0], wheel_rate * t, rtol=1e-12)
    np.testing.assert_allclose(xs[:, 4], yaw_rate * t, rtol=1e-12)
    decay = cf.beta ** np.arange(1, n + 1)
    np.testing.assert_allclose(xs[:, 2], wheel_rate * (1 - decay), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(xs[:, 5], yaw_rate * (1 - decay), rtol=1e-9, atol=1e-12)


def test_the_complementary_filter_on_the_simulated_robot(params, plant, feedback):
    xs, ys, _, _ = simulate(plant, feedback, 2500)
    cf = E.complementary_filter()
    start = 200
    s0 = cf.initial_state(ys[:start], params)
    assert s0[1] == pytest.approx(0.02, abs=1e-12)  # the bias, from the gyro at rest
    est = run_cf(cf, params, s0, ys[start:])
    error = est[:, 1] - xs[start:, 1]
    # What the accelerometer adds to the tilt is the mount's acceleration over g,
    # d ≈ −(R θ̈ + L ψ̈) / g (θ̈, ψ̈ by differences of the true rates); the filter passes
    # it through its low-pass: e_k = α e_{k−1} + (1 − α) d_k.
    rates = np.gradient(xs[:, 2:4], H, axis=0)
    d = -(params.R * rates[:, 0] + params.L * rates[:, 1]) / params.g
    predicted, e = [], 0.0
    for dk in d[start:]:
        e = cf.alpha * e + (1 - cf.alpha) * dk
        predicted.append(e)
    rms = np.sqrt(np.mean(error**2))
    assert rms == pytest.approx(np.sqrt(np.mean(np.square(predicted))), rel=0.05)
    assert np.abs(error - predicted).max() < 0.05 * np.abs(error).max()
    assert rms < 0.2 * np.abs(xs[:, 1]).max()
    # θ is the encoders' mean plus ψ̂: its error is ψ̂'s.
    np.testing.assert_allclose(est[:, 0] - xs[start:, 0], error, atol=1e-12)


# --- the extended Kalman filter's model ---------------------------------------------------


@pytest.fixture(scope="module")
def ekf(params) -> E.ExtendedKalmanModel:
    return E.extended_kalman_model(params)


@pytest.fixture(scope="module")
def transition(ekf, params):
    f = sp.lambdify(
        [list(E.ESTIMATOR_STATE), list(INPUTS), P_SYMBOLS], ekf.transition_expanded(), cse=True
    )
    return lambda z, v: np.asarray(f(z, v, params.as_vector()), dtype=float).ravel()


def evaluate(definitions, expr, values):
    """``expr`` at numeric ``values``, the stages evaluated one after the other."""
    values = dict(values)
    for symbol, value in definitions:
        values[symbol] = float(value.xreplace(values))
    return np.array([float(e.xreplace(values)) for e in expr])


def rk4(f, x, v, h, n=1):
    dt = h / n
    for _ in range(n):
        k1 = f(x, v)
        k2 = f(x + dt / 2 * k1, v)
        k3 = f(x + dt / 2 * k2, v)
        k4 = f(x + dt * k3, v)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_the_ekf_step_is_rk4_of_the_flow_over_a_sample(transition, plant, params):
    f, _ = plant
    z = np.array([0.3, 0.2, 3.0, -2.0, 0.4, 1.5, 0.01])
    v = np.array([2.0, -1.0])
    step = transition(z, v)
    np.testing.assert_allclose(step[:6], rk4(f, z[:6], v, H), rtol=1e-12, atol=1e-13)
    assert step[6] == z[6]
    flow = solve_ivp(lambda t, x: f(x, v), (0, H), z[:6], rtol=1e-12, atol=1e-14, method="DOP853")
    error = np.abs(step[:6] - flow.y[:, -1]).max()
    assert error < 3e-5  # RK4's error in one step of a fast motion (θ̇ = 3 rad/s)
    # Substeps: the local error of RK4 falls as (h/n)⁵ · n.
    definitions, x_next = E.discrete_model(mechanics.derive("exact"), H, "rk4", 2)
    values = dict(zip(STATE, z[:6])) | dict(zip(INPUTS, v))
    values |= {SYMBOLS[k]: val for k, val in params.as_dict().items()}
    halved = np.abs(evaluate(definitions, x_next, values) - flow.y[:, -1]).max()
    assert error / halved == pytest.approx(16, rel=0.2)


def test_the_euler_model_is_one_euler_step(params, plant):
    f, _ = plant
    x, v = np.array([0.1, -0.1, 1.0, 0.5, 0.2, -0.3]), np.array([1.0, 1.5])
    definitions, x_next = E.discrete_model(mechanics.derive("exact"), H, "euler")
    values = dict(zip(STATE, x)) | dict(zip(INPUTS, v))
    values |= {SYMBOLS[k]: val for k, val in params.as_dict().items()}
    np.testing.assert_allclose(
        evaluate(definitions, x_next, values), x + H * f(x, v), rtol=1e-13, atol=1e-15
    )
    with pytest.raises(SettingsError, match="method"):
        E.discrete_model(mechanics.derive("exact"), H, "midpoint")


def test_the_ekf_noise_is_the_kalman_filter_s(ekf, kf):
    assert ekf.measurement == sensors.measurement(mechanics.derive("exact"))
    np.testing.assert_array_equal(ekf.Q, kf.Q)
    np.testing.assert_array_equal(ekf.R, kf.R)
    np.testing.assert_array_equal(ekf.N, kf.N)
    assert np.linalg.eigvalsh(ekf.P0).min() > 0
    assert ekf.mount == {sensors.imu_height: 0.072, sensors.imu_forward: 0.0}


@pytest.mark.slow
def test_an_ekf_on_the_model_converges_to_the_true_state(ekf, transition, params, plant, feedback):
    # The EKF of the model's docstring, its Jacobians by central differences here.
    mount = ekf.mount
    y_of = sp.lambdify(
        [list(E.ESTIMATOR_STATE), list(INPUTS), P_SYMBOLS],
        ekf.measurement.xreplace(mount),
        cse=True,
    )
    p = params.as_vector()

    def measure(z, v):
        return np.asarray(y_of(z, v, p), dtype=float).ravel()

    def jacobian(fun, z, v, eps=1e-6):
        cols = [(fun(z + eps * e, v) - fun(z - eps * e, v)) / (2 * eps) for e in np.eye(7)]
        return np.column_stack(cols)

    xs, ys, vs, bs = simulate(plant, feedback, 1500, step_at=0.0)
    z = np.array([0.1, 0.08, 0.5, -0.3, 0.1, 0.2, 0.0])  # true bias 0.02
    P = ekf.P0 + np.diag(np.append(z[:6], 0.02) ** 2)  # a prior that covers the offsets
    for k in range(1, len(ys)):
        v = vs[k - 1]
        A = jacobian(transition, z, v)
        z, P = transition(z, v), A @ P @ A.T + ekf.Q
        C = jacobian(measure, z, v)
        S = C @ P @ C.T + ekf.R + C @ ekf.N + ekf.N.T @ C.T
        K = np.linalg.solve(S, (P @ C.T + ekf.N).T).T
        z, P = z + K @ (ys[k] - measure(z, v)), P - K @ S @ K.T
    error = z - np.append(xs[-1], bs[-1])
    assert np.abs(error[:6]).max() < 1e-4
    assert abs(error[6]) < 1e-4


def test_an_unobservable_sensor_set_is_refused(kf):
    with pytest.raises(DesignError, match="not observable"):
        E.require_observable(kf.Ad, kf.C[:3])  # without the encoders θ and φ are unseen
    with pytest.raises(DesignError, match="not observable"):
        E.require_observable(kf.Ad, kf.C[[1, 3, 4]])  # without the gyro: the bias unseen
    E.require_observable(kf.Ad, kf.C)
