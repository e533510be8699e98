"""Where a ``vector_env`` step's time goes from Python (docs/benchmarks.md, the Python table):
the native step alone, called back to back, against the same step inside the wrapper, and the
wrapper's own parts. Run in the venv that ``cargo xtask python-test`` builds:

    target/venv-py/bin/python tools/bench/vector_env_profile.py
"""

import time

import numpy as np

import makrl.mpe


def per_call_us(f, n=5000):
    f()
    start = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - start) / n * 1e6


def main():
    for threads in (1, 2):
        vec = makrl.mpe.vector_env("simple_spread_v3", num_envs=1024, seed=0, threads=threads)
        vec.reset()
        rng = np.random.default_rng(1)
        acts = {a: rng.integers(0, 5, size=1024) for a in vec.agents}
        buffers = [np.ascontiguousarray(acts[a], dtype="<u4").tobytes() for a in vec.agents]

        def checks_and_conversion():
            out = []
            for a in vec.agents:
                x = np.asarray(acts[a])
                n = vec.single_action_spaces[a].n
                if x.min(initial=0) < 0 or x.max(initial=0) >= n:
                    raise ValueError(a)
                out.append(np.ascontiguousarray(x, dtype="<u4").tobytes())
            return out

        def flags():
            return [np.frombuffer(get(i), dtype=dt) for i in range(len(vec.agents))
                    for get, dt in ((vec._native.rewards, np.float64), (vec._native.terminations, np.bool_),
                                    (vec._native.truncations, np.bool_))]

        rows = [
            ("native step alone, back to back", per_call_us(lambda: vec._native.step(buffers, False))),
            ("the step inside the wrapper", per_call_us(lambda: vec.step(acts))),
            ("wrapper: action checks and conversion", per_call_us(checks_and_conversion)),
            ("wrapper: observations", per_call_us(vec._obs)),
            ("wrapper: rewards and flags", per_call_us(flags)),
        ]
        for what, us in rows:
            print(f"threads {threads}: {what}: {us:.1f} µs")


if __name__ == "__main__":
    main()
