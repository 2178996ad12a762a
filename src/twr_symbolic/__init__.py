"""twr-symbolic: symbolic dynamics and controllers of a two-wheeled self-balancing robot.

The package reads like the pipeline (SPEC §1):

``parameters``     physical parameters, presets and TOML files
``mechanics``      energies, generalized forces, Euler-Lagrange (``paper`` / ``exact``)
``linearization``  the upright equilibrium, pitch / yaw subsystems
``lie``            Lie derivative and bracket, relative degree, involutivity
``flatness``       flat output, eq. (23), reference state and feed-forward
``lqr``            continuous and sampled LQR, flat tracking
``backstepping``   recursive backstepping with Lyapunov certificates
``design``         all designs for one parameter set
``lumped``         plants and laws in lumped parameters (k once per run)
``export``         SymPy → CasADi functions
``codegen``        C through CasADi's code generator, strict compile
``regenerate``     ``make regenerate-model``: all artefacts, atomically
``generated``      load the artefacts (CasADi or compiled C)
``runtime``        the closed loop over generated functions (``cloop``: in C, batches)
``metrics``        settling time, errors, voltages
``scenarios``      the paper's scenarios, region of attraction, tuning
``robustness``     Monte Carlo over plant mismatch and sensors, both controllers
``demo``           ``make demo``: the table and the figures
``report``         the numbers a user checks against the paper
``cli``            the ``twr-symbolic`` command
"""

__version__ = "0.1.0"
