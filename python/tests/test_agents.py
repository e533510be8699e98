"""makrl.agents: MAK-TD learns CartPole-v1 (python/examples/cartpole_mak_td.py; 150 training
episodes, chosen on seed 0, checked here on seeds 1-3), and every learner keeps the interface."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import load_example

from makrl.agents import Dqn, MakSr, MakTd


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_mak_td_beats_random_on_cartpole(seed):
    greedy, random = load_example("cartpole_mak_td").train_and_evaluate(episodes=150, seed=seed)
    # measured: 95 / 59 / 142 greedy steps against 22 / 23 / 26 for the random policy
    assert greedy >= 2.0 * random, (greedy, random)


@pytest.mark.parametrize("cls", [MakTd, MakSr, Dqn])
def test_interface_and_determinism(cls):
    env = gym.make("CartPole-v1")

    def episode_actions(seed):
        agent = cls.for_spaces(env.observation_space, env.action_space, seed=seed)
        obs, _ = env.reset(seed=0)
        chosen = []
        for _ in range(30):
            a = agent.act(obs)
            assert 0 <= a < 2
            nxt, r, term, trunc, _ = env.step(a)
            agent.learn(obs, a, r, nxt, term, trunc)
            chosen.append(a)
            obs = nxt
            if term or trunc:
                obs, _ = env.reset()
        assert agent.act(obs, explore=False) in (0, 1)
        return chosen

    assert episode_actions(4) == episode_actions(4)
    agent = cls(obs_dim=4, n_actions=2)
    with pytest.raises(ValueError):
        agent.act(np.zeros(3))
    with pytest.raises(ValueError):
        agent.learn(np.zeros(4), 2, 0.0, np.zeros(4), False, False)
    with pytest.raises(ValueError):
        cls(obs_dim=4, n_actions=2, preset="no-such-preset")
