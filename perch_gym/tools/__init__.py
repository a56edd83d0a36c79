"""Commands that use the simulator without being part of it.

:mod:`.calibration` (``perch-gym calibrate``), :mod:`.perf` (``perch-gym
perf``), :mod:`.demo` (``perch-gym demo``) and :mod:`.scene_pictures`
(``perch-gym scenes``). The simulator, the envs and the policies never
import from here.
"""
