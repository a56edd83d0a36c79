"""A behaviour-cloning term for PPO fine-tuning: keep the actor near the scripted pipeline's labels.

PPO fine-tuning of an imitated policy (``perch-gym train --init-from``) lost
success in every setting tried without it: the clipped objective normalises
its advantages, so where the reward hardly separates nearby actions the updates
are noise at full size, and they walk the actor away from what it imitated.
Rajeswaran et al. (RSS 2018, "DAPG") and Nair et al. (ICRA 2018) keep a
demonstration loss beside the policy gradient for this reason.

Here the demonstrations are a ``perch-gym imitate`` run's ``data.npz``: the
states its DAgger rounds visited, each labelled with the pipeline's action.
After every PPO update, :class:`DemonstrationLoss` takes ``batches`` Adam steps
on the (weighted) squared error between the actor's mean action and those
labels, at PPO's current learning rate. Noise in PPO's steps is pulled back
towards the labels after every update; a change that PPO's advantages keep
asking for, update after update, can still build up.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from perch_gym.envs.observation import OBS_SIZE
from perch_gym.sb3.memory import ObservationHistory
from perch_gym.train.action_loss import actor_parameters, perched_weights, weighted_action_error
from perch_gym.util.validation import check_number


def load_demonstrations(
    path: str | Path, perched_weight: float = 1.0, history: int = 1
) -> dict[str, np.ndarray]:
    """Observations, labels and per-state weights from an imitation run's ``data.npz``.

    ``path`` is the file or the run folder that holds it. States with all four
    pads on the plane weigh ``perched_weight``, the rest 1 (as ``perch-gym
    imitate --perched-weight`` fits them). With ``history`` > 1 (a policy that
    reads the last observations, ``perch-gym train --history``) each state's
    observation is stacked with the ones before it in its episode, as the
    policy stacks them in flight; that needs the episode lengths the file keeps.
    """
    path = Path(path)
    file = path / "data.npz" if path.is_dir() else path
    check_number("perched_weight", perched_weight, lo=1e-3, hi=1.0)
    if not file.is_file():
        raise FileNotFoundError(f"demonstrations: no file {file} (a perch-gym imitate run's data.npz)")
    try:
        with np.load(file) as data:
            observations = np.asarray(data["observations"], dtype=np.float32)
            labels = np.clip(np.asarray(data["labels"], dtype=np.float32), -1.0, 1.0)
            lengths = data["episode_lengths"].tolist() if "episode_lengths" in data.files else None
    except (KeyError, ValueError, OSError) as error:
        raise ValueError(f"demonstrations: {file} is not an imitation run's data.npz ({error})") from error
    if len(observations) == 0 or len(observations) != len(labels) or observations.shape[1:] != (OBS_SIZE,):
        raise ValueError(
            f"demonstrations: {file} holds observations of shape {observations.shape} and {len(labels)} "
            f"labels (want one {OBS_SIZE}-value observation per label)"
        )
    weights = perched_weights(observations, perched_weight)
    if history > 1:
        observations = _stacked(file, observations, lengths, history)
    return {"observations": observations, "labels": labels, "weights": weights}


def _stacked(file: Path, observations: np.ndarray, lengths: list[int] | None, history: int) -> np.ndarray:
    """Each state's last ``history`` observations in its episode (the file's ``episode_lengths``)."""
    if lengths is None:
        raise ValueError(
            f"demonstrations: {file} keeps no episode lengths, so its states cannot be stacked "
            f"for --history {history} (an imitation run written since it kept them can be)"
        )
    try:
        return ObservationHistory(history, OBS_SIZE).stack_episodes(observations, lengths)
    except ValueError as error:
        raise ValueError(f"demonstrations: {file}: {error}") from None


class DemonstrationLoss(BaseCallback):
    """After each PPO update, ``batches`` Adam steps of the actor towards the demonstrations' labels.

    The observations are normalised with the training env's current
    ``VecNormalize`` statistics (when it has them) at each step. While the
    actor is frozen (``--critic-warmup``) it takes no steps. The mean loss of
    the last update goes to the logger as ``train/demonstration_loss``.
    """

    def __init__(
        self,
        demonstrations: dict[str, np.ndarray],
        batches: int,
        batch_size: int = 512,
        seed: int = 0,
    ) -> None:
        super().__init__()
        check_number("batches", batches, lo=1, hi=100_000)
        check_number("batch_size", batch_size, lo=1, hi=1_000_000)
        self.data = demonstrations
        self.batches, self.batch_size = int(batches), int(batch_size)
        self.rng = np.random.default_rng(seed)
        self.optimiser: th.optim.Optimizer | None = None
        self.updates_seen = 0
        self.last_loss = float("nan")

    def _actor_parameters(self) -> list[th.nn.Parameter]:
        return actor_parameters(self.model.policy)

    def _on_training_start(self) -> None:
        learning_rate = self.model.policy.optimizer.param_groups[0]["lr"]
        self.optimiser = th.optim.Adam(self._actor_parameters(), lr=learning_rate)
        self.updates_seen = self.model._n_updates

    def _on_rollout_start(self) -> None:
        if self.model._n_updates == self.updates_seen:
            return  # no PPO update since the last call (the first rollout)
        self.updates_seen = self.model._n_updates
        if not all(p.requires_grad for p in self._actor_parameters()):
            return  # the actor is frozen
        self.last_loss = self.step()
        self.logger.record("train/demonstration_loss", self.last_loss)

    def step(self) -> float:
        """Take the ``batches`` Adam steps now; return their mean weighted squared error."""
        policy, env = self.model.policy, self.model.get_env()
        normalise = getattr(env, "normalize_obs", None)
        for group in self.optimiser.param_groups:  # follow PPO's learning-rate schedule
            group["lr"] = policy.optimizer.param_groups[0]["lr"]
        policy.set_training_mode(True)
        total = 0.0
        for _ in range(self.batches):
            index = self.rng.integers(0, len(self.data["observations"]), size=self.batch_size)
            obs = self.data["observations"][index]
            x = th.as_tensor(normalise(obs) if normalise else obs, dtype=th.float32)
            y = th.as_tensor(self.data["labels"][index])
            w = th.as_tensor(self.data["weights"][index])
            loss = weighted_action_error(policy, x, y, w)
            self.optimiser.zero_grad()
            loss.backward()
            self.optimiser.step()
            total += loss.item()
        policy.set_training_mode(False)
        return total / self.batches

    def _on_step(self) -> bool:
        return True
