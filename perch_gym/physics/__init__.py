"""Vehicle physics as small compiled functions: rotor/ESC, proximity, power, drag, pad contact.

Each function works on plain floats or small arrays so it can be unit-tested
without MuJoCo and called from the compiled control step in ``perch_gym.sim.kernel``
(``perch_gym.sim`` uses the power and contact helpers for its set-up and
resets). The wind's time series (``dryden``, ``gusts``, ``wind.WindSeries``)
are made per episode outside that step; the step reads only the wind vector.
"""
