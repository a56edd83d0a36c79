"""``perch-gym train --profile``: where a run's wall-clock goes, written beside it.

The run's own objects are timed where they do their work, by wrapping their
methods on the instance (nothing in SB3 or SBX changes): the compiled step
(the batched env's ``step_wait``), the wrappers above it (VecMonitor,
VecNormalize), the policy's forward pass while collecting (``forward`` for
PPO, ``_predict`` for the off-policy learners), the updates (``train``) and
each callback (evaluations, checkpoints, progress, curriculum). Each section
counts only where it is entered from the section it belongs to, so that the
evaluation's own steps and forward passes count as evaluation, not as
training. What no section holds is SB3's own bookkeeping in the rollout
(buffers, tensors, the callbacks' dispatch).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from perch_gym.util.atomic_files import write_json_atomic, write_text_atomic

# Section -> (what it is, the section it nests in: None = entered from the learning loop itself).
SECTIONS = {
    "env_wrappers": ("VecMonitor and VecNormalize around the step", None),
    "env_step": ("the batched env's step (compiled physics, info)", "env_wrappers"),
    "policy_forward": ("the policy's forward pass while collecting", None),
    "updates": ("gradient updates (the algorithm's train())", None),
    "evaluation": ("evaluations on held-out seeds", None),
    "checkpoints": ("checkpoints and run.json", None),
    "progress": ("progress bar and run.json", None),
    "curriculum": ("curriculum promotion checks", None),
}


class Profile:
    """Inclusive and exclusive seconds of each section, with a stack that says which one is running."""

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(SECTIONS, 0.0)
        self.calls = dict.fromkeys(SECTIONS, 0)
        self._stack: list[str] = []
        self._child_seconds = dict.fromkeys(SECTIONS, 0.0)
        self.started = time.perf_counter()

    def wrap(self, owner: Any, method: str, section: str, on_class: bool = False) -> None:
        """Time ``owner.method`` as ``section`` from now on (only where entered from its parent).

        ``on_class``: wrap it in a subclass of the owner's class rather than on the instance.
        """
        original = getattr(type(owner) if on_class else owner, method)  # on the class: takes self
        parent = SECTIONS[section][1]

        def timed(*args: Any, **kwargs: Any) -> Any:
            top = self._stack[-1] if self._stack else None
            if top != parent:
                return original(*args, **kwargs)
            self._stack.append(section)
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                self._stack.pop()
                self.seconds[section] += elapsed
                self.calls[section] += 1
                if parent is not None:
                    self._child_seconds[parent] += elapsed

        if on_class:  # a subclass, so that saving the object pickles no wrapper of its own
            cls = type(owner)
            owner.__class__ = type(cls.__name__, (cls,), {method: timed, "__module__": cls.__module__})
        else:
            setattr(owner, method, timed)

    def report(self) -> dict[str, Any]:
        """Seconds, share of the wall-clock and calls of each section (exclusive of nested ones)."""
        wall = time.perf_counter() - self.started
        rows = {}
        for name, (meaning, _) in SECTIONS.items():
            own = self.seconds[name] - self._child_seconds[name]
            rows[name] = {"seconds": round(own, 3), "share": round(own / wall, 4), "calls": self.calls[name],
                          "what": meaning}  # fmt: skip
        other = wall - sum(row["seconds"] for row in rows.values())
        rows["other"] = {
            "seconds": round(other, 3),
            "share": round(other / wall, 4),
            "calls": 0,
            "what": "SB3's rollout bookkeeping (buffers, tensors, callback dispatch)",
        }
        return {"wall_clock_s": round(wall, 3), "sections": rows}


def profile_run(model: Any, venv: Any, callbacks: Any, profile: Profile) -> None:
    """Wrap the run's env, policy, updates and callbacks so that ``profile`` times them."""
    inner = venv
    while hasattr(inner, "venv"):
        inner = inner.venv
    profile.wrap(venv, "step_wait", "env_wrappers")
    profile.wrap(inner, "step_wait", "env_step")
    # PPO and RecurrentPPO collect through the policy's forward, the off-policy learners through _predict.
    forward = "forward" if type(model).__name__ in ("PPO", "RecurrentPPO") else "_predict"
    profile.wrap(model.policy, forward, "policy_forward")
    profile.wrap(model, "train", "updates", on_class=True)  # the model is saved while it trains
    for callback in callbacks.callbacks:
        section = _callback_section(callback)
        if section:
            profile.wrap(callback, "on_step", section)


def _callback_section(callback: Any) -> str | None:
    name = type(callback).__name__
    for key, section in (("Eval", "evaluation"), ("Checkpoint", "checkpoints"), ("Progress", "progress"),
                         ("Curriculum", "curriculum")):  # fmt: skip
        if key in name:
            return section
    return None


def write_profile(out: Path, profile: Profile, steps: int, threads: dict[str, int]) -> dict[str, Any]:
    """``profile.json`` and ``profile.md`` in the run folder (atomically); return the JSON."""
    report = {**profile.report(), "env_steps": int(steps), "threads": threads}
    write_json_atomic(Path(out) / "profile.json", report)
    write_text_atomic(Path(out) / "profile.md", profile_markdown(report))
    return report


def profile_markdown(report: dict[str, Any]) -> str:
    """The profile as a Markdown table, largest share first."""
    rows = sorted(report["sections"].items(), key=lambda item: -item[1]["seconds"])
    lines = [
        f"# Where the run's {report['wall_clock_s']:.1f} s went",
        "",
        f"{report['env_steps']:,} env steps; threads: learner {report['threads']['learner']}, "
        f"compiled step {report['threads']['step']}.",
        "",
        "| section | seconds | share | calls | what |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| {name} | {row['seconds']:.1f} | {row['share']:.1%} | {row['calls']:,} | {row['what']} |"
              for name, row in rows]  # fmt: skip
    return "\n".join(lines) + "\n"
