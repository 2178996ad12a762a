"""The MuJoCo plant against independent references: the generated plants, energy, statics.

The references are the generated plants evaluated directly (``twr_plant_<form>``,
integrated here with RK4 at 0.1 ms under the same zero-order hold), a kinetic energy
written out by hand, the torque balance of a robot at rest on a slope and the geometry
of a tyre against a step. Open-loop runs are compared only while both tyres roll (the
contact log says when a tyre starts to slide or to leave the floor).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from helpers import MUJOCO_INSTALL, require

from twr_symbolic import errors, parameters
from twr_symbolic.runtime import artefacts
from twr_symbolic.runtime import loop as runtime
from twr_symbolic.studies import scenarios

mujoco = require("mujoco", MUJOCO_INSTALL)

from twr_symbolic import physics  # noqa: E402  (after the skip: the plant needs MuJoCo)
from twr_symbolic.physics import MujocoPlant, mjcf  # noqa: E402

H = 1e-3  # the controller's sample period [s]
RATES = [2, 3, 5]  # θ̇, ψ̇, φ̇ in the state
PAPER, BOX = parameters.load("paper"), parameters.load("box")

#: Initial states [θ, ψ, θ̇, ψ̇, φ, φ̇] of the open-loop runs.
STATES = {
    "small tilt": [0.0, 0.05, 0.0, 0.0, 0.0, 0.0],
    "large tilt": [0.0, 0.6, 0.0, 0.0, 0.0, 0.0],
    "forward speed": [0.0, 0.0, 5.0, 0.0, 0.0, 0.0],
    "yaw rate + tilt": [0.0, 0.3, 0.0, 0.0, 0.0, 2.0],
    "body below axle": [0.0, math.pi - 0.3, 0.0, 0.0, 0.0, 0.0],
    "below axle + yaw": [0.0, math.pi - 0.3, 0.0, 0.0, 0.0, 2.0],
    "mixed": [0.0, -0.2, 4.0, 1.0, 0.0, 2.0],
}
PROFILES = ("zero", "constant", "sine")
DURATION = 1.5  # [s]; most runs fall and start to slide before


def voltages(profile: str, n: int) -> np.ndarray:
    """(n, 2) [v_l, v_r]: none, unequal constants (a turn), or sines 90° apart."""
    t = np.arange(n) * H
    if profile == "zero":
        return np.zeros((n, 2))
    if profile == "constant":
        return np.column_stack([np.full(n, 1.5), np.full(n, 2.5)])
    w = 2 * np.pi * 2.0
    return np.column_stack([3 * np.sin(w * t), 3 * np.sin(w * t + np.pi / 2)])


def turning(state, profile: str) -> bool:
    return state[5] != 0.0 or profile != "zero"


def has_form(form: str) -> bool:
    return f"twr_plant_{form}" in artefacts.manifest()["functions"]


@functools.cache
def generated_plant(form: str) -> ca.Function:
    """``twr_plant_<form>``: (x[6], v[2], p) → ẋ."""
    return artefacts.load(f"twr_plant_{form}")


@functools.cache
def _rk4(form: str, n: int, substeps: int = 10) -> ca.Function:
    """n samples of ``twr_plant_<form>`` under ZOH, RK4 with ``substeps`` per sample."""
    f = generated_plant(form)
    x, v, p = ca.MX.sym("x", 6), ca.MX.sym("v", 2), ca.MX.sym("p", f.size1_in(2))
    dt, s = H / substeps, x
    for _ in range(substeps):
        k1 = f(s, v, p)
        k2 = f(s + dt / 2 * k1, v, p)
        k3 = f(s + dt / 2 * k2, v, p)
        k4 = f(s + dt * k3, v, p)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("sample", [x, v, p], [s]).mapaccum(n)


def reference(form: str, robot, x0, v: np.ndarray) -> np.ndarray:
    """(n + 1, 6) states of the generated plant of ``form``."""
    out = _rk4(form, len(v))(x0, v.T, artefacts.parameter_vector(robot))
    return np.vstack([x0, np.array(out).T])


def xdot(form: str, robot, x, v) -> np.ndarray:
    return np.array(generated_plant(form)(x, v, artefacts.parameter_vector(robot))).ravel()


def open_loop(robot, forms) -> list[dict]:
    """Every initial state under every profile: MuJoCo vs each form over the clean window.

    ``deviation[form]``: max |rate error| [rad/s] over the window; ``residual[form]``:
    the median |Δ(θ̈, ψ̈, φ̈)| [rad/s²] at MuJoCo's own states (every 5th sample, from
    10 ms to 10 ms before the window's end), each form's accelerations there against
    MuJoCo's, under the voltage that led there.
    """
    plant = MujocoPlant(robot, body_contact=False)  # so that the body can hang below the axle
    n = round(DURATION / H)
    runs = []
    for name, x0 in STATES.items():
        for profile in PROFILES:
            v = voltages(profile, n)
            plant.set_state(x0)
            x, mj_accelerations = [plant.state()], {}
            for k in range(n):
                x.append(plant.step(v[k]))
                if (k + 1) % 5 == 0:
                    mj_accelerations[k + 1] = plant.accelerations(None, v[k])
            x = np.array(x)
            log = plant.contact_log()
            window = log.rolling()  # samples 0 … window − 1 rolled: states 0 … window
            run = {
                "state": name,
                "profile": profile,
                "turning": turning(x0, profile),
                "window": window,
                "deviation": {},
                "residual": {},
            }
            for form in forms:
                ref = reference(form, robot, np.array(x0), v)
                error = np.abs(x[: window + 1] - ref[: window + 1])[:, RATES]
                run["deviation"][form] = float(error.max())
                at = [k for k in mj_accelerations if 10 <= k <= window - 10]
                residual = [
                    np.abs(xdot(form, robot, x[k], v[k - 1])[RATES] - mj_accelerations[k]).max()
                    for k in at
                ]
                run["residual"][form] = float(np.median(residual)) if residual else math.nan
            runs.append(run)
    return runs


@pytest.fixture(scope="module")
def paper_runs():
    return open_loop(PAPER, ("exact", "paper"))


@pytest.fixture(scope="module")
def box_runs():
    return open_loop(BOX, ("exact", "rigid") if has_form("rigid") else ("exact",))


def kinetic_energy(robot, x) -> float:
    """T of the rolling robot, by hand: body (CoM velocity, angular velocity
    (−φ̇ sin ψ, ψ̇, φ̇ cos ψ) in its axes), wheels (rolling, spin, yaw about a diameter),
    rotors (n² J_m on the relative angle)."""
    p = robot
    _, psi, theta_dot, psi_dot, _, phi_dot = x
    half = p.W / (2 * p.R)
    cm = (p.R * theta_dot + p.L * psi_dot * math.cos(psi)) ** 2
    cm += (p.L * psi_dot * math.sin(psi)) ** 2 + (p.L * math.sin(psi) * phi_dot) ** 2
    body = 0.5 * p.M * cm + 0.5 * (
        p.J_roll * (phi_dot * math.sin(psi)) ** 2
        + p.J_psi * psi_dot**2
        + p.J_phi * (phi_dot * math.cos(psi)) ** 2
    )
    wheels = 0.0
    for wheel_dot in (theta_dot - half * phi_dot, theta_dot + half * phi_dot):
        wheels += 0.5 * (p.m * p.R**2 + p.J_w) * wheel_dot**2 + 0.5 * p.J_wd * phi_dot**2
        wheels += 0.5 * p.n**2 * p.J_m * (wheel_dot - psi_dot) ** 2
    return body + wheels


def mujoco_energy(plant: MujocoPlant) -> float:
    mass = np.zeros((plant.model.nv, plant.model.nv))
    mujoco.mj_fullM(plant.model, plant.data, mass)
    return 0.5 * plant.data.qvel @ mass @ plant.data.qvel


# --- the model -------------------------------------------------------------------------


@pytest.mark.parametrize("preset", ["paper", "box", "table-i"])
def test_the_model_compiles_with_the_robots_masses(preset):
    robot = parameters.load(preset)
    model = mujoco.MjModel.from_xml_string(mjcf.mjcf(robot))
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.timestep == mjcf.DEFAULT_TIMESTEP
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    assert model.body_subtreemass[chassis] == pytest.approx(robot.M + 2 * robot.m, rel=1e-12)
    wheel = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "wheel_l")
    assert model.body_inertia[wheel][1] == pytest.approx(robot.J_w, rel=1e-12)
    alpha = robot.n * robot.K_t / robot.R_m
    np.testing.assert_allclose(model.actuator_gear[:2, 0], alpha, rtol=1e-12)
    np.testing.assert_allclose(model.dof_damping[6:], alpha * robot.K_b + robot.f_m, rtol=1e-12)
    np.testing.assert_allclose(model.dof_armature[6:], robot.n**2 * robot.J_m, rtol=1e-12)
    # f_w (table-i only) as two site actuators
    assert model.nu == (4 if robot.f_w > 0 else 2)


def test_the_wheels_diametral_inertia_comes_off_the_chassis():
    """paper: J_wd = 0 < J_w/2, so the wheels get J_w/2 and roll and yaw lose J_w;
    box: J_wd = m R²/4 = J_w/2 already, nothing moves."""
    paper, box = mjcf.inertias(PAPER), mjcf.inertias(BOX)
    assert paper["wheel"] == (PAPER.J_w / 2, PAPER.J_w, PAPER.J_w / 2)
    assert paper["chassis"] == pytest.approx(
        (PAPER.J_roll - PAPER.J_w, PAPER.J_psi, PAPER.J_phi - PAPER.J_w), rel=1e-12
    )
    assert box["chassis"] == (BOX.J_roll, BOX.J_psi, BOX.J_phi)
    assert box["wheel"] == (BOX.J_wd, BOX.J_w, BOX.J_wd)


@pytest.mark.parametrize("robot", [PAPER, BOX], ids=["paper", "box"])
def test_the_kinetic_energy_is_the_rolling_robots(robot):
    """½ q̇ᵀ M q̇ of MuJoCo's model equals T written out by hand (with the parameter
    set's own J_roll and J_wd) at states that pitch, drive and turn."""
    plant = MujocoPlant(robot, body_contact=False)
    states = [
        [0.0, 0.3, 2.0, 1.0, 0.4, 2.0],
        [1.0, -0.5, -3.0, 4.0, -1.0, -3.0],
        [0.0, math.pi - 0.3, 0.0, 0.0, 0.0, 5.0],  # only turning: the workaround's term
    ]
    for x in states:
        plant.set_state(x)
        energy = mujoco_energy(plant)
        assert energy == pytest.approx(kinetic_energy(robot, plant.state()), rel=1e-4)
    if robot is PAPER:  # without taking J_w off the chassis, T would be 1 % off
        wrong = kinetic_energy(PAPER.replace(J_wd=PAPER.J_w / 2), plant.state())
        assert abs(wrong / energy - 1) > 1e-2


def test_a_chassis_that_is_no_rigid_body_is_refused():
    """table-i's J_phi = M(W²+D²)/2 with a box's roll inertia: roll + pitch < yaw."""
    robot = parameters.from_mapping({"J_roll": 0.6 * (0.14**2 + 0.144**2) / 12}, preset="table-i")
    with pytest.raises(mjcf.ModelError, match="not those of a rigid body") as caught:
        mjcf.mjcf(robot)
    assert isinstance(caught.value, errors.InputError)
    assert "table-i" in str(caught.value)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"friction": 0.0}, "friction must be in"),
        ({"slope": 0.1, "step_height": 0.01}, "a step on a slope"),
        ({"timestep": 2e-3}, "timestep must be in"),
        ({"step_at": -1.0}, "step_at must be in"),
        ({"body_contact": 1}, "body_contact must be True or False"),
    ],
)
def test_bad_options_are_refused(options, message):
    with pytest.raises(errors.SettingsError, match=message):
        mjcf.mjcf(PAPER, **options)


def test_the_plant_checks_its_options_and_start():
    with pytest.raises(errors.SettingsError, match="unknown MuJoCo option 'frction'"):
        MujocoPlant(PAPER, frction=1.0)
    with pytest.raises(errors.SettingsError, match="multiple of the timestep"):
        MujocoPlant(PAPER, sample_period=1.1e-4)
    plant = MujocoPlant(PAPER, step_height=0.01, step_at=0.3)
    with pytest.raises(errors.SettingsError, match="clear of the step"):
        plant.set_state(np.zeros(6), position=(0.28, 0.0))


def test_importing_the_package_needs_no_mujoco():
    code = (
        "import sys, twr_symbolic, twr_symbolic.physics as ph;"
        "from twr_symbolic import parameters;"
        "ph.mjcf.mjcf(parameters.load('paper'));"
        "assert 'mujoco' not in sys.modules, 'imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_missing_mujoco_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    with pytest.raises(physics.MujocoMissingError, match=r"pip install 'twr-symbolic\[mujoco\]'"):
        MujocoPlant(PAPER)


def test_set_state_and_state_agree():
    """The rolling state comes back (velocities to the contacts' consistency, ~1e-5)."""
    plant = MujocoPlant(PAPER, body_contact=False)
    for x in ([0.3, 0.05, 0, 0, 0.2, 0], [1.0, 0.3, 2.0, 1.0, 0.5, 2.0], [0, 3.0, 0, 0, 7.0, 1]):
        plant.set_state(x, position=(0.1, -0.2))
        np.testing.assert_allclose(plant.state(), x, rtol=0, atol=5e-5)
        np.testing.assert_allclose(plant.position(), [0.1, -0.2], atol=1e-12)
    assert plant.penetration == pytest.approx(5.1e-7, rel=0.05)  # the soft contact at rest


# --- open loop -------------------------------------------------------------------------


@pytest.mark.slow
def test_mujoco_rolls_like_the_exact_form(paper_runs):
    """paper preset (J_roll = J_phi, J_wd = 0): measured ≤ 3.2e-3 rad/s over 21 runs."""
    deviations = [run["deviation"]["exact"] for run in paper_runs]
    assert max(deviations) < 2e-2
    assert np.median(deviations) < 5e-3
    windows = [run["window"] for run in paper_runs]
    assert min(windows) > 100  # every run rolls for a while (shortest: 157 ms)
    below = [r for r in paper_runs if r["state"].startswith(("body below", "below axle"))]
    assert all(r["window"] == round(DURATION / H) for r in below)  # a pendulum never slides


@pytest.mark.slow
def test_the_paper_form_misses_every_turn(paper_runs):
    """The paper form drops the body's lateral momentum turned by the yaw rate: it misses
    every turning run (measured ≥ 1.8e-2 rad/s), and is the exact form going straight."""
    for run in paper_runs:
        if run["turning"]:
            assert run["deviation"]["paper"] > 1e-2, run
            assert run["deviation"]["paper"] > 5 * run["deviation"]["exact"], run
        else:
            assert run["deviation"]["paper"] == pytest.approx(run["deviation"]["exact"], abs=1e-9)
    assert max(run["deviation"]["paper"] for run in paper_runs) > 0.3  # measured 0.78


@pytest.mark.slow
def test_the_exact_form_misses_a_real_body(box_runs):
    """box preset: roll inertia 2.0e-3 ≠ J_phi 1.06e-3 and disc wheels, which the exact
    form leaves out (measured: up to 0.52 rad/s, median over the turns 5.4e-2)."""
    turns = [run["deviation"]["exact"] for run in box_runs if run["turning"]]
    assert max(turns) > 0.2
    assert np.median(turns) > 2e-2
    straight = [run["deviation"]["exact"] for run in box_runs if not run["turning"]]
    assert max(straight) < 5e-3  # going straight the roll inertia does not show


@pytest.mark.slow
def test_mujoco_rolls_like_the_rigid_form(box_runs):
    if not has_form("rigid"):
        pytest.skip("the generated folder has no twr_plant_rigid yet")
    deviations = [run["deviation"]["rigid"] for run in box_runs]
    assert max(deviations) < 2e-2  # measured 2.9e-3
    assert np.median(deviations) < 5e-3


def test_the_wheel_floor_friction_acts_on_the_absolute_wheel_rate():
    """table-i has f_w = 0.0012 N m s/rad (site actuators in the model) and a 6× larger
    J_phi: driving and turning it agrees with the exact form."""
    robot = parameters.load("table-i")
    plant = MujocoPlant(robot, body_contact=False)
    x0 = np.array(STATES["below axle + yaw"])  # rolls for the whole run
    v = voltages("constant", 1000)
    plant.set_state(x0)
    x = np.array([plant.state()] + [plant.step(vk) for vk in v])
    assert plant.contact_log().rolling() == len(v)
    exact = np.abs(x - reference("exact", robot, x0, v))[:, RATES].max()
    without = np.abs(x - reference("exact", robot.replace(f_w=0.0), x0, v))[:, RATES].max()
    assert exact < 2e-2 and without > 5 * exact


# --- residuals at MuJoCo's own states -----------------------------------------------------


@pytest.mark.slow
def test_residuals_at_mujocos_states(paper_runs, box_runs):
    """Accelerations at the same states, so that no error grows along a run: the exact
    form within ~1e-3 rad/s² of MuJoCo (accelerations up to ~1000 rad/s²), the paper form
    off by ~1 rad/s² on the turns, and the exact form too on the box."""
    constant = [r for r in paper_runs if r["profile"] == "constant"]  # turning, no ZOH steps
    for run in constant:
        assert run["residual"]["exact"] < 1e-2, run  # measured ≤ 4.2e-3
        assert run["residual"]["paper"] > 0.1, run  # measured ≥ 0.35
        assert run["residual"]["paper"] > 50 * run["residual"]["exact"], run
    box = [r for r in box_runs if r["profile"] == "constant"]
    assert min(r["residual"]["exact"] for r in box) > 0.1  # measured ≥ 0.18
    if has_form("rigid"):
        assert max(r["residual"]["rigid"] for r in box) < 1e-2  # measured ≤ 4.2e-3


def test_accelerations_at_a_placed_state_settle_within_milliseconds():
    """A state placed as set_state does starts the soft contact at its static depth, so
    MuJoCo's q̈ there misses a changing load by a few % (measured 0.3–3 %); ten
    milliseconds later, at MuJoCo's own state, it is the exact form's to ~1e-3 rad/s²."""
    plant = MujocoPlant(PAPER, body_contact=False)
    for x, v in (
        ([0.0, -0.3, 0, 0, 0, 0], [0.0, 0.0]),
        ([0.0, 0.3, 2.0, 1.0, 0.0, 2.0], [2.0, 1.0]),
    ):
        exact = xdot("exact", PAPER, x, v)[RATES]
        placed = np.abs(plant.accelerations(x, v) - exact).max()
        assert 1e-3 * np.abs(exact).max() < placed < 5e-2 * np.abs(exact).max()
        plant.set_state(x)
        for _ in range(10):
            plant.step(v)
        settled = np.abs(
            plant.accelerations(None, v) - xdot("exact", PAPER, plant.state(), v)[RATES]
        )
        assert settled.max() < 5e-3 + 2e-4 * np.abs(exact).max()  # measured 1.8e-2 of 220
        assert settled.max() < placed / 50


# --- closed loop -------------------------------------------------------------------------


def _closed_loop(controller, scenario, robot=PAPER, sensors=None, **options):
    n = round(scenarios.DURATION[scenario] / H)
    yd, phid = scenarios.references(scenario, np.arange(n) * H, robot.as_dict())
    x0 = np.zeros(6)
    x0[1] = scenarios.DEFAULT_PSI0 if scenario == "balance" else 0.0
    settings = runtime.LoopSettings(controller=controller, sensors=sensors or runtime.Sensors())
    gains = runtime.controller_gains(controller)
    mj, log = physics.run(x0, yd, phid, settings, robot, gains, **options)
    exact = runtime.run(x0, yd, phid, settings, robot, gains)
    return mj, log, exact


@pytest.mark.parametrize("controller", runtime.CONTROLLERS)
@pytest.mark.parametrize("scenario", ["balance", "sine"])
def test_the_generated_controllers_on_mujoco_as_on_the_exact_plant(controller, scenario):
    """Measured: |Δψ| ≤ 6e-6 rad, |Δ rates| ≤ 3e-4 rad/s, |Δ(X, Y)| ≤ 6e-7 m."""
    mj, log, exact = _closed_loop(controller, scenario)
    assert mj.status == exact.status == "ok"
    assert len(mj.x) == len(exact.x) and np.array_equal(mj.t, exact.t)
    assert np.abs(mj.x[:, 1] - exact.x[:, 1]).max() < 1e-4
    assert np.abs(mj.x[:, RATES] - exact.x[:, RATES]).max() < 5e-3
    assert np.abs(mj.position - exact.position).max() < 1e-4
    np.testing.assert_allclose(mj.x[-1], exact.x[-1], atol=1e-4)
    if scenario == "balance":
        assert abs(mj.x[-1, 1]) < 1e-3
    summary = log.summary()
    assert summary["samples"] == len(mj.v) and summary["sliding_samples"] == 0
    assert summary["lift_off_samples"] == 0 and summary["max_slip"] < 1e-4


def test_the_sensors_are_the_runtimes():
    """Encoder quantization, seeded gyro noise and a 2-sample delay as in runtime.run:
    the runs agree as closely as without sensors (a delay off by one: |Δψ| ~ 1e-2)."""
    sensors = runtime.Sensors(encoder_counts=720, gyro_noise=0.02, delay=2, seed=7)
    mj, _, exact = _closed_loop("backstepping", "sine", sensors=sensors)
    np.testing.assert_array_equal(mj.v[:3], exact.v[:3])  # the first measurement, held
    assert np.abs(mj.x[:, 1] - exact.x[:, 1]).max() < 5e-5  # measured 3.2e-6
    assert np.abs(mj.v - exact.v).max() < 2e-2  # measured 1.2e-4


def test_mujocos_sensors_read_what_the_generated_sensor_model_says():
    """MuJoCo's gyro, accelerometer and hinge angles at an IMU site against twr_sensors at
    MuJoCo's states and accelerations: the gyro and the encoders to 1e-5 (measured 7e-7,
    3e-6); the accelerometer to 0.1 m/s² (measured 0.07): the soft contact moves the axle
    up and down, which the rolling model has not."""
    from twr_symbolic import generated

    mount = [0.1, 0.01]
    plant = MujocoPlant(PAPER, imu_height=mount[0], imu_forward=mount[1])
    read, p = generated.load("twr_sensors"), PAPER.as_vector()
    rng = np.random.default_rng(0)
    worst = np.zeros(5)
    for _ in range(4):
        plant.set_state([0, rng.uniform(-0.3, 0.3), 0, rng.uniform(-1, 1), 0, rng.uniform(-1, 1)])
        v = rng.uniform(-2, 2, 2)
        for _ in range(60):
            x = plant.step(v)
            theta_ddot, psi_ddot, phi_ddot = plant.accelerations(None, v)
            xdot = [x[2], x[3], theta_ddot, psi_ddot, x[5], phi_ddot]
            ours = np.array(read(x, xdot, p, mount)).ravel()
            worst = np.maximum(worst, np.abs(plant.readings() - ours))
        assert plant.contact_log().clean().all()
    assert worst[[0, 3, 4]].max() < 1e-5
    assert worst[1:3].max() < 0.1
    assert worst[1:3].max() > 1e-4  # the contact's compliance is there to be seen
    with pytest.raises(errors.SettingsError, match=r"IMU at height 0\.5 m"):
        mjcf.mjcf(PAPER, imu_height=0.5)


@pytest.mark.parametrize("estimator", ["kalman", "ekf"])
def test_the_estimators_on_mujocos_sensors(estimator):
    """Backstepping on the estimate from MuJoCo's own sensors balances as on the rigid
    plant's generated sensors (measured |Δψ| 2.7e-6 rad for the Kalman filter)."""
    n = 2000
    settings = runtime.LoopSettings(
        controller="backstepping", estimator=estimator, sensors=runtime.Sensors(seed=4, delay=1)
    )
    gains = runtime.controller_gains("backstepping")
    x0, yd, phid = [0, 0.1, 0, 0, 0, 0], np.zeros((n, 5)), np.zeros((n, 3))
    mj, log = physics.run(x0, yd, phid, settings, PAPER, gains)
    rigid = runtime.run(x0, yd, phid, dataclasses.replace(settings, plant="rigid"), PAPER, gains)
    assert mj.status == rigid.status == "ok"
    assert log.summary()["sliding_samples"] == 0
    error = mj.estimate[:, 1] - mj.x[:-1, 1]
    assert np.sqrt(np.mean(error**2)) < 2e-3  # 0.1°
    assert np.abs(mj.x[:, 1] - rigid.x[:, 1]).max() < 2e-2
    assert abs(mj.x[-1, 1]) < 1e-2  # measured 5.9e-3 (EKF)


def test_a_fall_ends_the_run():
    n = 2000
    settings = runtime.LoopSettings(controller="lqr")
    x0 = [0.0, 1.2, 0, 0, 0, 0]  # beyond what LQR recovers within ±8 V
    mj, log = physics.run(
        x0, np.zeros((n, 5)), np.zeros((n, 3)), settings, PAPER, runtime.controller_gains("lqr")
    )
    exact = runtime.run(
        x0, np.zeros((n, 5)), np.zeros((n, 3)), settings, PAPER, runtime.controller_gains("lqr")
    )
    assert mj.status == exact.status == "fell"
    assert mj.fell_at == pytest.approx(exact.fell_at, abs=0.02)
    assert abs(mj.x[-1, 1]) > math.pi / 2 and len(log) == len(mj.v) == len(mj.x) - 1
    fallen = physics.run(
        [0, 2.0, 0, 0, 0, 0],
        np.zeros((5, 5)),
        np.zeros((5, 3)),
        settings,
        PAPER,
        runtime.controller_gains("lqr"),
    )[0]
    assert fallen.status == "fell" and fallen.fell_at == 0.0 and len(fallen.v) == 0


# --- what contact adds -------------------------------------------------------------------


def _at_rest(controller, n, **options):
    settings = runtime.LoopSettings(controller=controller)
    return physics.run(
        np.zeros(6),
        np.zeros((n, 5)),
        np.zeros((n, 3)),
        settings,
        PAPER,
        runtime.controller_gains(controller),
        **options,
    )


@pytest.mark.parametrize("controller", runtime.CONTROLLERS)
def test_on_a_slope_the_robot_leans_into_it(controller):
    """Held on a 0.1 rad slope, the body leans until its weight's moment about the axle
    balances the wheels' torque: M g L sin ψ = (M + 2m) g R sin s. No form has a slope
    (on them the robot stays at ψ = 0)."""
    slope, p = 0.1, PAPER
    tr, log = _at_rest(controller, 5000, slope=slope)
    assert tr.status == "ok" and log.summary()["sliding_samples"] == 0
    lean = math.asin((p.M + 2 * p.m) * p.R * math.sin(slope) / (p.M * p.L))  # 0.0610
    assert tr.x[-1, 1] == pytest.approx(lean, abs=1e-3)
    alpha = p.n * p.K_t / p.R_m
    beta = alpha * p.K_b + p.f_m
    torque = alpha * tr.v[-1].mean() - beta * (tr.x[-1, 2] - tr.x[-1, 3])  # per motor
    assert torque == pytest.approx((p.M + 2 * p.m) * p.g * p.R * math.sin(slope) / 2, rel=2e-2)
    assert tr.position[-1, 0] < 0  # it gave way downhill (LQR 13 cm, backstepping 1 cm)


def _forward(n, speed=scenarios.FORWARD_SPEED):
    """The flat-output ramp that drives straight ahead at ``speed`` [m/s]."""
    yd = np.zeros((n, 5))
    yd[:, 1] = scenarios.flat_coefficients()[0] * speed / PAPER.R
    yd[:, 0] = yd[:, 1] * np.arange(n) * H
    return yd


def test_a_step_stops_lqr_at_its_edge_and_backstepping_climbs_it():
    """Driving at 0.2 m/s into a 1 cm step 0.3 m ahead: LQR stalls with the tyre against
    the edge, its axle √(R² − (R − h)²) before it; backstepping climbs the step. Without
    the step (any form) both reach 0.8 m."""
    n, h, at = 4000, 0.01, 0.3
    for controller in runtime.CONTROLLERS:
        settings = runtime.LoopSettings(controller=controller)
        gains = runtime.controller_gains(controller)
        tr, log = physics.run(
            np.zeros(6),
            _forward(n),
            np.zeros((n, 3)),
            settings,
            PAPER,
            gains,
            step_height=h,
            step_at=at,
        )
        flat = runtime.run(np.zeros(6), _forward(n), np.zeros((n, 3)), settings, PAPER, gains)
        assert tr.status == "ok" and flat.position[-1, 0] == pytest.approx(0.8, abs=0.01)
        if controller == "lqr":
            edge = at - math.sqrt(PAPER.R**2 - (PAPER.R - h) ** 2)  # 0.2735 m
            assert tr.position[-1, 0] == pytest.approx(edge, abs=2e-3)
        else:
            assert tr.position[-1, 0] == pytest.approx(0.8, abs=0.02)
        assert log.summary()["first_sliding"] > 1.0  # the impact at the edge


def test_on_low_friction_the_wheels_slide():
    """μ = 0.1: the first voltage step (which needs μ ≈ 0.4–0.7) slides the tyres at
    once; the robot's position leaves R θ, and backstepping falls. At μ = 2 nothing
    slides (|X − R θ| < 1e-6 m) and both balance."""
    for controller, falls in (("lqr", False), ("backstepping", True)):
        n = 3000
        x0 = np.array([0.0, 0.1, 0, 0, 0, 0])
        settings = runtime.LoopSettings(controller=controller)
        gains = runtime.controller_gains(controller)
        runs = {
            mu: physics.run(
                x0, np.zeros((n, 5)), np.zeros((n, 3)), settings, PAPER, gains, friction=mu
            )
            for mu in (2.0, 0.1)
        }
        (grip, grip_log), (ice, ice_log) = runs[2.0], runs[0.1]
        assert grip.status == "ok" and grip_log.summary()["sliding_samples"] == 0
        assert np.abs(grip.position[:, 0] - PAPER.R * grip.x[:, 0]).max() < 1e-6
        assert 0.3 < grip_log.summary()["friction_needed"] < 1.0  # the first sample's
        assert ice_log.summary()["first_sliding"] == 0.0
        assert np.abs(ice.position[:, 0] - PAPER.R * ice.x[:, 0]).max() > 1e-2
        assert (ice.status == "fell") is falls
        if falls:
            assert ice.fell_at < 1.0


# --- speed -------------------------------------------------------------------------------


def test_the_closed_loop_runs_faster_than_real_time():
    """Nearly all of a sample is MuJoCo's 4 RK4 steps (measured ~9× real time)."""
    import time

    start = time.perf_counter()
    _at_rest("backstepping", 2000)
    assert 2.0 / (time.perf_counter() - start) > 2.0


def test_mujoco_is_driven_through_the_sagging_supply_at_each_samples_start():
    """The supply's sag on the physics engine: the closed loop's run replayed open loop on
    a fresh MuJoCo plant, each sample's voltages from the circuit solved by hand at that
    sample's state (V_s = V − r Σ d_j i_j, R_m i_j = d_j V_s + K_b (ψ̇ − θ̇_j)), is the same
    run; the sag is not nothing (the same loop on a stiff supply ends elsewhere)."""
    from twr_symbolic.hardware import Driver

    n, r = 400, 0.8
    settings = runtime.LoopSettings(controller="lqr", driver=Driver(internal_resistance=r))
    gains = runtime.controller_gains("lqr")
    x0, yd, phid = [0.0, 0.15, 0, 0, 0, 0], np.zeros((n, 5)), np.zeros((n, 3))
    mj, _ = physics.run(x0, yd, phid, settings, PAPER, gains)
    half = PAPER.W / (2 * PAPER.R)
    plant = MujocoPlant(PAPER, sample_period=settings.sample_period, v_max=settings.v_max)
    plant.set_state(np.array(x0, dtype=float))
    replayed = [np.array(x0, dtype=float)]
    for x, v in zip(mj.x[:-1], mj.v):
        d = v / settings.v_max
        rates = [x[3] - (x[2] - half * x[5]), x[3] - (x[2] + half * x[5])]
        circuit = [[1, r * d[0], r * d[1]], [-d[0], PAPER.R_m, 0], [-d[1], 0, PAPER.R_m]]
        supply = np.linalg.solve(circuit, [settings.v_max, *(PAPER.K_b * w for w in rates)])[0]
        replayed.append(plant.step(d * supply))
    np.testing.assert_allclose(np.array(replayed), mj.x[:, :6], rtol=0, atol=1e-9)
    stiff, _ = physics.run(x0, yd, phid, runtime.LoopSettings(controller="lqr"), PAPER, gains)
    assert np.abs(stiff.x[:, 1] - mj.x[:, 1]).max() > 1e-4
