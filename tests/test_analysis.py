"""The sampled loop's margins and responses: against a hand computation from the state-space
model, python-control's own polynomial method, the closed loop's eigenvalues, the
symbolic design's equivalent gains and the nonlinear simulation."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import scipy.optimize
import scipy.signal

from twr_symbolic import cli
from twr_symbolic.runtime import artefacts
from twr_symbolic.runtime import loop as runtime
from twr_symbolic.runtime.inputs import controller_gains
from twr_symbolic.sensor_settings import SensorSettings
from twr_symbolic.studies import analysis, scenarios
from twr_symbolic.studies.analysis import figures, linear_loop

UNIT = re.compile(r"\[[^\]]+\]")


@pytest.fixture(scope="module")
def paper() -> analysis.Analysis:
    return analysis.analyze()


def _hand_pitch_loop():
    """L(z) = K (zI − Φ)⁻¹ Γ of the paper robot's LQR pitch loop, from the manifest's
    linear model (scipy's zero-order hold) and the recorded K."""
    info = artefacts.recorded()
    model, h = info["linear_model"], info["hardware"]["sample_period"]
    a, b = np.array(model["pitch_A"]), np.array(model["pitch_B"])
    phi, gamma, *_ = scipy.signal.cont2discrete((a, b, np.eye(4), np.zeros((4, 1))), h, "zoh")
    k = np.array(info["default_inputs"]["twr_state_feedback_pitch"]["K"])[None, :]
    return phi, gamma, k, h


def _hand_response(phi, gamma, k, h, w):
    z = np.exp(1j * w * h)
    return (k @ np.linalg.solve(z * np.eye(len(phi)) - phi, gamma)).item()


def test_the_lqr_pitch_margins_are_the_hand_computation_s(paper):
    phi, gamma, k, h = _hand_pitch_loop()
    L = lambda w: _hand_response(phi, gamma, k, h, w)  # noqa: E731
    grid = np.geomspace(2 * np.pi * 0.01, np.pi / h, 20_000)
    values = np.array([L(w) for w in grid])
    # The gain crossover |L| = 1 and the phase margin there.
    (i,) = np.flatnonzero(np.diff(np.sign(np.abs(values) - 1)))
    wc = scipy.optimize.brentq(lambda w: abs(L(w)) - 1, grid[i], grid[i + 1], xtol=1e-12)
    pm = 180 + np.degrees(np.angle(L(wc)))
    # The crossings of the negative real axis: 1/|L| there are the gain margins.
    crossings = [
        scipy.optimize.brentq(lambda w: L(w).imag, grid[j], grid[j + 1], xtol=1e-12)
        for j in np.flatnonzero(np.diff(np.sign(values.imag)))
        if values[j].real < 0
    ]  # fmt: skip
    gains = sorted(1 / abs(L(w)) for w in crossings)
    m = paper.controllers["lqr"].margins["pitch"]
    assert m.crossover == pytest.approx(wc / (2 * np.pi), rel=1e-5)
    assert m.phase == pytest.approx(pm, abs=1e-3)
    assert m.delay == pytest.approx(np.radians(pm) / wc, rel=1e-5)
    lower = [g for g in gains if g < 1]
    upper = [g for g in gains if g > 1]
    assert m.gain_lower == pytest.approx(max(lower), rel=1e-5)
    assert m.gain_upper is None if not upper else m.gain_upper == pytest.approx(min(upper))
    sensitivity = np.abs(1 / (1 + values))
    assert m.sensitivity_peak == pytest.approx(sensitivity.max(), rel=1e-3)


def test_python_control_s_nyquist_criterion_brackets_the_lower_gain_margin(paper):
    # python-control's own Nyquist count and feedback on the hand model: one unstable
    # open-loop pole (the pendulum), so the loop is stable exactly when −1 is circled
    # once counter-clockwise (count −1). (Its polynomial margins, through a transfer
    # function, put this margin at 0.390, where the loop is already unstable.)
    import control

    phi, gamma, k, h = _hand_pitch_loop()
    assert np.sum(np.abs(np.linalg.eigvals(phi)) > 1 + 1e-9) == 1
    lower = paper.controllers["lqr"].margins["pitch"].gain_lower
    for factor, stable in ((1.005, True), (0.995, False)):
        loop = control.ss(phi, gamma, factor * lower * k, 0, dt=h)
        assert (control.nyquist_response(loop).count == -1) == stable, factor
        poles = control.feedback(loop, 1).poles()
        assert (np.max(np.abs(poles)) < 1) == stable, factor


def _scaled_radius(loop: linear_loop.LinearLoop, at: str, factor: float, extra: int = 0) -> float:
    """The spectral radius of 1 + factor · z^(−extra) · L, the loop broken at ``at``: the
    channel scaled and delayed by ``extra`` more samples (a shift register r of its
    feedback, r₁⁺ = L's output, u = −factor · r_extra)."""
    a, b, c = loop.broken_at(at)  # L = c (zI − a)⁻¹ b
    n = len(a)
    big = np.zeros((n + extra, n + extra))
    if extra:
        big[:n, :n] = a
        big[:n, [n + extra - 1]] = -factor * b
        big[n, :n] = c[0]
        big[n + 1 :, n : n + extra - 1] = np.eye(extra - 1)
    else:
        big = a - factor * b @ c
    kept = np.concatenate([loop.moving, np.arange(n, n + extra)])
    return float(np.max(np.abs(np.linalg.eigvals(big[np.ix_(kept, kept)]))))


@pytest.mark.parametrize("controller", ["lqr", "backstepping"])
def test_the_gain_margins_are_where_the_closed_loop_s_eigenvalues_leave_the_unit_circle(
    paper, controller
):
    c = paper.controllers[controller]
    assert _scaled_radius(c.loop, "pitch", 1.0) == pytest.approx(c.spectral_radius, abs=1e-12)
    for at, m in c.margins.items():
        for margin in (m.gain_lower, m.gain_upper):
            if margin is not None:
                inside = 1 + 0.01 * np.sign(1 - margin)  # towards 1
                assert _scaled_radius(c.loop, at, margin * inside) < 1, (at, margin)
                assert _scaled_radius(c.loop, at, margin / inside) > 1, (at, margin)


def test_the_delay_margin_is_the_extra_delay_the_closed_loop_takes(paper):
    c = paper.controllers["backstepping"]
    m = c.margins["left"]
    samples = m.delay_samples  # 23.5 on the paper robot
    assert 5 < samples < 100 and abs(samples - round(samples)) > 0.05
    assert _scaled_radius(c.loop, "left", 1.0, int(samples)) < 1
    assert _scaled_radius(c.loop, "left", 1.0, int(samples) + 1) > 1


def _continuous_margins(K):
    """The continuous pitch loop K (sI − A)⁻¹ B of the manifest's linear model, as the
    robustness notebook computes it: the factors κ that keep A − κ B K Hurwitz (an upper
    one if there is one below 50), the last gain crossover and its phase margin."""
    model = artefacts.recorded()["linear_model"]
    a, b = np.array(model["pitch_A"]), np.array(model["pitch_B"])
    rightmost = lambda k: np.linalg.eigvals(a - k * b @ K).real.max()  # noqa: E731
    low = scipy.optimize.brentq(rightmost, 0.05, 1.0, xtol=1e-12)
    high = scipy.optimize.brentq(rightmost, 1.0, 50.0, xtol=1e-12) if rightmost(50) > 0 else None
    L = lambda w: (K @ np.linalg.solve(1j * w * np.eye(4) - a, b)).item()  # noqa: E731
    grid = np.geomspace(0.1, 1e3, 20_000)
    i = np.flatnonzero(np.diff(np.sign(np.abs([L(w) for w in grid]) - 1)))[-1]
    wc = scipy.optimize.brentq(lambda w: abs(L(w)) - 1, grid[i], grid[i + 1], xtol=1e-12)
    return low, high, wc, 180 + np.degrees(np.angle(L(wc)))


def test_the_nominal_loops_margins_are_the_continuous_ones_less_the_hold_s_lag(paper, paper_design):
    # The sampled loop (true state, no delay) against the continuous one of the symbolic
    # design's gains: the same gain margins within 2 % and, at the crossover ω_c, the
    # phase margin less the zero-order hold's lag ω_c h / 2. Backstepping's is thin
    # (×0.67–1.27, 11° continuous), LQR's wide.
    h = paper.sample_period
    lqr_k = np.array(artefacts.recorded()["default_inputs"]["twr_state_feedback_pitch"]["K"])
    for name, K in (("backstepping", paper_design.pitch_equivalent_gain()),
                    ("lqr", lqr_k[None, :])):  # fmt: skip
        low, high, wc, phase = _continuous_margins(K)
        m = paper.controllers[name].margins["pitch"]
        assert m.gain_lower == pytest.approx(low, rel=0.02), name
        assert (m.gain_upper is None) == (high is None), name
        if high is not None:
            assert m.gain_upper == pytest.approx(high, rel=0.02), name
        assert 2 * np.pi * m.crossover == pytest.approx(wc, rel=0.01), name
        assert m.phase == pytest.approx(phase - np.degrees(wc * h / 2), abs=0.1), name
    warned = paper.warnings()
    bs = paper.controllers["backstepping"].margins["pitch"]
    assert any(w.startswith("backstepping, pitch u1 = v_l + v_r: ") and f"phase margin "
               f"{bs.phase:.1f}° is below 30°" in w for w in warned), warned  # fmt: skip
    assert not any(w.startswith("lqr") for w in warned), warned


def test_the_equivalent_linear_law_is_the_symbolic_design_s(paper, paper_design):
    k_pitch, k_yaw = paper.controllers["backstepping"].loop.gains
    np.testing.assert_allclose(k_pitch, paper_design.pitch_equivalent_gain()[0], rtol=1e-9)
    np.testing.assert_allclose(k_yaw, paper_design.yaw_equivalent_gain()[0], rtol=1e-9)
    np.testing.assert_allclose(
        np.concatenate(paper.controllers["lqr"].loop.gains),
        np.concatenate(controller_gains("lqr")), rtol=1e-12,
    )  # fmt: skip


def _linear_run(loop, xi0, n):
    xi, v = xi0.copy(), []
    closed = loop.A + loop.B @ loop.C
    for _ in range(n):
        v.append(loop.C @ xi)
        xi = closed @ xi
    return np.array(v)


def test_the_linear_loop_is_the_runtime_s_loop_near_rest():
    # True state, 3 samples of delay: the runtime's run (RK4 on the exact plant) from a
    # small tilt against the linear loop from the same start.
    delay, n, tilt = 3, 600, 1e-4
    loop = linear_loop.linear_loop("backstepping", "none", delay)
    x0 = np.zeros(6)
    x0[1] = tilt
    settings = runtime.LoopSettings(controller="backstepping", sensors=runtime.Sensors(delay=delay))
    run = runtime.run(x0, np.zeros((n, 5)), np.zeros((n, 3)), settings, artefacts.robot(),
                      controller_gains("backstepping"))  # fmt: skip
    v = _linear_run(loop, np.tile(x0, 1 + delay), n)
    assert np.max(np.abs(run.v)) > 1e-3  # it moved [V]
    np.testing.assert_allclose(run.v, v, atol=1e-6 * np.max(np.abs(v)))


def test_the_linear_loop_with_a_kalman_filter_is_the_runtime_s_near_rest():
    # An ideal IMU (no noise or bias) and fine encoders: the estimated loop is linear
    # near rest; the estimator starts where the runtime's does.
    from twr_symbolic.runtime import sample

    delay, n, tilt = 2, 500, 1e-4
    imu = SensorSettings(gyro_noise_density=0.0, gyro_bias_random_walk=0.0,
                         gyro_initial_bias=0.0, accel_noise_density=0.0, accel_bias=0.0,
                         encoder_counts=2**31 - 1)  # fmt: skip
    sensors = runtime.Sensors(delay=delay, imu=imu)
    settings = runtime.LoopSettings(controller="lqr", estimator="kalman", sensors=sensors)
    x0 = np.zeros(6)
    x0[1] = tilt
    p = artefacts.robot()
    run = runtime.run(x0, np.zeros((n, 5)), np.zeros((n, 3)), settings, p,
                      controller_gains("lqr"))  # fmt: skip
    loop = linear_loop.linear_loop("lqr", "kalman", delay)
    chosen = runtime.estimation(settings)
    mount = runtime.sensor_mount(sensors)
    pv = artefacts.parameter_vector(p)
    start = sample.estimator_start("kalman", imu.encoder_counts, "casadi", None)
    z0 = np.array(start(x0, np.zeros(4), pv, chosen.p, chosen.constants, mount, 0.0,
                        np.zeros(2))).ravel()  # fmt: skip
    read = artefacts.load("twr_sensors", "casadi")
    plant = sample.plant("exact", "casadi", None)
    first = np.array(read(x0, plant(x0, np.zeros(2), pv), pv, mount)).ravel()
    rest = np.array(read(np.zeros(6), np.zeros(6), pv, mount)).ravel()
    z_rest = np.array(start(np.zeros(6), np.zeros(4), pv, chosen.p, chosen.constants, mount,
                            0.0, np.zeros(2))).ravel()  # fmt: skip
    pair = np.concatenate([first - rest, np.zeros(2)])
    xi0 = np.concatenate([x0, np.zeros(2), z0 - z_rest, np.tile(pair, delay), np.zeros(2)])
    v = _linear_run(loop, xi0, n)
    assert np.max(np.abs(run.v)) > 1e-3  # it moved [V]
    np.testing.assert_allclose(run.v, v, atol=1e-5 * np.max(np.abs(v)))


@pytest.mark.slow
def test_the_verdict_is_the_nonlinear_simulation_s():
    # Backstepping on the complementary filter is linearly unstable on the paper robot,
    # and falls; on the Kalman filter it is stable, and balances.
    verdict = {
        est: analysis.analyze(["backstepping"], est).controllers["backstepping"].stable
        for est in ("complementary", "kalman")
    }
    assert verdict == {"complementary": False, "kalman": True}
    for est, stable in verdict.items():
        run = scenarios.simulate("balance", "backstepping", "exact", estimator=est, duration=4.0)
        assert (run.summary()["status"] == "ok") == stable, est


def test_the_complementary_filter_s_held_bias_is_no_instability():
    loop = linear_loop.linear_loop("lqr", "complementary", 0)
    assert len(loop.moving) == len(loop.A) - 1  # b̂ is held from the start
    everything = np.max(np.abs(np.linalg.eigvals(loop.A + loop.B @ loop.C)))
    assert everything == pytest.approx(1.0, abs=1e-12)
    assert loop.spectral_radius() < 1


def test_another_robot_s_period_and_its_nyquist_frequency(hobby_generated):
    result = analysis.analyze(["lqr"], directory=hobby_generated)
    assert result.sample_period == pytest.approx(0.002)
    assert result.omega[-1] == pytest.approx(np.pi / 0.002)
    c = result.controllers["lqr"]
    assert c.stable
    assert c.margins["pitch"].gain_lower is not None and c.margins["pitch"].phase > 30


def test_every_figure_renders_with_its_units(paper, tmp_path):
    paths = figures.figures(paper, tmp_path)
    assert sorted(p.name.split("_")[0] for p in paths) == sorted([*figures.KINDS] * 2)
    assert all(p.stat().st_size > 20_000 for p in paths)
    for kind, draw in figures.KINDS.items():
        fig = draw(paper, "backstepping")
        axes = fig.get_axes()
        assert all(UNIT.search(axis.get_ylabel()) for axis in axes), kind
        assert any(UNIT.search(axis.get_xlabel()) for axis in axes), kind
        labels = [line.get_label() for axis in fig.get_axes() for line in axis.get_lines()]
        for at in analysis.BREAKS:
            assert any(label.startswith(analysis.study.BREAK_LABELS[at]) for label in labels)
    again = figures.figures(analysis.analyze(delay=2), tmp_path)
    assert not set(again) & set(paths)  # other options, other names


def test_analyze_command_prints_the_table_and_json(capsys):
    assert cli.main(["analyze", "--controller", "lqr", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    pitch = out["controllers"]["lqr"]["loops"]["pitch"]
    assert pitch["gain_lower"] == pytest.approx(0.40, abs=5e-3) and pitch["gain_upper"] is None
    assert out["artefacts"]["input_hash"] == artefacts.recorded()["input_hash"]
    assert cli.main(["analyze", "--controller", "backstepping", "--delay", "5"]) == 0
    captured = capsys.readouterr()
    assert "5 samples of delay" in captured.out and "pitch u1 = v_l + v_r" in captured.out
    assert "warning: backstepping, pitch u1 = v_l + v_r: " in captured.err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--delay", "64"], "delay must be in [0, 63]"),
        (["--plot", "figure.png"], "a folder is expected"),
    ],
)
def test_analyze_refuses_bad_input_in_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["analyze", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("h", [0.001, 0.002, 1 / 300, 0.004, 0.005])
def test_the_responses_end_at_the_nyquist_frequency_never_above(h):
    # python-control warns above π/h (an error in this suite): 10^log10(π/h) rounds up
    # for some h, 4 ms among them.
    omega = analysis.margins.frequencies(h)
    assert omega[-1] <= np.pi / h and omega[-1] == pytest.approx(np.pi / h, rel=1e-12)
    values = analysis.margins.response(np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]),
                                       h, omega)  # fmt: skip
    # L(z) = 1 / (z − 0.5) at z = e^{jωh}: at the Nyquist frequency z = −1.
    assert values[-1] == pytest.approx(1 / (-1 - 0.5), rel=1e-9)
