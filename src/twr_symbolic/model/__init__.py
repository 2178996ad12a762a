"""The model: symbols, the equations of motion (``paper`` and ``exact`` forms), the
linearization at the upright equilibrium and the plants in lumped parameters.

``symbols``        the SymPy symbols of parameters, state, inputs and references
``mechanics``      energies, generalized forces, Euler-Lagrange in two forms
``linearization``  the upright equilibrium, pitch / yaw subsystems (eqs. 8–10, 18–22)
``lumped``         plants in lumped parameters (k once per parameter vector)

It imports nothing of the package above it (the numeric parameter sets are
``twr_symbolic.parameters``).
"""
