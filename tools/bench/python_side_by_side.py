"""The makrl Python package against mpe2 1.1.1, same loops, one run.

* PettingZoo Parallel API, one environment: ``makrl.mpe.simple_spread_v3.parallel_env()``
  and ``mpe2.simple_spread_v3.parallel_env()`` stepped by the same loop (a dict of random
  discrete actions per step, reset when the episode ends);
* ``makrl.mpe.vector_env("simple_spread_v3", num_envs=1024)`` with random numpy actions.

Run in the venv that ``cargo xtask python-test`` builds (it holds the makrl wheel and mpe2):

    cargo xtask python-test && target/venv-py/bin/python tools/bench/python_side_by_side.py
"""

import argparse
import statistics
import time

import numpy as np


def parallel_loop(make, seconds):
    env = make()
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    agents = list(env.possible_agents)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        if not env.agents:
            env.reset()
        acts = rng.integers(0, 5, size=len(agents))
        env.step({a: int(x) for a, x in zip(agents, acts)})
        steps += 1
    return steps / (time.perf_counter() - start)


def vector_loop(num_envs, seconds):
    import makrl.mpe

    vec = makrl.mpe.vector_env("simple_spread_v3", num_envs=num_envs, seed=0)
    vec.reset()
    rng = np.random.default_rng(1)
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        vec.step({a: rng.integers(0, 5, size=num_envs) for a in vec.agents})
        calls += 1
    return calls * num_envs / (time.perf_counter() - start)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    import mpe2.simple_spread_v3
    import makrl.mpe.simple_spread_v3

    rows = {"makrl": [], "mpe2": [], "vec": []}
    for _ in range(args.rounds):
        rows["makrl"].append(parallel_loop(makrl.mpe.simple_spread_v3.parallel_env, args.seconds))
        rows["mpe2"].append(parallel_loop(mpe2.simple_spread_v3.parallel_env, args.seconds))
        rows["vec"].append(vector_loop(1024, args.seconds))
    m = {k: statistics.median(v) for k, v in rows.items()}
    print(f"simple_spread N=3, random discrete actions, medians of {args.rounds} rounds of {args.seconds} s\n")
    print("| loop | makrl (k steps/s) | mpe2 1.1.1 (k steps/s) | ratio |")
    print("|---|---|---|---|")
    print(f"| PettingZoo `parallel_env`, one env | {m['makrl'] / 1e3:.1f} | {m['mpe2'] / 1e3:.2f} | {m['makrl'] / m['mpe2']:.1f}× |")
    print(f"| `vector_env`, 1024 envs (numpy actions in, arrays out) | {m['vec'] / 1e3:.0f} | {m['mpe2'] / 1e3:.2f} (one env) | {m['vec'] / m['mpe2']:.0f}× |")


if __name__ == "__main__":
    main()
