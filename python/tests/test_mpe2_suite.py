"""mpe2 1.1.1's own test matrix on makrl.mpe: every (scenario, keyword arguments) combination
that mpe2's test suite (test/all_parameter_combs_test.py) runs passes the same PettingZoo
tests here (api, parallel api, seed, parallel seed, max cycles, render, state), and steps
equal to mpe2's own, benchmark data included.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test
from pettingzoo.test.render_test import render_test
from pettingzoo.test.seed_test import parallel_seed_test, seed_test
from pettingzoo.test.state_test import state_test

PO = [
    ("simple_tag_v3", dict(num_good=1, num_adversaries=3, num_obstacles=2, num_agent_neighbors=2,
                           num_landmark_neighbors=1, max_cycles=50)),
    ("simple_tag_v3", dict(num_good=1, num_adversaries=3, num_obstacles=2, num_agent_neighbors=100,
                           num_landmark_neighbors=100, max_cycles=50)),
    ("simple_tag_v3", dict(num_good=2, num_adversaries=4, num_obstacles=3, num_agent_neighbors=2, max_cycles=50)),
    ("simple_tag_v3", dict(num_good=1, num_adversaries=3, num_obstacles=2, num_agent_neighbors=2,
                           num_landmark_neighbors=1, continuous_actions=True, max_cycles=50)),
    ("simple_spread_v3", dict(N=5, num_agent_neighbors=2, num_landmark_neighbors=2, max_cycles=50)),
    ("simple_spread_v3", dict(N=4, num_landmark_neighbors=2, max_cycles=50)),
    ("simple_spread_v3", dict(N=5, num_agent_neighbors=2, num_landmark_neighbors=2, continuous_actions=True,
                              max_cycles=50)),
    ("simple_spread_v3", dict(N=3, num_agent_neighbors=100, num_landmark_neighbors=100, max_cycles=50)),
    ("simple_adversary_v3", dict(N=2, num_agent_neighbors=2, num_landmark_neighbors=1, max_cycles=50)),
    ("simple_adversary_v3", dict(N=3, num_agent_neighbors=2, max_cycles=50)),
]

PARAMETERS = [
    ("collect_treasure_v1", dict(max_cycles=50)),
    ("collect_treasure_v1", dict(num_collectors=4, num_deposits=2, num_treasures=4, max_cycles=50)),
    ("collect_treasure_v1", dict(continuous_actions=True, max_cycles=50)),
    ("collect_treasure_v1", dict(num_collectors=3, num_deposits=1, num_treasures=3, continuous_actions=True,
                                 max_cycles=50)),
    ("simple_v3", dict(max_cycles=50)),
    ("simple_v3", dict(continuous_actions=True, max_cycles=50)),
    ("simple_push_v3", dict(max_cycles=50)),
    ("simple_push_v3", dict(continuous_actions=True, max_cycles=50)),
    ("simple_crypto_v3", dict(max_cycles=50)),
    ("simple_crypto_v3", dict(continuous_actions=True, max_cycles=50)),
    ("simple_speaker_listener_v4", dict(max_cycles=50)),
    ("simple_speaker_listener_v4", dict(continuous_actions=True, max_cycles=50)),
    ("simple_adversary_v3", dict(N=4, max_cycles=50)),
    ("simple_reference_v3", dict(local_ratio=0.2, max_cycles=50)),
    ("simple_formation_v1", dict(max_cycles=50)),
    ("simple_formation_v1", dict(N=3, max_cycles=50)),
    ("simple_formation_v1", dict(N=6, max_cycles=50)),
    ("simple_formation_v1", dict(N=4, continuous_actions=True, max_cycles=50)),
    ("simple_formation_v1", dict(N=4, terminate_on_success=True, max_cycles=50)),
    ("simple_line_v1", dict(max_cycles=50)),
    ("simple_line_v1", dict(N=3, max_cycles=50)),
    ("simple_line_v1", dict(N=6, max_cycles=50)),
    ("simple_line_v1", dict(N=4, continuous_actions=True, max_cycles=50)),
    ("simple_line_v1", dict(N=4, terminate_on_success=True, max_cycles=50)),
    ("simple_spread_v3", dict(N=5, max_cycles=50)),
    ("simple_tag_v3", dict(num_good=5, num_adversaries=10, num_obstacles=4, max_cycles=50)),
    ("simple_tag_v3", dict(num_good=1, num_adversaries=1, num_obstacles=1, max_cycles=50)),
    ("simple_tag_v3", dict(num_good=5, num_adversaries=10, num_obstacles=4, continuous_actions=True,
                           max_cycles=50)),
    ("simple_tag_v3", dict(num_good=1, num_adversaries=1, num_obstacles=1, continuous_actions=True,
                           max_cycles=50)),
    ("simple_world_comm_v3", dict(num_good=5, num_adversaries=10, num_obstacles=4, num_food=3, max_cycles=50)),
    ("simple_world_comm_v3", dict(num_good=1, num_adversaries=1, num_obstacles=1, num_food=1, max_cycles=50)),
    ("simple_world_comm_v3", dict(num_good=5, num_adversaries=10, num_obstacles=4, num_food=3,
                                  continuous_actions=True, max_cycles=50)),
    ("simple_world_comm_v3", dict(num_good=1, num_adversaries=1, num_obstacles=1, num_food=1,
                                  continuous_actions=True, max_cycles=50)),
    ("simple_adversary_v3", dict(N=4, continuous_actions=True, max_cycles=50)),
    ("simple_reference_v3", dict(local_ratio=0.2, continuous_actions=True, max_cycles=50)),
    ("simple_spread_v3", dict(N=5, continuous_actions=True, max_cycles=50)),
]

# the newer keywords mpe2's matrix leaves out: the curriculum, benchmark data, success ends
EXTRA = [
    ("simple_spread_v3", dict(N=4, curriculum=True, benchmark_data=True)),
    ("simple_tag_v3", dict(curriculum=True, terminate_on_success=True, benchmark_data=True)),
    ("simple_tag_v3", dict(num_agent_neighbors=1, num_landmark_neighbors=1, curriculum=True)),
] + [(name, dict(benchmark_data=True, continuous_actions=c)) for c in (False, True) for name in (
    "simple_v3", "simple_adversary_v3", "simple_push_v3", "simple_reference_v3", "simple_speaker_listener_v4",
    "simple_crypto_v3", "simple_world_comm_v3", "collect_treasure_v1", "simple_formation_v1", "simple_line_v1")]


def ours(name):
    return importlib.import_module(f"makrl.mpe.{name}")


def ids(cases):
    return [f"{name}-{'-'.join(f'{k}={v}' for k, v in kw.items())}" for name, kw in cases]


@pytest.mark.parametrize(("name", "kwargs"), PARAMETERS, ids=ids(PARAMETERS))
def test_module(name, kwargs):
    m = ours(name)
    api_test(m.env(**kwargs))
    parallel_api_test(m.parallel_env())
    max_cycles_test(m)
    parallel_seed_test(lambda: m.parallel_env(**kwargs), 500)
    seed_test(lambda: m.env(**kwargs), 500)
    render_test(lambda render_mode: m.env(render_mode=render_mode, **kwargs))
    state_test(m.env(), m.parallel_env())
    # mpe2's matrix runs these two on the defaults only; here on the combination too
    parallel_api_test(m.parallel_env(**kwargs))
    state_test(m.env(**kwargs), m.parallel_env(**kwargs))


@pytest.mark.parametrize(("name", "kwargs"), PO, ids=ids(PO))
def test_partial_observability(name, kwargs):
    m = ours(name)
    api_test(m.env(**kwargs))
    parallel_api_test(m.parallel_env(**kwargs))
    seed_test(lambda: m.env(**kwargs), 500)
    parallel_seed_test(lambda: m.parallel_env(**kwargs), 500)
    state_test(m.env(**kwargs), m.parallel_env(**kwargs))
    env = m.env(**kwargs)
    env.reset(seed=0)
    for agent in env.agents:
        assert env.observe(agent).shape == env.observation_space(agent).shape


def same_info(a, b):
    """mpe2's benchmark data against makrl's, types included (numpy floats, tuples, arrays)."""
    if isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    if isinstance(b, tuple):
        return isinstance(a, tuple) and len(a) == len(b) and all(same_info(x, y) for x, y in zip(a, b))
    if isinstance(b, dict):
        return isinstance(a, dict) and a.keys() == b.keys() and all(same_info(a[k], b[k]) for k in b)
    return type(a) is type(b) and (a == b or (np.isfinite(b) and abs(a - b) <= 1e-15 * max(1.0, abs(b))))


@pytest.mark.parametrize(("name", "kwargs"), PO + PARAMETERS + EXTRA, ids=ids(PO + PARAMETERS + EXTRA))
def test_steps_equal_mpe2(name, kwargs):
    """Three seeded episodes of random actions: observations, spaces, rewards, flags and infos
    as mpe2's (rewards to a few ulps where numpy's SIMD exp / arctan2 round otherwise)."""
    ref_module = importlib.import_module(f"mpe2.{name}")
    a, b = ours(name).parallel_env(**kwargs), ref_module.parallel_env(**kwargs)
    assert a.possible_agents == b.possible_agents
    for agent in b.possible_agents:
        assert a.observation_space(agent) == b.observation_space(agent)
        assert a.action_space(agent) == b.action_space(agent)
    rng = np.random.default_rng(7)
    for seed in range(3):
        oa, ia = a.reset(seed=seed)
        ob, ib = b.reset(seed=seed)
        assert ia == ib
        for agent in b.agents:
            assert np.array_equal(oa[agent], ob[agent])
        while b.agents:
            actions = {agent: b.action_space(agent).sample() if kwargs.get("continuous_actions")
                       else int(rng.integers(b.action_space(agent).n)) for agent in b.agents}
            ra, rb = a.step(actions), b.step(actions)
            for agent in b.possible_agents:
                assert np.array_equal(ra[0][agent], rb[0][agent]), f"observation of {agent}"
                assert abs(ra[1][agent] - rb[1][agent]) <= 1e-15 * max(1.0, abs(rb[1][agent])), f"reward of {agent}"
                assert (ra[2][agent], ra[3][agent]) == (rb[2][agent], rb[3][agent]), f"flags of {agent}"
                assert same_info(ra[4][agent], rb[4][agent]), f"infos of {agent}: {ra[4][agent]} != {rb[4][agent]}"
            assert a.agents == b.agents


@pytest.mark.parametrize("name", ["simple_spread_v3", "simple_tag_v3"])
def test_curriculum_api(name):
    """The stage API of mpe2 on the raw, AEC and parallel forms: advance stops at the last
    stage, set clamps (negative stages to 0), and a copy keeps its stage."""
    import copy
    import pickle

    m = ours(name)
    last = {"simple_spread_v3": 1, "simple_tag_v3": 2}[name]
    for env in (m.parallel_env(curriculum=True), m.env(curriculum=True), m.raw_env(curriculum=True)):
        # as on mpe2's raw_env and through env()'s wrappers, the API is on the environment
        # itself, not only on its .unwrapped
        env.set_curriculum_stage(1)
        assert env.curriculum_stage == 1 == env.unwrapped.curriculum_stage
        env.set_curriculum_stage(0)
        assert env.benchmark_data is False and env.dynamic_rescaling is True
        u = env.unwrapped
        assert u.curriculum_stage == 0
        for k in range(1, last + 3):
            u.advance_curriculum()
            assert u.curriculum_stage == min(k, last)
        u.set_curriculum_stage(-4)
        assert u.curriculum_stage == 0
        u.set_curriculum_stage(10**30)
        assert u.curriculum_stage == last
        assert copy.deepcopy(u).curriculum_stage == last
        assert pickle.loads(pickle.dumps(u)).curriculum_stage == last
        with pytest.raises(TypeError):
            u.set_curriculum_stage(1.5)


def test_curriculum_stages_change_the_rules():
    """simple_spread's stage 0 drops the collision penalty; simple_tag's stage sets the prey's
    speed at the next reset (the goldens hold the exact values; here: that they differ)."""
    def spread_total(seed, stage=None):
        env = ours("simple_spread_v3").parallel_env(N=8, curriculum=stage is not None, local_ratio=1.0)
        env.unwrapped.set_curriculum_stage(stage or 0)
        env.reset(seed=seed)
        total = 0.0
        for _ in range(25):
            _, rew, _, _, _ = env.step({agent: 2 for agent in env.agents})
            total += sum(rew.values())
        return total

    # a seed whose agents touch (with local_ratio = 1 the reward is the collision penalty only)
    seed = next(s for s in range(50) if spread_total(s) < 0.0)
    assert spread_total(seed, stage=0) == 0.0
    assert spread_total(seed, stage=1) == spread_total(seed)
    tag = ours("simple_tag_v3").parallel_env(curriculum=True, num_good=1, num_adversaries=1, num_obstacles=0)
    speeds = []
    for stage in (0, 2):
        tag.unwrapped.set_curriculum_stage(stage)
        tag.reset(seed=0)
        for _ in range(20):
            obs, *_ = tag.step({"adversary_0": 0, "agent_0": 2})
        speeds.append(float(np.hypot(*obs["agent_0"][:2])))
    assert speeds[0] == pytest.approx(0.65, abs=1e-6) and speeds[1] == pytest.approx(1.3, abs=1e-6)


def test_bad_keywords_are_refused_as_mpe2_does():
    m = ours("simple_spread_v3")
    # beyond any scenario's entity count (mpe2 would only pad with zeros): a clear error, not an
    # allocation failure
    for huge in (257, 2**40, 2**64):
        with pytest.raises(ValueError, match="at most 256"):
            m.parallel_env(num_agent_neighbors=huge)
    assert m.parallel_env(N=3, num_agent_neighbors=256).observation_space("agent_0").shape == (4 + 6 + 4 * 256,)
    for bad in (0, -1, 1.5, np.int64(2)):
        with pytest.raises(AssertionError, match="num_agent_neighbors must be a positive integer or None"):
            m.parallel_env(num_agent_neighbors=bad)
        with pytest.raises(AssertionError, match="num_landmark_neighbors"):
            m.parallel_env(num_landmark_neighbors=bad)
