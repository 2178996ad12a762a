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
# # 11 — Tuning: from a fit's intervals to gains that hold, checked on other robots
#
# Notebook 07 shows what the default gains cost when the robot is not the model;
# notebook 10 fits a robot's parameters from its log, with intervals. Here the two meet:
# the fit's intervals become the uncertainty (`twr_symbolic.studies.uncertainty`), the
# controllers are regenerated for the fitted robot, `tune` searches the backstepping
# gains that keep the most robots drawn from that uncertainty upright, and the result is
# checked on robots the search never saw, then on the "real" robot itself.
#
# The sizes here are small so that the notebook runs in seconds (20 robots a candidate,
# two generations, 100 held-out robots); `twr-symbolic tune` defaults to 200, 12 and 2 000.

# %%
import tempfile
from pathlib import Path

import numpy as np
from IPython.display import Image, Markdown, display

from twr_symbolic import generated, parameters, runtime
from twr_symbolic.codegen.regenerate import regenerate
from twr_symbolic.identification import identify
from twr_symbolic.runtime import artefacts, cloop
from twr_symbolic.runtime import log as logs
from twr_symbolic.studies import robots, scenarios, uncertainty
from twr_symbolic.studies.tuning import report, search


def say(text):
    display(Markdown(text))


guess = generated.robot()
print(robots.describe(robots.of_run()))
truth = guess.replace(J_psi=1.2 * guess.J_psi, K_t=0.9 * guess.K_t, f_w=0.001)
work = Path(tempfile.mkdtemp())

# %% [markdown]
# ## The fit and its intervals
# 4 s of the excitation on the "real" robot (its pitch inertia 20 % above the file's,
# its torque constant 10 % below, a floor friction the file leaves out), LQR on the
# Kalman filter, the default sensors; `identify` from the file's values.

# %%
settings = runtime.LoopSettings(controller="lqr", estimator="kalman",
                                sensors=runtime.Sensors(seed=5))  # fmt: skip
t = np.arange(4000) * settings.sample_period
yd, phid = scenarios.references("excitation", t, guess.as_dict())
run = cloop.run(np.zeros(6), yd, phid, settings, truth, runtime.controller_gains("lqr"))
log_path = logs.write(work / "run.csv", logs.from_run(
    run, settings, generated.parameter_vector(truth), parameters=guess.label))  # fmt: skip
analysis, fit, log = identify.identify(log_path, guess)
fitted_file = identify.write(work / "fitted.toml", identify.parameter_file(fit, log_path))
rows = ["| parameter | file | fit [95 % interval] | truth |", "|---|---|---|---|"]
for name, value, (low, high) in zip(fit.names, fit.estimate, fit.interval()):
    rows.append(f"| {name} | {getattr(guess, name):.4g} | {value:.4g} [{low:.4g}, "
                f"{high:.4g}] | {getattr(truth, name):.4g} |")  # fmt: skip
say("\n".join(rows))

# %% [markdown]
# ## The uncertainty
# The fitted parameters log-normal, each σ from its 95 % interval; what the log did not
# fit (the measured masses and lengths, the held ones) ±10 % uniform; one or two samples
# of delay. The controllers are regenerated for the fitted robot: the spreads are about it.

# %%
robots_file = work / "robots.toml"
robots_file.write_text(
    "[parameters]\nspread = 0.1\nfrom_fit = 'fitted.toml'\n[loop]\ndelay = [1, 2]\n"
)
robots_drawn = uncertainty.load(robots_file)
print("\n".join(robots_drawn.describe()))
folder = work / "generated"
regenerate(fitted_file, folder, log=lambda line: None)  # regenerate --params fitted.toml

# %% [markdown]
# ## The search and its check
# Every candidate runs on the same 20 robots (common random numbers), scored by the share
# upright, then settled, then the peak voltage; CMA-ES moves the logarithms of the six
# backstepping gains from the default design. The best is then run on 100 other robots.

# %%
tuning = search.TuneSettings(uncertainty=robots_drawn, robots=20, held_out=100, generations=2)
result = search.tune(tuning, directory=folder, progress=print)
print(report.text(result))
figure = report.figure(result, work / "tune_backstepping.png")
display(Image(filename=str(figure)))

# %% [markdown]
# ## On the real robot
# The tuned file regenerates like any robot file (its `[design]` holds the gains); here
# the tuned and the default gains run, on the truth, the balance test from 0.1 rad and
# the sine, through the generated loop with the Kalman filter and one sample of delay.

# %%
tuned_file = work / "tuned.toml"
tuned_file.write_text(report.robot_file(result, folder))
print("tuned [design]:", {k: np.round(v, 3).tolist() for k, v in
                          parameters.read(tuned_file)[1]["design"].items()})  # fmt: skip
rows = ["| gains | scenario | on the truth | peak voltage [V] |", "|---|---|---|---|"]
default_gains = runtime.controller_gains("backstepping", folder)
sensors = runtime.Sensors(delay=1, seed=1, imu=artefacts.hardware(folder).sensors)
for label, gains in (("default", default_gains), ("tuned", result.tuned.gains)):
    for scenario in ("balance", "sine"):
        r = scenarios.simulate(scenario, "backstepping", "exact", engine="c", params=truth,
                               gains=gains, estimator="kalman", sensors=sensors,
                               directory=folder)  # fmt: skip
        rows.append(f"| {label} | {scenario} | {r.trajectory.status} | "
                    f"{r.metrics['peak_voltage']:.2f} |")  # fmt: skip
say("\n".join(rows))

# %% [markdown]
# What the held-out share measures is the gains on robots like the fit says this one is;
# the real robot is one draw of those. With the sizes of this notebook the intervals of
# the shares are wide (a few tens of robots): `twr-symbolic tune` with its defaults, or
# on Dask (`--dask`), narrows them. A tuned backstepping design can reach the supply's
# limit often (the score weighs the peak voltage last): read the peak column before
# taking the gains to the robot.
