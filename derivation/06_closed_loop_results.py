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
# They are the controllers of the generated folder, designed for the robot it holds:
# the paper's unless you regenerated for your own. Every number in the text below is
# computed from the runs of this notebook.
#
# What the paper leaves unstated, and we had to choose:
#
# * **the gains.** The paper prints an LQR gain that no Q, R reproduces (errata E14)
#   and no backstepping gains at all. By default, LQR with Q = I, R = 1 (its eq. 26)
#   and backstepping c = (15, 15, 15, 15), yaw c = (20, 20) (chosen in notebook 05);
#   the gains the folder records are printed below.
# * **the references.** The sinusoid's amplitude and frequency and the ramp's slope
#   are not given. We use y_d = 0.5 sin(π t) on the flat output y = c·x (c below) and
#   φ_d = 0.5 t. The paper's captions say "body pitch" tracks the sinusoid; what the
#   design tracks is the flat output y, in which the wheel angle dominates (a balancing
#   robot cannot hold a pitch angle away from upright).
# * **the plant.** The paper simulated "the feedback linearized model", i.e. the
#   linear one; we also run the nonlinear `paper` and `exact` forms.

# %%
import io

import numpy as np
from IPython.display import Image, Markdown, display

from twr_symbolic import generated, runtime
from twr_symbolic.studies import demo, figures, robots, scenarios


def say(text):
    display(Markdown(text))


def show(figure):
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=80)
    display(Image(data=buffer.getvalue()))


recorded = generated.manifest()
flat = scenarios.flat_coefficients()
print(robots.describe(robots.of_run()))
print("design options:", recorded["design"])
print("flat output y =", " + ".join(f"{c:.4g}·{s}" for c, s in zip(flat, ("θ", "ψ", "θ̇", "ψ̇"))))

runs = {
    (s, c, p): scenarios.simulate(s, c, p, engine="c")
    for s in scenarios.SCENARIOS
    for c in runtime.CONTROLLERS
    for p in runtime.PLANTS
}

# %% [markdown]
# ## Fig. 2–3: tracking a sinusoid on the flat output

# %%
show(figures.comparison_figure({c: runs["sine", c, "exact"] for c in runtime.CONTROLLERS}, flat))

# %% [markdown]
# ## Fig. 4: yaw ramp, and Fig. 5: the X–Y plane

# %%
for scenario in ("yaw-ramp", "xy"):
    show(figures.comparison_figure({c: runs[scenario, c, "exact"] for c in runtime.CONTROLLERS}))

# %% [markdown]
# ## Our metrics beside the paper's
#
# On the exact plant; "—" where a metric does not apply (no settling time after a fall,
# nor for a signal that never leaves its 2 % band). The paper's numbers are for its robot.

# %%
paper = {
    ("sine", "lqr"): "settling ≈ 0.3 s, steady-state error 0.07",
    ("sine", "backstepping"): "settling 0.6 s, steady-state error 0.2 %",
    ("yaw-ramp", "backstepping"): "settling 0.3 s, steady-state error 0.1 %",
}


def cell(value, fmt):
    return "—" if value is None else format(value, fmt)


def status(result):
    tr = result.trajectory
    return "ok" if tr.status == "ok" else f"{tr.status} at {tr.fell_at:.3f} s"


print(
    f"{'scenario':<9} {'controller':<13} {'status':<16} {'settling [s]':>12} "
    f"{'ss error [rad]':>14} {'ss [%]':>8}  paper"
)
for s in scenarios.SCENARIOS:
    for c in runtime.CONTROLLERS:
        result = runs[s, c, "exact"]
        m = result.metrics
        print(
            f"{s:<9} {c:<13} {status(result):<16} {cell(m['settling_time'], '.3f'):>12} "
            f"{cell(m['steady_state_error'], '.2e'):>14} "
            f"{cell(m['steady_state_error_percent'], '.3f'):>8}  {paper.get((s, c), '')}"
        )


# %%
def outcome(result):
    """A run's tracking outcome, in words."""
    m, tr = result.metrics, result.trajectory
    if tr.status != "ok":
        return f"{tr.status} at {tr.fell_at:.2f} s"
    if m["settling_time"] is None:
        return (
            f"never leaves its 2 % band (steady-state error "
            f"{m['steady_state_error_percent']:.2g} %)"
        )
    return (
        f"{m['settling_time']:.2f} s to the 2 % band and "
        f"{m['steady_state_error']:.2g} ({m['steady_state_error_percent']:.2g} %) residual error"
    )


def spread(scenario, key):
    """The largest difference of a metric between the generated plants, over both controllers."""
    values = [
        [runs[scenario, c, p].metrics[key] for p in runtime.PLANTS] for c in runtime.CONTROLLERS
    ]
    finite = [np.ptp(v) for v in values if None not in v]
    return max(finite) if finite else None


upright = {
    p: all(runs[s, c, p].trajectory.status == "ok" for s in scenarios.SCENARIOS
           for c in runtime.CONTROLLERS)
    for p in runtime.PLANTS
}  # fmt: skip
settling_spread = spread("sine", "settling_time")
standing = [p for p in runtime.PLANTS if upright[p]]
plants = (
    f"every run stays upright on all {len(upright)} generated plants; "
    if len(standing) == len(upright)
    else f"every run stays upright on the {' and '.join(standing)} plant; "
    if standing
    else "some run falls on every plant; "
) + (
    f"the sine's settling time differs by at most {settling_spread:.3f} s between the "
    f"plants and its steady-state error by {spread('sine', 'steady_state_error'):.2g}"
    if settling_spread is not None
    else "the sine settles on no plant for at least one controller"
)
say(
    f"""What these runs say ({recorded["parameter_source"]}):

* **Backstepping, sine:** {outcome(runs["sine", "backstepping", "exact"])}; the paper's
  robot: 0.6 s and 0.2 %. Its law carries the reference derivatives exactly (y_d to
  y_d⁽⁴⁾), so a residual comes only from the ZOH, the saturation and the nonlinear plant.
* **LQR, sine:** {outcome(runs["sine", "lqr", "exact"])}; the paper's robot: 0.3 s and 0.07.
  With Q = I the wheel-angle mode, weighted as much as the pitch, is slow; the paper's
  LQR gain cannot be reproduced (E14), so its 0.3 s cannot be checked: the equal-peak
  comparison below is the fair one.
* **Yaw ramp:** LQR {outcome(runs["yaw-ramp", "lqr", "exact"])}, backstepping
  {outcome(runs["yaw-ramp", "backstepping", "exact"])}. Both laws use the ramp's
  derivative as feed-forward, so φ tracks from the start; the paper's 0.3 s suggests a
  law without that feed-forward.
* **Plants:** {plants} (the forms differ by terms in φ̇² sin ψ and θ̇ φ̇ sin ψ)."""
)

# %% [markdown]
# ## A fair comparison: the same peak voltage
#
# Both controllers tuned so that the balance test from ψ0 = 0.1 rad peaks at 6 V:
# backstepping with equal gains c (bisection on c), LQR with Q = q·I (bisection on
# log q, K from SciPy's Riccati solver). Region of attraction: the largest initial
# tilt recovered within ±8 V on the exact plant, by bisection to 0.01 rad.

# %%
compared = demo.comparison(engine="c")
entries = compared["controllers"]
for name, entry in entries.items():
    print(
        name, entry["tuning"],
        f"balance settling {cell(entry['balance']['settling_time'], '.3f')} s,",
        f"sine ss error {cell(entry['sine']['steady_state_error'], '.2e')},",
        f"sine settling {cell(entry['sine']['settling_time'], '.3f')} s,",
        f"ROA {entry['roa_default']:.2f} rad (default gains) → {entry['roa_tuned']:.2f} rad",
    )  # fmt: skip

# %%
bs, lq = entries["backstepping"], entries["lqr"]


def compare(metric, a, b, unit="", fmt=".2g"):
    """'a against b' for two metrics that may be missing."""
    if a is None or b is None:
        return "— (one of them does not settle)"
    return f"{a:{fmt}}{unit} against {b:{fmt}}{unit}"


fell = [n for n, e in entries.items() if e["fell_at"]["sine"] is not None]
if fell:
    tracking = f"{' and '.join(fell)} fell on the sinusoid at these gains"
else:
    ratio = bs["sine"]["steady_state_error"] / lq["sine"]["steady_state_error"]
    tracking = (
        f"**{'backstepping' if ratio < 1 else 'LQR'}** tracks more closely: backstepping's "
        f"residual error is {ratio:.2g} times the LQR's"
    )
wider = "LQR" if lq["roa_tuned"] > bs["roa_tuned"] else "backstepping"
say(
    f"""At equal peak voltage ({compared["target_peak_voltage"]:g} V) the balance test settles in
{compare("settling", bs["balance"]["settling_time"], lq["balance"]["settling_time"], " s", ".2f")}
(backstepping against LQR). On the sinusoid, {tracking}; it settles in
{compare("settling", bs["sine"]["settling_time"], lq["sine"]["settling_time"], " s", ".2f")}.
**{wider}** recovers from larger tilts: a region of attraction of
{max(lq["roa_tuned"], bs["roa_tuned"]):.2f} rad against
{min(lq["roa_tuned"], bs["roa_tuned"]):.2f} rad at the tuned gains (default gains: LQR
{lq["roa_default"]:.2f} rad, backstepping {bs["roa_default"]:.2f} rad). The paper's conclusion,
that backstepping performs better, is a statement about tracking; the region of
attraction is the other half of the comparison."""
)
