"""Code generation: the symbolic design as CasADi functions and C, and ``generated/``.

``sx``                SymPy → CasADi SX with CSE (``to_casadi``)
``export``            the generated plants, transforms and laws, each described once
``estimation``        the generated sensors and estimators
``drive``             the generated driving commands (a speed and a yaw rate into references)
``c``                 C through CasADi's code generator; the layout and defaults headers;
                      the check that the C runtime can call every function
``single_precision``  the generated C kept in single precision in a float build
``request``           which robot and options a folder is for, and the toolkit's hash
``regenerate``        ``make regenerate-model``: every artefact, atomically, with a manifest
"""
