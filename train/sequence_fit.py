"""Fitting a recurrent actor (sb3-contrib ``RecurrentPPO``) to labelled episodes.

``perch-gym imitate --student lstm`` fits the mean action of a
``RecurrentPPO`` actor (features, LSTM, MLP, action head) to the pipeline's
labels by truncated back-propagation through time: each batch of whole
episodes is run forward from a fresh memory, as the policy flies them, in
windows of ``window`` steps; the loss of a window is back-propagated within
it and the optimiser steps, and the LSTM's state goes on into the next
window with its gradient cut.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from perch_gym.train.action_loss import perched_weights


def recurrent_actor_parameters(policy: Any) -> list[Any]:
    """The parameters of a recurrent policy's mean action: the actor's LSTM, policy net and action head."""
    return (
        list(policy.lstm_actor.parameters())
        + list(policy.mlp_extractor.policy_net.parameters())
        + list(policy.action_net.parameters())
    )


def actor_means(policy: Any, observations: Any, lstm_state: tuple[Any, Any]) -> tuple[Any, tuple[Any, Any]]:
    """The mean actions of ``(time, episodes, obs)`` normalised observations, and the LSTM state after them.

    The same path as ``RecurrentActorCriticPolicy.get_distribution``, for many
    steps at once (no episode starts inside: each column is one episode).
    """
    steps, episodes = observations.shape[:2]
    features = policy.extract_features(
        observations.reshape(steps * episodes, -1), policy.pi_features_extractor
    )
    output, lstm_state = policy.lstm_actor(features.reshape(steps, episodes, -1), lstm_state)
    latent = policy.mlp_extractor.forward_actor(output.reshape(steps * episodes, -1))
    return policy.action_net(latent).reshape(steps, episodes, -1), lstm_state


def padded_batch(
    episodes: list[tuple[np.ndarray, np.ndarray, np.ndarray]], normalise: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observations, labels and weights of a few episodes as ``(time, episodes, ...)``, zero-padded.

    The padding's weight is 0: it adds nothing to the loss.
    """
    length = max(len(obs) for obs, _, _ in episodes)
    x = np.zeros((length, len(episodes), episodes[0][0].shape[1]), dtype=np.float32)
    y = np.zeros((length, len(episodes), episodes[0][1].shape[1]), dtype=np.float32)
    w = np.zeros((length, len(episodes)), dtype=np.float32)
    for j, (obs, labels, weights) in enumerate(episodes):
        x[: len(obs), j] = normalise(obs)
        y[: len(obs), j] = np.clip(labels, -1.0, 1.0)  # the env clips its actions
        w[: len(obs), j] = weights
    return x, y, w


def fit_recurrent_actor(
    model: Any,
    normalise: Any,
    episodes: list[tuple[np.ndarray, np.ndarray]],
    *,
    epochs: int,
    batch_episodes: int,
    window: int,
    learning_rate: float,
    perched_weight: float,
    seed: int,
) -> float:
    """Fit the recurrent actor's mean action to each episode's labels; return the last epoch's mean loss.

    Args:
        model: a ``RecurrentPPO``.
        normalise: raw observations to the policy's input (the run's fixed statistics).
        episodes: ``(observations, labels)`` of each episode, in flight order.
        epochs: passes over the episodes.
        batch_episodes: episodes per batch.
        window: steps per back-propagation window.
        learning_rate: Adam's.
        perched_weight: the weight of states on four pads (others 1), as the MLP fit weighs them.
        seed: the order of the episodes.

    """
    import torch

    policy = model.policy
    rng = np.random.default_rng(int(seed))
    weighted = [(obs, labels, perched_weights(obs, perched_weight)) for obs, labels in episodes]
    optimiser = torch.optim.Adam(recurrent_actor_parameters(policy), lr=learning_rate)
    layers, _, hidden = policy.lstm_hidden_state_shape
    policy.set_training_mode(True)
    loss_sum = weight_sum = 0.0
    for _ in range(epochs):
        loss_sum = weight_sum = 0.0
        order = rng.permutation(len(weighted))
        for start in range(0, len(order), batch_episodes):
            x, y, w = (
                torch.as_tensor(a)
                for a in padded_batch([weighted[k] for k in order[start : start + batch_episodes]], normalise)
            )
            state = (torch.zeros(layers, x.shape[1], hidden), torch.zeros(layers, x.shape[1], hidden))
            for t in range(0, len(x), window):
                means, state = actor_means(policy, x[t : t + window], state)
                squared = torch.mean((means - y[t : t + window]) ** 2, dim=2)
                total = torch.sum(w[t : t + window] * squared)
                mass = float(w[t : t + window].sum())
                if mass > 0.0:
                    optimiser.zero_grad()
                    (total / mass).backward()
                    torch.nn.utils.clip_grad_norm_(recurrent_actor_parameters(policy), 1.0)
                    optimiser.step()
                state = (state[0].detach(), state[1].detach())
                loss_sum, weight_sum = loss_sum + float(total.detach()), weight_sum + mass
    policy.set_training_mode(False)
    return loss_sum / max(weight_sum, 1e-12)


__all__ = ["actor_means", "fit_recurrent_actor", "padded_batch", "recurrent_actor_parameters"]
