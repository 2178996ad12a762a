"""The runtime: generated artefacts evaluated in closed loop, without SymPy.

``artefacts``  load the generated functions (CasADi or compiled C), checked first
``loop``       the closed loop over them in Python (one CasADi call per run)
``cloop``      the same loop in plain C (``runtime/c``), single runs and batches

It reads ``generated/`` and ``twr_symbolic.layout`` only: never SymPy, nor the model,
design or codegen packages, so it loads fast and is what a batch worker (or, in C,
a firmware) runs. The names of :mod:`~twr_symbolic.runtime.loop` are here too.
"""

from . import artefacts, cloop, loop

__all__ = ["artefacts", "cloop", "loop", *loop.__all__]
globals().update({name: getattr(loop, name) for name in loop.__all__})
