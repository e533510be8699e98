"""The cost of ``makrl.mpe.agent_vector_env`` (one row per environment and agent, padded
observations, Gymnasium's same-step autoreset) over the bare ``vector_env`` it wraps, in one
run: the same scenario and batch, random discrete actions from numpy every step, both
alternated in rounds so that the machine's drift falls on both.

    target/venv-py/bin/python tools/bench/agent_vector_env_cost.py [--envs 1024] [--rounds 7] [--max-cycles 25]
"""

import argparse
import statistics
import time

import numpy as np

from makrl.mpe import agent_vector_env, vector_env


def rate(step, make_actions, steps):
    actions = [make_actions() for _ in range(16)]
    for k in range(50):
        step(actions[k % 16])
    start = time.perf_counter()
    for k in range(steps):
        step(actions[k % 16])
    return steps / (time.perf_counter() - start)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--name", default="simple_spread_v3")
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--max-cycles", type=int, default=25,
                    help="episode length (25: every environment ends and resets every 25 steps)")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    bare = vector_env(args.name, args.envs, seed=0, max_cycles=args.max_cycles)
    bare.reset()
    rows = agent_vector_env(args.name, args.envs, seed=0, max_cycles=args.max_cycles)
    rows.reset()
    n = rows.single_action_space.n

    def bare_actions():
        return {a: rng.integers(0, bare.single_action_spaces[a].n, args.envs) for a in bare.agents}

    def row_actions():
        return rng.integers(0, n, rows.num_envs)

    bare_rates, row_rates = [], []
    for _ in range(args.rounds):
        bare_rates.append(rate(bare.step, bare_actions, args.steps))
        row_rates.append(rate(rows.step, row_actions, args.steps))
    b, r = statistics.median(bare_rates), statistics.median(row_rates)
    print(f"{args.name}, {args.envs} environments, max_cycles {args.max_cycles}, "
          f"median of {args.rounds} rounds of {args.steps} steps")
    print(f"vector_env        {b * args.envs / 1e6:7.2f} M env-steps/s ({1e6 / b:8.1f} us per batch step)")
    print(f"agent_vector_env  {r * args.envs / 1e6:7.2f} M env-steps/s ({1e6 / r:8.1f} us per batch step)")
    print(f"cost of the adapter: {(1 / r - 1 / b) * 1e6:.1f} us per batch step, rate ratio {r / b:.3f}")


if __name__ == "__main__":
    main()
