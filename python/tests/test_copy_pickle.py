"""Copying and pickling makrl.mpe environments: ``copy.copy``, ``copy.deepcopy``, ``pickle``
and cloudpickle of ``parallel_env``, ``env`` (AEC, with its wrappers) and ``raw_env``, at any
point of an episode, give environments that continue bit-identically to the original."""

import copy
import pickle

import cloudpickle
import numpy as np
import pytest

import makrl.mpe as mpe

MODULES = [
    "simple_v3",
    "simple_spread_v3",
    "simple_adversary_v3",
    "simple_push_v3",
    "simple_tag_v3",
    "simple_reference_v3",
    "simple_speaker_listener_v4",
    "simple_crypto_v3",
    "simple_world_comm_v3",
    "collect_treasure_v1",
    "simple_formation_v1",
    "simple_line_v1",
    "guided_tag_v0",
]

COPIES = {
    "copy": copy.copy,
    "deepcopy": copy.deepcopy,
    "pickle": lambda e: pickle.loads(pickle.dumps(e)),
    "cloudpickle": lambda e: cloudpickle.loads(cloudpickle.dumps(e)),
}


def make(module, **kwargs):
    kwargs.setdefault("max_cycles", 25)
    if module == "guided_tag_v0":
        kwargs["max_cycles"] = 30
    return getattr(mpe, module).parallel_env(**kwargs)


def joint_action(env, rng):
    return {a: _draw(env.action_space(a), rng) for a in env.agents}


def _draw(space, rng):
    if hasattr(space, "n"):
        return int(rng.integers(space.n))
    return rng.uniform(space.low, space.high).astype(np.float32)


def same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(np.asarray(a[k]), np.asarray(b[k])), k


@pytest.mark.parametrize("how", list(COPIES))
@pytest.mark.parametrize("continuous", [False, True])
@pytest.mark.parametrize("module", MODULES)
def test_a_parallel_env_copy_continues_bit_identically(module, continuous, how):
    env = make(module, continuous_actions=continuous)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(11):
        env.step(joint_action(env, rng))
    other = COPIES[how](env)
    assert other._native is not env._native
    for step in range(40):
        if not env.agents:
            same(env.reset(seed=100 + step)[0], other.reset(seed=100 + step)[0])
            continue
        actions = joint_action(env, rng)
        out_a, out_b = env.step(actions), other.step(actions)
        for x, y in zip(out_a[:4], out_b[:4]):
            same(x, y)
        assert env.agents == other.agents
    assert np.array_equal(env.state(), other.state())


@pytest.mark.parametrize("how", ["deepcopy", "pickle", "cloudpickle"])
@pytest.mark.parametrize("maker", ["env", "raw_env"])
@pytest.mark.parametrize("module", ["simple_spread_v3", "simple_tag_v3", "simple_world_comm_v3", "guided_tag_v0"])
def test_an_aec_env_copy_continues_bit_identically(module, maker, how):
    kwargs = {"max_cycles": 30} if module == "guided_tag_v0" else {"max_cycles": 25}
    env = getattr(getattr(mpe, module), maker)(**kwargs)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(17):
        agent = env.agent_selection
        env.step(None if env.terminations[agent] or env.truncations[agent] else _draw(env.action_space(agent), rng))
    other = COPIES[how](env)
    for _ in range(80):
        if not env.agents:
            break
        agent = env.agent_selection
        assert other.agent_selection == agent
        a, b = env.last(), other.last()
        assert np.array_equal(a[0], b[0]) and a[1:4] == b[1:4]
        action = None if a[2] or a[3] else _draw(env.action_space(agent), rng)
        env.step(action)
        other.step(action)
    assert env.agents == other.agents


def test_a_copy_is_independent_and_a_damaged_state_is_refused():
    env = make("simple_tag_v3")
    env.reset(seed=1)
    other = copy.copy(env)
    rng = np.random.default_rng(2)
    env.step(joint_action(env, rng))
    assert env._native.steps() == 1 and other._native.steps() == 0
    data = env._native.to_bytes()
    with pytest.raises(ValueError):
        type(env._native).from_bytes(data[:-3])
    with pytest.raises(ValueError):
        type(env._native).from_bytes(data.replace(b"makrl-mpe/env", b"makrl-mpe/xyz"))


# mpe2 1.1.1's newer keywords travel with the copy: the partial observability, the curriculum
# and its stage, benchmark data in the infos, render settings
KEYWORDS = [
    ("simple_spread_v3", {"N": 4, "num_agent_neighbors": 2, "curriculum": True, "benchmark_data": True}),
    ("simple_tag_v3", {"num_landmark_neighbors": 1, "curriculum": True, "benchmark_data": True,
                       "render_mode": "rgb_array", "dynamic_rescaling": False}),
    ("simple_adversary_v3", {"num_agent_neighbors": 1, "benchmark_data": True}),
]


@pytest.mark.parametrize("how", list(COPIES))
@pytest.mark.parametrize(("module", "kwargs"), KEYWORDS)
def test_a_copy_keeps_the_keywords_and_the_curriculum_stage(module, kwargs, how):
    env = make(module, **kwargs)
    env.reset(seed=2)
    rng = np.random.default_rng(4)
    for _ in range(7):
        env.step(joint_action(env, rng))
    if kwargs.get("curriculum"):
        env.unwrapped.set_curriculum_stage(1)
    other = COPIES[how](env)
    if kwargs.get("curriculum"):
        assert other.curriculum_stage == 1
    assert other.benchmark_data and other.render_mode == env.render_mode
    for step in range(40):
        if not env.agents:
            same(env.reset()[0], other.reset()[0])
            continue
        actions = joint_action(env, rng)
        out_a, out_b = env.step(actions), other.step(actions)
        for x, y in zip(out_a[:4], out_b[:4]):
            same(x, y)
        assert repr(out_a[4]) == repr(out_b[4])
    if env.render_mode == "rgb_array":
        assert np.array_equal(env.render(), other.render())


@pytest.mark.parametrize("how", list(COPIES))
def test_a_vector_env_copy_continues_bit_identically(how):
    vec = mpe.vector_env("simple_tag_v3", num_envs=9, seed=3, num_agent_neighbors=2, curriculum=True, threads=2)
    vec.reset()
    rng = np.random.default_rng(5)

    def actions():
        return {a: rng.integers(0, vec.single_action_spaces[a].n, vec.num_envs) for a in vec.agents}

    for _ in range(30):  # past the end of the first episodes: auto-resets happened
        vec.step(actions())
    vec.set_curriculum_stage(2)
    other = COPIES[how](vec)
    assert other._native is not vec._native and other.curriculum_stage == 2
    for _ in range(40):
        acts = actions()
        out_a, out_b = vec.step(acts), other.step(acts)
        for x, y in zip(out_a[:4], out_b[:4]):
            same(x, y)
        assert np.array_equal(out_a[4]["_final_observation"], out_b[4]["_final_observation"])
        if "final_observation" in out_a[4]:
            same(out_a[4]["final_observation"], out_b[4]["final_observation"])
    rows = mpe.agent_vector_env("simple_spread_v3", 4, seed=1)
    rows.reset()
    twin = COPIES[how](rows)
    acts = np.arange(12) % 5
    assert np.array_equal(rows.step(acts)[0], twin.step(acts)[0])
