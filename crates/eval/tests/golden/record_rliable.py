#!/usr/bin/env python3
"""Record rliable 1.2.0 reference values for makrl-eval's golden test.

Writes ``rliable.json`` beside this script: the score sets (task-major: one list of run scores per
task) and, for each, what rliable computes from them. The Rust test
(``crates/eval/tests/rliable_golden.rs``) reads that file and never needs Python.

How to run (from the workspace root):

    python3 -m venv target/venv-rliable
    target/venv-rliable/bin/pip install rliable==1.2.0 "pandas<3"
    target/venv-rliable/bin/python crates/eval/tests/golden/record_rliable.py

Pinned versions the committed JSON was recorded with (checked at run time and stored in the file):
rliable 1.2.0, arch 7.2.0, numpy 2.4.6, scipy 1.17.1, pandas 2.3.3 (Python 3.11). arch 7.2.0 does
not import under pandas 3 (its `deprecate_kwarg` changed), hence the pandas pin.

Notes on rliable's layout and randomness:
* rliable wants a ``(num_runs, num_tasks)`` matrix per algorithm, so every set here has the same
  run count on each of its tasks; the JSON stores the transpose (task-major).
* rliable's ``StratifiedBootstrap.update_indices`` draws from numpy's *global* RNG
  (``np.random.choice``), not from ``random_state``; each interval below therefore seeds the
  global RNG (``np.random.seed``) right before it is computed, so the file is reproducible.
"""

import json
import os
import sys

import numpy as np
import scipy
import arch
import rliable
from importlib.metadata import version as pkg_version
from rliable import library as rly
from rliable import metrics

EXPECTED = {"rliable": "1.2.0", "arch": "7.2.0", "numpy": "2.4.6", "scipy": "1.17.1", "pandas": "2.3.3"}

AGG_REPS = 50000  # rliable's default `reps` of get_interval_estimates
PROFILE_REPS = 2000  # rliable's default `reps` of create_performance_profile (and its PoI examples)
GAMMA = 1.0


def rounded(rng, loc, scale, shape, decimals):
    return np.round(rng.normal(loc, scale, size=shape), decimals)


def build_sets():
    rng = np.random.default_rng(20240607)
    sets = {}
    # 10 runs x 3 tasks: 10 runs per task, 30 in all (30 // 4 = 7 cut from each end), values on a
    # 0.1 grid so pairs with `b` tie, negatives and values above gamma = 1.
    sets["a"] = rounded(rng, [0.2, 0.9, 1.4], 0.6, (10, 3), 1)
    sets["b"] = rounded(rng, [0.0, 1.0, 1.0], 0.5, (10, 3), 1)
    # `a_same`: identical to `a` (PoI special case on every task).
    sets["a_same"] = sets["a"].copy()
    # `a_part`: task 0 identical to `a`, the other two shifted (special case on one task only).
    part = sets["a"].copy()
    part[:, 1] += 0.3
    part[:, 2] -= 0.2
    sets["a_part"] = part
    # 7 runs x 3 tasks (PoI with different run counts against `a`; 21 // 4 = 5).
    sets["f"] = rounded(rng, [0.4, 0.6, 1.2], 0.7, (7, 3), 2)
    # 7 runs x 4 tasks: 28 scores (28 // 4 = 7), many negatives.
    sets["c"] = rounded(rng, [-0.5, 0.1, 0.8, 2.0], 0.8, (7, 4), 2)
    sets["d"] = rounded(rng, [-0.2, 0.0, 1.1, 1.5], 0.6, (7, 4), 2)
    # integer scores with heavy ties: 9 runs x 2 tasks (18 // 4 = 4) and 6 runs x 2 tasks.
    sets["g"] = rng.integers(0, 4, size=(9, 2)).astype(float)
    sets["h"] = rng.integers(0, 4, size=(6, 2)).astype(float)
    # a single task with 5 runs (5 // 4 = 1), continuous values.
    sets["e"] = np.round(rng.uniform(-1.0, 2.0, size=(5, 1)), 6)
    # 13 runs x 5 tasks (65 // 4 = 16), unrounded.
    sets["k"] = rng.normal([0.1, 0.5, 0.7, 1.0, 1.3], 0.4, size=(13, 5))
    return sets


def aggregate_funcs():
    return {
        "mean": metrics.aggregate_mean,
        "median": metrics.aggregate_median,
        "iqm": metrics.aggregate_iqm,
        "optimality_gap": lambda x: metrics.aggregate_optimality_gap(x, GAMMA),
    }


def main():
    got = {name: pkg_version(name) for name in EXPECTED}
    if got != EXPECTED:
        print(f"warning: versions {got} differ from the pinned {EXPECTED}", file=sys.stderr)

    sets = build_sets()
    out = {
        "versions": got,
        "gamma": GAMMA,
        "aggregate_reps": AGG_REPS,
        "profile_reps": PROFILE_REPS,
        "confidence": 0.95,
        "sets": {k: v.T.tolist() for k, v in sets.items()},
    }

    # Point estimates of the four aggregates.
    funcs = aggregate_funcs()
    out["aggregates"] = {
        key: {name: float(f(scores)) for name, f in funcs.items()} for key, scores in sets.items()
    }

    # Probability of improvement for pairs (same task count).
    pairs = [("a", "b"), ("b", "a"), ("a", "a_same"), ("a", "a_part"), ("a_part", "a"), ("a", "f"),
             ("f", "b"), ("c", "d"), ("d", "c"), ("g", "h"), ("h", "g"), ("g", "g")]
    out["poi"] = [
        {"x": x, "y": y, "value": float(metrics.probability_of_improvement(sets[x], sets[y]))}
        for x, y in pairs
    ]

    # Performance profiles on a tau grid: run-score and mean-score distributions.
    taus = np.linspace(-1.0, 2.5, 15)
    taus = np.concatenate([taus, [0.0, 1.0, 2.0, 3.0]])  # exact grid values hit ties (0, 1, 2, 3)
    out["taus"] = taus.tolist()
    out["profiles"] = {
        key: {
            "run_score": rly.score_distributions(scores, taus).tolist(),
            "mean_score": rly.average_score_distributions(scores, taus).tolist(),
        }
        for key, scores in sets.items()
    }

    # numpy's default (linear) percentile, as arch's percentile interval calls it.
    pdata = np.random.default_rng(7).normal(size=37)
    alpha = (1.0 - 0.95) / 2
    qs = [100 * alpha, 100 * (1.0 - alpha), 0.0, 50.0, 100.0, 33.3]
    out["percentile"] = {"data": pdata.tolist(), "q": qs,
                         "values": [float(v) for v in np.percentile(pdata, qs)]}

    # Bootstrap intervals (percentile method, 95%), default reps.
    intervals = []
    seed = 0
    for key in ["a", "c", "e", "g", "k"]:
        for name, f in funcs.items():
            for task_bootstrap in ([False, True] if key in ("a", "k") else [False]):
                seed += 1
                np.random.seed(seed)
                point, ci = rly.get_interval_estimates(
                    {key: sets[key]}, lambda x, f=f: np.array([f(x)]), reps=AGG_REPS,
                    task_bootstrap=task_bootstrap, random_state=np.random.RandomState(seed))
                intervals.append({"set": key, "aggregate": name, "task_bootstrap": task_bootstrap,
                                  "reps": AGG_REPS, "point": float(point[key][0]),
                                  "lower": float(ci[key][0, 0]), "upper": float(ci[key][1, 0])})
                print(f"interval {key} {name} task_bootstrap={task_bootstrap}", file=sys.stderr)
    out["intervals"] = intervals

    # Probability-of-improvement intervals: rliable's independent stratified bootstrap of (x, y).
    poi_intervals = []
    for x, y in [("a", "b"), ("a", "f"), ("c", "d"), ("g", "h"), ("a", "a_part")]:
        seed += 1
        np.random.seed(seed)
        point, ci = rly.get_interval_estimates(
            {"pair": [sets[x], sets[y]]},
            lambda sx, sy: np.array([metrics.probability_of_improvement(sx, sy)]),
            reps=PROFILE_REPS, random_state=np.random.RandomState(seed))
        poi_intervals.append({"x": x, "y": y, "reps": PROFILE_REPS, "point": float(point["pair"][0]),
                              "lower": float(ci["pair"][0, 0]), "upper": float(ci["pair"][1, 0])})
        print(f"poi interval {x} {y}", file=sys.stderr)
    out["poi_intervals"] = poi_intervals

    # Performance-profile bands (create_performance_profile defaults: reps = 2000, 95%).
    bands = []
    for key in ["a", "c", "k"]:
        for use_score_distribution in [True, False]:
            seed += 1
            np.random.seed(seed)
            prof, cis = rly.create_performance_profile(
                {key: sets[key]}, taus, use_score_distribution=use_score_distribution)
            bands.append({"set": key, "kind": "run_score" if use_score_distribution else "mean_score",
                          "reps": PROFILE_REPS, "point": prof[key].tolist(),
                          "lower": cis[key][0].tolist(), "upper": cis[key][1].tolist()})
            print(f"profile band {key} {use_score_distribution}", file=sys.stderr)
    out["profile_bands"] = bands

    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "rliable.json")
    with open(path, "w") as fh:
        json.dump(out, fh, indent=1)
        fh.write("\n")
    print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
