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
# # 01 — Equations of motion
#
# The two-wheeled robot of the paper (§II), derived from its Lagrangian with
# `twr_symbolic.model.lagrangian` (the energies and forces) and
# `twr_symbolic.model.mechanics` (the forms). Coordinates: θ the mean wheel angle, ψ the
# body pitch, φ the yaw; the wheels turn at θ_l,r = θ ∓ (W/2R) φ. The axle centre (x, y)
# rolls without slipping: ẋ = R θ̇ cos φ, ẏ = R θ̇ sin φ — a *nonholonomic* constraint.

# %%
import numpy as np
import sympy as sp
from IPython.display import Math, display
from scipy.integrate import solve_ivp

from twr_symbolic import parameters
from twr_symbolic.model import mechanics, symbols

sp.init_printing()


def show(label, expr):
    display(Math(label + " = " + sp.latex(expr, symbol_names=mechanics.LATEX_NAMES)))


# %% [markdown]
# ## Energies (eqs. 1–3)
# In the free coordinates (x, y, θ, ψ, φ). The rotors carry ½ n² J_m (θ̇_j − ψ̇)²;
# eq. (2) prints it without the ½, but eq. (8) — with 2n²J_m — shows the ½ was meant.

# %%
parts = mechanics.energies()
show("T_1", parts.translational)
show("T_2", parts.rotational)
show("U", parts.potential)

# %% [markdown]
# ## Generalized forces (eqs. 11–17)
# With the motor inductance neglected, i_j = (v_j + K_b(ψ̇ − θ̇_j))/R_m; each motor
# drives its wheel against the body with α v_j + β (ψ̇ − θ̇_j), α = nK_t/R_m,
# β = nK_tK_b/R_m + f_m, and the floor resists with −f_w θ̇_j.

# %%
show(r"(F_\theta, F_\psi, F_\phi)", mechanics.generalized_forces())

# %% [markdown]
# ## Two forms of the Euler-Lagrange equations
# *paper*: substitute the rolling constraint into the Lagrangian, then form
# d/dt ∂Z/∂q̇ − ∂Z/∂q = F in (θ, ψ, φ) — what the paper and the NXTway-GS model do.
#
# *exact*: form the Euler-Lagrange equations in (x, y, θ, ψ, φ) and project them onto
# the null space S(q) of the constraint (Lagrange–d'Alembert):
# Sᵀ(d/dt ∂Z/∂Q̇ − ∂Z/∂Q − F) = 0 with Q̇ = S(q) q̇.
#
# Both come out as M(q) q̈ = f(q, q̇, v).

# %%
exact = mechanics.derive("exact")
paper = mechanics.derive("paper")
show("M(q)", exact.mass_matrix)

# %%
show("f_{exact}", exact.forcing)

# %% [markdown]
# Both forms share the mass matrix. Their difference is what substituting a
# nonholonomic constraint into the Lagrangian loses: the body's lateral momentum
# M L sin ψ φ̇, turned by the heading rate.

# %%
difference = mechanics.form_difference(exact, paper)
show("f_{exact} - f_{paper}", difference)
show(
    r"\left.(f_{exact} - f_{paper})\right|_{\dot\phi = 0}",
    difference.subs(mechanics.phi_dot, 0),
)

# %% [markdown]
# The difference is quadratic in the velocities, so it vanishes at the upright
# equilibrium to first order: both forms have the same linearization (notebook 02).
# In a turn with the body tilted it is not small: at ψ = 0.3 rad, φ̇ = 3 rad/s and
# θ̇ = 10 rad/s, compare the two parts of the yaw torque:

# %%
p = parameters.load("paper")
point = {mechanics.psi: 0.3, mechanics.phi_dot: 3.0, mechanics.theta_dot: 10.0}
print("exact − paper:", [float(e.subs(symbols.substitutions(p)).subs(point)) for e in difference])

# %% [markdown]
# ## A physics check: energy conservation
# Without friction and back-EMF (f_m = f_w = K_b = 0) and with zero voltage,
# T + U must stay constant along any motion of either form.

# %%
parameter_symbols = list(symbols.SYMBOLS.values())
values = p.replace(f_m=0.0, f_w=0.0, K_b=0.0).as_vector()
for eom in (exact, paper):
    rhs = sp.lambdify([mechanics.STATE, mechanics.INPUTS, parameter_symbols], eom.state_derivative)
    energy = sp.lambdify(
        [mechanics.STATE, parameter_symbols], eom.kinetic_energy + eom.potential_energy
    )
    sol = solve_ivp(
        lambda t, x, rhs=rhs: np.ravel(rhs(x, [0, 0], values)),
        (0, 2),
        [0, 1.2, 3.0, -2.0, 0.0, 5.0],
        method="DOP853",
        rtol=1e-13,
        atol=1e-13,
    )
    e = [energy(x, values) for x in sol.y.T]
    print(f"{eom.form:>5}: relative energy drift {np.ptp(e) / abs(e[0]):.1e}")
