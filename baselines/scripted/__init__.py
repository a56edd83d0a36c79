"""The paper's scripted perching pipeline (Sec. II-B): trajectory, MPC, throttle control.

- :mod:`.minco`, :mod:`.perch_problem`, :mod:`.perch_planner`,
  :mod:`.flatness`: the MINCO perching trajectory and its references;
- :mod:`.mpc`: the perching-adjustment MPC on OSQP;
- :mod:`.throttle_ramp`: throttle control once the guards touch the plane, which
  finds ``T_min`` by ramping the throttle down in flight;
- :mod:`.policy`: the phases strung together as
  :class:`ScriptedPerchPolicy`, exported here;
- :mod:`.planning_report`: the planner's and the MPC's timings and the paper's
  cases drawn (``perch-gym plan``, ``perch-gym perf``); :mod:`.compare_planners`
  times the planner of several commits side by side.
"""

from perch_gym.baselines.scripted.policy import ScriptedConfig, ScriptedPerchPolicy

__all__ = ["ScriptedConfig", "ScriptedPerchPolicy"]
