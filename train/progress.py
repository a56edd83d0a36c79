"""Training-time callbacks: a progress bar, evaluations at fixed env steps, and their wall-clock log."""

from __future__ import annotations

import io
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from perch_gym.util.atomic_files import write_bytes_atomic, write_csv_atomic

PROGRESS_COLUMNS = ("timesteps", "wall_clock_s", "success_rate", "mean_return", "mean_length")


class WallClockLog(BaseCallback):
    """Run after each EvalCallback evaluation: append its figures and the wall-clock to a CSV.

    The wall-clock counts on from ``elapsed_before`` (a resumed run's time so
    far); ``rows`` are the rows before (a resumed run's, from its checkpoint).
    The file is rewritten atomically each time.
    """

    def __init__(
        self, path: Path, elapsed_before: float = 0.0, rows: list[list[float]] | None = None
    ) -> None:
        super().__init__()
        self.path, self._before, self._start = Path(path), float(elapsed_before), time.perf_counter()
        self.rows: list[list[float]] = [list(map(float, row)) for row in rows or []]
        write_csv_atomic(self.path, PROGRESS_COLUMNS, self.rows)

    def elapsed(self) -> float:
        """Wall-clock seconds of the run, resumed parts included."""
        return self._before + time.perf_counter() - self._start

    def _on_step(self) -> bool:
        evaluation = self.parent
        successes = getattr(evaluation, "_is_success_buffer", [])
        self.rows.append(
            [
                float(self.num_timesteps),
                self.elapsed(),
                float(np.mean(successes)) if successes else float("nan"),
                float(evaluation.last_mean_reward),
                float(np.mean(evaluation.evaluations_length[-1]))
                if evaluation.evaluations_length
                else float("nan"),
            ]
        )
        write_csv_atomic(self.path, PROGRESS_COLUMNS, self.rows)
        return True


class StepEvalCallback(EvalCallback):
    """SB3's ``EvalCallback``, evaluating each time the env steps pass a multiple of ``every``.

    SB3 counts calls of the callback, which restart at 0 in a resumed run;
    env steps carry on, so a resumed run evaluates where the uninterrupted
    one does. ``history`` (from :meth:`history`) restores the evaluations
    before a resume, so that ``evaluations.npz`` keeps them all.
    """

    def __init__(self, eval_env, every: int, history: dict | None = None, **kwargs) -> None:
        super().__init__(eval_env, eval_freq=1, **kwargs)
        self.every, self._restore = max(1, int(every)), history
        self._evaluated = 0

    def _init_callback(self) -> None:
        super()._init_callback()
        self._evaluated = self.model.num_timesteps // self.every
        if self._restore:
            self.evaluations_timesteps = [int(t) for t in self._restore["timesteps"]]
            self.evaluations_results = [list(r) for r in self._restore["results"]]
            self.evaluations_length = [list(n) for n in self._restore["ep_lengths"]]
            self.evaluations_successes = [list(s) for s in self._restore["successes"]]
            self.best_mean_reward = float(self._restore["best_mean_reward"])
            if self.log_path is not None:  # drop the evaluations made after the checkpoint
                self._write_log()

    def _on_step(self) -> bool:
        due = self.num_timesteps // self.every
        self.eval_freq = 1 if due > self._evaluated else 0  # SB3 skips the evaluation when eval_freq is 0
        self._evaluated = max(due, self._evaluated)
        return super()._on_step()

    def _write_log(self) -> None:
        """``evaluations.npz`` as SB3 writes it, atomically."""
        buffer = io.BytesIO()
        extra = {"successes": self.evaluations_successes} if self.evaluations_successes else {}
        np.savez(
            buffer,
            timesteps=np.array(self.evaluations_timesteps, dtype=np.int64),
            results=self.evaluations_results,
            ep_lengths=self.evaluations_length,
            **extra,
        )
        write_bytes_atomic(f"{self.log_path}.npz", buffer.getvalue())

    def history(self) -> dict:
        """The evaluations so far (JSON-able), for a checkpoint."""
        return {
            "timesteps": list(self.evaluations_timesteps),
            "results": [[float(v) for v in r] for r in self.evaluations_results],
            "ep_lengths": [[int(v) for v in n] for n in self.evaluations_length],
            "successes": [[bool(v) for v in s] for s in self.evaluations_successes],
            "best_mean_reward": float(self.best_mean_reward),
        }


class ProgressCallback(BaseCallback):
    """A tqdm bar of env steps; calls ``on_step`` every ``every`` calls (to save the run's state)."""

    def __init__(self, total: int, on_step: Callable[[], None] | None = None, every: int = 1000) -> None:
        super().__init__()
        self.total, self.on_step_hook, self.every = int(total), on_step, int(every)
        self.bar = None

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(
            total=self.total, initial=self.num_timesteps, unit="step", desc="train", dynamic_ncols=True
        )

    def _on_step(self) -> bool:
        self.bar.n = self.num_timesteps
        if self.n_calls % 50 == 0:
            self.bar.refresh()
        if self.on_step_hook and self.n_calls % self.every == 0:
            self.on_step_hook()
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.n = self.num_timesteps
            self.bar.close()


class CriticWarmup(BaseCallback):
    """Freeze the actor (PPO/A2C policy net, action head, log std) for the first ``steps`` env steps.

    A warm-started actor meets a value function that has never seen its task;
    the first updates' advantages are then noise, and they moved an imitated
    policy far from where it was. Only the value function learns until
    ``steps``, from where on everything does.
    """

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = int(steps)
        self.frozen = False

    def _actor_parameters(self):
        policy = self.model.policy
        yield from policy.mlp_extractor.policy_net.parameters()
        yield from policy.action_net.parameters()
        if isinstance(getattr(policy, "log_std", None), th.nn.Parameter):
            yield policy.log_std

    def _set(self, frozen: bool) -> None:
        for parameter in self._actor_parameters():
            parameter.requires_grad_(not frozen)
        self.frozen = frozen

    def _on_rollout_start(self) -> None:
        frozen = self.num_timesteps < self.steps
        if frozen != self.frozen:
            self._set(frozen)

    def _on_step(self) -> bool:
        return True
