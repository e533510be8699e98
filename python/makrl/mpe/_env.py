"""The PettingZoo environments of ``makrl.mpe`` (one class for every scenario)."""

from __future__ import annotations

import json
import warnings
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from makrl import _native

#: mpe2's frame size (it renders 700 x 700 whatever the display).
FRAME_SIZE = 700


class MpeParallelEnv(ParallelEnv):
    """An mpe2 scenario in PettingZoo's Parallel API, stepped by makrl-mpe in Rust.

    Observations, rewards, terminations and truncations equal mpe2 1.1.1's for the same
    seed and actions (tests/test_mpe2_parity.py). Discrete actions are ints in the agent's
    ``Discrete(n)`` (``move + 5 * word`` for an agent that moves and speaks, as in mpe2);
    continuous ones are float32 vectors in ``Box(0, 1, (k,))``, clipped to the box as mpe2's
    ``ClipOutOfBoundsWrapper`` does.
    """

    metadata: dict[str, Any] = {
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 10,
    }

    def __init__(
        self,
        name: str,
        scenario: dict[str, Any],
        max_cycles: int = 25,
        continuous_actions: bool = False,
        render_mode: str | None = None,
        dynamic_rescaling: bool = True,
        config: dict[str, Any] | None = None,
        benchmark_data: bool = False,
    ) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.metadata = dict(self.metadata, name=name)
        self.render_mode = render_mode
        self.max_cycles = max_cycles
        self.continuous_actions = continuous_actions
        self.dynamic_rescaling = dynamic_rescaling
        self.benchmark_data = benchmark_data
        # simple_crypto's utterances are float32 under continuous actions, as in mpe2
        self._comm_dtype = np.float32 if continuous_actions else np.float64
        if config is None:
            self._native = _native.Env(json.dumps(scenario), max_cycles)
        else:
            self._native = _native.Env.from_config(json.dumps(config))
        self.possible_agents = list(self._native.agent_names())
        self.agents: list[str] = []
        dims = self._native.obs_dims()
        sizes = self._native.action_sizes()
        self._dims = dict(zip(self.possible_agents, dims))
        ends = np.cumsum(dims)
        self._slices = [(a, int(e - d), int(e)) for a, d, e in zip(self.possible_agents, dims, ends)]
        self._discrete_n = [(a, n) for a, (n, _) in zip(self.possible_agents, sizes)]
        self.observation_spaces = {
            a: spaces.Box(low=-np.float32(np.inf), high=+np.float32(np.inf), shape=(d,), dtype=np.float32)
            for a, d in zip(self.possible_agents, dims)
        }
        if continuous_actions:
            self.action_spaces = {
                a: spaces.Box(low=0, high=1, shape=(k,)) for a, (_, k) in zip(self.possible_agents, sizes)
            }
        else:
            self.action_spaces = {a: spaces.Discrete(n) for a, (n, _) in zip(self.possible_agents, sizes)}
        self.state_space = spaces.Box(
            low=-np.float32(np.inf), high=+np.float32(np.inf), shape=(sum(dims),), dtype=np.float32
        )
        self._screen = None
        self._clock = None

    def __getstate__(self) -> dict[str, Any]:
        # pickle and deepcopy: the Rust environment goes as its whole state (``Env.to_bytes``);
        # a display window is not state, so a copy opens its own at its first human render
        state = self.__dict__.copy()
        state["_screen"] = None
        state["_clock"] = None
        return state

    def __copy__(self) -> MpeParallelEnv:
        # an independent environment in the same state (mpe2's shallow copy would share its
        # world with the original, so that stepping one steps both)
        other = object.__new__(type(self))
        other.__dict__.update(self.__getstate__())
        other._native = self._native.__copy__()
        other.agents = list(self.agents)
        return other

    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    def observation_layout(self, agent: str) -> list[tuple[str, int, int]]:
        """What each stretch of ``agent``'s observation holds, in order and covering all of it:
        ``(part, start, length)`` with part one of ``own_velocity``, ``own_position``,
        ``relative_position`` (another body's position minus the agent's), ``other_velocity``
        and ``other`` (colours, communication, flags). The same for every state."""
        return self._native.observation_layout(self.possible_agents.index(agent))

    def _observe(self, i: int) -> np.ndarray:
        return np.frombuffer(self._native.observation(i), dtype=np.float32).copy()

    def _split(self, flat: bytearray) -> dict[str, np.ndarray]:
        values = np.frombuffer(flat, dtype=np.float32)
        return {a: values[lo:hi] for a, lo, hi in self._slices}

    def _observations(self) -> dict[str, np.ndarray]:
        return self._split(self._native.observations())

    def reset(self, seed: int | None = None, options: dict | None = None):
        self._native.reset(seed)
        self.agents = self.possible_agents[:]
        if self.render_mode == "human":
            self.render()
        return self._observations(), {a: {} for a in self.agents}

    def _action(self, agent: str, action: Any):
        space = self.action_spaces[agent]
        if self.continuous_actions:
            a = np.asarray(action, dtype=np.float32)
            if a.shape != space.shape:
                raise ValueError(f"{agent}: expected a continuous action of shape {space.shape}, got {a.shape}")
            if not space.contains(a):
                warnings.warn(f"[makrl] {agent}: action {a} is outside {space}; it is clipped (as mpe2 does)")
                a = np.clip(a, space.low, space.high)
            return a.astype("<f4").tobytes()
        if isinstance(action, (int, np.integer)) and not isinstance(action, bool):
            if 0 <= action < space.n:
                return int(action)
        elif space.contains(action):
            return int(action)
        raise AssertionError(f"{agent}: action {action!r} is not in {space}")

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        if self.continuous_actions:
            native_actions = [self._action(a, actions[a]) for a in self.possible_agents]
        else:
            native_actions = []
            for a, n in self._discrete_n:
                x = actions[a]
                # the common case inline: a Python or numpy integer in range
                if type(x) is int and 0 <= x < n:
                    native_actions.append(x)
                else:
                    native_actions.append(self._action(a, x))
        over, rew, term, trunc, flat = self._native.step_all(native_actions)
        obs = self._split(flat)
        agents = self.possible_agents
        rewards = dict(zip(agents, rew))
        terminations = dict(zip(agents, term))
        truncations = dict(zip(agents, trunc))
        if self.benchmark_data:
            infos = {a: {"benchmark_data": self._benchmark(i)} for i, a in enumerate(agents)}
        else:
            infos = {a: {} for a in agents}
        if over:
            # the episode ends for everyone (guided tag ends it when one agent leaves the
            # arena): the agents that did not end it themselves are truncated
            for a in agents:
                if not (terminations[a] or truncations[a]):
                    truncations[a] = True
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _benchmark(self, i: int) -> Any:
        """Agent ``i``'s ``benchmark_data`` in mpe2's types: numpy floats, Python ints, tuples,
        numpy arrays for simple_crypto, ``{}`` for a scenario without any."""
        value = self._native.benchmark_data(i)
        if value is None:
            return {}
        if isinstance(value, float):
            return np.float64(value)
        if isinstance(value, tuple) and value and isinstance(value[0], list):
            comm, goal = value
            return np.array(comm, dtype=self._comm_dtype), np.array(goal, dtype=np.float64)
        if isinstance(value, tuple):
            return tuple(np.float64(v) if isinstance(v, float) else v for v in value)
        return value

    def state(self) -> np.ndarray:
        return np.concatenate([self._observe(i) for i in range(len(self.possible_agents))])

    def render(self):
        if self.render_mode is None:
            warnings.warn("You are calling render method without specifying any render mode.")
            return None
        frame = np.frombuffer(
            self._native.render_rgb(FRAME_SIZE, FRAME_SIZE, self.dynamic_rescaling), dtype=np.uint8
        ).reshape(FRAME_SIZE, FRAME_SIZE, 3)
        if self.render_mode == "rgb_array":
            return frame.copy()
        import pygame  # human mode only: a window needs pygame and a display

        if self._screen is None:
            pygame.display.init()
            self._screen = pygame.display.set_mode((FRAME_SIZE, FRAME_SIZE))
            self._clock = pygame.time.Clock()
        pygame.surfarray.blit_array(self._screen, np.transpose(frame, (1, 0, 2)))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            self._screen = None


class CurriculumParallelEnv(MpeParallelEnv):
    """An mpe2 scenario with a curriculum (simple_spread, simple_tag): mpe2's stage API.

    With ``curriculum=True``, simple_spread's stage 0 has no collision penalty and stage 1
    restores it (from the next step); simple_tag's stages 0, 1, 2 give the prey 50 %, 75 % and
    100 % of their speed and acceleration (from the next reset). mpe2 1.1.1 documents these
    stages but never leaves stage 0 (its scenarios' stage property stores nothing), so
    ``set_curriculum_stage`` and ``advance_curriculum`` do nothing there; here they do what
    mpe2 documents (docs/ambiguities.md). Without calls, both stay in stage 0 and agree.
    """

    @property
    def curriculum_stage(self) -> int:
        """Current curriculum stage (0-indexed). Only meaningful when curriculum=True."""
        return self._native.curriculum_stage()

    def advance_curriculum(self) -> None:
        """Advance to the next curriculum stage. No-op if already at the final stage."""
        self._native.advance_curriculum()

    def set_curriculum_stage(self, stage: int) -> None:
        """Jump to a specific curriculum stage (0-indexed, clamped to valid range)."""
        if not isinstance(stage, (int, np.integer)) or isinstance(stage, bool):
            raise TypeError(f"stage must be an integer, got {stage!r}")
        self._native.set_curriculum_stage(min(max(int(stage), 0), 1 << 30))


class RawEnv(parallel_to_aec_wrapper):
    """mpe2's ``raw_env``: the AEC form of a parallel environment, whose public attributes
    (the curriculum API, ``benchmark_data``, ``dynamic_rescaling``, …) are reachable on it, as
    they are on mpe2's ``raw_env`` (and through the wrappers of ``env()``, which forward to it)."""

    def __getattr__(self, name: str) -> Any:
        # only called for names the wrapper lacks; private names and ``env`` itself (absent
        # while unpickling) are not forwarded
        if name.startswith("_") or name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)


def aec_functions(parallel_env):
    """The AEC forms of a ``parallel_env`` function: ``env`` (with mpe2's wrappers: clip or
    assert the action bounds, enforce the call order) and ``raw_env`` (no wrappers)."""

    def raw_env(**kwargs: Any):
        return RawEnv(parallel_env(**kwargs))

    def env(**kwargs: Any):
        aec = raw_env(**kwargs)
        if kwargs.get("continuous_actions", False):
            aec = wrappers.ClipOutOfBoundsWrapper(aec)
        else:
            aec = wrappers.AssertOutOfBoundsWrapper(aec)
        return wrappers.OrderEnforcingWrapper(aec)

    return env, raw_env


def make_functions(name: str, scenario_of):
    """``parallel_env``, ``env`` and ``raw_env`` for one scenario module.

    ``scenario_of(**kwargs)`` turns mpe2's scenario keyword arguments into makrl-mpe's
    scenario dict; the common ones (``max_cycles``, ``continuous_actions``, ``render_mode``,
    ``dynamic_rescaling``, ``benchmark_data``) are handled here.
    """

    def parallel_env(
        max_cycles: int = 25,
        continuous_actions: bool = False,
        render_mode: str | None = None,
        dynamic_rescaling: bool = True,
        benchmark_data: bool = False,
        **kwargs: Any,
    ) -> MpeParallelEnv:
        cls = CurriculumParallelEnv if name in ("simple_spread_v3", "simple_tag_v3") else MpeParallelEnv
        return cls(
            name,
            scenario_of(**kwargs),
            max_cycles=max_cycles,
            continuous_actions=continuous_actions,
            render_mode=render_mode,
            dynamic_rescaling=dynamic_rescaling,
            benchmark_data=bool(benchmark_data),
        )

    env, raw_env = aec_functions(parallel_env)
    parallel_env.__doc__ = f"mpe2's ``{name}.parallel_env`` in makrl (keyword arguments as mpe2's)."
    env.__doc__ = f"mpe2's ``{name}.env`` (the AEC form) in makrl."
    raw_env.__doc__ = f"mpe2's ``{name}.raw_env`` in makrl (AEC, no wrappers)."
    return parallel_env, env, raw_env


def guided_tag_functions():
    """``parallel_env``, ``env`` and ``raw_env`` of the paper's guided tag scenarios."""

    def parallel_env(
        variant: str = "2v1",
        core: str = "legacy",
        done_penalty: float = -50.0,
        max_cycles: int | None = None,
        continuous_actions: bool = False,
        render_mode: str | None = None,
        dynamic_rescaling: bool = True,
    ) -> MpeParallelEnv:
        if variant not in ("1v1", "1v2", "2v1"):
            raise ValueError(f"variant must be '1v1', '1v2' or '2v1', got {variant!r}")
        config = {
            "scenario": {"name": "guided_tag", "variant": variant},
            "core": core,
            "max_cycles": max_cycles,
            "done_penalty": float(done_penalty),
            # the paper's DQN scales adversary one-hot actions by 0.9 on the original core
            "adversary_action_scale": 0.9 if core == "legacy" else 1.0,
        }
        return MpeParallelEnv(
            "guided_tag_v0",
            config["scenario"],
            max_cycles=max_cycles or 0,
            continuous_actions=continuous_actions,
            render_mode=render_mode,
            dynamic_rescaling=dynamic_rescaling,
            config=config,
        )

    env, raw_env = aec_functions(parallel_env)
    return parallel_env, env, raw_env
