"""twr-symbolic: symbolic dynamics and controllers of a two-wheeled self-balancing robot.

The package reads like the pipeline; each floor uses only the floors below it
(checked by ``lint-imports``, see ``docs/conventions.md``):

``cli``, ``report``  the faces: the ``twr-symbolic`` command, the numbers of one design
``studies``          scenarios, metrics, robustness, the demo (composing runtime runs)
``runtime``          generated artefacts in closed loop, in Python and in C (no SymPy)
``codegen``          SymPy → CasADi export, C, ``make regenerate-model``
``design``           Lie tools, flatness, LQR, backstepping, the designs of one robot
``model``            symbols, equations of motion, linearization, lumped parameters

and, shared by all of them: ``layout`` (the contract between generated code and
runtime), ``parameters`` (numeric parameter sets, presets, TOML files), ``errors``,
``outputs`` (output files, strict JSON), ``compiler`` (the strict C build), and
``generated`` (the loader, under the name users import it by).
"""

__version__ = "0.1.0"
