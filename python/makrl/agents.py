"""makrl's learners for your own loop: one agent over a discrete action space.

``MakTd(obs_dim, n_actions, preset="principled", seed=0)``, ``MakSr(...)`` and ``Dqn(...,
preset="paper-lineage")`` share one interface::

    agent = MakTd(obs_dim=4, n_actions=2, seed=0)
    a = agent.act(obs)                       # exploration on; act(obs, explore=False) is greedy
    agent.learn(obs, a, reward, next_obs, terminated, truncated)

Presets are the Rust crates' (``principled``, ``principled-lstd``, ``principled-kalman``,
``principled-fourier``, ``principled-torso`` for MAK-TD and MAK-SR; ``paper-lineage`` and ``openai-maddpg`` for DQN).
``principled-fourier`` reads the observation as consecutive 2-D vectors, the first the agent's
own velocity (bounds ±2), the others positions relative to it (±2.5). ``faithful`` is refused
here: the paper's action rule simulates every action in the environment, a lookahead your own
loop does not offer (``makrl.run`` runs it on a scenario file). A learner
starts a new episode at the first ``act`` after a ``learn`` with ``terminated or truncated``.

``agent.save(path)`` writes the learner's whole state (filters, MMAE bank, RBF banks, networks,
optimiser moments, replay memory, exploration state, random streams) as a makrl snapshot, and
``makrl.agents.load(path)`` (or ``MakTd.load(path)``) gives back an agent that acts and learns
bit-identically to the saved one. Agents also pickle (``copy.deepcopy``, ``multiprocessing``)
through the same snapshot. ``head -2 <file>`` shows what a snapshot holds.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

import numpy as np

from makrl import _native


_OWN_FIELDS = frozenset({"obs_dim", "n_actions", "preset", "seed", "_native"})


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

    def to_bytes(self) -> bytes:
        """The agent's whole state as a makrl snapshot."""
        return self._native.to_bytes()

    @classmethod
    def from_bytes(cls, data: bytes) -> "_Agent":
        """An agent from :meth:`to_bytes`; raises ``ValueError`` on a damaged snapshot, one of
        another kind or layout version, or (called on a subclass) one of another family."""
        native = _native.Agent.from_bytes(bytes(data))
        family, preset, obs_dim, n_actions, seed = native.describe()
        kind = _FAMILIES[family]
        if cls is _Agent:
            cls = kind
        elif not issubclass(cls, kind):
            raise ValueError(f"the snapshot holds a {kind.__name__} agent, not {cls.__name__}")
        agent = cls.__new__(cls)
        agent.obs_dim, agent.n_actions, agent.preset, agent.seed = obs_dim, n_actions, preset, seed
        agent._native = native
        return agent

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the snapshot to ``path`` atomically (a temporary file in the same folder, then
        a rename): a crash never leaves a half-written file there."""
        path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=os.path.basename(path) + ".", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(self.to_bytes())
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
            # the rename is durable once the folder is
            if hasattr(os, "O_DIRECTORY"):
                dir_fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
                try:
                    os.fsync(dir_fd)
                finally:
                    os.close(dir_fd)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "_Agent":
        """The agent saved at ``path`` (see :meth:`from_bytes`)."""
        with open(path, "rb") as f:
            data = f.read()
        try:
            return cls.from_bytes(data)
        except ValueError as e:
            raise ValueError(f"{os.fspath(path)}: {e}") from None

    def __getstate__(self) -> tuple[bytes, dict[str, Any]]:
        # the learner through its snapshot, and whatever else a subclass keeps
        extra = {k: v for k, v in self.__dict__.items() if k not in _OWN_FIELDS}
        return self.to_bytes(), extra

    def __setstate__(self, state: tuple[bytes, dict[str, Any]]) -> None:
        data, extra = state
        other = type(self).from_bytes(data)
        self.__dict__.update(other.__dict__)
        self.__dict__.update(extra)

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


_FAMILIES: dict[str, type[_Agent]] = {"mak-td": MakTd, "mak-sr": MakSr, "dqn": Dqn}


def load(path: str | os.PathLike[str]) -> _Agent:
    """The agent (of whichever family) saved at ``path`` with :meth:`MakTd.save` and the like."""
    return _Agent.load(path)


__all__ = ["Dqn", "MakSr", "MakTd", "load"]
