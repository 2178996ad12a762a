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
# # 10 — Identification: from a robot's log back to its parameters
#
# The parameter file is a guess. Here a "real" robot differs from it (its yaw inertia
# three times the file's, and a floor friction the file leaves out); it is simulated
# under an excitation, with the default sensors, and logged. From the log: what it can
# determine (symbolically), the fit of those parameters, and the loop closed again:
# controllers designed on the guess, on the fit and on the truth, each run on the truth.
# Last, a log from the physics engine: what the model cannot explain there.

# %%
import tempfile
from pathlib import Path

import numpy as np
import sympy as sp
from IPython.display import Markdown, display

from twr_symbolic import generated, layout, parameters, runtime
from twr_symbolic.codegen.regenerate import regenerate
from twr_symbolic.identification import identify
from twr_symbolic.model.identifiability import identifiability
from twr_symbolic.model.lumped import lumped_plant
from twr_symbolic.runtime import cloop
from twr_symbolic.runtime import log as logs
from twr_symbolic.sensor_settings import SensorSettings
from twr_symbolic.studies import robots, scenarios


def say(text):
    display(Markdown(text))


guess = generated.robot()
print(robots.describe(robots.of_run()))
truth_values = {**guess.as_dict(), "J_phi": 3 * guess.J_phi, "J_roll": 3 * guess.J_phi,
                "f_w": 0.0012}  # fmt: skip
work = Path(tempfile.mkdtemp())
truth_file = work / "truth.toml"
truth_file.write_text("[parameters]\n" + "".join(f"{k} = {v!r}\n" for k, v in truth_values.items()))
truth = parameters.load(truth_file)

# %% [markdown]
# ## What a log can determine
# A log gives the state's trajectory and the voltages, so it determines what ẋ(x, v)
# depends on: the lumped parameters k of the plant, except what leaves ẋ unchanged. The
# equations of motion can be multiplied by a constant: every k scaled together is the
# same robot. Symbolically:

# %%
model = lumped_plant("exact")
scaled = model.state_derivative.xreplace({k: 2 * k for k in model.symbols})
print("ẋ(2k) − ẋ(k) =", sp.simplify(scaled - model.state_derivative).T)
analysis = identifiability(guess.as_dict())
print(analysis.summary())

# %% [markdown]
# ## The log and the fit
# 4 s of the excitation (multisines on the flat output and the heading: turning while
# tilting), LQR on the Kalman filter, the default sensors; then `identify` from the guess.

# %%
settings = runtime.LoopSettings(controller="lqr", estimator="kalman",
                                sensors=runtime.Sensors(seed=3))  # fmt: skip
n = 4000
t = np.arange(n) * settings.sample_period
yd, phid = scenarios.references("excitation", t, guess.as_dict())
run = cloop.run(np.zeros(6), yd, phid, settings, truth, runtime.controller_gains("lqr"))
p_true = generated.parameter_vector(truth)
log_path = logs.write(work / "run.csv", logs.from_run(run, settings, p_true,
                                                      parameters=guess.label))  # fmt: skip
analysis, result, log = identify.identify(log_path, guess)
print(identify.report(analysis, result, log, log_path.name))

# %%
k_true = np.array(generated.load("twr_lumped_parameters_exact")(p_true)).ravel()
k_guess = np.array(generated.load("twr_lumped_parameters_exact")(
    generated.parameter_vector(guess))).ravel()  # fmt: skip
ref = result.reference
rows = ["| combination | guess | fit | truth | fit's error |", "|---|---|---|---|---|"]
for j, i in enumerate(result.ratio_indices):
    g, f, tr = k_guess[i] / k_guess[ref], result.ratios()[j], k_true[i] / k_true[ref]
    if abs(g - tr) < 1e-12 * abs(tr) and abs(f - tr) < 1e-12 * abs(tr):
        continue  # set by the measured parameters alone
    rows.append(f"| {result.k_names[i]} / {result.k_names[ref]} | {g:.5g} | {f:.5g} | "
                f"{tr:.5g} | {100 * (f / tr - 1):+.2f} % |")  # fmt: skip
say("\n".join(rows))

# %% [markdown]
# ## The loop closed again
# Regenerate for the fitted file and for the truth, then run each design's controllers
# on the truth: balance from 0.1 rad and the sine, both controllers.

# %%
fitted_file = identify.write(work / "fitted.toml", identify.parameter_file(result, log_path))
folders = {"guess": generated.artefacts()}
for name, file in (("fit", fitted_file), ("truth", truth_file)):
    folders[name] = work / name
    # as `twr-symbolic regenerate --params FILE --generated FOLDER` does
    regenerate(file, folders[name], log=lambda line: None)

rows = ["| design | controller | scenario | on the truth | settling time [s] | "
        "ss error | RMS voltage [V] |", "|---|---|---|---|---|---|---|"]  # fmt: skip
for design, folder in folders.items():
    for controller in ("lqr", "backstepping"):
        for scenario in ("balance", "sine"):
            r = scenarios.simulate(scenario, controller, "exact", engine="c", params=truth,
                                   directory=folder)  # fmt: skip
            m = r.metrics
            settle = "—" if m["settling_time"] is None else f"{m['settling_time']:.3f}"
            sse = "—" if m["steady_state_error"] is None else f"{m['steady_state_error']:.2e}"
            rows.append(f"| {design} | {controller} | {scenario} | {r.trajectory.status} | "
                        f"{settle} | {sse} | {m['rms_voltage']:.3f} |")  # fmt: skip
say("\n".join(rows))

# %% [markdown]
# Designed on the fit, the controllers behave on the truth as the truth's own do; the
# guess's differ where the yaw inertia and the floor friction matter. The fitted file
# differs from the truth mostly along what the log hardly sees (the motor inertia's
# ratio is the weakest), and what it hardly sees the controllers hardly feel.

# %% [markdown]
# ## A log from the physics engine
# MuJoCo's robot (`physics/mjcf.py`) is the same rigid-body robot as the model, but it
# stands on soft contacts instead of a rolling constraint, and its sensors are MuJoCo's
# own. Its log, with sensors a hundred times quieter than the default ones and fine
# encoders so that the model's shortfall is not hidden in the noise, fitted from the
# parameters it was built from: the residuals left over and the parameters the fit
# moves are what the model cannot explain there.

# %%
quiet = SensorSettings(
    gyro_noise_density=0.01 * SensorSettings().gyro_noise_density,
    accel_noise_density=0.01 * SensorSettings().accel_noise_density,
    gyro_bias_random_walk=0.0, encoder_counts=1 << 16,
)  # fmt: skip
engine = scenarios.simulate("excitation", "lqr", "mujoco", duration=2.0, estimator="kalman",
                            sensors=runtime.Sensors(imu=quiet))  # fmt: skip
engine_log = logs.write(work / "mujoco.csv", logs.from_run(
    engine.trajectory, engine.settings, generated.parameter_vector(guess),
    parameters=guess.label, source="MuJoCo, excitation"))  # fmt: skip
_, engine_fit, read_back = identify.identify(engine_log, guess)
noise = read_back.sensors.measurement_std(read_back.sample_period)  # encoders: quantization
rows = ["| reading | residual RMS | over its noise |", "|---|---|---|"]
for name, ratio, size in zip(layout.MEASUREMENTS, engine_fit.residual_rms, noise):
    rows.append(f"| {name} | {ratio * size:.3g} | {ratio:.2f} |")
say("\n".join(rows))
interval = engine_fit.interval()
rows = ["| parameter | MuJoCo's | fitted (95 %) | moved by |", "|---|---|---|---|"]
for i, name in enumerate(engine_fit.names):
    built = getattr(guess, name)
    moved = f"{100 * (engine_fit.estimate[i] / built - 1):+.1f} %" if built else "—"
    rows.append(f"| {name} | {built:.4g} | {engine_fit.estimate[i]:.4g} "
                f"[{interval[i, 0]:.4g}, {interval[i, 1]:.4g}] | {moved} |")  # fmt: skip
say("\n".join(rows))
worst = int(np.argmax(engine_fit.residual_rms))
moved = {name: engine_fit.estimate[i] / getattr(guess, name) - 1
         for i, name in enumerate(engine_fit.names) if getattr(guess, name)}  # fmt: skip
most = max(moved, key=lambda name: abs(moved[name]))
say(f"The model leaves {engine_fit.residual_rms[worst]:.2f} times the noise in "
    f"{layout.MEASUREMENTS[worst]}, and explains the rest only with {most} moved by "
    f"{100 * moved[most]:+.1f} %.")  # fmt: skip

# %% [markdown]
# What is left is the contact, the one thing the engine's robot has and the model has
# not (their rigid bodies are the same by construction): tyres that press into the floor
# and let it creep a little under the driving torque, instead of rolling exactly. The fit
# can explain part of that only by giving the wheels more inertia than they have; the
# rest shows in the gyro and the accelerometer. With the default sensors a 3 s log of the
# same kind fits to the noise (every residual's RMS within a few percent of its noise) and
# MuJoCo's parameters lie inside the fit's intervals: at those sensors, for a
# controller, the model is the robot.
