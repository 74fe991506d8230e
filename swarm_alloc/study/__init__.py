"""Studies: many replays — missions × a parameter grid × seeds — run as tasks on Dask.

:func:`load_study` reads and validates a study file (:mod:`swarm_alloc.study.spec`); :func:`run_study` runs its
unfinished tasks on a ``LocalCluster`` or an existing Dask scheduler and writes the tables (CSV) and
``summary.html`` (:mod:`swarm_alloc.study.runner`). ``swarm-alloc study STUDY.toml --out DIR`` is the command.
"""

from swarm_alloc.study.runner import StudyError, StudyResult, TaskOutcome, load_finished, result_path, run_study
from swarm_alloc.study.spec import Configuration, Study, TaskSpec, load_study, parse_study

__all__ = [
    "Configuration",
    "Study",
    "StudyError",
    "StudyResult",
    "TaskOutcome",
    "TaskSpec",
    "load_finished",
    "load_study",
    "parse_study",
    "result_path",
    "run_study",
]
