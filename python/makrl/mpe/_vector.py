"""``vector_env``: a batch of one scenario's environments, numpy arrays in and out."""

from __future__ import annotations

import json
import warnings
from typing import Any

import gymnasium
import gymnasium.vector.utils
import numpy as np
from gymnasium import spaces

from makrl import _native
from makrl.mpe._scenarios import MODULES


class VectorEnv:
    """``num_envs`` environments of one scenario, stepped together in Rust with the GIL released.

    Per agent: observations ``(num_envs, obs_dim)`` float32, rewards ``(num_envs,)`` float64,
    terminations / truncations ``(num_envs,)`` bool. Environment ``k`` is seeded with
    ``seed + k`` at the first ``reset()`` (the constructor's ``seed``) and at every
    ``reset(seed=...)``; a later ``reset()`` without a seed continues each environment's own
    random stream, as Gymnasium's and PettingZoo's resets do. An environment whose episode ends is reset at once (same-step auto-reset),
    its last observations reported in ``infos["final_observation"]`` (present in the steps where
    some episode ended) and the rows in ``infos["_final_observation"]``.

    Actions: per agent an integer array ``(num_envs,)``, or with ``continuous_actions`` a real
    array ``(num_envs, k)``; any other shape or dtype, NaN, or an index out of range raises
    ``ValueError``, and continuous values outside ``Box(0, 1)`` are clipped with a warning (as
    the Parallel env does). At most 2²⁰ environments and 1024 threads.

    ``threads`` defaults to all cores from 128 environments on (one thread below).
    Each thread keeps its own share of the environments. After a step the helper threads
    spin for ``keep_awake_us`` microseconds (default 1000) before they sleep, so a loop that
    steps again sooner does not wait for them to wake; ``keep_awake_us=0`` lets them sleep
    at once, leaving the cores to other work between steps.
    """

    def __init__(self, name: str, num_envs: int, seed: int | None = 0, max_cycles: int = 25,
                 continuous_actions: bool = False, threads: int | None = None, keep_awake_us: int | None = None,
                 **kwargs: Any) -> None:
        if name not in MODULES:
            raise ValueError(f"unknown scenario {name!r}; one of {sorted(MODULES)}")
        for key in ("benchmark_data", "render_mode", "dynamic_rescaling"):
            if key in kwargs:
                raise TypeError(f"vector_env does not take {key!r}: benchmark data and rendering are the "
                                "Parallel / AEC environments' (makrl.mpe.<scenario>.parallel_env)")
        self.name = name
        self.num_envs = int(num_envs)
        self.continuous_actions = continuous_actions
        if keep_awake_us is not None and int(keep_awake_us) < 0:
            raise ValueError(f"keep_awake_us must be >= 0, got {keep_awake_us}")
        self._native = _native.VecEnv(json.dumps(MODULES[name](**kwargs)), max_cycles, self.num_envs, threads,
                                      None if keep_awake_us is None else int(keep_awake_us))
        self.agents = list(self._native.agent_names())
        dims = self._native.obs_dims()
        sizes = self._native.action_sizes()
        self._dims = dict(zip(self.agents, dims))
        self._act_dims = dict(zip(self.agents, (k for _, k in sizes)))
        self.single_observation_spaces = {
            a: spaces.Box(-np.float32(np.inf), np.float32(np.inf), (d,), np.float32) for a, d in zip(self.agents, dims)
        }
        self.single_action_spaces = {
            a: (spaces.Box(0, 1, (k,)) if continuous_actions else spaces.Discrete(n))
            for a, (n, k) in zip(self.agents, sizes)
        }
        self._seed = seed
        self._seeded = False

    def __copy__(self) -> VectorEnv:
        # an independent batch in the same state (a shallow copy would share the Rust batch)
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__)
        other._native = self._native.__copy__()
        return other

    @property
    def curriculum_stage(self) -> int:
        """The environments' curriculum stage (simple_spread and simple_tag with ``curriculum=True``)."""
        return self._native.curriculum_stage()

    def set_curriculum_stage(self, stage: int) -> None:
        """Put every environment in curriculum stage ``stage`` (clamped to the scenario's stages)."""
        if not isinstance(stage, (int, np.integer)) or isinstance(stage, bool):
            raise TypeError(f"stage must be an integer, got {stage!r}")
        self._native.set_curriculum_stage(min(max(int(stage), 0), 1 << 30))

    def advance_curriculum(self) -> None:
        """Every environment to the next curriculum stage (stay at the last)."""
        self.set_curriculum_stage(self.curriculum_stage + 1)

    def _obs(self, final: bool = False) -> dict[str, np.ndarray]:
        get = self._native.final_observations if final else self._native.observations
        return {a: np.frombuffer(get(i), dtype=np.float32).reshape(self.num_envs, self._dims[a])
                for i, a in enumerate(self.agents)}

    def reset(self, seed: int | None = None):
        """Reset every environment: ``k`` from ``seed + k`` (the constructor's seed at the first
        reset), else each continuing its own stream; returns ``(observations, infos)``."""
        if seed is None and not self._seeded:
            seed = self._seed
        self._native.reset(seed)
        self._seeded = True
        return self._obs(), {}

    def step(self, actions: dict[str, np.ndarray]):
        """Step all environments; ``actions[agent]`` is ``(num_envs,)`` ints or ``(num_envs, k)`` floats."""
        self._send(actions)
        rewards = {a: np.frombuffer(self._native.rewards(i), dtype=np.float64) for i, a in enumerate(self.agents)}
        terms = {a: np.frombuffer(self._native.terminations(i), dtype=np.bool_) for i, a in enumerate(self.agents)}
        truncs = {a: np.frombuffer(self._native.truncations(i), dtype=np.bool_) for i, a in enumerate(self.agents)}
        ended = np.frombuffer(self._native.ended(), dtype=np.bool_)
        infos: dict[str, Any] = {"_final_observation": ended}
        if ended.any():
            # only when an episode ended: copying the final rows costs as much as the observations
            infos["final_observation"] = self._obs(final=True)
        return self._obs(), rewards, terms, truncs, infos

    def _send(self, actions: dict[str, Any]) -> None:
        """Check ``actions`` (per agent) and step the batch with them."""
        buffers = []
        for a in self.agents:
            x = np.asarray(actions[a])
            if self.continuous_actions:
                shape = (self.num_envs, self._act_dims[a])
                # a transposed or flat array of the right size would hand actions to the wrong envs
                if x.shape != shape:
                    raise ValueError(f"{a}: expected actions of shape {shape}, got {x.shape}")
                if not np.issubdtype(x.dtype, np.number) or np.issubdtype(x.dtype, np.complexfloating):
                    raise ValueError(f"{a}: expected real actions, got dtype {x.dtype}")
                x = np.asarray(x, dtype=np.float32)
                if not np.isfinite(x).all():
                    raise ValueError(f"{a}: actions must be finite")
                if x.min(initial=0.0) < 0.0 or x.max(initial=0.0) > 1.0:
                    warnings.warn(f"[makrl] {a}: actions outside Box(0, 1) are clipped (as mpe2 does)")
                    x = np.clip(x, 0.0, 1.0)
                buffers.append(np.ascontiguousarray(x, dtype="<f4").tobytes())
            else:
                if x.shape != (self.num_envs,):
                    raise ValueError(f"{a}: expected actions of shape ({self.num_envs},), got {x.shape}")
                # a float array would be truncated (2.7 → 2) and NaN cast to some integer
                if not np.issubdtype(x.dtype, np.integer):
                    raise ValueError(f"{a}: expected integer actions, got dtype {x.dtype}")
                n = self.single_action_spaces[a].n
                if x.min(initial=0) < 0 or x.max(initial=0) >= n:
                    raise ValueError(f"{a}: actions must be in 0..{n}")
                buffers.append(np.ascontiguousarray(x, dtype="<u4").tobytes())
        self._native.step(buffers, self.continuous_actions)


def vector_env(name: str, num_envs: int = 1024, seed: int | None = 0, **kwargs: Any) -> VectorEnv:
    """``num_envs`` environments of mpe2's scenario ``name`` (e.g. ``"simple_spread_v3"``)."""
    return VectorEnv(name, num_envs, seed=seed, **kwargs)


class AgentVectorEnv(gymnasium.vector.VectorEnv):
    """``vector_env`` as a Gymnasium 1.x vector environment of agents, the form CleanRL-style
    trainers consume (SB3's own ``VecEnv`` API is SuperSuit's ``base_class="stable_baselines3"``
    chain on ``parallel_env``): one row per (environment, agent), ``num_envs * num_agents`` rows in
    environment-major order (row ``k * num_agents + i`` is agent ``i`` of environment ``k``),
    the layout SuperSuit's ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` give.

    * Observations: float32 rows of the longest observation, shorter ones zero-padded at the
      end (SuperSuit's ``pad_observations_v0``).
    * Actions: ``Discrete(max n)`` (an index beyond an agent's own space is the no-op 0) or
      ``Box(0, 1, (max k,))`` (an agent reads the first entries of its row), as SuperSuit's
      ``pad_action_space_v0``.
    * Rewards float64, terminations and truncations bool, one per row.
    * Gymnasium's same-step autoreset (``metadata["autoreset_mode"]``): an environment whose
      episode ends is reset at once; its rows' last observations are in ``infos["final_obs"]``
      (an object array, ``None`` in the other rows) and ``infos["_final_obs"]`` marks them.
      ``final_info`` is empty: the environments' infos are empty.

    Environment ``k`` is seeded with ``seed + k``, as in ``vector_env`` (an unseeded reset
    after the first continues the streams); the steps equal SuperSuit's chain on mpe2
    (python/tests/test_supersuit.py). Where it is stricter than that chain: NaN continuous
    actions and discrete actions beyond the padded ``Discrete(max n)`` raise ``ValueError``
    (SuperSuit passes NaN on and maps any index beyond an agent's space to 0), and ``seed`` is
    one integer (not Gymnasium's list of seeds).
    """

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP}

    def __init__(self, name: str, num_envs: int, seed: int | None = 0, **kwargs: Any) -> None:
        self.env = VectorEnv(name, num_envs, seed=seed, **kwargs)
        agents = self.env.agents
        self.agents = list(agents)
        self.num_agents = len(agents)
        self.num_envs = self.env.num_envs * self.num_agents
        self._obs_dims = [self.env._dims[a] for a in agents]
        width = max(self._obs_dims)
        self.single_observation_space = spaces.Box(-np.float32(np.inf), np.float32(np.inf), (width,), np.float32)
        self.continuous_actions = self.env.continuous_actions
        own = [self.env.single_action_spaces[a] for a in agents]
        if self.continuous_actions:
            self._act_dims = [s.shape[0] for s in own]
            self.single_action_space = spaces.Box(0.0, 1.0, (max(self._act_dims),), np.float32)
        else:
            self._act_n = np.array([s.n for s in own])
            self.single_action_space = spaces.Discrete(int(self._act_n.max()))
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def __copy__(self) -> AgentVectorEnv:
        # an independent batch in the same state
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__)
        other.env = self.env.__copy__()
        return other

    def _rows_now(self, final: bool = False) -> np.ndarray:
        native = self.env._native.agent_rows(self.single_observation_space.shape[0], final)
        return np.frombuffer(native, dtype=np.float32).reshape(self.num_envs, -1)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset every environment (``k`` from ``seed + k``); returns ``(observations, {})``."""
        self.env.reset(seed=seed)
        return self._rows_now(), {}

    def step(self, actions):
        """Step with one action per row: ``(num_envs * num_agents,)`` indices or
        ``(num_envs * num_agents, max k)`` reals."""
        b, n = self.env.num_envs, self.num_agents
        x = np.asarray(actions)
        if self.continuous_actions:
            if x.shape != (self.num_envs, self.single_action_space.shape[0]):
                raise ValueError(f"expected actions of shape {(self.num_envs, self.single_action_space.shape[0])}, "
                                 f"got {x.shape}")
            x = x.reshape(b, n, -1)
            per_agent = {a: x[:, i, : self._act_dims[i]] for i, a in enumerate(self.agents)}
        else:
            if x.shape != (self.num_envs,):
                raise ValueError(f"expected actions of shape ({self.num_envs},), got {x.shape}")
            if not np.issubdtype(x.dtype, np.integer):
                raise ValueError(f"expected integer actions, got dtype {x.dtype}")
            if x.min(initial=0) < 0 or x.max(initial=0) >= self.single_action_space.n:
                raise ValueError(f"actions must be in 0..{self.single_action_space.n}")
            x = x.reshape(b, n)
            # an index beyond an agent's own space is the no-op, as SuperSuit pads it
            x = np.where(x < self._act_n[None, :], x, 0)
            per_agent = {a: x[:, i] for i, a in enumerate(self.agents)}
        self.env._send(per_agent)
        native = self.env._native

        def rows(get, dtype) -> np.ndarray:
            # per-agent vectors interleaved into environment-major rows
            return np.stack([np.frombuffer(get(i), dtype=dtype) for i in range(n)], axis=1).reshape(-1)

        rewards = rows(native.rewards, np.float64)
        terms, truncs = rows(native.terminations, np.bool_), rows(native.truncations, np.bool_)
        out_infos: dict[str, Any] = {}
        ended = np.repeat(np.frombuffer(native.ended(), dtype=np.bool_), n)
        if ended.any():
            final = self._rows_now(final=True)
            final_obs = np.full(self.num_envs, None, dtype=object)
            rows_ended = np.flatnonzero(ended)
            # one view per ended row, built in C (a Python loop costs ~0.3 µs a row)
            final_obs[rows_ended] = np.fromiter(final[rows_ended], dtype=object, count=len(rows_ended))
            out_infos = {"final_obs": final_obs, "_final_obs": ended, "final_info": {}, "_final_info": ended}
        return self._rows_now(), rewards, terms, truncs, out_infos

    @property
    def curriculum_stage(self) -> int:
        """The environments' curriculum stage (``VectorEnv.curriculum_stage``)."""
        return self.env.curriculum_stage

    def set_curriculum_stage(self, stage: int) -> None:
        """Every environment's curriculum stage (``VectorEnv.set_curriculum_stage``)."""
        self.env.set_curriculum_stage(stage)

    def advance_curriculum(self) -> None:
        """Every environment to the next curriculum stage (``VectorEnv.advance_curriculum``)."""
        self.env.advance_curriculum()


def agent_vector_env(name: str, num_envs: int = 256, seed: int | None = 0, **kwargs: Any) -> AgentVectorEnv:
    """``num_envs`` environments of mpe2's scenario ``name`` as one batch of
    ``num_envs * num_agents`` rows for single-agent-style trainers ([`AgentVectorEnv`])."""
    return AgentVectorEnv(name, num_envs, seed=seed, **kwargs)
