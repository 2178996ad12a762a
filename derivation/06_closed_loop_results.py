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
# # 06 — Closed-loop results (§V, Figs. 2–5)
#
# The generated controllers (LQR of eqs. 24–28 and the backstepping laws of §IV) run
# at 1 kHz with a zero-order hold and ±8 V saturation on the generated plants
# (`linear`, `paper`, `exact`), integrated by RK4 between samples
# (`twr_symbolic.runtime`; the plain-C loop gives the same trajectories bit for bit).
#
# What the paper leaves unstated, and we had to choose:
#
# * **the gains.** The paper prints an LQR gain that no Q, R reproduces (errata E14)
#   and no backstepping gains at all. We use LQR with Q = I, R = 1 (its eq. 26) and
#   backstepping c = (15, 15, 15, 15), yaw c = (20, 20) (chosen in notebook 05).
# * **the references.** The sinusoid's amplitude and frequency and the ramp's slope
#   are not given. We use y_d = 0.5 sin(π t) on the flat output y = 0.482 θ + ψ and
#   φ_d = 0.5 t. The paper's captions say "body pitch" tracks the sinusoid; what the
#   design tracks is the flat output y, in which the wheel angle dominates (a balancing
#   robot cannot hold a pitch angle away from upright).
# * **the plant.** The paper simulated "the feedback linearized model", i.e. the
#   linear one; we also run the nonlinear `paper` and `exact` forms.

# %%
import matplotlib.pyplot as plt

from twr_symbolic import runtime
from twr_symbolic.studies import demo, scenarios

runs = {
    (s, c): scenarios.simulate(s, c, "exact", engine="c")
    for s in scenarios.SCENARIOS
    for c in runtime.CONTROLLERS
}

# %% [markdown]
# ## Fig. 2–3: tracking a sinusoid on the flat output

# %%
fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
for ax, controller in zip(axes, runtime.CONTROLLERS):
    result = runs["sine", controller]
    tr = result.trajectory
    ax.plot(tr.t[:-1], tr.yd[:, 0], "k--", label="y_d")
    ax.plot(tr.t[:-1], tr.yd[:, 0] + result.tracked, label=f"y ({controller})")
    ax.set(ylabel="flat output y")
    ax.legend(loc="upper right")
axes[-1].set(xlabel="t [s]")
plt.show()

# %% [markdown]
# ## Fig. 4: yaw ramp, and Fig. 5: the X–Y plane

# %%
fig, (ax, axy) = plt.subplots(1, 2, figsize=(10, 4))
for controller in runtime.CONTROLLERS:
    tr = runs["yaw-ramp", controller].trajectory
    ax.plot(tr.t, tr.x[:, 4], label=f"φ ({controller})")
    tr = runs["xy", controller].trajectory
    axy.plot(tr.position[:, 0], tr.position[:, 1], label=controller)
ramp = runs["yaw-ramp", "lqr"].trajectory
ax.plot(ramp.t[:-1], ramp.phid[:, 0], "k--", label="φ_d")
ax.set(xlabel="t [s]", ylabel="yaw φ [rad]")
axy.set(xlabel="X [m]", ylabel="Y [m]", aspect="equal")
ax.legend()
axy.legend()
plt.show()

# %% [markdown]
# ## Our metrics beside the paper's

# %%
paper = {
    ("sine", "lqr"): "settling ≈ 0.3 s, steady-state error 0.07",
    ("sine", "backstepping"): "settling 0.6 s, steady-state error 0.2 %",
    ("yaw-ramp", "backstepping"): "settling 0.3 s, steady-state error 0.1 %",
}
print(
    f"{'scenario':<9} {'controller':<13} {'settling [s]':>12} {'ss error':>10} {'ss [%]':>8}  paper"
)
for (s, c), result in runs.items():
    m = result.metrics
    settling = "—" if m["settling_time"] is None else f"{m['settling_time']:.3f}"
    print(
        f"{s:<9} {c:<13} {settling:>12} {m['steady_state_error']:10.2e} "
        f"{m['steady_state_error_percent']:8.3f}  {paper.get((s, c), '')}"
    )

# %% [markdown]
# An honest account of the differences:
#
# * **Backstepping, sine:** 0.54 s to the 2 % band and 0.1 % residual error, close to
#   the paper's 0.6 s and 0.2 %. Its law carries the reference derivatives exactly
#   (y_d to y_d⁽⁴⁾), so the residual comes only from the ZOH and the nonlinear plant.
# * **LQR, sine:** our LQR with Q = I takes about 5.7 s to settle, not 0.3 s: Q = I
#   leaves a slow closed-loop pole (the wheel-angle mode, weighted as much as the
#   pitch). Its residual error, 2.7e-3 (0.5 % of the amplitude), is far below the
#   paper's 0.07. The paper's LQR gain cannot be reproduced (E14), so its 0.3 s cannot
#   be checked; the equal-peak comparison below is the fair one.
# * **Yaw ramp:** both laws use the ramp's derivative as feed-forward, so φ tracks
#   from the start: the error never leaves the 2 % band (settling "0"), and the
#   steady-state error is 0.02 % (LQR) and ~1e-14 (backstepping). The paper's 0.3 s
#   suggests a law without that feed-forward.
# * **Plants:** the linear, `paper` and `exact` plants give nearly the same metrics for
#   these small motions (the forms differ by terms in φ̇² sin ψ and θ̇ φ̇ sin ψ).

# %% [markdown]
# ## A fair comparison: the same peak voltage
#
# Both controllers tuned so that the balance test from ψ0 = 0.1 rad peaks at 6 V:
# backstepping with equal gains c (bisection on c), LQR with Q = q·I (bisection on
# log q, K from SciPy's Riccati solver). Region of attraction: the largest initial
# tilt recovered within ±8 V on the exact plant, by bisection to 0.01 rad.

# %%
compared = demo.comparison(engine="c")
for name, entry in compared["controllers"].items():
    print(
        name, entry["tuning"],
        f"balance settling {entry['balance']['settling_time']:.3f} s,",
        f"sine ss error {entry['sine']['steady_state_error']:.2e},",
        f"ROA {entry['roa_default']:.2f} rad (default gains) → {entry['roa_tuned']:.2f} rad",
    )  # fmt: skip

# %% [markdown]
# At equal peak voltage both settle the balance test in about 0.6 s; backstepping
# tracks the sinusoid with about half the LQR's residual error and settles it ten
# times faster (0.43 s against 4.2 s), because its law feeds the reference derivatives
# forward through every step. LQR recovers from larger tilts (region of attraction
# 0.61 rad against 0.38–0.44 rad): its gain on ψ is gentler, so it saturates later.
# The paper's conclusion that backstepping performs better holds for tracking, not
# for the region of attraction.
