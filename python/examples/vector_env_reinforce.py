"""A training loop in numpy on makrl.mpe.vector_env: REINFORCE with a linear softmax policy
on mpe2's `simple` (one agent, go to the landmark), 256 environments stepped together.

    python python/examples/vector_env_reinforce.py [iterations]

Each iteration runs one 25-step episode in every environment (they end together, and the
vector env resets them itself), then takes one policy-gradient step on the batch's
returns-to-go with a mean baseline (settings chosen on seed 0). Prints the mean episode
return, which rises from about −40 (the untrained, uniform policy) to about −10 in 40
iterations.
"""

import sys

import numpy as np

import makrl.mpe


def features(obs: np.ndarray) -> np.ndarray:
    """[velocity, landmark − position, 1]: the landmark direction is what matters."""
    return np.concatenate([obs, np.ones((obs.shape[0], 1), dtype=np.float32)], axis=1)


def train(iterations: int = 60, num_envs: int = 256, seed: int = 0, lr: float = 1.0, verbose: bool = True):
    vec = makrl.mpe.vector_env("simple_v3", num_envs=num_envs, seed=seed)
    (agent,) = vec.agents
    n_actions = vec.single_action_spaces[agent].n
    rng = np.random.default_rng(seed)
    obs, _ = vec.reset()
    w = np.zeros((5, n_actions))
    history = []
    for it in range(iterations):
        feats, acts, rews = [], [], []
        for t in range(25):
            x = features(obs[agent])
            logits = x @ w
            p = np.exp(logits - logits.max(axis=1, keepdims=True))
            p /= p.sum(axis=1, keepdims=True)
            a = (rng.random((num_envs, 1)) > np.cumsum(p, axis=1)).sum(axis=1)
            obs, rew, term, trunc, infos = vec.step({agent: a})
            feats.append((x, p))
            acts.append(a)
            rews.append(rew[agent])
        returns = np.cumsum(np.array(rews)[::-1], axis=0)[::-1]  # returns-to-go, (25, num_envs)
        advantages = returns - returns.mean(axis=1, keepdims=True)
        grad = np.zeros_like(w)
        for (x, p), a, adv in zip(feats, acts, advantages):
            onehot = np.eye(n_actions)[a]
            grad += x.T @ ((onehot - p) * adv[:, None])
        w += lr * grad / (25 * num_envs)
        history.append(float(np.mean(returns[0])))
        if verbose and it % 10 == 0:
            print(f"iteration {it:3d}: mean return {history[-1]:8.3f}")
    return history


if __name__ == "__main__":
    train(int(sys.argv[1]) if len(sys.argv) > 1 else 60)
