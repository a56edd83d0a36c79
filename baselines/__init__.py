"""Policies to compare against and the harness that compares them (installed as ``perch_gym.baselines``).

- :mod:`perch_gym.baselines.scripted`: the paper's scripted perching pipeline
  (MINCO trajectory, perching MPC on OSQP, throttle control) as a policy,
  :class:`~perch_gym.baselines.scripted.ScriptedPerchPolicy`.
- :mod:`perch_gym.baselines.benchmark`: flying policies through seeded
  episodes and reporting on them: ``perch-gym benchmark`` and ``reproduce``.
- :mod:`perch_gym.baselines.dataset`: the pipeline's episodes as a Minari
  dataset (``perch-gym dataset``).
"""
