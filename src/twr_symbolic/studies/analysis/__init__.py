"""Stability margins and frequency responses of the sampled closed loop.

``linear_loop``  the loop linearized at rest and opened at the plant input
                 (:func:`linear_loop`)
``margins``      gain, phase and delay margins, Ms and the bandwidth of a SISO loop
                 (:func:`loop_margins`)
``study``        every controller of a generated folder, broken at each channel
                 (:func:`analyze`, :func:`to_text`)
``figures``      Bode, Nyquist and sensitivity plots (:func:`figures`)
"""

from . import linear_loop, margins, study
from .linear_loop import BREAKS, LinearLoop
from .margins import BOUNDS, Margins, loop_margins
from .study import Analysis, ControllerAnalysis, analyze, to_text

__all__ = [
    "BOUNDS",
    "BREAKS",
    "Analysis",
    "ControllerAnalysis",
    "LinearLoop",
    "Margins",
    "analyze",
    "linear_loop",
    "loop_margins",
    "margins",
    "study",
    "to_text",
]
