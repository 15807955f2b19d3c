"""Design studies: many variants of one welding job (model parameters, payload, motors, control), on Dask.

``study.load(path)`` reads a study file (TOML: the robot, the seams, the axes to vary, grid / random / Latin
hypercube); ``evaluate.evaluate_variant`` runs one variant in this process (plan, execute at the chosen rates,
size the motors: one row of results); ``runner.run_study`` runs them all on a local or remote Dask cluster,
writing results incrementally so an interrupted study resumes; ``report.write_report`` writes the summary, the
Pareto fronts and the sensitivity plots. ``armgen sweep STUDY.toml`` is the command line.

Dask (``armgen[sweep]``) is imported only by ``runner``; matplotlib only by ``report``.
"""

from . import evaluate, study
from .evaluate import evaluate_variant
from .study import Axis, Study, StudyError, Variant

__all__ = ["Axis", "Study", "StudyError", "Variant", "evaluate", "evaluate_variant", "study"]
