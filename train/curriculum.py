"""A start curriculum: easy inclines and a near start first, the env id's own task last.

A curriculum is a list of stages, each an incline (or range) and a start
distance handed to :meth:`perch_gym.envs.perch.PerchEnv.configure_start` of
every training vehicle. Training moves to the next stage when the success rate
over the last ``window`` finished training episodes reaches ``promote_at``.
The evaluation env is never staged: its success rate is always the target
task's. The schedules for each id are in ``hyperparams/curriculum.yml``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from stable_baselines3.common.callbacks import BaseCallback

from perch_gym.util.atomic_files import write_csv_atomic
from perch_gym.util.validation import check_number

CURRICULUM_FILE = Path(__file__).resolve().parent / "hyperparams" / "curriculum.yml"
STAGE_KEYS = ("incline_deg", "start_distance", "start_attitude", "reset_noise_scale", "randomize")
CURRICULUM_COLUMNS = ("timesteps", "wall_clock_s", "stage", *STAGE_KEYS, "success_rate")
# What a promotion is judged on: the training episodes (stochastic actions) or a
# deterministic evaluation of the current stage's start (the policy as it is evaluated).
PROMOTE_ON = ("training", "evaluation")


@dataclass(frozen=True)
class Curriculum:
    """Stages of the start, and when to move on.

    Args:
        stages: each a dict of :meth:`PerchEnv.configure_start` arguments:
            ``incline_deg`` (a number or [low, high]), ``start_distance`` (m),
            ``start_attitude`` (0 level .. 1 perched), ``reset_noise_scale``,
            ``randomize``; a key a stage leaves out keeps its value from the
            stage before. The last stage is the task trained for.
        promote_at: success rate over the window that moves training to the next stage, in (0, 1].
        window: finished training episodes the rate is taken over, in [1, 100000].
        promote_on: ``"training"``: the rate of the training episodes, whose
            actions carry PPO's noise; ``"evaluation"``: every ``eval_every``
            env steps, ``eval_episodes`` deterministic episodes from the
            current stage's start on a separate batched env (seeds apart from
            training and the evaluation env). Noise that breaks a perch for an
            instant fails a training episode that the policy itself would hold.
        review: the share of training vehicles, in [0, 0.9], that keep flying
            the stages already passed (the last vehicles, the latest passed
            stage first), so that a promotion does not make the policy forget
            what it has learned; 0 moves every vehicle on.

    """

    stages: tuple[dict[str, Any], ...]
    promote_at: float = 0.6
    window: int = 100
    promote_on: str = "training"
    eval_episodes: int = 20
    eval_every: int = 100_000
    review: float = 0.0

    def __post_init__(self) -> None:
        if not self.stages:
            raise ValueError("a curriculum needs at least one stage")
        for i, stage in enumerate(self.stages):
            unknown = sorted(set(stage) - set(STAGE_KEYS))
            if unknown:
                raise ValueError(f"curriculum stage {i} has unknown key(s) {unknown}; allowed: {STAGE_KEYS}")
        check_number("promote_at", self.promote_at, 1e-6, 1.0)
        check_number("window", self.window, 1, 100_000)
        if self.promote_on not in PROMOTE_ON:
            raise ValueError(f"promote_on must be one of {PROMOTE_ON}, got {self.promote_on!r}")
        check_number("eval_episodes", self.eval_episodes, 1, 1000)
        check_number("eval_every", self.eval_every, 1, 10**9)
        check_number("review", self.review, 0.0, 0.9)

    @classmethod
    def from_dict(cls, block: dict[str, Any]) -> Curriculum:
        """From a YAML block ``{stages: [...], promote_at: x, window: n}``."""
        unknown = sorted(set(block) - {"stages", *(f.name for f in fields(cls))})
        if unknown:
            raise ValueError(f"curriculum has unknown key(s) {unknown}")
        return cls(
            stages=tuple(dict(s) for s in block["stages"]),
            promote_at=float(block.get("promote_at", cls.promote_at)),
            window=int(block.get("window", cls.window)),
            promote_on=str(block.get("promote_on", cls.promote_on)),
            eval_episodes=int(block.get("eval_episodes", cls.eval_episodes)),
            eval_every=int(block.get("eval_every", cls.eval_every)),
            review=float(block.get("review", cls.review)),
        )


def load_curriculum(env_id: str, path: Path | None = None) -> Curriculum:
    """The curriculum for ``env_id`` in ``hyperparams/curriculum.yml`` (or ``path``)."""
    path = Path(path or CURRICULUM_FILE)
    blocks = yaml.safe_load(path.read_text())
    if env_id not in blocks:
        raise ValueError(f"{path} has no curriculum for {env_id!r}; it has {sorted(blocks)}")
    return Curriculum.from_dict(blocks[env_id])


class CurriculumCallback(BaseCallback):
    """Stage the training vehicles' start; promote on the training episodes' success rate.

    Each promotion is appended to ``log_path`` (a CSV, rewritten atomically)
    with the run's wall-clock from ``clock`` (seconds, resumed parts
    included); ``stage`` and ``rows`` are what a resumed run starts from.
    """

    def __init__(
        self,
        curriculum: Curriculum,
        log_path: Path,
        clock: Callable[[], float],
        stage: int = 0,
        rows: list[list[Any]] | None = None,
        env_id: str | None = None,
        env_kwargs: dict[str, Any] | None = None,
        eval_seed: int = 0,
        history: int = 1,
    ) -> None:
        super().__init__()
        self.curriculum = curriculum
        self.stage = int(check_number("curriculum stage", stage, 0, len(curriculum.stages) - 1))
        self.log_path = Path(log_path)
        self._results: deque[float] = deque(maxlen=curriculum.window)
        self.success_rate = float("nan")  # over the latest full window (or evaluation) of this stage
        self._clock = clock
        if curriculum.promote_on == "evaluation" and env_id is None:
            raise ValueError("a curriculum with promote_on: evaluation needs the env_id it evaluates on")
        self._env_id, self._env_kwargs = env_id, dict(env_kwargs or {})
        self._eval_seed = int(eval_seed)
        self._history = int(history)  # a policy that reads the last few observations (--history)
        self._last_evaluated = -1
        self._on_stage: set[int] = set()  # the vehicles flying the current stage
        self.rows: list[list[Any]] = [list(row) for row in rows or []]  # a resumed run's rows

    @property
    def final(self) -> bool:
        """Whether training has reached the last stage (the target task)."""
        return self.stage == len(self.curriculum.stages) - 1

    def _stage_start(self, index: int | None = None) -> dict[str, Any]:
        """Stage ``index``'s start (the current one's by default), keys it leaves out carried over."""
        index = self.stage if index is None else index
        stage: dict[str, Any] = {}
        for earlier in self.curriculum.stages[: index + 1]:
            stage.update(earlier)
        return stage

    def review_stages(self, num_envs: int) -> list[int]:
        """The stage each training vehicle flies: the current one, or a passed one for review."""
        reviewing = round(self.curriculum.review * num_envs) if self.stage > 0 else 0
        flying = [self.stage] * (num_envs - reviewing)
        return flying + [self.stage - 1 - (j % self.stage) for j in range(reviewing)]

    def _apply(self, success_rate: float) -> None:
        stage = self._stage_start()
        env = self.training_env
        stages = self.review_stages(env.num_envs)
        for index in sorted(set(stages)):
            vehicles = [i for i, s in enumerate(stages) if s == index]
            env.env_method("configure_start", indices=vehicles, **self._stage_start(index))
        self._on_stage = {i for i, s in enumerate(stages) if s == self.stage}
        self.rows.append(
            [self.num_timesteps, round(self._clock(), 1), self.stage]
            + [stage.get(key) for key in STAGE_KEYS]
            + [success_rate]
        )
        write_csv_atomic(self.log_path, CURRICULUM_COLUMNS, self.rows)

    def _on_training_start(self) -> None:
        self._apply(float("nan"))

    def _on_step(self) -> bool:
        if not self.final:
            judged = self.curriculum.promote_on == "evaluation"
            rate = self._evaluated_rate() if judged else self._training_rate()
            if rate is not None:
                self.success_rate = rate
                self.logger.record("curriculum/success_rate", rate)
                if rate >= self.curriculum.promote_at:
                    self.stage += 1
                    self._results.clear()
                    self.success_rate = float("nan")
                    self._apply(rate)
        self.logger.record("curriculum/stage", self.stage)
        return True

    def _training_rate(self) -> float | None:
        """Success over the last ``window`` finished training episodes, once the window is full."""
        infos = self.locals["infos"]
        for i in np.flatnonzero(self.locals["dones"]):
            if i not in self._on_stage:  # a vehicle reviewing a passed stage
                continue
            self._results.append(float(infos[i].get("is_success", False)))
        if len(self._results) < self.curriculum.window:
            return None
        return float(np.mean(self._results))

    def _evaluated_rate(self) -> float | None:
        """Deterministic success from the current stage's start, every ``eval_every`` env steps."""
        since = self.num_timesteps - self._last_evaluated
        if self._last_evaluated >= 0 and since < self.curriculum.eval_every:
            return None
        self._last_evaluated = self.num_timesteps
        from perch_gym.envs.observation import OBS_SIZE
        from perch_gym.sb3.memory import ObservationHistory
        from perch_gym.train.evaluate import evaluate

        env = self.training_env
        normalise = env.normalize_obs if hasattr(env, "normalize_obs") else (lambda obs: obs)
        model = self.model
        stacker = ObservationHistory(self._history, OBS_SIZE) if self._history > 1 else None

        class _Policy:  # SB3's predict on raw observations, through the training statistics
            @staticmethod
            def predict(obs, state=None, episode_start=None, deterministic=True):
                if stacker is None:
                    return model.predict(normalise(obs), state, episode_start, deterministic)
                stacked, state = stacker.stack(obs, state, episode_start)
                return model.predict(normalise(stacked), None, episode_start, deterministic)[0], state

        kwargs = {**self._env_kwargs, **self._stage_start()}
        result = evaluate(_Policy, self._env_id, self.curriculum.eval_episodes, self._eval_seed, **kwargs)
        self._eval_seed += self.curriculum.eval_episodes  # fresh starts at every evaluation
        return float(result["success_rate"])


__all__ = ["CURRICULUM_FILE", "Curriculum", "CurriculumCallback", "load_curriculum"]
