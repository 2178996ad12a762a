"""The model: symbols, the equations of motion in three forms, their linearization, the
plants in lumped parameters, the sensors, and what a robot's log can determine.

``symbols``          the SymPy symbols of parameters, state, inputs and references
``lagrangian``       the energies, the motors' generalized forces, Euler–Lagrange, and
                     the record every form returns (eqs. 1–17)
``mechanics``        the ``paper`` and ``exact`` forms, and ``derive`` for every form
``multibody``        the ``rigid`` form: Kane's method on the 3-D multibody robot
``linearization``    the upright equilibrium, pitch / yaw subsystems (eqs. 8–10, 18–22)
``lumped``           plants in lumped parameters (k once per parameter vector)
``sensors``          the IMU and encoder readings, by point kinematics
``identifiability``  what a log determines: the lumped parameters up to their scale

It imports nothing of the package above it (the numeric parameter sets are
``twr_symbolic.parameters``).
"""
