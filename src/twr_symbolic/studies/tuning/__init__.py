"""Tuning: the gains that keep the most sampled robots upright, and their check.

``search``   the candidates, their score over a draw of robots, CMA-ES, the held-out
             check (:func:`tune`)
``report``   the result as text, as a robot file ``regenerate`` takes, and as figures

The robots come from :mod:`twr_symbolic.studies.uncertainty`.
"""

from . import search
from .search import TuneResult, TuneSettings, tune

__all__ = ["TuneResult", "TuneSettings", "search", "tune"]
