"""SuperSuit's common wrapper chain for training on MPE (pad observations and actions, then one
vector environment of (environment, agent) rows) on makrl.mpe and on mpe2: the same
observations, rewards and dones, step for step; and makrl's own ``agent_vector_env`` against
the chain on mpe2."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

ss = pytest.importorskip("supersuit")

CASES = [
    ("simple_spread_v3", {}),
    ("simple_spread_v3", {"N": 4, "num_agent_neighbors": 2, "continuous_actions": True}),
    ("simple_adversary_v3", {}),
    ("simple_tag_v3", {"num_good": 2, "num_adversaries": 2, "num_obstacles": 1}),
    ("simple_speaker_listener_v4", {}),
    ("simple_speaker_listener_v4", {"continuous_actions": True}),
    ("simple_world_comm_v3", {}),
    ("collect_treasure_v1", {"num_collectors": 3, "num_deposits": 2, "num_treasures": 3}),
]
ENVS = 3
STEPS = 60  # more than two episodes of 25 steps: the autoresets are compared too


def chain(package: str, name: str, kwargs: dict):
    env = importlib.import_module(f"{package}.{name}").parallel_env(**kwargs)
    env = ss.pad_observations_v0(env)
    env = ss.pad_action_space_v0(env)
    env = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(env, ENVS, num_cpus=0, base_class="gymnasium")


def random_actions(rng, space, rows):
    if hasattr(space, "n"):
        return rng.integers(space.n, size=rows)
    return rng.random((rows,) + space.shape, dtype=np.float32)


def ids(cases):
    return [f"{n}-{'-'.join(f'{k}={v}' for k, v in kw.items())}" for n, kw in cases]


@pytest.mark.parametrize(("name", "kwargs"), CASES, ids=ids(CASES))
def test_the_supersuit_chain_steps_as_on_mpe2(name, kwargs):
    ours, ref = chain("makrl.mpe", name, kwargs), chain("mpe2", name, kwargs)
    assert ours.observation_space == ref.observation_space
    assert ours.action_space == ref.action_space
    oa, _ = ours.reset(seed=11)
    ob, _ = ref.reset(seed=11)
    assert np.array_equal(oa, ob)
    rng = np.random.default_rng(3)
    rows = ob.shape[0]
    for t in range(STEPS):
        actions = random_actions(rng, ref.action_space, rows)
        ra, rb = ours.step(actions), ref.step(actions)
        assert np.array_equal(ra[0], rb[0]), f"t={t}: observations"
        assert np.allclose(ra[1], rb[1], rtol=1e-6, atol=0), f"t={t}: rewards"
        assert np.array_equal(ra[2], rb[2]) and np.array_equal(ra[3], rb[3]), f"t={t}: dones"


@pytest.mark.parametrize(("name", "kwargs"), CASES, ids=ids(CASES))
def test_agent_vector_env_steps_as_the_supersuit_chain_on_mpe2(name, kwargs):
    from makrl.mpe import agent_vector_env

    ours, ref = agent_vector_env(name, ENVS, seed=11, **kwargs), chain("mpe2", name, kwargs)
    assert ours.num_envs == ref.num_envs
    assert ours.single_observation_space == ref.observation_space
    assert ours.single_action_space == ref.action_space
    oa, _ = ours.reset(seed=11)
    ob, _ = ref.reset(seed=11)
    assert oa.shape == ob.shape and np.array_equal(oa, ob)
    rng = np.random.default_rng(3)
    ended = 0
    for t in range(STEPS):
        actions = random_actions(rng, ref.action_space, ob.shape[0])
        oa, rew_a, term_a, trunc_a, info_a = ours.step(actions)
        ob, rew_b, term_b, trunc_b, info_b = ref.step(actions)
        assert np.array_equal(oa, ob), f"t={t}: observations"
        # SuperSuit's rewards are float32
        assert np.array_equal(rew_a.astype(np.float32), rew_b), f"t={t}: rewards"
        assert np.array_equal(term_a, term_b.astype(bool)) and np.array_equal(trunc_a, trunc_b.astype(bool))
        done = term_a | trunc_a
        assert np.array_equal(info_a.get("_final_obs", np.zeros_like(done)), done), f"t={t}: final_obs mask"
        for row in np.flatnonzero(done):
            assert np.array_equal(info_a["final_obs"][row], info_b[row]["terminal_observation"])
            ended += 1
    assert ended > 0


def test_agent_vector_env_is_a_gymnasium_vector_env():
    import gymnasium

    from makrl.mpe import agent_vector_env

    env = agent_vector_env("simple_speaker_listener_v4", 4, seed=0)
    assert isinstance(env, gymnasium.vector.VectorEnv)
    assert env.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8, 11) and obs.dtype == np.float32
    assert env.action_space.shape == (8,)
    # the speaker has 3 actions: 3 and 4 are the no-op, as under SuperSuit's padding
    a = np.array([4, 1] * 4)
    b = np.array([0, 1] * 4)
    first = env.step(a)
    env.reset(seed=0)
    second = env.step(b)
    assert np.array_equal(first[0], second[0])
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(7, dtype=np.int64))
    with pytest.raises(ValueError, match="in 0..5"):
        env.step(np.full(8, 5))


def test_an_unseeded_reset_continues_the_streams_as_supersuit_does():
    from makrl.mpe import agent_vector_env

    ours, ref = agent_vector_env("simple_spread_v3", ENVS, seed=5), chain("mpe2", "simple_spread_v3", {})
    ours.reset(seed=5)
    ref.reset(seed=5)
    second_a, _ = ours.reset()
    second_b, _ = ref.reset()
    assert np.array_equal(second_a, second_b)
    first_again, _ = ours.reset(seed=5)
    assert not np.array_equal(first_again, second_a)
    with pytest.raises(TypeError, match="benchmark_data"):
        agent_vector_env("simple_spread_v3", 2, benchmark_data=True)
