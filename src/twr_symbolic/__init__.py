"""twr-symbolic: symbolic dynamics and controllers of a two-wheeled self-balancing robot.

The package reads like the pipeline (SPEC §1):

``parameters``     physical parameters, presets and TOML files
``mechanics``      energies, generalized forces, Euler-Lagrange (``paper`` / ``exact``)
``linearization``  the upright equilibrium, pitch / yaw subsystems
``report``         the numbers a user checks against the paper
``cli``            the ``twr-symbolic`` command
"""

__version__ = "0.1.0"
