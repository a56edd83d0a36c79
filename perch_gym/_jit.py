"""Compiled inner loop support: numba's ``njit`` and MuJoCo's C step functions.

The physics step (rotor lag, 3D-mode ESC, proximity gains, drag, power) and
the inner control loops run at every physics step. Written in plain Python and
compiled by numba, they call ``mj_step1``/``mj_step2`` straight from compiled
code, so a whole control step runs without returning to the interpreter.
Setting ``NUMBA_DISABLE_JIT=1`` runs the very same functions as Python (slow,
for debugging).
"""

from __future__ import annotations

import ctypes
import os

import llvmlite.binding as llvm
import mujoco
import numba
from numba import types

_MUJOCO_DIR = os.path.dirname(mujoco.__file__)
_LIBMUJOCO = next(
    os.path.join(_MUJOCO_DIR, f) for f in sorted(os.listdir(_MUJOCO_DIR)) if f.startswith("libmujoco.so")
)
# Make the symbols of the libmujoco that the Python bindings already loaded
# visible to numba's linker (same file, so the same library in the process).
llvm.load_library_permanently(_LIBMUJOCO)

if numba.config.DISABLE_JIT:
    # Interpreted fallback: the same C functions through ctypes.
    _lib = ctypes.CDLL(_LIBMUJOCO)
    mj_step1, mj_step2 = _lib.mj_step1, _lib.mj_step2
    for _f in (mj_step1, mj_step2):
        _f.argtypes, _f.restype = [ctypes.c_void_p, ctypes.c_void_p], None
else:
    _STEP_SIGNATURE = types.void(types.voidptr, types.voidptr)
    mj_step1 = types.ExternalFunction("mj_step1", _STEP_SIGNATURE)
    mj_step2 = types.ExternalFunction("mj_step2", _STEP_SIGNATURE)

jit = numba.njit(cache=True, nogil=True)
