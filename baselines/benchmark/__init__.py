"""Flying policies through seeded episodes and reporting on them.

- ``perch-gym benchmark``: :mod:`.runner` (policies, tasks, the episode
  cache), :mod:`.episodes` (one episode from its task), :mod:`.backends`
  (local workers or Ray), :mod:`.metrics` and :mod:`.gust` (what an episode
  measures), :mod:`.aggregate`, :mod:`.report` and :mod:`.figures` (the
  outputs, ``results.json`` to ``benchmark_schema.json``);
- ``perch-gym reproduce``: :mod:`.reproduce`, the paper's experiments.

The planner's timings (``perch-gym plan``) live beside the planner, in
:mod:`perch_gym.baselines.scripted.planning_report`; the Minari export
(``perch-gym dataset``) in :mod:`perch_gym.baselines.dataset`.

:class:`BenchmarkConfig`, :func:`run_benchmark` and :class:`RunOutcome` are
exported here.
"""

from perch_gym.baselines.benchmark.runner import BenchmarkConfig, RunOutcome, run_benchmark

__all__ = ["BenchmarkConfig", "RunOutcome", "run_benchmark"]
