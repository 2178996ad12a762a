"""The closed loop: analytic error dynamics, balance and falls, backends, metrics."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from helpers import c_demo_settings
from scipy.linalg import expm

from twr_symbolic import cli, generated, parameters, runtime
from twr_symbolic.design import controllers as design
from twr_symbolic.runtime import cloop
from twr_symbolic.studies import demo, metrics, scenarios

ROOT = Path(__file__).resolve().parents[1]


def test_backstepping_follows_the_analytic_error_dynamics(paper_design):
    """Linear plant, no saturation: e(t) = exp(A_e t) e(0) to 1e-6.

    The zero-order hold makes the sampled loop differ from the continuous one by
    O(h) (measured: 93·h relative); Richardson extrapolation of h and h/2 removes
    that term, leaving O(h²).
    """
    d, c = paper_design, np.array([4.0, 5.0, 6.0, 7.0])
    A_e = np.array(d.pitch.error_matrix().xreplace(dict(zip(d.pitch.gains, c))), dtype=float)
    at_rest = {**dict(zip(d.pitch.gains, c)), **dict.fromkeys(design.PITCH_REFERENCE, 0)}
    errors = sp.Matrix([e.xreplace(at_rest) for e in d.pitch.errors])
    E = np.array(errors.jacobian(sp.Matrix(design.FLAT_STATE)).evalf(17), dtype=float)
    E = E @ np.array(d.flat.T.evalf(17), dtype=float)  # e = E x when y_d ≡ 0

    def errors_at(h):
        run = scenarios.simulate(
            "balance", "backstepping", "linear", psi0=0.05, duration=1.0, sample_period=h,
            substeps=1, v_max=1e12, engine="c", gains=(c, np.array([20.0, 20.0])),
        )  # fmt: skip
        every = round(0.01 / h)
        return run.trajectory.t[::every], run.trajectory.x[::every, :4] @ E.T

    t, coarse = errors_at(5e-6)
    _, fine = errors_at(2.5e-6)
    extrapolated = 2 * fine - coarse
    analytic = np.array([expm(A_e * tk) @ coarse[0] for tk in t])
    assert np.abs(extrapolated - analytic).max() / np.abs(coarse[0]).max() < 1e-6
    assert np.abs(analytic[-1]).max() < 0.1 * np.abs(analytic[0]).max()  # it really decays


@pytest.mark.parametrize("controller", runtime.CONTROLLERS)
def test_both_controllers_balance_the_exact_plant(controller):
    run = scenarios.simulate("balance", controller, "exact", psi0=0.1)
    assert run.trajectory.status == "ok" and run.trajectory.fell_at is None
    assert abs(run.trajectory.x[-1, 1]) < 1e-3
    assert 1.0 < run.metrics["peak_voltage"] < 8.0
    assert 0.3 < run.metrics["settling_time"] < 1.5


def test_an_impossible_tilt_is_reported_as_a_fall():
    run = scenarios.simulate("balance", "backstepping", "exact", psi0=1.2)
    tr = run.trajectory
    assert tr.status == "fell" and 0.05 < tr.fell_at < 1.0
    assert tr.t[-1] == pytest.approx(tr.fell_at)
    assert abs(tr.x[-1, 1]) > np.pi / 2 and np.all(np.isfinite(tr.x))
    assert run.summary()["metrics"]["settling_time"] is None


def test_backends_and_loops_agree_with_sensors():
    """CasADi, C through Python, and the plain-C loop: the same trajectory to 1e-9."""
    sensors = runtime.Sensors(encoder_counts=720, gyro_noise=0.02, delay=2, seed=7)
    runs = [
        scenarios.simulate("sine", "backstepping", "exact", sensors=sensors, **options)
        for options in ({}, {"backend": "c"}, {"engine": "c"})
    ]
    for other in runs[1:]:
        np.testing.assert_allclose(other.trajectory.x, runs[0].trajectory.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(other.trajectory.v, runs[0].trajectory.v, rtol=0, atol=1e-9)
    clean = scenarios.simulate("sine", "backstepping", "exact")
    # The sensors matter: quantization, noise and delay change the run.
    assert np.abs(clean.trajectory.v - runs[0].trajectory.v).max() > 0.01


@pytest.mark.parametrize("controller", runtime.CONTROLLERS)
def test_a_batch_is_its_runs_one_by_one(controller):
    """cloop.run_batch: each run's final state, samples done and fall as cloop.run's."""
    rng = np.random.default_rng(3)
    runs, n = 7, 1500
    nominal = generated.parameter_vector(scenarios.design_parameters())
    p = nominal * rng.uniform(0.8, 1.2, (runs, nominal.size))
    x0 = np.zeros((runs, 6))
    x0[:, 1] = np.linspace(0.05, 1.3, runs)  # the largest tilts fall

    def sensors(seed):
        return runtime.Sensors(encoder_counts=720, gyro_noise=0.02, delay=1, seed=seed)

    settings = runtime.LoopSettings(controller=controller, sensors=sensors(0))
    noise = np.array([sensors(i).noise(n) for i in range(runs)])
    yd, phid = scenarios.references("sine", np.arange(n) * settings.sample_period, nominal)
    gains = runtime.controller_gains(controller)
    batches = [
        cloop.run_batch(x0, p, yd, phid, settings, gains, gyro_noise=noise, threads=threads)
        for threads in (1, 2)
    ]
    np.testing.assert_array_equal(batches[0].final_states, batches[1].final_states)
    for i in range(runs):
        alone = runtime.LoopSettings(controller=controller, sensors=sensors(i))
        tr = cloop.run(x0[i], yd, phid, alone, p[i], gains)
        assert (batches[0].done[i], batches[0].fell[i]) == (len(tr.v), tr.status == "fell")
        np.testing.assert_array_equal(batches[0].final_states[i, :6], tr.x[-1])
        np.testing.assert_array_equal(batches[0].final_states[i, 6:], tr.position[-1])
    assert 0 < batches[0].fell.sum() < runs


def test_batch_and_many_runs_check_their_arguments():
    settings = runtime.LoopSettings()
    p = generated.parameter_vector(scenarios.design_parameters())
    gains = runtime.controller_gains("backstepping")
    with pytest.raises(ValueError, match="x0 \\(runs, 6\\) and p \\(runs, 20\\)"):
        cloop.run_batch(np.zeros((2, 6)), np.tile(p, (3, 1)), np.zeros((5, 5)),
                        np.zeros((5, 3)), settings, gains)  # fmt: skip
    with pytest.raises(ValueError, match="yd must have shape \\(n, 5\\)"):
        cloop.run(np.zeros(6), np.zeros((5, 4)), np.zeros((5, 3)), settings, p, gains)
    with pytest.raises(ValueError, match="the noise of each run"):
        noisy = runtime.LoopSettings(sensors=runtime.Sensors(gyro_noise=0.1))
        cloop.run_batch(np.zeros((1, 6)), p, np.zeros((5, 5)), np.zeros((5, 3)), noisy, gains)
    with pytest.raises(ValueError, match="gyro_noise must be"):
        cloop.run_batch(np.zeros((1, 6)), p, np.zeros((5, 5)), np.zeros((5, 3)), settings,
                        gains, gyro_noise=np.zeros((1, 4)))  # fmt: skip
    x0 = np.array([0, 0.1, 0, 0, 0, 0.0])
    args = (x0, np.zeros((50, 5)), np.zeros((50, 3)), settings, p, gains)
    tilts = cloop.run_many([args] * 3, reduce=lambda tr: tr.x[-1, 1], threads=2)
    assert tilts == [cloop.run(*args).x[-1, 1]] * 3


def test_lqr_on_the_paper_plant_agrees_across_loops():
    a = scenarios.simulate("xy", "lqr", "paper", duration=2.0)
    b = scenarios.simulate("xy", "lqr", "paper", duration=2.0, engine="c")
    np.testing.assert_allclose(b.trajectory.position, a.trajectory.position, atol=1e-9, rtol=0)
    assert a.trajectory.position[-1, 0] > 0.2  # it drove forward


def test_the_rigid_plant_agrees_across_loops_and_differs_from_exact_on_a_box():
    box = parameters.load("box")
    run = {
        (plant, engine): scenarios.simulate(
            "xy", "backstepping", plant, duration=3.0, engine=engine, params=box
        ).trajectory
        for plant in ("rigid", "exact")
        for engine in ("python", "c")
    }
    np.testing.assert_allclose(run["rigid", "c"].x, run["rigid", "python"].x, atol=1e-9, rtol=0)
    # Turning while leaning: the box's roll inertia moves the tilt the law holds.
    gap = np.abs(run["rigid", "c"].x[:, 1] - run["exact", "c"].x[:, 1]).max()
    assert gap > 1e-4  # 3.7e-4 rad measured


def test_metrics_on_signals_with_known_answers():
    t = np.linspace(0, 10, 100_001)
    tau = 0.5
    # First-order step response: 2 % settling at τ ln 50.
    assert metrics.settling_time(t, np.exp(-t / tau), 1.0) == pytest.approx(
        tau * np.log(50), abs=1e-6
    )
    # Second-order underdamped: overshoot 100 exp(−ζπ/√(1−ζ²)).
    zeta, wn = 0.3, 4.0
    wd = wn * np.sqrt(1 - zeta**2)
    error = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    expected = 100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2))
    assert metrics.overshoot(error, 1.0) == pytest.approx(expected, rel=1e-6)
    assert metrics.steady_state_error(t, 0.25 + 0 * t) == pytest.approx(0.25)
    assert metrics.rms(3 * np.sin(2 * np.pi * t)) == pytest.approx(3 / np.sqrt(2), rel=1e-4)
    assert metrics.control_energy(np.full((1000, 2), 2.0), 1e-3) == pytest.approx(8.0)
    assert metrics.peak(np.array([[1.0, -7.5], [3.0, 2.0]])) == 7.5
    assert metrics.settling_time(t, np.ones_like(t), 1.0) is None  # never settles


def test_region_of_attraction_is_a_bisection_boundary():
    roa = scenarios.region_of_attraction("backstepping", engine="c")
    assert 0.2 < roa < 1.2
    inside = scenarios.simulate("balance", "backstepping", psi0=roa, duration=4.0, engine="c")
    outside = scenarios.simulate(
        "balance", "backstepping", psi0=roa + 0.011, duration=4.0, engine="c"
    )
    assert scenarios.recovers(inside) and not scenarios.recovers(outside)


def test_equal_peak_tuning_matches_the_target():
    tuned = scenarios.equal_peak_tuning(6.0)
    for controller in runtime.CONTROLLERS:
        run = scenarios.simulate(
            "balance", controller, gains=tuned[controller]["gains"], engine="c"
        )
        assert run.metrics["peak_voltage"] == pytest.approx(6.0, rel=0.005)


def test_simulate_cli_json(capsys):
    assert cli.main(["simulate", "--scenario", "balance", "--psi0", "1.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "fell" and out["fell_at"] > 0 and len(out["final_state"]) == 6
    assert set(out["metrics"]) >= {"settling_time", "steady_state_error", "peak_voltage"}


@pytest.mark.parametrize(
    "argv, culprit",
    [
        (["--duration", "-1"], "duration"),
        (["--params", "nope"], "nope"),
        (["--delay", "-3"], "delay"),
        (["--gyro-noise", "-1"], "gyro_noise"),
    ],
)
def test_simulate_cli_rejects_bad_input(argv, culprit, capsys):
    assert cli.main(["simulate", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and culprit in err


@pytest.mark.slow
def test_c_demo_builds_runs_and_matches_the_python_loop(tmp_path, tall_generated):
    """``make c-demo`` on another robot's folder: the controller library with its Kalman
    filter on the simulated robot; the CSV names the robot and matches the Python loop
    with the same (ideal) sensors, and without an estimator the true-state loop on the
    encoders' measured state."""
    folder = tmp_path / "generated"
    shutil.copytree(tall_generated, folder)
    subprocess.run(
        ["make", "-s", "c-demo", f"BUILD={tmp_path}", f"GENERATED={folder}"],
        cwd=ROOT, check=True, capture_output=True,
    )  # fmt: skip
    csv = tmp_path / "c-demo" / "trajectory.csv"
    robot = generated.robot(folder)
    assert csv.read_text().splitlines()[0] == (
        f"# twr_demo: backstepping on the kalman estimate, exact plant, controllers and plant "
        f"for tall.toml ({robot.digest()}), psi0 0.1 rad"
    )
    rows = np.genfromtxt(csv, delimiter=",", names=True, skip_header=1)
    assert len(rows) == 3001 and set(rows["status"][:-1]) <= {0, 1}
    settings = c_demo_settings()
    x0, n = [0, 0.1, 0, 0, 0, 0], 3000
    gains = runtime.controller_gains("backstepping", folder)
    python = cloop.run(x0, np.zeros((n, 5)), np.zeros((n, 3)), settings, robot, gains,
                       directory=folder)  # fmt: skip
    np.testing.assert_allclose(rows["psi"], python.x[:, 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rows["v_l"][:-1], python.v[:, 0], rtol=0, atol=1e-9)
    exact = subprocess.run([tmp_path / "c-demo" / "twr_demo", "0.1", "3", "lqr", "none"],
                           capture_output=True, text=True, check=True).stdout  # fmt: skip
    rows = np.genfromtxt(exact.splitlines(), delimiter=",", names=True, skip_header=1)
    python = scenarios.simulate("balance", "lqr", "exact", psi0=0.1, duration=3.0,
                                sensors=runtime.Sensors(encoder_counts=360),
                                directory=folder)  # fmt: skip
    np.testing.assert_allclose(rows["psi"], python.trajectory.x[:, 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rows["theta"], python.trajectory.x[:, 0], rtol=0, atol=1e-9)

    demo_program = tmp_path / "c-demo" / "twr_demo"
    shown = subprocess.run([demo_program, "--help"], capture_output=True, text=True)
    assert shown.returncode == 0 and "usage: twr_demo" in shown.stdout
    assert "tall.toml" in shown.stdout
    refused = {
        ("abc",): "psi0 must be a finite number, got 'abc' (see --help)",
        ("nan",): "psi0 must be a finite number, got 'nan' (see --help)",
        ("2",): "psi0 must lie in (-1.5708, 1.5708) rad, got 2",
        ("0.1", "1e9"): "duration must lie in [0.001, 20] s, got 1e+09",
        ("0.1", "3", "pid"): "the law is lqr or backstepping, got 'pid' (see --help)",
        ("--psi0", "0.1"): "unknown option '--psi0' (see --help)",
        ("0.1", "3", "lqr", "x"): "the estimator is kalman, complementary, ekf or none, got 'x' "
        "(see --help)",
        ("0.1", "3", "lqr", "none", "x"): "at most 4 arguments besides --write-log (see --help)",
        ("--write-log",): "--write-log needs one file name (see --help)",
        ("--write-log", "run.csv", "0.1", "3", "lqr", "none"): "--write-log needs an "
        "estimator: on the measured state no IMU is read",
    }
    for args, message in refused.items():
        run = subprocess.run([demo_program, *args], capture_output=True, text=True)
        assert (run.returncode, run.stdout, run.stderr) == (2, "", f"twr_demo: {message}\n")


@pytest.mark.slow
def test_demo_writes_the_table_and_the_figures(tmp_path):
    text = demo.run_demo(tmp_path)
    data = json.loads((tmp_path / "metrics.json").read_text())
    # 4 scenarios × 2 controllers × 5 plants (MuJoCo's with them), all upright
    assert len(data["runs"]) == 4 * 2 * 5 and all(r["status"] == "ok" for r in data["runs"])
    assert len(data["contact"]) == 3 * 2 and "What contact adds" in text
    assert (tmp_path / "metrics.md").read_text() == text
    for name in ("balance", "sine", "yaw_ramp", "xy"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
