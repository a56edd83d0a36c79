"""Vehicle physics as small compiled functions: rotor/ESC, proximity, power, drag.

Each function works on plain floats or small arrays so it can be unit-tested
without MuJoCo and called from the compiled physics step in ``perch_gym.sim``.
"""
