#!/usr/bin/env python3
"""Record mpe2 1.1.1's partially observed observations in states full of distance ties.

Every entity sits on a lattice of step 0.25 (exact in binary), so many distances between an
agent and the entities it may see are exactly equal, and mpe2's nearest-neighbour choice
(``np.argsort`` of the distances, not a stable sort) decides which of the tied ones each
agent sees and in which order. Writes ``crates/mpe/tests/data/mpe2_po_ties.json``; the Rust
test sets each state with ``Env::set_state`` and compares the float32 observations.

    target/venv-mpe2/bin/python tools/golden/record_ties.py
"""

from __future__ import annotations

import importlib
import json
import platform
from pathlib import Path

import numpy as np

CASES = [
    ("simple_spread_v3", {"N": 6, "num_agent_neighbors": 3, "num_landmark_neighbors": 2}),
    ("simple_spread_v3", {"N": 9, "num_agent_neighbors": 4, "num_landmark_neighbors": 5}),
    ("simple_tag_v3", {"num_good": 3, "num_adversaries": 4, "num_obstacles": 4, "num_agent_neighbors": 3,
                       "num_landmark_neighbors": 2}),
    ("simple_adversary_v3", {"N": 5, "num_agent_neighbors": 2, "num_landmark_neighbors": 3}),
]
STATES = 40


def lattice(rng: np.random.Generator, k: int) -> list[list[float]]:
    return [[float(v) for v in rng.integers(-3, 4, 2) * 0.25] for _ in range(k)]


def main() -> None:
    rng = np.random.default_rng(0x7469)
    out = []
    for module, kwargs in CASES:
        env = importlib.import_module(f"mpe2.{module}").raw_env(**kwargs)
        env.reset(seed=0)
        world = env.world
        states = []
        for _ in range(STATES):
            agents = [p + v for p, v in zip(lattice(rng, len(world.agents)), lattice(rng, len(world.agents)))]
            landmarks = lattice(rng, len(world.landmarks))
            for a, s in zip(world.agents, agents):
                a.state.p_pos = np.array(s[:2])
                a.state.p_vel = np.array(s[2:])
            for lm, p in zip(world.landmarks, landmarks):
                lm.state.p_pos = np.array(p)
            goal = None
            if module == "simple_adversary_v3":
                goal = int(rng.integers(len(world.landmarks)))
                for a in world.agents:
                    a.goal_a = world.landmarks[goal]
            obs = {a.name: [float(x) for x in env.observe(a.name)] for a in world.agents}
            states.append({"agents": agents, "landmarks": landmarks, "goal": goal, "obs": obs})
        out.append({"env": module, "kwargs": kwargs, "states": states})
    from importlib.metadata import version

    doc = {"cases": out, "generator": {"mpe2": version("mpe2"), "numpy": np.__version__,
                                        "python": platform.python_version()}}
    path = Path(__file__).resolve().parents[2] / "crates/mpe/tests/data/mpe2_po_ties.json"
    path.write_text(json.dumps(doc, separators=(",", ":")) + "\n", encoding="utf-8")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
