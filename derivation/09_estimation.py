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
# # 09 — Sensors and estimators: what the loop sees instead of the state
#
# Notebooks 06 and 07 give the controllers the state (07 with quantized angles and a
# noisy pitch rate). A robot measures none of it directly: an IMU on the body gives the
# pitch rate (with a bias) and the specific force, the motor encoders the wheels' angles
# *relative to the body*. Here: the sensor model derived from the mechanics, three
# estimators designed from it (a complementary filter, a steady-state Kalman filter with
# the gyro's bias, an extended Kalman filter on the nonlinear model), and what running
# the controllers on their estimates costs. The estimators and controllers use the
# design robot's parameters; the simulated sensors read the simulated plant.

# %%
import matplotlib.pyplot as plt
import numpy as np
import sympy as sp
from IPython.display import Markdown, display

from twr_symbolic import generated, layout, parameters, runtime
from twr_symbolic.design import estimators
from twr_symbolic.model import sensors
from twr_symbolic.runtime import cloop
from twr_symbolic.sensor_settings import SensorSettings
from twr_symbolic.studies import estimation, robots, scenarios

sp.init_printing()


def say(text):
    display(Markdown(text))


def show(label, expr):
    display(sp.Eq(sp.Symbol(label), expr, evaluate=False))


robot = generated.robot()
print(robots.describe(robots.of_run()))

# %% [markdown]
# ## The sensor model
# `twr_symbolic.model.sensors` writes the IMU's mount as a point of the body,
# S = P + imu_forward B.x + imu_height B.z, and takes its velocity and acceleration with
# `sympy.physics.mechanics` (two-point theorems in the rotating body frame). The gyro
# reads the body's angular velocity in body axes, the accelerometer the specific force
# a_S + g N.z in body axes: gravity, and the mount's tangential and centripetal
# accelerations.

# %%
model = sensors.sensor_model()
show("gyro", model.gyro)
show("accelerometer", model.accelerometer)
show("encoders", model.encoders)

# %% [markdown]
# At rest the accelerometer reads gravity alone, so the tilt is atan2(−acc_x, acc_z);
# when the robot accelerates, acc_x carries (R θ̈ + imu_height ψ̈) besides −g sin ψ. The
# estimators read y = [gyro_y, acc_x, acc_z, enc_l, enc_r]; substituting the `exact`
# form's accelerations q̈ = M⁻¹ f makes every reading a function of (x, v, p, mount),
# which the Kalman filters linearize or evaluate.

# %%
defaults = SensorSettings()
print("sensor noise per sample at 1 kHz (std):")
for name, std in zip(layout.MEASUREMENTS, defaults.measurement_std()):
    print(f"  {name:<7} {std:.3g}")
print(f"mount on {robot.label}: imu_height, imu_forward = {defaults.mount(robot)} m")

# %% [markdown]
# ## The estimators
# **Complementary filter**: the gyro integrated, pulled towards the accelerometer's tilt
# below a crossover (0.5 Hz); θ and φ from the encoders, the wheel and yaw rates from
# their differences low-passed at 10 Hz. **Kalman filter**: steady state, on the
# linearization at upright with z = [x, gyro_bias]; the process noise is a disturbance
# on the motor voltages, which the accelerometer also feels (so the measurement noise is
# correlated with the process noise), and the gain comes from SciPy's discrete Riccati
# solver. **EKF**: the same noise on the nonlinear model, one RK4 step per sample, the
# Jacobians by CasADi's algorithmic differentiation, a Joseph-form update.

# %%
kf = estimators.kalman_filter(robot)
say(
    "Kalman filter: steady-state error std (after the correction) "
    + ", ".join(f"{name} {std:.3g}" for name, std in zip(estimators.ESTIMATOR_STATE_NAMES, kf.std))
    + f"; slowest mode |λ| = {np.abs(np.linalg.eigvals(kf.F)).max():.5f} per sample."
)
functions = generated.manifest()["functions"]
for name in layout.ESTIMATORS[1:]:
    init, step = layout.estimator_functions(name)
    print(f"{step:<26} {functions[step]['instructions']:6d} CasADi instructions per sample")

# %% [markdown]
# ## The estimate's error and what it costs the loop
# Every scenario on the `exact` plant, with the default sensors (MPU-6050-class IMU with
# a calibrated accelerometer, 360-count encoders) and with `estimation.WORSE_SENSORS`
# (five times the noise, a rougher calibration, 90-count encoders). For the worse
# sensors the two Kalman filters are designed for them (the complementary filter has
# nothing to tune to them). Errors are estimate minus truth over the whole run.

# %%
worse = estimation.WORSE_SENSORS
redesigned = {
    (name, "worse"): runtime.Estimation(
        generated.parameter_vector(robot), estimators.design_constants(name, robot, worse)
    )
    for name in ("kalman", "ekf")
}
rows = estimation.errors({"default": defaults, "worse": worse}, estimations=redesigned)
say(estimation.errors_table(rows))

# %%
deg = 180 / np.pi
by = {(r.estimator, r.sensors, r.controller, r.scenario): r for r in rows}
balance_kf = by[("kalman", "default", "lqr", "balance")].errors["psi"]["rms"] * deg
say(
    f"With the Kalman filter and the default sensors the tilt's RMS error in balance is "
    f"**{balance_kf:.3f}°** (goal: below 0.2°) for LQR, "
    f"{by[('kalman', 'default', 'backstepping', 'balance')].errors['psi']['rms'] * deg:.3f}° "
    "for backstepping. The complementary filter's tilt lags the accelerations the pitch "
    "dynamics make, and its wheel rate is low-passed: "
    + ", ".join(
        f"{c} {by[('complementary', 'default', c, 'balance')].status}" for c in layout.CONTROLLERS
    )
    + " in balance."
)

# %% [markdown]
# The error of ψ along the balance run (the robot released at ψ0 = 0.1 rad after the
# initialisation at rest), with the default sensors:

# %%
fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
for column, controller in enumerate(layout.CONTROLLERS):
    for name in layout.ESTIMATORS[1:]:
        result = scenarios.simulate(
            "balance", controller, engine="c", estimator=name,
            sensors=runtime.Sensors(imu=defaults),
        )  # fmt: skip
        tr = result.trajectory
        error = (tr.estimate[:, 1] - tr.x[: len(tr.estimate), 1]) * deg
        for row in (0, 1):
            if row == 1 and name == "complementary":
                continue  # the bottom row zooms in on the Kalman filters
            label = f"{name} ({tr.status})"
            color = f"C{layout.ESTIMATORS.index(name) - 1}"  # one colour per estimator
            axes[row, column].plot(tr.t[: len(error)], error, label=label, lw=0.9, color=color)
    axes[0, column].set_title(f"{controller}, balance from 0.1 rad")
    axes[0, column].set_ylim(-3, 3)
    axes[1, column].set_ylim(-0.15, 0.15)
    axes[1, column].set_xlabel("t [s]")
    for row in (0, 1):
        axes[row, column].grid(alpha=0.3)
        axes[row, column].legend(fontsize=8, loc="upper right")
axes[0, 0].set_ylabel("ψ̂ − ψ [°]")
axes[1, 0].set_ylabel("ψ̂ − ψ [°] (Kalman filters)")
fig.suptitle(f"Estimation error of the tilt, {robot.label}, default sensors", fontsize=10)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## Region of attraction and the robustness study
# The largest initial tilt each loop recovers (default sensors), and the robustness
# study's fraction of upright runs under ±20 % mismatch of the plant (notebook 07's
# settings; the perfect-state loop with its gyro noise, the estimators on the default
# sensors), 100 samples.

# %%
roa = estimation.attraction()
studies = estimation.upright(100)
fractions = estimation.upright_fractions(studies)
header = (
    "| estimator | "
    + " | ".join(f"ROA {c} [rad]" for c in layout.CONTROLLERS)
    + " | "
    + " | ".join(f"upright {c} {s}" for c, s in fractions["none"])
    + " |"
)
lines = [header, "|" + "---|" * (1 + len(layout.CONTROLLERS) + len(fractions["none"]))]
for name in layout.ESTIMATORS:
    cells = [f"{roa[(name, c)]:.3f}" for c in layout.CONTROLLERS]
    cells += [f"{fractions[name][key]:.2f}" for key in fractions["none"]]
    lines.append(f"| {name} | " + " | ".join(cells) + " |")
say("\n".join(lines))


# %%
def within(value, reference, tolerance=0.1):
    return (
        "within"
        if reference == 0 or abs(value - reference) <= tolerance * reference
        else "not within"
    )


say(
    "Against the perfect-state loop (goal: within 10 %), the Kalman filter: "
    + "; ".join(
        f"ROA {c} {roa[('kalman', c)]:.3f} vs {roa[('none', c)]:.3f} rad "
        f"({within(roa[('kalman', c)], roa[('none', c)])})"
        for c in layout.CONTROLLERS
    )
    + "; upright "
    + "; ".join(
        f"{c} {s} {fractions['kalman'][(c, s)]:.2f} vs {fractions['none'][(c, s)]:.2f} "
        f"({within(fractions['kalman'][(c, s)], fractions['none'][(c, s)])})"
        for c, s in fractions["none"]
    )
    + "."
)

# %% [markdown]
# ## The model the estimator trusts
# Where backstepping falls more often on the estimate than on the true state, the
# estimator's model is the cause, not the sensors' noise: the Kalman filter reads the
# accelerometer through the accelerations its model predicts, and a plant 20 % off makes
# them wrong. Run on the design model (noiseless sensors) and on each sample's own plant
# (a filter designed for it), the same samples give:

# %%
study = studies["none"]
quiet = SensorSettings(
    gyro_noise_density=0.0, gyro_bias_random_walk=0.0, accel_noise_density=0.0,
    accel_bias=0.0, gyro_initial_bias=0.0, encoder_counts=2**30,
)  # fmt: skip
n = round(scenarios.DURATION["balance"] / layout.DEFAULT_SAMPLE_PERIOD)
yd, phid = np.zeros((n, 5)), np.zeros((n, 3))
x0 = np.zeros(6)
x0[1] = scenarios.DEFAULT_PSI0
gains = runtime.controller_gains("backstepping")
counts = {"design model, noiseless sensors": 0, "each plant's own model": 0}
for plant, seed in zip(study.plants[:50], study.sensor_seeds):
    for case in counts:
        sensed = runtime.Sensors(seed=seed, delay=1, imu=quiet if "noiseless" in case else defaults)
        settings = runtime.LoopSettings(
            controller="backstepping", estimator="kalman", sensors=sensed
        )
        given = None
        if "own" in case:
            own = dict(zip(study.parameter_order, plant))
            own_robot = parameters.from_mapping(own, source="a sample")
            given = runtime.Estimation(plant, estimators.design_constants("kalman", own_robot))
        run = cloop.run(x0, yd, phid, settings, plant, gains, estimation=given)
        counts[case] += run.status == "ok"
true_state = np.mean([r.upright for r in study.select("backstepping", "balance")][:50])
say(
    "Backstepping in balance on the Kalman filter, first 50 samples: "
    + ", ".join(f"{case}: {count / 50:.2f} upright" for case, count in counts.items())
    + f" (true state: {true_state:.2f})."
)

# %% [markdown]
# The filter's trust in its model is a tuning choice, `model_noise_density`: white noise
# on the wheel and pitch rates' derivatives that the readings do not see. Raising it
# makes the filter lean on the encoders and the gyro instead of the model, which helps
# a wrong model and costs a noisier wheel rate; backstepping, whose gain on θ̇ is high,
# turns that noise into chatter. On the design robot, balance from 0.1 rad, and over the
# robustness samples:

# %%
sweep = []
for q_m in (0.0, 0.3, 1.0, 3.0):
    e = estimators.design_constants("kalman", robot, model_noise_density=q_m)
    given = runtime.Estimation(generated.parameter_vector(robot), e)
    nominal = scenarios.simulate(
        "balance", "backstepping", engine="c", estimator="kalman", estimation=given
    )
    tr = nominal.trajectory
    tail = len(tr.x) // 10
    error = tr.estimate[:, :6] - tr.x[: len(tr.estimate)]
    upright = 0
    for plant, seed in zip(study.plants[:50], study.sensor_seeds):
        settings = runtime.LoopSettings(
            controller="backstepping", estimator="kalman",
            sensors=runtime.Sensors(seed=seed, delay=1, encoder_counts=360),
        )  # fmt: skip
        upright += cloop.run(x0, yd, phid, settings, plant, gains, estimation=given).status == "ok"
    sweep.append(
        f"| {q_m:g} | {np.sqrt(np.mean(error[:, 1] ** 2)) * deg:.3f} "
        f"| {np.sqrt(np.mean(error[:, 2] ** 2)):.3f} "
        f"| {np.sqrt(np.mean(tr.x[-tail:, 3] ** 2)):.3f} | {upright / 50:.2f} |"
    )
say(
    "| model noise [rad/s²/√Hz] | ψ error RMS [°] | θ̇ error RMS [rad/s] "
    "| ψ̇ over the last 10 % RMS [rad/s] | upright under mismatch (50) |\n|---|---|---|---|---|\n"
    + "\n".join(sweep)
)
say(
    f"The default is {estimators.DEFAULT_MODEL_NOISE:g}: the quiet balance and the region "
    "of attraction of the true-state loop, at the cost of robustness to a wrong model "
    "when the controller is backstepping. A robot whose parameters are uncertain is "
    "better served by fitting them than by distrusting the model."
)
