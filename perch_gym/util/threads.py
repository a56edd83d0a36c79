"""How many threads the learner and the compiled step get: one each unless the user says otherwise.

torch's intra-op pool, JAX's (XLA's) CPU pool and numba's parallel loops each
take every core by default. On a 2-core machine with anything else running
they fight: measured with PPO on the ceiling's settings (``perch-gym perf
--training``, docs: Performance), two threads each made 4,910 steps/s idle
and 1,365 beside one busy core, where one thread each made 4,271 and 4,773.
So the project's default is one thread for the learner and one for the
step; ``--threads`` chooses others (``--threads 2`` on a machine you have to
yourself), and the card records what a run used.
"""

from __future__ import annotations

import os
import sys
from typing import Any, NamedTuple

from perch_gym.util.validation import UsageError

# The flags that hold XLA's CPU backend to one thread; read once, when JAX starts its backend.
_XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


class Threads(NamedTuple):
    """Threads for the learner (torch's intra-op pool, JAX's) and for the compiled step (numba)."""

    learner: int = 1
    step: int = 1

    def card(self) -> dict[str, int]:
        """The card's record of them."""
        return {"learner": self.learner, "step": self.step}


DEFAULT = Threads(1, 1)


def max_threads() -> int:
    """The most threads either side may have: numba's thread count (the cores, unless set lower)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def parse_threads(text: str | None) -> Threads:
    """``--threads``: ``N`` (both sides), ``LEARNER,STEP``, or None for :data:`DEFAULT`.

    Raises:
        UsageError: naming ``--threads`` and the allowed range.

    """
    if text is None:
        return DEFAULT
    limit = max_threads()
    message = f"--threads must be N or LEARNER,STEP with integers in [1, {limit}], got {text!r}"
    parts = str(text).split(",")
    if len(parts) not in (1, 2):
        raise UsageError(message)
    try:
        values = [int(part) for part in parts]
    except ValueError:
        raise UsageError(message) from None
    if not all(1 <= value <= limit for value in values):
        raise UsageError(message)
    return Threads(values[0], values[-1])


def apply_learner_threads(threads: Threads) -> None:
    """Give torch (and JAX, if it has not started yet) ``threads.learner`` intra-op threads.

    XLA reads its thread flags once, when JAX first builds its CPU backend;
    after that a change has no effect, so a JAX already running is left as
    it is, with a warning where it was asked for one thread.
    """
    import torch

    torch.set_num_threads(threads.learner)
    if threads.learner == 1 and "--xla_cpu_multi_thread_eigen" not in os.environ.get("XLA_FLAGS", ""):
        if _jax_backend_started():
            print("perch_gym: JAX started before --threads was applied; its threads stay as they are",
                  file=sys.stderr)  # fmt: skip
        else:
            os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_XLA_ONE_THREAD}".strip()


def _jax_backend_started() -> bool:
    jax: Any = sys.modules.get("jax")
    if jax is None:
        return False
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge._backends)
    except (ImportError, AttributeError):
        return True  # cannot tell: assume it has


__all__ = ["DEFAULT", "Threads", "apply_learner_threads", "max_threads", "parse_threads"]
