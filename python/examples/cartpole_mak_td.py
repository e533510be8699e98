"""MAK-TD on Gymnasium's CartPole-v1 (the pure-Python one), with makrl.agents.

    python python/examples/cartpole_mak_td.py [episodes] [seed]

Trains for `episodes` episodes, then plays 20 greedy episodes and prints their mean length
beside a uniformly random policy's (about 22 steps).
"""

import sys

import gymnasium as gym
import numpy as np

from makrl.agents import MakTd


def run(agent, env, episodes, seed, learn=True, explore=True):
    lengths = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        steps, done = 0, False
        while not done:
            a = agent.act(obs, explore=explore) if agent is not None else int(env.action_space.sample())
            nxt, r, term, trunc, _ = env.step(a)
            if learn and agent is not None:
                agent.learn(obs, a, r, nxt, term, trunc)
            obs, done, steps = nxt, term or trunc, steps + 1
        lengths.append(steps)
    return lengths


def train_and_evaluate(episodes=150, seed=0, preset="principled"):
    env = gym.make("CartPole-v1")
    env.action_space.seed(seed)
    agent = MakTd.for_spaces(env.observation_space, env.action_space, preset=preset, seed=seed)
    run(agent, env, episodes, seed=1000 * seed)
    greedy = run(agent, env, 20, seed=10_000 + seed, learn=False, explore=False)
    random = run(None, env, 20, seed=10_000 + seed, learn=False)
    return float(np.mean(greedy)), float(np.mean(random))


if __name__ == "__main__":
    episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 150
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    greedy, random = train_and_evaluate(episodes, seed)
    print(f"MAK-TD greedy: {greedy:.1f} steps per episode; random policy: {random:.1f}")
