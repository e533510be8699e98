"""makrl.mpe against mpe2 1.1.1 itself: every scenario, discrete and continuous actions,
20 seeds x 100 random steps (episodes of 25 steps, reset without a seed in between).

Observations, terminations and truncations must be identical; rewards too, except where
numpy's SIMD exp / arctan2 round differently from the platform libm (the boundary penalties
of simple_tag / simple_world_comm and simple_formation's angles): there they may differ by at
most 1e-15 × max(1, |reward|) (a few ulps), and we count how often.
"""

import importlib

import numpy as np
import pytest

from makrl.mpe._scenarios import MODULES

NAMES = sorted(MODULES)
SEEDS = range(20)
STEPS = 100


def run_pair(name, continuous, seed):
    ours = importlib.import_module(f"makrl.mpe.{name}").parallel_env(continuous_actions=continuous)
    ref = importlib.import_module(f"mpe2.{name}").parallel_env(continuous_actions=continuous)
    rng = np.random.default_rng(1000 + seed)
    o1, _ = ours.reset(seed=seed)
    o2, _ = ref.reset(seed=seed)
    not_bitwise = 0
    for a in ref.possible_agents:
        assert np.array_equal(o1[a], o2[a]), f"{name} seed {seed}: reset observation of {a}"
        assert o1[a].dtype == o2[a].dtype == np.float32
    for t in range(STEPS):
        if not ref.agents:
            assert not ours.agents
            o1, _ = ours.reset()
            o2, _ = ref.reset()
            for a in ref.possible_agents:
                assert np.array_equal(o1[a], o2[a]), f"{name} seed {seed} t={t}: unseeded reset of {a}"
        actions = {}
        for a in ref.agents:
            space = ref.action_space(a)
            if continuous:
                actions[a] = rng.random(space.shape, dtype=np.float32)
            else:
                actions[a] = int(rng.integers(space.n))
        r1 = ours.step(actions)
        r2 = ref.step(actions)
        for a in ref.possible_agents:
            assert np.array_equal(r1[0][a], r2[0][a]), f"{name} seed {seed} t={t}: observation of {a}"
            tolerance = 1e-15 * max(1.0, abs(r2[1][a]))
            assert abs(r1[1][a] - r2[1][a]) <= tolerance, f"{name} seed {seed} t={t}: reward of {a}"
            not_bitwise += r1[1][a] != r2[1][a]
            assert r1[2][a] == r2[2][a] and r1[3][a] == r2[3][a], f"{name} seed {seed} t={t}: flags of {a}"
        assert ours.agents == ref.agents
    return not_bitwise


def numpy_norm_is_fused():
    """Whether ``np.linalg.norm`` of a 2-vector is ``sqrt(fma(y, y, x*x))`` on this CPU.

    numpy takes the norm through OpenBLAS's ``ddot``, and OpenBLAS (DYNAMIC_ARCH) picks its
    kernel per CPU: the AVX-512 (SkylakeX) kernel fuses the second product into the sum, the
    AVX2 (Haswell / Zen) kernel does not. makrl follows the fused form on every machine, so
    that its own results do not depend on the CPU; mpe2's rewards that go through a norm do.
    For x = 1 + 2^-30, x*x rounds away 2^-60, which the fused form keeps."""
    x = 1.0 + 2.0**-30
    return np.linalg.norm(np.array([x, x])) != np.sqrt(x * x + x * x)


# the scenarios whose rewards take a norm (collect_treasure's distances, the formation and line
# costs): on a CPU whose OpenBLAS kernel does not fuse, their last bits differ from makrl's in
# a few per cent of the rewards (measured on an AVX2 EPYC: 1.4 % of collect_treasure's, 6-7.5 %
# of simple_formation's and simple_line's), within the 1e-15 relative bound all the same
NORM_REWARDS = ("collect_treasure_v1", "simple_formation_v1", "simple_line_v1")


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("continuous", [False, True])
def test_equal_to_mpe2(name, continuous):
    not_bitwise = sum(run_pair(name, continuous, seed) for seed in SEEDS)
    # last-bit reward differences only where numpy's exp / arctan2 enter (module docs):
    # measured, at most 2.4 % of simple_formation's rewards, a few in the tag-like scenarios
    limit = {"simple_formation_v1": 0.05, "simple_tag_v3": 0.01, "simple_world_comm_v3": 0.01}.get(name, 0.0)
    if name in NORM_REWARDS and not numpy_norm_is_fused():
        limit = 0.10
    rewards = len(SEEDS) * STEPS * len(importlib.import_module(f"mpe2.{name}").parallel_env().possible_agents)
    print(f"{name} continuous={continuous}: {not_bitwise} of {rewards} rewards differ in the last bits")
    assert not_bitwise <= limit * rewards, not_bitwise


@pytest.mark.parametrize("name", NAMES)
def test_observation_layout_names_what_mpe2_observes(name):
    """Every relative position of the layout is, in mpe2's own world after a few steps, some
    body's position minus the agent's (or zeros, a body out of sight); the own velocity and
    position are the agent's; the segments tile the observation."""
    ours = importlib.import_module(f"makrl.mpe.{name}").parallel_env()
    ref = importlib.import_module(f"mpe2.{name}").parallel_env()
    ref.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(3):
        obs, *_ = ref.step({a: int(rng.integers(ref.action_space(a).n)) for a in ref.agents})
    world = ref.unwrapped.world
    bodies = [e.state.p_pos for e in world.agents + world.landmarks]
    for agent, body in zip(ref.possible_agents, world.agents):
        layout = ours.observation_layout(agent)
        assert sum(n for _, _, n in layout) == ours.observation_space(agent).shape[0]
        assert [s for _, s, _ in layout] == list(np.cumsum([0] + [n for _, _, n in layout])[:-1])
        o = obs[agent].astype(np.float64)
        for part, start, n in layout:
            v = o[start : start + n]
            if part == "own_velocity":
                assert np.allclose(v, body.state.p_vel, atol=1e-6), (agent, start)
            elif part == "own_position":
                assert np.allclose(v, body.state.p_pos, atol=1e-6), (agent, start)
            elif part == "relative_position":
                assert n == 2
                rel = [p - body.state.p_pos for p in bodies]
                assert not v.any() or any(np.allclose(v, r, atol=1e-6) for r in rel), (agent, start, v)
            elif part == "other_velocity":
                others = [a.state.p_vel for a in world.agents if a is not body]
                assert not v.any() or any(np.allclose(v, u, atol=1e-6) for u in others), (agent, start, v)
            else:
                assert part == "other", part


def test_simple_push_layout():
    env = importlib.import_module("makrl.mpe.simple_push_v3").parallel_env()
    rel = [s for p, s, _ in env.observation_layout("agent_0") if p == "relative_position"]
    assert rel == [2, 7, 9, 17]
    assert env.observation_layout("adversary_0")[0] == ("own_velocity", 0, 2)
