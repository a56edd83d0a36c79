"""An off-policy run's replay buffer beside its newest checkpoint, so that a resumed run learns on from it.

SB3's own ``save_replay_buffer`` pickles the buffer object, which a resume
would have to unpickle. Here the buffer's arrays (the filled part) and
NumPy's global random state (which SB3's buffer samples with) are written as
a plain ``.npz``, ``checkpoints/replay_buffer_step_<n>.npz``, before the
checkpoint of step n itself; at most two are kept, the newest checkpoint's
and the one before it (a full buffer of 10⁶ transitions is about 290 MB).
A resume from step n reads it back; without it the buffer refills from the
resumed step on, and the run says so.
"""

from __future__ import annotations

import io
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.util.atomic_files import write_bytes_atomic

FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
_NAME = re.compile(r"replay_buffer_step_(\d+)\.npz")


def replay_path(out: Path, steps: int) -> Path:
    """Where the buffer of the checkpoint at ``steps`` lies."""
    return Path(out) / "checkpoints" / f"replay_buffer_step_{int(steps)}.npz"


def save_replay_buffer(out: Path, steps: int, model: Any, keep_from: int) -> Path | None:
    """Write ``model``'s buffer for the checkpoint at ``steps``; remove older ones below ``keep_from``.

    ``keep_from`` is the step of the newest complete checkpoint before this one, whose
    buffer stays until this checkpoint exists. None: the model has no replay buffer.
    """
    buffer = getattr(model, "replay_buffer", None)
    if buffer is None:
        return None
    filled = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {name: getattr(buffer, name)[:filled] for name in FIELDS if getattr(buffer, name) is not None}
    _, keys, position, has_gauss, cached = np.random.get_state()
    stream = io.BytesIO()
    np.savez(stream, **arrays, pos=buffer.pos, full=buffer.full, rng_keys=keys,
             rng_state=np.array([position, has_gauss], dtype=np.int64), rng_gauss=cached)  # fmt: skip
    path = write_bytes_atomic(replay_path(out, steps), stream.getvalue())
    for old in path.parent.glob("replay_buffer_step_*.npz"):
        match = _NAME.fullmatch(old.name)
        if match and int(match.group(1)) not in (int(steps),) and int(match.group(1)) < keep_from:
            old.unlink(missing_ok=True)
    return path


def load_replay_buffer(out: Path, steps: int, model: Any) -> bool:
    """Fill ``model``'s buffer (and NumPy's random state) from the checkpoint at ``steps``; False if none."""
    buffer = getattr(model, "replay_buffer", None)
    path = replay_path(out, steps)
    if buffer is None:
        return False
    if not path.is_file():
        print(f"no replay buffer for step {steps} in {path.parent}: it refills from here", file=sys.stderr)
        return False
    with np.load(path, allow_pickle=False) as saved:
        for name in FIELDS:
            target = getattr(buffer, name)
            if target is None or name not in saved:
                continue
            data = saved[name]
            if data.shape[1:] != target.shape[1:] or len(data) > len(target):
                raise ValueError(f"{path}: its {name} is {data.shape}, the run's buffer holds {target.shape}")
            target[: len(data)] = data
        buffer.pos, buffer.full = int(saved["pos"]), bool(saved["full"])
        position, has_gauss = (int(v) for v in saved["rng_state"])
        np.random.set_state(("MT19937", saved["rng_keys"], position, has_gauss, float(saved["rng_gauss"])))
    return True


__all__ = ["FIELDS", "load_replay_buffer", "replay_path", "save_replay_buffer"]
