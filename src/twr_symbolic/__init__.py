"""twr-symbolic: symbolic dynamics and controllers of a two-wheeled self-balancing robot.

The package reads like the pipeline; each floor uses only the floors below it
(checked by ``lint-imports``, see ``docs/conventions.md``), from the top:

``__main__``, ``cli``  the command line (``twr-symbolic``, ``python -m twr_symbolic``)
``report``             the numbers of one design
``firmware``           ``make firmware``: the controller library for a microcontroller
``generated``          the loader of the generated functions, under the name users import
``studies``            scenarios, metrics, robustness, the demo (composing runtime runs)
``identification``     a robot's parameters fitted to its logs
``physics``            a physics engine (MuJoCo) as a plant
``codegen``            SymPy → CasADi export, C, ``make regenerate-model``
``runtime``            generated artefacts in closed loop, in Python and in C (no SymPy)
``design``             Lie tools, flatness, LQR, backstepping, estimators, one robot's designs
``model``              symbols, equations of motion, linearization, lumped parameters,
                       sensors, what a log determines

and, shared by all of them, at the bottom: ``log_format`` (the robot log's columns and
metadata), ``outputs`` (output files, strict JSON), ``cache`` (the private cache of
compiled C), ``compiler`` (the strict C build),
``hardware`` (the robot's sample period, supply and sensors, from its file),
``sensor_settings`` (the sensors' noise, biases and mount), ``parameters`` (numeric
parameter sets, presets, TOML files), ``errors``, and ``layout`` (the contract between
generated code and runtime). ``docs/extending.md`` says where a new plant form,
estimator, controller or microcontroller goes.
"""

__version__ = "0.1.0"
