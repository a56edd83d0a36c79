"""Training-time callbacks: a progress bar, and the wall-clock log of every evaluation."""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from perch_gym.results import write_csv_atomic

PROGRESS_COLUMNS = ("timesteps", "wall_clock_s", "success_rate", "mean_return", "mean_length")


class WallClockLog(BaseCallback):
    """Run after each EvalCallback evaluation: append its figures and the wall-clock to a CSV.

    The wall-clock counts on from ``elapsed_before`` (a resumed run's time so
    far); the file is rewritten atomically each time.
    """

    def __init__(self, path: Path, elapsed_before: float = 0.0) -> None:
        super().__init__()
        self.path, self._before, self._start = Path(path), float(elapsed_before), time.perf_counter()
        self.rows: list[list[float]] = []
        if self.path.is_file():  # a resumed run keeps its history
            with self.path.open() as handle:
                self.rows = [[float(v) for v in row.values()] for row in csv.DictReader(handle)]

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
