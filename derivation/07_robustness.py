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
# # 07 — Robustness: model mismatch and imperfect sensors
#
# Notebook 06 compares the controllers on a plant that is exactly the model they were
# designed on, with perfect sensors. Both designs use that model: LQR through its A, B,
# and backstepping far more, since it cancels the model's dynamics step by step. This
# notebook asks what is left when the robot is not the model.
#
# **The study** (`twr_symbolic.studies.robustness`, also `twr-symbolic robustness`): the
# controllers stay as generated, designed for the nominal robot of the generated folder
# (the paper's, unless you regenerated for your own); each Monte Carlo sample changes
# only the simulated (`exact`) plant and the sensors. The defaults:
#
# * **±20 % mismatch:** each parameter but g and n gets its own factor 1 + 0.2 u,
#   u ~ U(−1, 1). g is known; n is a gear ratio (1: the NXT motor's gearing is inside
#   K_t, K_b). The derived J_w, L, J_psi, J_phi are drawn on their own: M L²/3 and H/2
#   are idealizations of the real body, not facts about it. f_w = 0 stays 0.
# * **gyro noise** σ = 0.02 rad/s (≈ 1.1 °/s) on ψ̇: about one step of the HiTechnic
#   gyro of the NXTway-GS, whose parameters the paper's are (a modern MEMS gyro's white
#   noise at 1 kHz is ≈ 0.002 rad/s; the margin stands for vibration and for the ψ
#   estimate, which the loop takes as exact);
# * **encoders** with 360 counts per wheel revolution (the NXT motor's 1°);
# * **one sample of delay** (1 ms) between measuring and acting.
#
# Each sample runs for both controllers with the same plant and the same noise, so the
# comparison is paired; on `balance` (ψ0 = 0.1 rad, 3 s) and `sine` (the flat output
# tracking 0.5 sin(π t), 8 s), in the multi-threaded C loop. Sample i comes from the
# i-th child of `SeedSequence(seed)`: the same seed gives the same table, whatever the
# number of threads.
#
# Per run: **upright** (never |ψ| > π/2), **settled** (inside the 2 % band for good from
# before the last 10 % of the run, where the steady-state error is averaged), the
# settling time, the steady-state error (mean |error| over that last 10 %), the RMS
# error, and the peak voltage. The distributions are over the upright runs; "—" where
# no run qualifies. Every number in the text below is computed from these runs.

# %%
import time
from tempfile import TemporaryDirectory

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, Markdown, display

from twr_symbolic import generated, parameters, runtime
from twr_symbolic.studies import analysis, demo, robots, robustness, scenarios
from twr_symbolic.studies.robustness import RobustnessSettings


def say(text):
    display(Markdown(text))


def cell(value, spec):
    return "—" if value is None else format(value, spec)


settings = RobustnessSettings()  # the command's defaults
robot = generated.robot()
order = generated.parameter_order()
nominal = generated.parameter_vector(robot)
print(robots.describe(robots.of_run()))
print(f"{'parameter':<8} {'nominal':>10}  range (±{100 * settings.mismatch:g} %)")
for name in robustness.UNCERTAIN:
    value = nominal[order.index(name)]
    low, high = value * (1 - settings.mismatch), value * (1 + settings.mismatch)
    print(f"{name:<8} {value:10.4g}  [{low:.4g}, {high:.4g}] {parameters.UNITS[name]}")

# %% [markdown]
# ## The study

# %%
start = time.perf_counter()
result = robustness.run_study(settings)
print(f"{len(result.records)} closed-loop runs in {time.perf_counter() - start:.2f} s")
display(Markdown(robustness.markdown(result)))
rows = {(r["scenario"], r["controller"]): r for r in robustness.summary_table(result)}

# %%
with TemporaryDirectory() as folder:  # the figures of `twr-symbolic robustness --plot`
    for path in robustness.figures(result, folder):
        display(Image(filename=str(path)))

# %% [markdown]
# ## Which perturbation does it?
#
# The same samples (same seed: the same directions u and the same noise), with one
# source of error at a time.


# %%
def brief(label, study):
    for row in robustness.summary_table(study):
        print(
            f"{label:<16} {row['scenario']:<8} {row['controller']:<13} "
            f"upright {100 * row['upright']:5.1f} %  settled {100 * row['settled']:5.1f} %  "
            f"ss error {cell(row['steady_state_error_p50'], '.1e')}  "
            f"peak p95 {cell(row['peak_voltage_p95'], '.2f')} V"
        )


clean = dict(gyro_noise=0.0, encoder_counts=None, delay=0)
ablation = {
    "nominal": RobustnessSettings(mismatch=0.0, **clean),
    "gyro noise only": RobustnessSettings(
        mismatch=0.0, **{**clean, "gyro_noise": settings.gyro_noise}
    ),
    "encoders only": RobustnessSettings(
        mismatch=0.0, **{**clean, "encoder_counts": settings.encoder_counts}
    ),
    "delay only": RobustnessSettings(mismatch=0.0, **{**clean, "delay": settings.delay}),
    "sensors only": RobustnessSettings(mismatch=0.0),
    "mismatch only": RobustnessSettings(**clean),
    "±10 %, sensors": RobustnessSettings(mismatch=settings.mismatch / 2),
}
studies = {label: robustness.run_study(s) for label, s in ablation.items()}
for label, study in studies.items():
    brief(label, study)
ablated = {
    label: {(r["scenario"], r["controller"]): r for r in robustness.summary_table(study)}
    for label, study in studies.items()
}

# %% [markdown]
# ## Paired outcomes on the balance test
#
# Each sample's plant and noise, under both controllers:

# %%
upright = {
    c: np.array([r.upright for r in result.select(c, "balance")]) for c in runtime.CONTROLLERS
}
settled = {
    c: np.array([r.settled for r in result.select(c, "balance")]) for c in runtime.CONTROLLERS
}
paired = {}
for a, b in (("lqr", "backstepping"), ("backstepping", "lqr")):
    paired[a] = (int(np.sum(settled[a] & ~settled[b])), int(np.sum(upright[a] & ~upright[b])))
    print(
        f"{a} settled, {b} did not: {paired[a][0]} samples; {a} upright, {b} fell: {paired[a][1]}"
    )

# %% [markdown]
# ## Why: the mismatched loop, linearized
#
# Both pitch laws are linear in x on the design's linear model (backstepping was
# designed on it: u1 = −K_eq x when y_d ≡ 0), so each sample has a linear closed loop
# A_i − B_i K, with A_i, B_i from the generated `twr_plant_linear` at the sample's
# parameters. Its rightmost eigenvalue α_i says whether the mismatched robot is
# stable at all near upright (ZOH, delay and saturation left out).

# %%
plant = generated.load("twr_plant_linear")
laws = {
    "lqr": generated.load("twr_state_feedback_pitch"),
    "backstepping": generated.load("twr_backstepping_pitch"),
}


def equivalent_gain(controller):
    gains = runtime.controller_gains(controller)[0]
    return -np.array([float(laws[controller](e, np.zeros(5), gains)) for e in np.eye(4)])


def pitch_model(p):
    """A (4×4) and the column of u1 = v_l + v_r (v_l = v_r = u1/2) of the linear plant."""
    A = np.column_stack([np.array(plant(e, np.zeros(2), p)).ravel() for e in np.eye(6)])
    B = np.column_stack([np.array(plant(np.zeros(6), e, p)).ravel() for e in np.eye(2)])
    return A[:4, :4], (B[:4, 0] + B[:4, 1])[:, None] / 2


K = {c: equivalent_gain(c) for c in runtime.CONTROLLERS}
A, B = pitch_model(nominal)
nominal_poles = {}
for c, k in K.items():
    nominal_poles[c] = np.sort_complex(np.linalg.eigvals(A - B @ k[None, :]))
    print(
        f"{c:<13} K = {np.round(k, 3)}, nominal closed-loop poles {np.round(nominal_poles[c], 2)}"
    )

alpha = {c: np.empty(settings.runs) for c in K}
for i, p in enumerate(result.plants):
    A, B = pitch_model(p)
    for c, k in K.items():
        alpha[c][i] = np.linalg.eigvals(A - B @ k[None, :]).real.max()
unstable = {c: alpha[c] > 0 for c in K}
for c in K:
    print(
        f"{c:<13} linearly unstable in {unstable[c].sum()} samples (rightmost α up to "
        f"{alpha[c].max():.2f} s⁻¹); of these {np.sum(unstable[c] & ~upright[c])} fell and "
        f"{np.sum(unstable[c] & ~settled[c])} did not settle; stable but not settled: "
        f"{np.sum(~unstable[c] & ~settled[c])}"
    )

# %% [markdown]
# The classical margins of the nominal loop, broken at u1 (the loop gain
# L(s) = K (sI − A)⁻¹ B): the range of a scalar factor κ on u1 that keeps A − κ B K
# stable, and the phase margin at the crossover |L(jω)| = 1. A mismatch in R_m, K_t
# or R scales the plant's input gain, and a delay eats phase (1 ms at ω rad/s costs
# 0.057 ω degrees).

# %%
A, B = pitch_model(nominal)
kappa = np.geomspace(0.01, 100.0, 4001)
omega = np.geomspace(1e-2, 1e4, 20001)
margins = {}
for c, k in K.items():
    stable = np.array([np.linalg.eigvals(A - f * B @ k[None, :]).real.max() < 0 for f in kappa])
    loop = np.array([(k @ np.linalg.solve(1j * w * np.eye(4) - A, B)).item() for w in omega])
    crossing = np.argmin(np.abs(np.abs(loop) - 1))
    margins[c] = {
        "kappa": (kappa[stable].min(), kappa[stable].max()) if stable.any() else None,
        "phase": 180 + np.degrees(np.angle(loop[crossing])),
        "omega": omega[crossing],
    }
    span = "for no κ" if margins[c]["kappa"] is None else (
        f"for κ in [{margins[c]['kappa'][0]:.2f}, {margins[c]['kappa'][1]:.3g}]"
    )  # fmt: skip
    print(
        f"{c:<13} stable {span}, phase margin {margins[c]['phase']:.0f}° "
        f"at ω = {margins[c]['omega']:.1f} rad/s"
    )

# %% [markdown]
# The same margins in the loop as the robot runs it, as `twr-symbolic analyze` gives them
# (`twr_symbolic.studies.analysis`): sampled at h with the voltage held, broken at u1 with
# the yaw loop closed; then with the study's one sample of delay, which costs
# ω h of phase at the crossover ω.

# %%
for delay in (0, settings.delay):
    sampled = analysis.analyze(delay=delay)
    for c in K:
        m = sampled.controllers[c].margins["pitch"]
        upper = "∞" if m.gain_upper is None else f"{m.gain_upper:.3g}"
        print(
            f"{c:<13} delay {delay}: gain ×{m.gain_lower:.3g} … ×{upper}, phase margin "
            f"{m.phase:.1f}° at {2 * np.pi * m.crossover:.1f} rad/s, delay margin "
            f"{1e3 * m.delay:.3g} ms"
        )

# %% [markdown]
# Which parameters push backstepping over the edge: the correlation of each factor u
# with α (|r| above 1.96/√n is unlikely by chance at 5 %).

# %%
factors = (result.plants / np.where(nominal == 0, 1, nominal) - 1) / settings.mismatch
names = [n for n in robustness.UNCERTAIN if nominal[order.index(n)] != 0]
r = {n: np.corrcoef(factors[:, order.index(n)], alpha["backstepping"])[0, 1] for n in names}
chance = 1.96 / np.sqrt(settings.runs)
print(f"|r| > {chance:.2f} is unlikely by chance ({settings.runs} samples)")
ranked = sorted(r, key=lambda n: -abs(r[n]))
for n in ranked[:6]:
    print(f"{n:<6} r = {r[n]:+.2f}")

u = [factors[:, order.index(n)] for n in ranked[:2]]
fig, ax = plt.subplots(figsize=(5.5, 4.5))
groups = (
    ("settled", settled["backstepping"]),
    ("upright, not settled", upright["backstepping"] & ~settled["backstepping"]),
    ("fell", ~upright["backstepping"]),
)
for label, mask in groups:
    ax.scatter(u[0][mask] * settings.mismatch * 100, u[1][mask] * settings.mismatch * 100,
               s=14, label=f"{label} ({mask.sum()})")  # fmt: skip
ax.set(
    xlabel=f"{ranked[0]} mismatch [%]",
    ylabel=f"{ranked[1]} mismatch [%]",
    title=f"backstepping, balance: outcome per sample\n{robot.label}",
)
ax.legend(fontsize="small")
plt.show()

# %% [markdown]
# ## Is it only the gain? Equal peak voltage
#
# Both controllers tuned to the same peak voltage on the nominal balance test (6 V as in
# notebook 06, and a gentler 3 V), then the same study.

# %%
equal = {}
for peak in (3.0, demo.EQUAL_PEAK_VOLTAGE):
    tuned = scenarios.equal_peak_tuning(peak)
    study = robustness.run_study(
        RobustnessSettings(gains={c: tuned[c]["gains"] for c in runtime.CONTROLLERS})
    )
    equal[peak] = (
        tuned,
        {(r["scenario"], r["controller"]): r for r in robustness.summary_table(study)},
    )
    print(
        f"peak {peak:g} V: backstepping c = {tuned['backstepping']['c']:.2f} "
        f"(peaks at {tuned['backstepping']['peak_voltage']:.2f} V), "
        f"LQR Q = {tuned['lqr']['q']:.3g}·I ({tuned['lqr']['peak_voltage']:.2f} V)"
    )
    brief(f"equal peak {peak:g} V", study)

# %% [markdown]
# ## What the numbers say


# %%
def pct(fraction):
    return f"{100 * fraction:.3g} %"


def fell(rows, controller, scenario="balance"):
    return 1 - rows[scenario, controller]["upright"]


def holds(c):
    """The smaller upright fraction of a controller over the scenarios."""
    return min(rows[s, c]["upright"] for s in settings.scenarios)


robust, fragile = sorted(runtime.CONTROLLERS, key=holds, reverse=True)
name = {"lqr": "LQR", "backstepping": "backstepping"}


def cap(text):
    return text[0].upper() + text[1:]


if holds(robust) > holds(fragile):
    headline = f"{cap(name[robust])} holds better than {name[fragile]}."
    verdict = f"the controller that keeps it upright more often here is {name[robust]}"
else:
    headline = "Both stay upright equally often."
    verdict = "neither controller keeps it upright more often than the other here"


def standing(c):
    parts = [f"{pct(rows[s, c]['upright'])} ({s})" for s in settings.scenarios]
    b = rows["balance", c]
    settling = (
        "" if b["settling_time_p50"] is None else
        f", median {b['settling_time_p50']:.2f} s, 5–95 % "
        f"{b['settling_time_p5']:.2f}–{b['settling_time_p95']:.2f} s"
    )  # fmt: skip
    return (
        f"{cap(name[c])} stays upright in {' and '.join(parts)} and settles "
        f"{pct(b['settled'])} of the balance tests{settling}; its peak voltage is "
        f"{cell(b['peak_voltage_p95'], '.2f')} V at p95 and "
        f"{cell(b['peak_voltage_p100'], '.2f')} V at most"
    )


nominal_balance = ablated["nominal"]
sensors = ablated["sensors only"]
sensors_clean = all(
    row["upright"] == 1 and row["settled"] == 1
    for (s, c), row in sensors.items() if s == "balance"
)  # fmt: skip
noise_effect = max(
    abs((ablated["gyro noise only"][k]["peak_voltage_p95"] or 0)
        - (nominal_balance[k]["peak_voltage_p95"] or 0))
    for k in nominal_balance
)  # fmt: skip
delay_sine = [
    nominal_balance["sine", "backstepping"]["steady_state_error_p50"],
    ablated["delay only"]["sine", "backstepping"]["steady_state_error_p50"],
]
half = ablated["±10 %, sensors"]
unstable_bs = unstable["backstepping"]
k_range = {
    c: "no factor" if margins[c]["kappa"] is None
    else f"a factor of {margins[c]['kappa'][0]:.2f} to {margins[c]['kappa'][1]:.3g}"
    for c in K
}  # fmt: skip
sine_tracking = {
    c: (
        nominal_balance["sine", c]["steady_state_error_p50"],
        rows["sine", c]["steady_state_error_p50"],
        rows["sine", c]["settled"],
        rows["sine", c]["rms_error_p50"],
    )
    for c in K
}


def tuning(peak):
    """How the gains were tuned to ``peak`` volts, naming a controller that did not get there."""
    parts = [f"{peak:g} V, c = {equal[peak][0]['backstepping']['c']:.2f}"]
    for c, knob in (("backstepping", "c"), ("lqr", "q")):
        tuned = equal[peak][0][c]
        if abs(tuned["peak_voltage"] - peak) > 0.01 * peak:
            parts.append(
                f"out of reach for {name[c]}: {knob} = {tuned[knob]:.3g} peaks at "
                f"{tuned['peak_voltage']:.2f} V"
            )
    return "; ".join(parts)


def tracking(c):
    before, after, inside, rms = sine_tracking[c]
    if after is None:
        return f"{name[c]} stays upright in no sine run"
    return (
        f"{name[c]}'s median steady-state error of the flat output goes from "
        f"{cell(before, '.2g')} to {after:.2g} ({100 * after / scenarios.SINE_AMPLITUDE:.2g} % of "
        f"the amplitude), {pct(inside)} of its runs in the 2 % band, RMS error median {rms:.2g}"
    )


say(
    f"""From the runs above ({robot.label}, {settings.runs} samples, seed {settings.seed}):
reproducible, but a description of these {settings.runs} robots, not a bound.

* **{headline}** With ±{100 * settings.mismatch:g} %
  mismatch and the sensor errors: {standing(robust)}. {standing(fragile)}. Paired, on
  the balance test: in {paired[robust][0]} samples {name[robust]} settled where
  {name[fragile]} did not (in {paired[robust][1]} {name[fragile]} fell); the other way
  round {paired[fragile][0]} (and {paired[fragile][1]}).
* **Mismatch against sensors.** The sensor errors alone
  {"leave every balance run upright and settled" if sensors_clean else "already cost balance runs"}.
  The gyro noise alone moves the p95 peak voltage by at most {noise_effect:.2f} V; the
  delay alone changes backstepping's median residual sine error from
  {cell(delay_sine[0], ".2g")} to {cell(delay_sine[1], ".2g")}, its feed-forward arriving a
  sample late. Mismatch alone makes backstepping fall in
  {pct(fell(ablated["mismatch only"], "backstepping"))} and LQR in
  {pct(fell(ablated["mismatch only"], "lqr"))} of the balance tests; at
  ±{50 * settings.mismatch:g} % with the sensors, backstepping falls in
  {pct(fell(half, "backstepping"))} and settles {pct(half["balance", "backstepping"]["settled"])}.
* **Why.** Linearized at each sample's parameters, the backstepping loop is unstable in
  {unstable_bs.sum()} of the {settings.runs} samples:
  {np.sum(unstable_bs & ~upright["backstepping"])} of those fell,
  {np.sum(unstable_bs & settled["backstepping"])} settled.
  {np.sum(~unstable_bs & ~settled["backstepping"])} more are linearly stable yet do not settle:
  the linearization leaves out the saturation, the delay and the sensors. LQR's rightmost
  eigenvalue stays below {alpha["lqr"].max():.2f} s⁻¹ in every sample. The nominal margins
  say the same: the backstepping loop survives {k_range["backstepping"]} on its input gain,
  with {margins["backstepping"]["phase"]:.0f}° of phase margin; the LQR loop {k_range["lqr"]}, with
  {margins["lqr"]["phase"]:.0f}° (LQR guarantees [½, ∞) and 60°). Backstepping places its
  poles at |s| from {np.abs(nominal_poles["backstepping"]).min():.3g} to
  {np.abs(nominal_poles["backstepping"]).max():.3g} s⁻¹, LQR from
  {np.abs(nominal_poles["lqr"]).min():.3g} to {np.abs(nominal_poles["lqr"]).max():.3g} s⁻¹.
  The deviations most correlated with backstepping's α:
  {", ".join(f"{n} (r = {r[n]:+.2f})" for n in ranked[:3])}.
* **Gain or structure?** Tuned to LQR's peak voltage on the nominal test, backstepping falls
  in {" and ".join(f"{pct(fell(equal[v][1], 'backstepping'))} ({tuning(v)})" for v in equal)}
  of the balance tests, LQR in {" and ".join(pct(fell(equal[v][1], "lqr")) for v in equal)}.
* **Tracking under mismatch.** Both laws feed the sinusoid forward through the nominal
  model, so the mismatch biases the tracking: {tracking("lqr")}; {tracking("backstepping")}.

The paper's verdict for backstepping (notebook 06: better tracking) is a statement about
the nominal model; on a robot within ±{100 * settings.mismatch:g} % of it, {verdict}.
Exact pole placement on the nominal
model, as the backstepping design stands, needs margin designed in before it meets hardware."""
)
