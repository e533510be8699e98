"""makrl's learners for your own loop: one agent over a discrete action space.

``MakTd(obs_dim, n_actions, preset="principled", seed=0)``, ``MakSr(...)`` and ``Dqn(...,
preset="paper-lineage")`` share one interface::

    agent = MakTd(obs_dim=4, n_actions=2, seed=0)
    a = agent.act(obs)                       # exploration on; act(obs, explore=False) is greedy
    agent.learn(obs, a, reward, next_obs, terminated, truncated)

Presets are the Rust crates' (``principled``, ``principled-lstd``, ``principled-kalman``,
``faithful`` for MAK-TD and MAK-SR; ``paper-lineage`` and ``openai-maddpg`` for DQN). A learner
starts a new episode at the first ``act`` after a ``learn`` with ``terminated or truncated``.
Saving and loading a learner is not available yet.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from makrl import _native


class _Agent:
    family = ""
    default_preset = ""

    def __init__(self, obs_dim: int, n_actions: int, preset: str | None = None, seed: int = 0) -> None:
        self.obs_dim = int(obs_dim)
        self.n_actions = int(n_actions)
        self.preset = preset or self.default_preset
        self.seed = int(seed)
        self._native = _native.Agent(self.family, self.preset, self.obs_dim, self.n_actions, self.seed)

    @classmethod
    def for_spaces(cls, observation_space: Any, action_space: Any, **kwargs: Any) -> "_Agent":
        """A learner for a Gymnasium ``Box`` observation space and ``Discrete`` action space."""
        return cls(int(np.prod(observation_space.shape)), int(action_space.n), **kwargs)

    def act(self, observation: Any, explore: bool = True) -> int:
        """An action for ``observation`` (the exploration rule, or greedy with ``explore=False``)."""
        return self._native.act(np.asarray(observation, dtype=np.float64).ravel().tolist(), explore)

    def learn(self, observation: Any, action: int, reward: float, next_observation: Any,
              terminated: bool, truncated: bool) -> float | None:
        """Learn from one transition; returns the squared TD error when the learner reports it."""
        return self._native.learn(
            np.asarray(observation, dtype=np.float64).ravel().tolist(),
            int(action),
            float(reward),
            np.asarray(next_observation, dtype=np.float64).ravel().tolist(),
            bool(terminated),
            bool(truncated),
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}(obs_dim={self.obs_dim}, n_actions={self.n_actions}, preset={self.preset!r}, seed={self.seed})"


class MakTd(_Agent):
    """MAK-TD (Alg. 1 of Salimibeni et al. 2022) with makrl's presets (default ``principled``)."""

    family = "mak-td"
    default_preset = "principled"


class MakSr(_Agent):
    """MAK-SR (Alg. 2) with makrl's presets (default ``principled``)."""

    family = "mak-sr"
    default_preset = "principled"


class Dqn(_Agent):
    """DQN (default ``paper-lineage``: 2 x 50 ReLU, Adam 1e-3, replay 10^4, batch 128)."""

    family = "dqn"
    default_preset = "paper-lineage"


__all__ = ["Dqn", "MakSr", "MakTd"]
