"""makrl-mpe against mpe2 1.1.1 and JaxMARL 0.2.0 on CPU, measured in one run.

simple_spread N = 3, uniform random discrete actions drawn every step, episodes of 25 steps
with resets (auto-resets for the batched ones):

* makrl-mpe: a single `Env` on one thread, and `VecEnv` at B = 64, 256, 1024, 4096
  (crates/mpe/examples/speed.rs, built with --release);
* mpe2 1.1.1: `simple_spread_v3.parallel_env()` stepped with a dict of actions;
* JaxMARL 0.2.0: `jit` of a `lax.scan` over `vmap(env.step)` (its auto-reset included),
  actions from `jax.random.randint` inside the scan, timed after compilation.

Each measurement is repeated `--rounds` times (default 3) and its median reported. The script
creates its venvs under target/ (target/venv-mpe2-bench, target/venv-jaxmarl) from the package
registry if they are missing, then prints a Markdown table with the ratios.

    python3 tools/bench/mpe_side_by_side.py [--seconds 2] [--rounds 3]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import textwrap

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
BATCHES = [64, 256, 1024, 4096]


def venv(name, packages):
    path = os.path.join(ROOT, "target", name)
    python = os.path.join(path, "bin", "python")
    if not os.path.exists(python):
        subprocess.run([sys.executable, "-m", "venv", path], check=True)
        subprocess.run([python, "-m", "pip", "install", "-q", *packages], check=True)
    return python


MPE2_LOOP = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np
    from mpe2 import simple_spread_v3
    seconds = float(sys.argv[1])
    env = simple_spread_v3.parallel_env(N=3, max_cycles=25)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        if not env.agents:
            env.reset()
        acts = rng.integers(0, 5, size=len(env.agents))
        env.step({a: int(x) for a, x in zip(env.agents, acts)})
        steps += 1
    print(json.dumps({"steps_per_s": steps / (time.perf_counter() - start)}))
    """
)

JAXMARL_LOOP = textwrap.dedent(
    """
    import json, sys, time
    import jax, jax.numpy as jnp
    from jaxmarl import make
    seconds, batch = float(sys.argv[1]), int(sys.argv[2])
    env = make("MPE_simple_spread_v3")
    T = 100
    def rollout(key, state):
        def one(carry, _):
            key, state = carry
            key, ka, ks = jax.random.split(key, 3)
            acts = {a: jax.random.randint(jax.random.fold_in(ka, i), (batch,), 0, 5) for i, a in enumerate(env.agents)}
            obs, state, rew, done, info = jax.vmap(env.step)(jax.random.split(ks, batch), state, acts)
            return (key, state), rew[env.agents[0]].sum()
        (key, state), r = jax.lax.scan(one, (key, state), None, length=T)
        return key, state, r.sum()
    rollout = jax.jit(rollout)
    key = jax.random.PRNGKey(0)
    obs, state = jax.vmap(env.reset)(jax.random.split(key, batch))
    key, state, r = rollout(key, state)
    r.block_until_ready()
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        key, state, r = rollout(key, state)
        r.block_until_ready()
        calls += 1
    print(json.dumps({"steps_per_s": calls * T * batch / (time.perf_counter() - start)}))
    """
)


def run_json(cmd):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=ROOT).stdout
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    mpe2 = venv("venv-mpe2-bench", ["mpe2==1.1.1"])
    jaxmarl = venv("venv-jaxmarl", ["jaxmarl==0.2.0"])
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "makrl-mpe", "--example", "speed"], check=True, cwd=ROOT)
    speed = os.path.join(ROOT, "target", "release", "examples", "speed")
    rounds = {"makrl": [], "mpe2": [], "jax": {b: [] for b in BATCHES}}
    for r in range(args.rounds):
        rounds["makrl"].append(run_json([speed, str(args.seconds)]))
        rounds["mpe2"].append(run_json([mpe2, "-c", MPE2_LOOP, str(args.seconds)])[0]["steps_per_s"])
        for b in BATCHES:
            rounds["jax"][b].append(run_json([jaxmarl, "-c", JAXMARL_LOOP, str(args.seconds), str(b)])[0]["steps_per_s"])
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)
    med = statistics.median
    single = med(m[0]["steps_per_s"] for m in rounds["makrl"])
    vec = {b: med(next(x for x in m if x["what"] == "vec_env" and x["num_envs"] == b)["steps_per_s"] for m in rounds["makrl"]) for b in BATCHES}
    threads = {b: next(x for x in rounds["makrl"][0] if x["what"] == "vec_env" and x["num_envs"] == b)["threads"] for b in BATCHES}
    mpe2_rate = med(rounds["mpe2"])
    print(f"simple_spread N=3, random discrete actions, medians of {args.rounds} rounds of {args.seconds} s\n")
    print("| what | B | makrl-mpe (M steps/s) | peer | peer (M steps/s) | ratio |")
    print("|---|---|---|---|---|---|")
    print(f"| single env, one thread | 1 | {single / 1e6:.2f} | mpe2 1.1.1 `parallel_env` | {mpe2_rate / 1e6:.4f} | {single / mpe2_rate:,.0f}× |")
    for b in BATCHES:
        j = med(rounds["jax"][b])
        print(f"| `VecEnv` ({threads[b]} thread{'s' if threads[b] > 1 else ''}) | {b} | {vec[b] / 1e6:.2f} | JaxMARL 0.2.0 CPU `jit(scan(vmap(step)))` | {j / 1e6:.3f} | {vec[b] / j:.1f}× |")


if __name__ == "__main__":
    main()
