"""Identification: a robot's parameters fitted to its log.

``shooting``      the multiple-shooting problem of a log: residuals, continuity, their
                  sensitivities, the banded Gauss-Newton KKT system
``gauss_newton``  the constrained Gauss-Newton iterations (line search, damping, limits)
``fit``           the fit and its intervals (the held values' uncertainty in)
``identify``      ``twr-symbolic identify``: the analysis, the fit (restarted when it
                  explains the log poorly), its report and the parameter file it writes
"""
