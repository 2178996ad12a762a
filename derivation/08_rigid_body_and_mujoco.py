# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 08 — The robot as rigid bodies, checked against a physics engine
#
# Eqs. (1)–(3) give the body the rotational energy ½ J_ψ ψ̇² + ½ J_φ φ̇² at every tilt
# and the wheels no inertia about a diameter. Both hold only for a special body: once
# the robot tilts *and* turns, the yaw rate seen from the tilted body is partly a roll
# rate, and a real body's roll inertia is not its yaw inertia. The `rigid` form builds
# the robot from rigid bodies with `sympy.physics.mechanics` (Kane's method, the two
# rolling conditions as nonholonomic constraints) and keeps both inertias. Here:
# the derivation, the three forms side by side, and all of them against MuJoCo.

# %%
import casadi as ca
import numpy as np
import sympy as sp
from IPython.display import Math, display

from twr_symbolic import generated, parameters
from twr_symbolic.model import linearization, mechanics
from twr_symbolic.model.symbols import SYMBOLS
from twr_symbolic.runtime.sample import rk4

sp.init_printing()


def show(label, expr):
    display(Math(label + " = " + sp.latex(expr, symbol_names=mechanics.LATEX_NAMES)))


# %% [markdown]
# ## The multibody model
# Frames: N inertial; A the heading (N turned by φ about the vertical); B the body (A
# turned by ψ about the axle). The body's centre of mass is L above the axle along B.z;
# its principal inertias are J_roll (forward axis), J_psi (axle) and J_phi (long axis).
# Each wheel has J_w about the axle and J_wd about a diameter. The contact points, as
# points of the wheels, do not move: of those six conditions two are independent,
# and Kane's method eliminates them as velocity constraints
# (`twr_symbolic.model.multibody` writes down every modelling choice).

# %%
rigid, exact, paper = (mechanics.derive(form) for form in ("rigid", "exact", "paper"))
show(r"M_\mathrm{rigid}(q)", rigid.mass_matrix)
show(r"f_\mathrm{rigid}", rigid.forcing)

# %% [markdown]
# ## What the rigid form adds
# The difference from the exact form is, exactly, the Euler-Lagrange terms of the
# rotational energy eqs. (1)–(3) leave out,
# ΔT = ½ (J_roll − J_phi) sin²ψ φ̇² + J_wd φ̇²:

# %%
J_phi, J_roll, J_wd = (SYMBOLS[k] for k in ("J_phi", "J_roll", "J_wd"))
delta_mass = (rigid.mass_matrix - exact.mass_matrix).applyfunc(lambda e: sp.factor(sp.expand(e)))
delta_forcing = (rigid.forcing - exact.forcing).applyfunc(lambda e: sp.factor(sp.expand(e)))
show(r"M_\mathrm{rigid} - M_\mathrm{exact}", delta_mass)
show(r"f_\mathrm{rigid} - f_\mathrm{exact}", delta_forcing)
papers_body = {J_roll: J_phi, J_wd: 0}
same = all(
    sp.expand(e.xreplace(papers_body)) == 0 for e in (*delta_mass, *delta_forcing)
)  # fmt: skip
print("rigid = exact when J_roll = J_phi and J_wd = 0:", same)

# %% [markdown]
# A body heavier at the top than it is wide (J_roll > J_phi) gets a larger
# "centrifugal" pitch torque when it turns, and its yaw inertia grows with the tilt.
# At the upright equilibrium only the yaw inertia changes, by the wheels' 2 J_wd:
# the pitch numbers of eq. (21) are the same, the yaw numbers of eq. (22) shrink.

# %%
robots = {name: parameters.load(name) for name in ("paper", "box")}
for name, robot in robots.items():
    lin_rigid = linearization.evaluate(linearization.linearize(rigid), robot)
    lin_exact = linearization.evaluate(linearization.linearize(exact), robot)
    print(
        f"{name:6} J_roll {robot.J_roll:.3e}, J_phi {robot.J_phi:.3e}, J_wd {robot.J_wd:.1e}: "
        f"yaw a22 {lin_exact.yaw_A[1, 1]:.3f} (exact) → {lin_rigid.yaw_A[1, 1]:.3f} (rigid), "
        f"b2 {lin_exact.yaw_B[1, 0]:.3f} → {lin_rigid.yaw_B[1, 0]:.3f}; pitch A equal: "
        f"{np.allclose(lin_rigid.pitch_A, lin_exact.pitch_A, rtol=1e-14)}"
    )

# %% [markdown]
# ## The three forms on one motion
# A large tilt while spinning, no input, on the `box` robot (a homogeneous box body,
# J_roll = M(W² + H²)/12 ≈ 1.9 J_phi): the generated plants, integrated with RK4.

# %%
box = robots["box"]
p = generated.parameter_vector(box)


def rk4_run(form, p, x0, v, steps, h):
    """x0 and the states after each of ``steps`` RK4 steps of h of the generated plant
    ``form`` with the voltages v held (the steps chained by CasADi: one call)."""
    f = generated.load(f"twr_plant_{form}")
    x = ca.MX.sym("x", len(x0))
    step = ca.Function("step", [x], [rk4(lambda state: f(state, v, p), x, h)])
    return np.vstack([x0, np.array(step.mapaccum(steps)(x0)).T])


def integrate(form, x0, duration=1.0, h=2.5e-4):
    return rk4_run(form, p, x0, [0.0, 0.0], round(duration / h), h)


x0 = [0.0, 0.6, 0.0, 0.0, 0.0, 6.0]
runs = {form: integrate(form, x0) for form in ("rigid", "exact", "paper")}
for form in ("exact", "paper"):
    gap = np.abs(runs[form] - runs["rigid"]).max(axis=0)
    print(f"{form} vs rigid after 1 s: max |Δψ| {gap[1]:.3f} rad, max |Δφ̇| {gap[5]:.3f} rad/s")

# %% [markdown]
# ## Against a physics engine
# `twr-symbolic mjcf` writes the robot as a MuJoCo model from the same parameter set:
# a free chassis with the body's inertias, hinged wheels with sphere tyres on a plane,
# the rotors as hinge armature n²J_m, back-EMF and motor friction as hinge damping β,
# the voltages through motor actuators of gear α (`twr_symbolic.physics.mjcf` lists
# every choice). MuJoCo knows nothing of eqs. (1)–(3): it integrates contact dynamics.
# Each run below starts from a state, holds constant voltages, and is compared over its
# window of clean rolling (both tyres down, not sliding) with the generated plants.

# %%
from matplotlib.figure import Figure

from twr_symbolic.physics import MujocoPlant

STARTS = {
    "tilt, turning": [0.0, 0.3, 0.0, 0.0, 0.0, 2.0],
    "mixed": [0.0, -0.2, 4.0, 1.0, 0.0, 2.0],
    "forward, turning": [0.0, 0.1, 3.0, 0.0, 0.0, 1.5],
}
DURATION, H = 1.0, 1e-3


def mujoco_run(robot, x0, v):
    """MuJoCo's states while both tyres roll and the body is far from the floor."""
    plant = MujocoPlant(robot)
    plant.set_state(x0)
    states = [np.array(x0, dtype=float)]
    for _ in range(round(DURATION / H)):
        states.append(plant.step(v))
        if abs(np.cos(states[-1][1])) < np.cos(1.2):  # lying down: the body may touch
            break
    clean = plant.contact_log().rolling()
    return np.array(states)[: clean + 1]


def form_run(form, robot, x0, v, n):
    """The generated plant over n samples of MuJoCo's, in four RK4 steps each."""
    p = generated.parameter_vector(robot)
    return rk4_run(form, p, x0, v, n * 4, H / 4)[::4]


rates = [2, 3, 5]  # θ̇, ψ̇, φ̇
deviation, traces = {}, {}
for robot_name, robot in robots.items():
    for start, x0 in STARTS.items():
        engine = mujoco_run(robot, x0, [0.0, 0.0])
        n = len(engine) - 1
        for form in ("rigid", "exact", "paper"):
            ours = form_run(form, robot, x0, [0.0, 0.0], n)
            deviation[robot_name, start, form] = np.abs(ours[:, rates] - engine[:, rates]).max()
            traces[robot_name, start, form] = ours
        traces[robot_name, start, "mujoco"] = engine

print(f"max |rate − MuJoCo's| over the clean window [rad/s], v = 0 ({DURATION} s at most):")
print(f"{'robot':6} {'start':24} {'window [s]':>10} {'rigid':>9} {'exact':>9} {'paper':>9}")
for robot_name in robots:
    for start in STARTS:
        row = [deviation[robot_name, start, f] for f in ("rigid", "exact", "paper")]
        window = (len(traces[robot_name, start, "mujoco"]) - 1) * H
        print(f"{robot_name:6} {start:24} {window:10.3f} " + " ".join(f"{d:9.2e}" for d in row))

# %% [markdown]
# On `paper` (roll inertia = yaw inertia, no diametral wheel inertia) `rigid` and
# `exact` are the same equations, and both follow MuJoCo to its own numerical error;
# `paper` misses every run that turns. On `box`, `exact` misses too once the robot
# tilts while it turns: only `rigid` keeps the body's roll inertia.

# %%
fig = Figure(figsize=(9, 5.5), layout="constrained")
axes = fig.subplots(2, 1, sharex=True)
start = "mixed"
engine = traces["box", start, "mujoco"]
t = np.arange(len(engine)) * H
for form, style in (("rigid", "C0-"), ("exact", "C1--"), ("paper", "C2-.")):
    error = np.abs(traces["box", start, form] - engine)
    axes[0].semilogy(t[1:], error[1:, 3], style, label=form)
    axes[1].semilogy(t[1:], error[1:, 5], style, label=form)
axes[0].set(
    ylabel="|ψ̇ − ψ̇_MuJoCo| [rad/s]",
    title=f"box robot, {start} start, v = 0: each form against MuJoCo (clean rolling)",
)
axes[1].set(ylabel="|φ̇ − φ̇_MuJoCo| [rad/s]", xlabel="t [s]")
for ax in axes:
    ax.legend(fontsize="small")
fig

# %% [markdown]
# ## The generated controllers on MuJoCo
# The same closed loop as everywhere (1 kHz, zero-order hold, ±8 V), with MuJoCo as the
# plant (`simulate --plant mujoco`), for the robot of the generated folder: on it the
# laws should see no difference from the `rigid` plant (the exact one, when the body's
# roll inertia is its yaw inertia).

# %%
from twr_symbolic.physics import ModelError
from twr_symbolic.studies import robots as naming
from twr_symbolic.studies import scenarios

print(naming.describe(naming.of_run()))
for controller in ("lqr", "backstepping"):
    model = scenarios.simulate("xy", controller, "rigid")
    try:
        engine = scenarios.simulate("xy", controller, "mujoco")
    except ModelError as exc:
        print(f"{controller:12} MuJoCo cannot model this robot: {exc}")
        continue
    n = min(len(engine.trajectory.x), len(model.trajectory.x))
    gap = np.abs(engine.trajectory.x[:n, 1] - model.trajectory.x[:n, 1]).max()
    end = np.abs(engine.trajectory.position[n - 1] - model.trajectory.position[n - 1]).max()
    print(
        f"{controller:12} xy on MuJoCo: {engine.trajectory.status} (rigid plant: "
        f"{model.trajectory.status}); max |Δψ| {gap:.1e} rad, end points {end * 1e3:.2f} mm "
        f"apart; slip ≤ {engine.contact['max_slip']:.1e} m/s"
    )

# %% [markdown]
# ## What the paper's simplification costs
# For a body whose roll inertia is not its yaw inertia, eqs. (1)–(3) are wrong by
# ½ (J_roll − J_phi) sin²ψ φ̇² in the kinetic energy: nothing at upright or without
# turning — the linearization and the controllers do not see it — but an error in the
# pitch and yaw accelerations of order (J_roll − J_phi) sin ψ cos ψ φ̇², which the table
# above measures against the physics engine. For the `box` robot:

# %%
worst = {form: max(deviation["box", s, form] for s in STARTS) for form in ("rigid", "exact")}
print(
    f"box: rigid within {worst['rigid']:.1e} rad/s of MuJoCo, exact within "
    f"{worst['exact']:.1e} rad/s ({worst['exact'] / worst['rigid']:.0f}× worse)"
)
