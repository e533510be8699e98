"""makrl.mpe.vector_env equals independent environments, with same-step auto-reset."""

import numpy as np
import pytest

import makrl.mpe
from makrl.mpe import simple_spread_v3, simple_world_comm_v3


@pytest.mark.parametrize("continuous", [False, True])
@pytest.mark.parametrize("threads, keep_awake_us", [(1, None), (2, None), (2, 0)])
def test_vector_env_equals_single_envs(continuous, threads, keep_awake_us):
    # 70 environments: on two threads, shards of 64 and 6
    B = 70
    vec = makrl.mpe.vector_env("simple_world_comm_v3", num_envs=B, seed=5, max_cycles=10,
                               continuous_actions=continuous, threads=threads, keep_awake_us=keep_awake_us)
    singles = [simple_world_comm_v3.parallel_env(max_cycles=10, continuous_actions=continuous) for _ in range(B)]
    obs, _ = vec.reset()
    for k, e in enumerate(singles):
        o, _ = e.reset(seed=5 + k)
        for a in vec.agents:
            assert np.array_equal(obs[a][k], o[a])
    rng = np.random.default_rng(0)
    for t in range(25):
        if continuous:
            acts = {a: rng.random((B, vec.single_action_spaces[a].shape[0]), dtype=np.float32) for a in vec.agents}
        else:
            acts = {a: rng.integers(0, vec.single_action_spaces[a].n, size=B) for a in vec.agents}
        obs, rew, term, trunc, infos = vec.step(acts)
        for k, e in enumerate(singles):
            o, r, te, tr, _ = e.step({a: acts[a][k] if continuous else int(acts[a][k]) for a in vec.agents})
            for a in vec.agents:
                assert rew[a][k] == r[a] and term[a][k] == te[a] and trunc[a][k] == tr[a]
            assert infos["_final_observation"][k] == (not e.agents)
            if not e.agents:
                for a in vec.agents:
                    assert np.array_equal(infos["final_observation"][a][k], o[a])
                o, _ = e.reset()
            elif not infos["_final_observation"].any():
                assert "final_observation" not in infos
            for a in vec.agents:
                assert np.array_equal(obs[a][k], o[a]), (t, k, a)


def test_vector_env_shapes_and_errors():
    vec = makrl.mpe.vector_env("simple_spread_v3", num_envs=16, seed=0)
    obs, _ = vec.reset()
    assert obs["agent_0"].shape == (16, 18) and obs["agent_0"].dtype == np.float32
    with pytest.raises(ValueError):
        vec.step({a: np.full(16, 7) for a in vec.agents})
    # the native accessors refuse an agent index that does not exist (no panic)
    for get in ("observations", "final_observations", "rewards", "terminations", "truncations"):
        with pytest.raises(ValueError, match="3 agents"):
            getattr(vec._native, get)(3)
    # float indices would be truncated, NaN cast to some integer
    with pytest.raises(ValueError, match="integer"):
        vec.step({a: np.full(16, 2.7) for a in vec.agents})
    with pytest.raises(ValueError):
        makrl.mpe.vector_env("no_such_env", num_envs=2)
    cont = makrl.mpe.vector_env("simple_spread_v3", num_envs=4, seed=0, continuous_actions=True)
    cont.reset()
    ok = {a: np.full((4, 5), 0.5, dtype=np.float32) for a in cont.agents}
    # a transposed or flat array of the right size would hand actions to the wrong environments
    for bad in (np.full((5, 4), 0.5), np.full(20, 0.5)):
        with pytest.raises(ValueError, match="shape"):
            cont.step({**ok, "agent_0": bad})
    with pytest.raises(ValueError, match="finite"):
        cont.step({**ok, "agent_0": np.full((4, 5), np.nan)})
    with pytest.warns(UserWarning, match="clipped"):
        cont.step({**ok, "agent_0": np.full((4, 5), 1.5)})
    # the clipped step is the step of the clipped actions
    twin = makrl.mpe.vector_env("simple_spread_v3", num_envs=4, seed=0, continuous_actions=True)
    twin.reset()
    other, *_ = twin.step({**ok, "agent_0": np.ones((4, 5), dtype=np.float32)})
    mine = cont._obs()
    assert all(np.array_equal(mine[a], other[a]) for a in cont.agents)
    with pytest.raises(ValueError, match="keep_awake_us"):
        makrl.mpe.vector_env("simple_spread_v3", num_envs=2, keep_awake_us=-1)
    assert simple_spread_v3.parallel_env().metadata["name"] == "simple_spread_v3"
