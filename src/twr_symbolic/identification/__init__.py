"""Identification: a robot's parameters fitted to its log.

``fit``       the multiple-shooting output-error fit (CasADi and IPOPT) and its intervals
``identify``  ``twr-symbolic identify``: the analysis, the fit, its report and the
              parameter file it writes
"""
