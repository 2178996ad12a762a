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
# **The study** (`twr_symbolic.robustness`, also `twr-symbolic robustness`): the
# controllers stay as generated, designed on the nominal `paper` parameters; each Monte
# Carlo sample changes only the simulated (`exact`) plant and the sensors:
#
# * **±20 % mismatch:** each parameter but g and n gets its own factor 1 + 0.2 u,
#   u ~ U(−1, 1). g is known; n is a gear ratio (1: the NXT motor's gearing is inside
#   K_t, K_b). The derived J_w, L, J_psi, J_phi are drawn on their own: M L²/3 and H/2
#   are idealizations of the real body, not facts about it. f_w = 0 stays 0.
# * **gyro noise** σ = 0.02 rad/s (≈ 1.1 °/s) on ψ̇: about one step of the HiTechnic
#   gyro of the NXTway-GS, whose parameters these are (a modern MEMS gyro's white noise
#   at 1 kHz is ≈ 0.002 rad/s; the margin stands for vibration and for the ψ estimate,
#   which the loop takes as exact);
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
# error, and the peak voltage. The distributions are over the upright runs.

# %%
import time
from tempfile import TemporaryDirectory

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, Markdown, display

from twr_symbolic import generated, parameters, runtime
from twr_symbolic.studies import demo, robustness, scenarios
from twr_symbolic.studies.robustness import RobustnessSettings

settings = RobustnessSettings()  # 200 samples, seed 0: the command's defaults
nominal = generated.parameter_vector(scenarios.design_parameters())
print(f"{'parameter':<8} {'nominal':>10}  range (±{100 * settings.mismatch:g} %)")
for name in robustness.UNCERTAIN:
    value = nominal[parameters.NAMES.index(name)]
    low, high = value * (1 - settings.mismatch), value * (1 + settings.mismatch)
    print(f"{name:<8} {value:10.4g}  [{low:.4g}, {high:.4g}] {parameters.UNITS[name]}")

# %% [markdown]
# ## The study

# %%
start = time.perf_counter()
result = robustness.run_study(settings)
print(f"{len(result.records)} closed-loop runs in {time.perf_counter() - start:.2f} s")
display(Markdown(robustness.markdown(result)))

# %%
with TemporaryDirectory() as folder:  # the figures of `twr-symbolic robustness --plot`
    for path in robustness.figures(result, folder):
        display(Image(filename=str(path)))

# %% [markdown]
# ## Which perturbation does it?
#
# The same 200 samples (same seed: the same directions u and the same noise), with one
# source of error at a time.


# %%
def brief(label, study):
    for row in robustness.summary_table(study):
        print(
            f"{label:<16} {row['scenario']:<8} {row['controller']:<13} "
            f"upright {100 * row['upright']:5.1f} %  settled {100 * row['settled']:5.1f} %  "
            f"ss error {row['steady_state_error_p50']:.1e}  "
            f"peak p95 {row['peak_voltage_p95']:.2f} V"
        )


clean = dict(gyro_noise=0.0, encoder_counts=None, delay=0)
ablation = {
    "nominal": RobustnessSettings(mismatch=0.0, **clean),
    "gyro noise only": RobustnessSettings(mismatch=0.0, **{**clean, "gyro_noise": 0.02}),
    "encoders only": RobustnessSettings(mismatch=0.0, **{**clean, "encoder_counts": 360}),
    "delay only": RobustnessSettings(mismatch=0.0, **{**clean, "delay": 1}),
    "sensors only": RobustnessSettings(mismatch=0.0),
    "mismatch only": RobustnessSettings(**clean),
    "±10 %, sensors": RobustnessSettings(mismatch=0.1),
}
studies = {label: robustness.run_study(s) for label, s in ablation.items()}
for label, study in studies.items():
    brief(label, study)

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
for a, b in (("lqr", "backstepping"), ("backstepping", "lqr")):
    print(
        f"{a} settled, {b} did not: {np.sum(settled[a] & ~settled[b])} samples; "
        f"{a} upright, {b} fell: {np.sum(upright[a] & ~upright[b])}"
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
for c, k in K.items():
    poles = np.sort_complex(np.linalg.eigvals(A - B @ k[None, :]))
    print(f"{c:<13} K = {np.round(k, 3)}, nominal closed-loop poles {np.round(poles, 2)}")

alpha = {c: np.empty(settings.runs) for c in K}
for i, p in enumerate(result.plants):
    A, B = pitch_model(p)
    for c, k in K.items():
        alpha[c][i] = np.linalg.eigvals(A - B @ k[None, :]).real.max()
for c in K:
    unstable = alpha[c] > 0
    print(
        f"{c:<13} linearly unstable in {unstable.sum()} samples (rightmost α up to "
        f"{alpha[c].max():.2f} s⁻¹); of these {np.sum(unstable & ~upright[c])} fell and "
        f"{np.sum(unstable & ~settled[c])} did not settle; stable but not settled: "
        f"{np.sum(~unstable & ~settled[c])}"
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
for c, k in K.items():
    stable = [np.linalg.eigvals(A - f * B @ k[None, :]).real.max() < 0 for f in kappa]
    loop = np.array([(k @ np.linalg.solve(1j * w * np.eye(4) - A, B)).item() for w in omega])
    crossing = np.argmin(np.abs(np.abs(loop) - 1))
    print(
        f"{c:<13} stable for κ in [{kappa[stable].min():.2f}, {kappa[stable].max():.3g}], "
        f"phase margin {180 + np.degrees(np.angle(loop[crossing])):.0f}° "
        f"at ω = {omega[crossing]:.1f} rad/s"
    )

# %% [markdown]
# Which parameters push backstepping over the edge: the correlation of each factor u
# with α (200 samples: |r| above ≈ 0.14 is unlikely by chance at 5 %).

# %%
factors = (result.plants / np.where(nominal == 0, 1, nominal) - 1) / settings.mismatch
names = [n for n in robustness.UNCERTAIN if nominal[parameters.NAMES.index(n)] != 0]
r = {
    n: np.corrcoef(factors[:, parameters.NAMES.index(n)], alpha["backstepping"])[0, 1]
    for n in names
}
for n in sorted(r, key=lambda n: -abs(r[n]))[:6]:
    print(f"{n:<6} r = {r[n]:+.2f}")

lead = sorted(r, key=lambda n: -abs(r[n]))[:2]
u = [factors[:, parameters.NAMES.index(n)] for n in lead]
fig, ax = plt.subplots(figsize=(5.5, 4.5))
groups = (
    ("settled", settled["backstepping"]),
    ("upright, not settled", upright["backstepping"] & ~settled["backstepping"]),
    ("fell", ~upright["backstepping"]),
)
for label, mask in groups:
    ax.scatter(u[0][mask] * settings.mismatch * 100, u[1][mask] * settings.mismatch * 100,
               s=14, label=label)  # fmt: skip
ax.set(
    xlabel=f"{lead[0]} mismatch [%]",
    ylabel=f"{lead[1]} mismatch [%]",
    title="backstepping, balance: outcome per sample",
)
ax.legend(fontsize="small")
plt.show()

# %% [markdown]
# ## Is it only the gain? Equal peak voltage
#
# Both controllers tuned to the same peak voltage on the nominal balance test (6 V as in
# notebook 06, and a gentler 3 V), then the same study.

# %%
for peak in (3.0, demo.EQUAL_PEAK_VOLTAGE):
    tuned = scenarios.equal_peak_tuning(peak)
    equal = robustness.run_study(
        RobustnessSettings(gains={c: tuned[c]["gains"] for c in runtime.CONTROLLERS})
    )
    print(
        f"peak {peak:g} V: backstepping c = {tuned['backstepping']['c']:.2f}, "
        f"LQR Q = {tuned['lqr']['q']:.3g}·I"
    )
    brief(f"equal peak {peak:g} V", equal)

# %% [markdown]
# ## What the numbers say
#
# From the runs above (200 samples, seed 0): reproducible, but a description of these
# 200 robots, not a bound.
#
# * **LQR holds, backstepping does not.** With ±20 % mismatch and the sensor errors,
#   LQR stays upright in all 200 samples on both scenarios and settles every balance
#   test (median 0.68 s, 5–95 % 0.48–0.88 s; 0.69 s nominal) with a peak voltage of
#   4.1 V at p95 and 5.1 V at most. Backstepping stays upright in 89 % (balance) and
#   86 % (sine) and settles 75.5 % of the balance tests, in 0.63–1.9 s; its p95 peak is
#   the 8 V limit. Paired: in 49 samples LQR settled where backstepping did not (in 22
#   backstepping fell), never the other way round.
# * **The mismatch does it, not the sensors.** Each sensor error alone, and the three
#   together, leave every run upright and settled (but one LQR sine run, settling just
#   late). The gyro noise adds at most about 0.1 V to the p95 peak; the 1 ms delay quadruples
#   backstepping's residual sine error (5.0e-4 → 2.0e-3), its feed-forward arriving a
#   sample late. Mismatch alone makes backstepping fall in 8.5 % of the balance tests; at
#   ±10 % it never falls, but 6.5 % of the balance tests do not settle.
# * **Why.** Linearized at each sample's parameters, the backstepping loop is unstable in
#   30 of the 200 samples: 22 of those fell, none settled. 19 more are linearly stable
#   yet do not settle, most of them caught in a saturated limit cycle (ψ swinging by
#   about ±0.2 rad with the motors at ±8 V): the 0.1 rad tilt saturates the motors and
#   the thin margin does the rest. LQR's rightmost eigenvalue stays below −0.58 s⁻¹ in
#   every sample. The nominal margins say the same: the backstepping loop survives a
#   factor of only 0.67–1.27 on its input gain, with 11° of phase margin; the LQR loop
#   0.40 to over 100, with 77° (LQR guarantees [½, ∞) and 60°). Backstepping places all
#   four poles at |s| ≈ 15, which takes the plant's fast motor mode (left near −298 s⁻¹
#   by LQR) down to −15 with gains that are right only for the nominal model. The most
#   harmful deviations: a smaller wheel radius R (r = −0.36 with α), a weaker back-EMF
#   constant K_b (−0.31), a higher centre of mass L (+0.27).
# * **Not a matter of gain.** Tuned to LQR's peak voltage on the nominal test,
#   backstepping still falls in 10.5 % (3 V, c = 10.85) and 16.5 % (6 V, c = 17.95) of
#   the balance tests, LQR in none; the gentler c settles even fewer (59.5 %).
# * **Tracking under mismatch.** Both laws feed the sinusoid forward through the nominal
#   model, so the mismatch biases the tracking: the median steady-state error of the
#   flat output grows from 2.7e-3 to 4.0e-2 for LQR (8 % of the amplitude) and from
#   5.0e-4 to 2.7e-2 for backstepping (5 %), and few runs (1 % and 4 %) stay in the
#   2 % band. Where it stays upright, backstepping still tracks more closely (RMS error
#   median 0.038 against LQR's 0.134, the latter mostly its slow start).
#
# So the paper's verdict for backstepping (notebook 06: better tracking) holds on the
# nominal model; on a robot within ±20 % of it, the LQR with Q = I is the one that keeps
# it upright, and the backstepping design as it stands (exact pole placement on the
# nominal model) would need margin designed in before it met hardware.
