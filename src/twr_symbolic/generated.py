"""The generated functions: ``twr_symbolic.generated.load(name, backend)``.

The loader lives in :mod:`twr_symbolic.runtime.artefacts`; this module keeps its
public names (``load``, ``manifest``, …) where users import them from.
"""

from .runtime import artefacts as _artefacts

__all__ = list(_artefacts.__all__)
globals().update({name: getattr(_artefacts, name) for name in __all__})
