"""Compiled inner loop support: numba's ``njit`` and MuJoCo's C step functions.

The physics step (rotor lag, 3D-mode ESC, proximity gains, drag, power) and
the inner control loops run at every physics step. Written in plain Python and
compiled by numba, they call ``mj_step1``/``mj_step2`` straight from compiled
code, so a whole control step runs without returning to the interpreter.

Compiled code gets MuJoCo's model and data as raw pointers
(:func:`mujoco_handles`). Where the MuJoCo library cannot be found or its
symbols cannot be linked, and with ``NUMBA_DISABLE_JIT=1``, the very same
functions run as Python, calling the bindings' ``mujoco.mj_step1``/``mj_step2``
on the objects themselves (slow, but correct on any platform).
"""

from __future__ import annotations

import glob
import os
import warnings
from typing import Any

import mujoco
import numba
import numpy as np
from numba import types

# How each platform names the shared library beside MuJoCo's Python bindings.
_LIBRARY_PATTERNS = ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll")


def _find_library() -> str | None:
    """Path of the libmujoco that the bindings loaded (same folder), or None."""
    folder = os.path.dirname(mujoco.__file__)
    for pattern in _LIBRARY_PATTERNS:
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            return found[0]
    return None


def _link_mujoco() -> str | None:
    """Make mj_step1/mj_step2 visible to numba's linker; return why not, or None."""
    import llvmlite.binding as llvm

    path = _find_library()
    if path is None:
        return f"no MuJoCo library matching {_LIBRARY_PATTERNS} beside {mujoco.__file__}"
    try:
        llvm.load_library_permanently(path)
    except RuntimeError as error:
        return f"cannot load {path}: {error}"
    missing = [name for name in ("mj_step1", "mj_step2") if not llvm.address_of_symbol(name)]
    if missing:
        return f"{path} exports no {missing}"
    return None


def _compile_mode() -> bool:
    """True if the inner loop is compiled; warn once (here) if it cannot be."""
    if numba.config.DISABLE_JIT:
        return False
    reason = _link_mujoco()
    if reason is None:
        return True
    warnings.warn(
        f"perch_gym: the compiled physics loop cannot link MuJoCo ({reason}); running it "
        "interpreted instead (same results, much slower).",
        RuntimeWarning,
        stacklevel=2,
    )
    return False


def _own_thread_pool() -> None:
    """Give numba's parallel loops a thread pool of their own (``workqueue``), not OpenMP's.

    numba's OpenMP layer binds the libgomp that torch has already loaded, and
    its first parallel launch sets that library's thread count to numba's
    (every core), silently undoing ``torch.set_num_threads(1)``: measured, a
    PPO run "on one thread" then spun a second torch thread at 50% of a core,
    and two such runs side by side ran 8 times slower than one. The
    ``workqueue`` layer shares nothing with torch. ``NUMBA_THREADING_LAYER``
    still chooses, where the user sets it.
    """
    if "NUMBA_THREADING_LAYER" not in os.environ:
        numba.config.THREADING_LAYER = "workqueue"


_own_thread_pool()
COMPILED = _compile_mode()

if COMPILED:
    _STEP_SIGNATURE = types.void(types.voidptr, types.voidptr)
    mj_step1 = types.ExternalFunction("mj_step1", _STEP_SIGNATURE)
    mj_step2 = types.ExternalFunction("mj_step2", _STEP_SIGNATURE)
    jit = numba.njit(cache=True, nogil=True)
    jit_parallel = numba.njit(cache=True, nogil=True, parallel=True)  # loops over ``prange`` run on threads
    prange = numba.prange
else:
    mj_step1, mj_step2 = mujoco.mj_step1, mujoco.mj_step2

    def jit(function):
        """Interpreted fallback: leave the function as it is."""
        return function

    jit_parallel = jit
    prange = range


def mujoco_handles(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[Any, Any]:
    """What the kernel passes to ``mj_step1``/``mj_step2``: raw pointers when compiled, else the objects.

    The one place that touches the bindings' private ``_address``.
    """
    if COMPILED:
        return model._address, data._address
    return model, data


def records(count: int, dtype: np.dtype) -> np.ndarray:
    """A zeroed array of ``count`` structured records that compiled and interpreted code read alike.

    Compiled: a plain structured array (numba dispatches it about ten times
    faster than a ``np.recarray``). Interpreted: a ``np.recarray`` view, so
    that fields read by attribute (``record.name``) as in compiled code.
    """
    array = np.zeros(count, dtype=dtype)
    return array if COMPILED else array.view(np.recarray)
