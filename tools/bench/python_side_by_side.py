"""The makrl Python package against mpe2 1.1.1, same loops, one run.

* PettingZoo Parallel API, one environment: ``makrl.mpe.simple_spread_v3.parallel_env()``
  and ``mpe2.simple_spread_v3.parallel_env()`` stepped by the same loop (a dict of random
  discrete actions per step, reset when the episode ends);
* ``makrl.mpe.vector_env("simple_spread_v3", num_envs=1024)`` with random numpy actions,
  against JaxMARL 0.2.0's MPE on CPU at the same batch, ``jit(vmap(env.step))`` called once per
  step with numpy actions and its observations handed to numpy every step (both sides pay for
  the hand-off); JaxMARL runs from target/venv-jaxmarl (created from PyPI if missing);
* the same ``vector_env`` against VMAS 1.5.2's ``simple_spread`` on CPU (torch, all cores) at
  the same batch: random discrete actions from numpy every step, observations handed to numpy
  every step, finished environments reset (all at once when all are done, as they are every 25
  steps here, else one by one with ``reset_at``). VMAS runs from target/venv-vmas (created from
  PyPI if missing; torch from PyPI is a 5 GB install). Its discrete spread has 9 actions (with
  diagonals) and 14-value observations, so this compares the cost of a step of each library's
  own spread, not bit-equal tasks.

Run in the venv that ``cargo xtask python-test`` builds (it holds the makrl wheel and mpe2):

    cargo xtask python-test && target/venv-py/bin/python tools/bench/python_side_by_side.py
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import textwrap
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


JAXMARL_STEP_LOOP = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np
    import jax, jax.numpy as jnp
    from jaxmarl import make
    seconds, batch = float(sys.argv[1]), int(sys.argv[2])
    env = make("MPE_simple_spread_v3")
    step = jax.jit(jax.vmap(env.step))
    key = jax.random.PRNGKey(0)
    obs, state = jax.vmap(env.reset)(jax.random.split(key, batch))
    rng = np.random.default_rng(1)
    def one(state, key):
        acts = {a: jnp.asarray(rng.integers(0, 5, size=batch)) for a in env.agents}
        key, sub = jax.random.split(key)
        obs, state, rew, done, info = step(jax.random.split(sub, batch), state, acts)
        host = {a: np.asarray(obs[a]) for a in env.agents}
        return state, key, host
    state, key, _ = one(state, key)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        state, key, _ = one(state, key)
        steps += 1
    print(json.dumps({"steps_per_s": steps * batch / (time.perf_counter() - start)}))
    """
)


VMAS_STEP_LOOP = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np
    import torch, vmas
    seconds, batch = float(sys.argv[1]), int(sys.argv[2])
    env = vmas.make_env(scenario="simple_spread", num_envs=batch, device="cpu", continuous_actions=False,
                        n_agents=3, seed=0, max_steps=25)
    env.reset()
    n_actions = [space.n for space in env.action_space]
    rng = np.random.default_rng(1)
    def one():
        acts = [torch.from_numpy(rng.integers(0, n, size=(batch, 1))) for n in n_actions]
        obs, rews, dones, info = env.step(acts)
        host = [o.numpy() for o in obs]
        if bool(dones.all()):
            env.reset()
        elif bool(dones.any()):
            for i in torch.nonzero(dones).flatten().tolist():
                env.reset_at(i)
        return host
    one()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        one()
        steps += 1
    print(json.dumps({"steps_per_s": steps * batch / (time.perf_counter() - start), "threads": torch.get_num_threads()}))
    """
)


def peer_loop(venv, requirement, program, seconds, batch):
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
    python = os.path.join(root, "target", venv, "bin", "python")
    if not os.path.exists(python):
        subprocess.run([sys.executable, "-m", "venv", os.path.dirname(os.path.dirname(python))], check=True)
        subprocess.run([python, "-m", "pip", "install", "-q", requirement], check=True)
    out = subprocess.run([python, "-c", program, str(seconds), str(batch)], check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])["steps_per_s"]


def jaxmarl_step_loop(seconds, batch):
    return peer_loop("venv-jaxmarl", "jaxmarl==0.2.0", JAXMARL_STEP_LOOP, seconds, batch)


def vmas_step_loop(seconds, batch):
    return peer_loop("venv-vmas", "vmas==1.5.2", VMAS_STEP_LOOP, seconds, batch)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    import mpe2.simple_spread_v3
    import makrl.mpe.simple_spread_v3

    rows = {"makrl": [], "mpe2": [], "vec": [], "jax": [], "vmas": []}
    for _ in range(args.rounds):
        rows["makrl"].append(parallel_loop(makrl.mpe.simple_spread_v3.parallel_env, args.seconds))
        rows["mpe2"].append(parallel_loop(mpe2.simple_spread_v3.parallel_env, args.seconds))
        rows["vec"].append(vector_loop(1024, args.seconds))
        rows["jax"].append(jaxmarl_step_loop(args.seconds, 1024))
        rows["vmas"].append(vmas_step_loop(args.seconds, 1024))
    m = {k: statistics.median(v) for k, v in rows.items()}
    print(f"simple_spread N=3, random discrete actions, medians of {args.rounds} rounds of {args.seconds} s\n")
    print("| loop | makrl (k steps/s) | peer | peer (k steps/s) | ratio |")
    print("|---|---|---|---|---|")
    print(f"| PettingZoo `parallel_env`, one env | {m['makrl'] / 1e3:.1f} | mpe2 1.1.1, same loop | {m['mpe2'] / 1e3:.2f} | {m['makrl'] / m['mpe2']:.1f}× |")
    print(f"| `vector_env`, 1024 envs, numpy in and out every step | {m['vec'] / 1e3:.0f} | JaxMARL 0.2.0 CPU `jit(vmap(step))`, numpy in and out every step | {m['jax'] / 1e3:.0f} | {m['vec'] / m['jax']:.1f}× |")
    print(f"| `vector_env`, 1024 envs, numpy in and out every step | {m['vec'] / 1e3:.0f} | VMAS 1.5.2 CPU (torch), numpy in and out every step | {m['vmas'] / 1e3:.0f} | {m['vec'] / m['vmas']:.1f}× |")
    print(f"| `vector_env`, 1024 envs | {m['vec'] / 1e3:.0f} | mpe2 1.1.1, one env | {m['mpe2'] / 1e3:.2f} | {m['vec'] / m['mpe2']:.0f}× |")


if __name__ == "__main__":
    main()
