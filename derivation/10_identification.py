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

# %%
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import sympy as sp
from IPython.display import Markdown, display

from twr_symbolic import generated, parameters, runtime
from twr_symbolic.identification import identify
from twr_symbolic.model.identifiability import identifiability
from twr_symbolic.model.lumped import lumped_plant
from twr_symbolic.runtime import cloop
from twr_symbolic.runtime import log as logs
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
# 5 s of the excitation (multisines on the flat output and the heading: turning while
# tilting), LQR on the Kalman filter, the default sensors; then `identify` from the guess.

# %%
settings = runtime.LoopSettings(controller="lqr", estimator="kalman",
                                sensors=runtime.Sensors(seed=3))  # fmt: skip
n = 5000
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
    command = ["regenerate", "--params", str(file), "--generated", str(folders[name])]
    subprocess.run([sys.executable, "-m", "twr_symbolic", *command], check=True,
                   capture_output=True)  # fmt: skip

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
