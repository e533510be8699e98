#!/usr/bin/env python3
"""Record golden trajectories from mpe2 1.1.1 for the makrl Rust port.

Every output file holds two consecutive episodes of one parallel environment:
episode 1 begins with ``reset(seed=seed)`` and episode 2 with a plain
``reset()``, so the second episode exercises the continuation of the env's own
random stream.  For every step we store the joint action that was fed in and
everything that came back (observations, rewards, termination and truncation
flags) together with the full physical world state and the scenario's hidden
variables.

Action choice uses a separate numpy Generator, so nothing here touches the
environment's RNG.  The Rust tests only read the recorded actions; they never
need to reproduce the policy.

See tools/golden/README.md for the file format.
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np

SCHEMA_VERSION = 2
# Fixed salt mixed into every policy seed; changing it changes all actions.
POLICY_SALT = 0x6D616B72  # "makr"
STICKY_PROB = 0.6
SEEDS = (0, 1, 2)
# Default (repository) selection, to keep tests/golden/mpe2 at roughly 6-7 MB.
# The complete matrix (every case, both modes, seeds 0, 1, 2) is about 13 MB
# and is produced with --full.
CONTINUOUS_SEEDS = (0, 1)
# Cases whose files are > 200 KB each (many agents, long observations) are
# recorded for seed 0 only, in every mode they support.
HEAVY_CASES = frozenset(
    {
        "collect_treasure_default",
        "simple_world_comm_default",
        "collect_treasure_greedy",
        "simple_world_comm_greedy",
    }
)

# (case name, mpe2 module, kwargs, modes, policy).  The position in this list
# is the "case index" used for the policy seed, so only append new cases.
DISCRETE = False
CONTINUOUS = True
BOTH = (DISCRETE, CONTINUOUS)
CASES: list[tuple[str, str, dict[str, Any], tuple[bool, ...], str]] = [
    ("simple", "simple_v3", {}, BOTH, "sticky"),
    ("simple_spread_N3", "simple_spread_v3", {"N": 3, "local_ratio": 0.5}, BOTH, "sticky"),
    ("simple_adversary_N2", "simple_adversary_v3", {"N": 2}, BOTH, "sticky"),
    ("simple_push", "simple_push_v3", {}, BOTH, "sticky"),
    (
        "simple_tag_default",
        "simple_tag_v3",
        {"num_good": 1, "num_adversaries": 3, "num_obstacles": 2},
        BOTH,
        "sticky",
    ),
    ("simple_reference", "simple_reference_v3", {"local_ratio": 0.5}, BOTH, "sticky"),
    ("simple_speaker_listener", "simple_speaker_listener_v4", {}, BOTH, "sticky"),
    ("simple_crypto", "simple_crypto_v3", {}, BOTH, "sticky"),
    (
        "simple_world_comm_default",
        "simple_world_comm_v3",
        {"num_good": 2, "num_adversaries": 4, "num_obstacles": 1, "num_food": 2, "num_forests": 2},
        BOTH,
        "sticky",
    ),
    (
        "collect_treasure_default",
        "collect_treasure_v1",
        {"num_collectors": 6, "num_deposits": 2, "num_treasures": 6},
        BOTH,
        "sticky",
    ),
    ("simple_formation_N4", "simple_formation_v1", {"N": 4}, BOTH, "sticky"),
    ("simple_line_N4", "simple_line_v1", {"N": 4}, BOTH, "sticky"),
    # ---- greedy, discrete-only cases that make rare events happen ----
    (
        "simple_tag_terminate",
        "simple_tag_v3",
        {
            "num_good": 1,
            "num_adversaries": 2,
            "num_obstacles": 0,
            "terminate_on_success": True,
            "max_cycles": 50,
        },
        (DISCRETE,),
        "greedy",
    ),
    (
        "simple_spread_terminate",
        "simple_spread_v3",
        {"N": 2, "local_ratio": 0.5, "terminate_on_success": True, "max_cycles": 60},
        (DISCRETE,),
        "greedy",
    ),
    (
        "collect_treasure_greedy",
        "collect_treasure_v1",
        {"num_collectors": 3, "num_deposits": 2, "num_treasures": 3, "max_cycles": 60},
        (DISCRETE,),
        "greedy",
    ),
    ("simple_world_comm_greedy", "simple_world_comm_v3", {}, (DISCRETE,), "greedy"),
]

# mpe2 1.1.1's newer keywords. A sixth entry holds options: "seeds" replaces the default
# selection, and "stages" lists curriculum calls as (episode, t, stage): before step t of
# episode `episode` (t = 0: before its reset) call set_curriculum_stage(stage). The cases
# with stages are recorded with mpe2's stage property repaired (see fixed_stage_property):
# unrepaired, mpe2 1.1.1 never leaves stage 0.
PO = "num_agent_neighbors", "num_landmark_neighbors"
FEW = {"seeds": (0, 1)}
ONE = {"seeds": (0,)}
CASES += [
    ("simple_spread_po", "simple_spread_v3", {"N": 4, PO[0]: 2, PO[1]: 3}, BOTH, "sticky", FEW),
    ("simple_spread_po_excess", "simple_spread_v3", {"N": 3, PO[0]: 5, PO[1]: 1}, (DISCRETE,), "sticky", FEW),
    (
        "simple_tag_po",
        "simple_tag_v3",
        {"num_good": 2, "num_adversaries": 3, "num_obstacles": 2, PO[0]: 2, PO[1]: 1},
        BOTH,
        "sticky",
        FEW,
    ),
    (
        "simple_tag_po_excess",
        "simple_tag_v3",
        {"num_good": 1, "num_adversaries": 2, "num_obstacles": 1, PO[0]: 4, PO[1]: 3},
        (DISCRETE,),
        "sticky",
        FEW,
    ),
    ("simple_tag_po_agents", "simple_tag_v3", {PO[0]: 1}, (DISCRETE,), "sticky", ONE),
    ("simple_adversary_po", "simple_adversary_v3", {"N": 3, PO[0]: 1, PO[1]: 2}, BOTH, "sticky", FEW),
    ("simple_adversary_po_excess", "simple_adversary_v3", {"N": 2, PO[0]: 3, PO[1]: 5}, (DISCRETE,), "sticky", FEW),
    ("simple_adversary_po_landmarks", "simple_adversary_v3", {PO[1]: 1}, (DISCRETE,), "sticky", ONE),
    # mpe2 as it is: the stage stays 0 (spread without the collision penalty, tag's prey at
    # half speed)
    ("simple_spread_curriculum", "simple_spread_v3", {"N": 4, "curriculum": True}, (DISCRETE,), "sticky", FEW),
    ("simple_tag_curriculum", "simple_tag_v3", {"curriculum": True}, (DISCRETE,), "sticky", FEW),
    # the stages as documented: spread's stage 1 restores the collision penalty at once; tag's
    # stages act at the next reset
    (
        "simple_spread_curriculum_stages",
        "simple_spread_v3",
        {"N": 4, "curriculum": True},
        (DISCRETE,),
        "sticky",
        {"seeds": (0, 1), "stages": [(0, 12, 1), (1, 0, 0), (1, 5, 7)]},
    ),
    (
        "simple_tag_curriculum_stages",
        "simple_tag_v3",
        {"curriculum": True},
        (DISCRETE,),
        "sticky",
        {"seeds": (0, 1), "stages": [(0, 10, 1), (1, 3, 2)]},
    ),
    (
        "simple_tag_curriculum_last",
        "simple_tag_v3",
        {"num_good": 2, "curriculum": True, "terminate_on_success": True},
        (DISCRETE,),
        "sticky",
        {"seeds": (0,), "stages": [(0, 0, 2), (1, 0, -3)]},
    ),
    (
        "simple_tag_curriculum_off",
        "simple_tag_v3",
        {},
        (DISCRETE,),
        "sticky",
        {"seeds": (0,), "stages": [(0, 0, 0), (1, 0, 1)]},
    ),
    (
        "simple_spread_curriculum_off",
        "simple_spread_v3",
        {},
        (DISCRETE,),
        "sticky",
        {"seeds": (0,), "stages": [(0, 0, 0)]},
    ),
]
# benchmark_data for every scenario (in each file's infos)
BENCHMARK_CASES = [
    ("simple", "simple_v3", {}),
    ("simple_spread", "simple_spread_v3", {"N": 3}),
    ("simple_adversary", "simple_adversary_v3", {"N": 2}),
    ("simple_push", "simple_push_v3", {}),
    ("simple_tag", "simple_tag_v3", {}),
    ("simple_reference", "simple_reference_v3", {}),
    ("simple_speaker_listener", "simple_speaker_listener_v4", {}),
    ("simple_crypto", "simple_crypto_v3", {}),
    ("simple_world_comm", "simple_world_comm_v3", {}),
    ("collect_treasure", "collect_treasure_v1", {"num_collectors": 3, "num_deposits": 2, "num_treasures": 3}),
    ("simple_formation", "simple_formation_v1", {}),
    ("simple_line", "simple_line_v1", {}),
]
for _name, _module, _kwargs in BENCHMARK_CASES:
    _modes = BOTH if _module in ("simple_crypto_v3", "simple_spread_v3") else (DISCRETE,)
    CASES.append((f"{_name}_benchmark", _module, dict(_kwargs, benchmark_data=True), _modes, "sticky", ONE))
# the tag benchmark with contacts: predators steer to the prey
CASES.append(
    (
        "simple_tag_benchmark_greedy",
        "simple_tag_v3",
        {"num_good": 1, "num_adversaries": 3, "num_obstacles": 0, "benchmark_data": True, "max_cycles": 40},
        (DISCRETE,),
        "greedy",
        ONE,
    )
)


# --------------------------------------------------------------------------
# JSON helpers: every number is converted to a Python float (float64) so that
# json writes repr(), which round-trips bit-exactly.  float32 inputs widen
# exactly.
# --------------------------------------------------------------------------


def fl(x: Any) -> float:
    return float(x)


def vec(a: Any) -> list[float]:
    return [float(v) for v in np.asarray(a).reshape(-1)]


# --------------------------------------------------------------------------
# World state
# --------------------------------------------------------------------------


def index_of(items: list[Any], obj: Any) -> int:
    for i, it in enumerate(items):
        if it is obj:
            return i
    raise LookupError("object not found by identity")


def hidden_state(module: str, env: Any) -> dict[str, Any]:
    world = env.world
    lms = world.landmarks
    if module == "collect_treasure_v1":
        return {
            "holding": [None if a.holding is None else int(a.holding) for a in world.agents],
            "alive": [bool(lm.alive) for lm in lms],
            "type": [int(lm.type) for lm in lms],
        }
    if module == "simple_reference_v3":
        return {"goal_b": [index_of(lms, a.goal_b) for a in world.agents]}
    if module == "simple_speaker_listener_v4":
        return {"goal_b": index_of(lms, world.agents[0].goal_b)}
    if module == "simple_crypto_v3":
        key = world.agents[2].key  # alice holds the key (a landmark's color array)
        key_idx = next(i for i, lm in enumerate(lms) if lm.color is key)
        return {"goal": index_of(lms, world.agents[0].goal_a), "key": key_idx}
    if module in ("simple_adversary_v3", "simple_push_v3"):
        return {"goal": index_of(lms, world.agents[0].goal_a)}
    if module == "simple_line_v1":
        # Ideal line slots drawn at reset (landmark 0 + i * sep * direction).
        return {"expected_positions": [vec(p) for p in env.scenario._expected_positions]}
    return {}


def world_state(module: str, env: Any) -> dict[str, Any]:
    world = env.world
    return {
        "agents": [
            {"p_pos": vec(a.state.p_pos), "p_vel": vec(a.state.p_vel), "c": vec(a.state.c)}
            for a in world.agents
        ],
        "landmarks": [
            {"p_pos": vec(lm.state.p_pos), "p_vel": vec(lm.state.p_vel)} for lm in world.landmarks
        ],
        "extra": hidden_state(module, env),
    }


# --------------------------------------------------------------------------
# Policies
# --------------------------------------------------------------------------


def steer(delta: np.ndarray) -> int:
    """mpe2 movement index toward delta along the axis with the larger |delta|.

    Ties go to the x axis; a zero delta gives 0 (no-op).
    """
    dx, dy = float(delta[0]), float(delta[1])
    if dx == 0.0 and dy == 0.0:
        return 0
    if abs(dx) >= abs(dy):
        return 2 if dx > 0 else 1
    return 4 if dy > 0 else 3


def steer_to(agent: Any, target_pos: np.ndarray, dt: float) -> int:
    """Steer from the agent's predicted next position (p_pos + dt * p_vel).

    Looking one step ahead damps the bang-bang oscillation around a target, so
    the agent actually settles on it (needed for simple_spread termination).
    """
    return steer(target_pos - (agent.state.p_pos + dt * agent.state.p_vel))


def nearest(pos: np.ndarray, candidates: list[Any]) -> Any | None:
    best, best_d = None, None
    for c in candidates:
        d = float(np.sum(np.square(c.state.p_pos - pos)))
        if best_d is None or d < best_d:
            best, best_d = c, d
    return best


class Policy:
    def __init__(self, kind: str, env: Any, module: str, rng: np.random.Generator) -> None:
        self.kind = kind
        self.env = env
        self.module = module
        self.rng = rng
        self.prev: dict[str, Any] = {}

    def reset(self) -> None:
        self.prev = {}

    def _sticky(self, key: str, fresh) -> Any:
        """Repeat the previous value with probability STICKY_PROB, else draw fresh.

        One uniform is always drawn first, so the generator's stream does not
        depend on whether a previous value exists.
        """
        u = self.rng.random()
        if key in self.prev and u < STICKY_PROB:
            return self.prev[key]
        val = fresh()
        self.prev[key] = val
        return val

    def _random(self, name: str, space: Any) -> Any:
        if hasattr(space, "n"):
            n = int(space.n)
            return self._sticky(name, lambda: int(self.rng.integers(n)))
        shape = space.shape
        return self._sticky(name, lambda: self.rng.random(shape, dtype=np.float32))

    def act(self, live: list[str]) -> dict[str, Any]:
        env = self.env
        if self.kind == "sticky":
            return {name: self._random(name, env.action_space(name)) for name in live}
        world = env.world
        by_name = {a.name: a for a in world.agents}
        out: dict[str, Any] = {}
        for name in live:
            agent = by_name[name]
            out[name] = self._greedy(agent, name, world)
        return out

    def _greedy(self, agent: Any, name: str, world: Any) -> int:
        env = self.env
        m = self.module
        pos = agent.state.p_pos
        if m == "simple_tag_v3":
            if agent.adversary:
                prey = nearest(pos, [a for a in world.agents if not a.adversary])
                return steer_to(agent, prey.state.p_pos, world.dt)
            return self._random(name, env.action_space(name))
        if m == "simple_spread_v3":
            i = index_of(world.agents, agent)
            return steer_to(agent, world.landmarks[i].state.p_pos, world.dt)
        if m == "collect_treasure_v1":
            if not agent.collector:
                return self._random(name, env.action_space(name))
            if agent.holding is None:
                target = nearest(pos, [lm for lm in world.landmarks if lm.alive])
            else:
                target = next(
                    d for d in world.agents if (not d.collector) and d.d_i == agent.holding
                )
            return 0 if target is None else steer_to(agent, target.state.p_pos, world.dt)
        if m == "simple_world_comm_v3":
            if agent.adversary:
                target = nearest(pos, [a for a in world.agents if not a.adversary])
            else:
                target = nearest(pos, world.food)
            move = steer_to(agent, target.state.p_pos, world.dt)
            if agent.silent:
                return move
            say = self._sticky(name + "/say", lambda: int(self.rng.integers(world.dim_c)))
            return move + 5 * say  # movable speaking agent: move + 5 * say
        raise ValueError(f"no greedy policy for {m}")


# --------------------------------------------------------------------------
# Recording
# --------------------------------------------------------------------------


def encode_benchmark(value: Any) -> Any:
    """mpe2's benchmark data as JSON: tuples as lists, numpy arrays as lists of floats
    (with their dtype), numpy scalars as Python numbers."""
    if isinstance(value, dict):
        assert not value, value
        return {}
    if isinstance(value, tuple):
        return [encode_benchmark(v) for v in value]
    if isinstance(value, np.ndarray):
        return {"array": vec(value), "dtype": str(value.dtype)}
    if value is None or isinstance(value, (bool, int, np.integer)):
        return value if value is None else int(value)
    return {"float": fl(value), "type": type(value).__name__}


def encode_action(a: Any) -> Any:
    if isinstance(a, np.ndarray):
        assert a.dtype == np.float32, a.dtype
        return vec(a)
    return int(a)


def run_episode(
    penv: Any, raw: Any, module: str, policy: Policy, seed: int | None, stages: dict[int, int]
) -> dict:
    if 0 in stages:
        raw.set_curriculum_stage(stages[0])
    if seed is None:
        obs, _ = penv.reset()
    else:
        obs, _ = penv.reset(seed=seed)
    policy.reset()
    episode: dict[str, Any] = {
        "seeded": seed is not None,
        "initial_state": world_state(module, raw),
        "initial_obs": {k: vec(v) for k, v in obs.items()},
        "steps": [],
    }
    if stages:
        episode["stages"] = [[t, s] for t, s in sorted(stages.items())]
    t = 0
    while penv.agents:
        if t + 1 in stages:
            raw.set_curriculum_stage(stages[t + 1])
        live = list(penv.agents)
        actions = policy.act(live)
        obs, rew, term, trunc, infos = penv.step(actions)
        t += 1
        step = {
            "t": t,
            "actions": {k: encode_action(actions[k]) for k in live},
            "obs": {k: vec(v) for k, v in obs.items()},
            "rewards": {k: fl(v) for k, v in rew.items()},
            "terminations": {k: bool(v) for k, v in term.items()},
            "truncations": {k: bool(v) for k, v in trunc.items()},
            "state": world_state(module, raw),
        }
        if raw.benchmark_data:
            step["infos"] = {k: encode_benchmark(v["benchmark_data"]) for k, v in infos.items()}
        if hasattr(raw, "curriculum_stage"):
            step["curriculum_stage"] = int(raw.curriculum_stage)
        episode["steps"].append(step)
    return episode


def fixed_stage_property(module: str):
    """mpe2 1.1.1's ``BaseScenario.curriculum_stage`` is a property whose setter stores
    nothing, so the scenarios' ``self.curriculum_stage = ...`` is lost and the stage reads 0
    whatever ``set_curriculum_stage`` or ``advance_curriculum`` asked. This replaces the
    property on the module's Scenario class with one that stores the stage, for the cases
    that record the stages as documented; it returns a function that undoes it."""
    scenario = importlib.import_module(f"mpe2.{module[:-3]}.{module[:-3]}").Scenario
    saved = scenario.__dict__.get("curriculum_stage")
    scenario.curriculum_stage = property(
        lambda self: self.__dict__.get("_stage", 0), lambda self, v: self.__dict__.__setitem__("_stage", v)
    )

    def undo() -> None:
        if saved is None:
            del scenario.curriculum_stage
        else:
            scenario.curriculum_stage = saved

    return undo


def record(case_index: int, case: tuple, continuous: bool, seed: int) -> dict:
    name, module, kwargs, _modes, policy_kind = case[:5]
    options = case[5] if len(case) > 5 else {}
    stages: list[dict[int, int]] = [{}, {}]
    for e, t, s in options.get("stages", ()):
        stages[e][t] = s
    undo = fixed_stage_property(module) if "stages" in options else None
    mod = importlib.import_module(f"mpe2.{module}")
    env_kwargs = dict(kwargs)
    env_kwargs["continuous_actions"] = continuous
    penv = mod.parallel_env(**env_kwargs)
    raw = penv.unwrapped
    rng = np.random.default_rng([POLICY_SALT, case_index, int(continuous), seed])
    policy = Policy(policy_kind, raw, module, rng)

    agents = list(penv.possible_agents)
    action_spaces = {}
    for a in agents:
        sp = penv.action_space(a)
        if hasattr(sp, "n"):
            action_spaces[a] = {"kind": "discrete", "n": int(sp.n)}
        else:
            action_spaces[a] = {"kind": "box", "dim": int(sp.shape[0])}
    obs_dims = {a: int(penv.observation_space(a).shape[0]) for a in agents}

    episodes = [
        run_episode(penv, raw, module, policy, seed, stages[0]),
        run_episode(penv, raw, module, policy, None, stages[1]),
    ]
    penv.close()
    if undo is not None:
        undo()

    import mpe2
    import pettingzoo

    try:
        from importlib.metadata import version

        mpe2_ver = version("mpe2")
    except Exception:  # pragma: no cover
        mpe2_ver = getattr(mpe2, "__version__", "unknown")

    return {
        "schema_version": SCHEMA_VERSION,
        "case": name,
        "env": module,
        "env_kwargs": env_kwargs,
        "seed": seed,
        "continuous_actions": continuous,
        "policy": policy_kind,
        "agents": agents,
        "action_spaces": action_spaces,
        "obs_dims": obs_dims,
        "dim_c": int(raw.world.dim_c),
        "episodes": episodes,
        **({"mpe2_patch": "curriculum_stage stored (fixed_stage_property)"} if undo else {}),
        "generator": {
            "mpe2": mpe2_ver,
            "pettingzoo": pettingzoo.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
    }


# --------------------------------------------------------------------------
# Summary statistics printed after recording (termination / event counts)
# --------------------------------------------------------------------------


def summarize(doc: dict) -> str:
    parts = []
    for e_i, ep in enumerate(doc["episodes"]):
        steps = ep["steps"]
        last = steps[-1]
        ended = "terminated" if any(last["terminations"].values()) else "truncated"
        s = f"ep{e_i + 1}: {len(steps)} steps, {ended}"
        if doc["env"] == "collect_treasure_v1":
            pick = deliv = resp = 0
            prev = ep["initial_state"]["extra"]
            for st in steps:
                cur = st["state"]["extra"]
                p = sum(1 for a, b in zip(prev["alive"], cur["alive"]) if a and not b)
                r = sum(1 for a, b in zip(prev["alive"], cur["alive"]) if b and not a)
                held0 = sum(1 for h in prev["holding"] if h is not None)
                held1 = sum(1 for h in cur["holding"] if h is not None)
                pick += p
                resp += r
                deliv += p - (held1 - held0)
                prev = cur
            s += f", pickups={pick} deliveries={deliv} respawns={resp}"
        parts.append(s)
    return "; ".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="tests/golden/mpe2", help="output directory")
    ap.add_argument("--only", default=None, help="record only cases whose name contains this")
    ap.add_argument(
        "--full",
        action="store_true",
        help="record seeds 0,1,2 for every case and mode (about 13 MB)",
    )
    ap.add_argument("-q", "--quiet", action="store_true")
    args = ap.parse_args(argv)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    n = 0
    for ci, case in enumerate(CASES):
        name = case[0]
        if args.only and args.only not in name:
            continue
        for continuous in case[3]:
            if args.full:
                seeds = SEEDS
            elif len(case) > 5 and "seeds" in case[5]:
                seeds = case[5]["seeds"]
            elif name in HEAVY_CASES:
                seeds = (0,)
            elif continuous:
                seeds = CONTINUOUS_SEEDS
            else:
                seeds = SEEDS
            for seed in seeds:
                doc = record(ci, case, continuous, seed)
                mode = "continuous" if continuous else "discrete"
                path = out / f"{name}__{mode}__seed{seed}.json"
                text = json.dumps(doc, allow_nan=False, separators=(",", ":"))
                path.write_text(text + "\n", encoding="utf-8")
                n += 1
                if not args.quiet:
                    print(f"{path.name}: {summarize(doc)}", flush=True)
    if not args.quiet:
        print(f"wrote {n} files to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
