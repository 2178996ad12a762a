"""Monte Carlo robustness of LQR and backstepping: model mismatch and imperfect sensors.

``study``   the settings, the samples and their runs, the summary table
            (:func:`run_study`, :func:`summary_table`)
``report``  the summary as Markdown and the runs as histograms (:func:`markdown`,
            :func:`figures`)

The study itself is described in :mod:`~twr_symbolic.studies.robustness.study`.
"""

from . import report, study
from .report import figure, figures, markdown
from .study import (
    DEFAULT_ENCODER_COUNTS,
    DEFAULT_GYRO_NOISE,
    MAX_RUNS,
    STEADY_STATE_TAIL,
    STUDY_SCENARIOS,
    UNCERTAIN,
    RobustnessSettings,
    RunRecord,
    StudyResult,
    draw_samples,
    run_study,
    summary_table,
)

__all__ = [
    "DEFAULT_ENCODER_COUNTS",
    "DEFAULT_GYRO_NOISE",
    "MAX_RUNS",
    "STEADY_STATE_TAIL",
    "STUDY_SCENARIOS",
    "UNCERTAIN",
    "RobustnessSettings",
    "RunRecord",
    "StudyResult",
    "draw_samples",
    "figure",
    "figures",
    "markdown",
    "report",
    "run_study",
    "study",
    "summary_table",
]
