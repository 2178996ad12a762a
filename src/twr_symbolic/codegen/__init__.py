"""Code generation: the symbolic design as CasADi functions and C, and ``generated/``.

``export``      SymPy → CasADi SX with CSE; each function and law described once
``c``           C through CasADi's code generator; the layout and defaults headers
``regenerate``  ``make regenerate-model``: every artefact, atomically, with a manifest
"""
