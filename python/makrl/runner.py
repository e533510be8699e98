"""Scenario files from Python: ``makrl.run`` and ``makrl.evaluate``.

``makrl.run("configs/mpe2_simple_spread.toml", out="results", jobs=2)`` is ``makrl run`` on the
command line: every algorithm and repeat of the file, on ``jobs`` threads (the results do not
depend on it), finished repeats resumed, each repeat's result written atomically to
``<out>/<scenario>/<algorithm>/repeat_NNN.json`` with its metrics lines beside it. It returns a
:class:`RunResults`. ``makrl.evaluate(scenario, agents=...)`` runs greedy episodes of agents
saved with ``save_agents=True`` (``makrl evaluate``).
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field
from typing import Any

from makrl import _native


@dataclass
class RunResults:
    """What a run produced: one dict per repeat (the JSON of ``repeat_NNN.json``), in
    (algorithm, repeat) order."""

    results: list[dict[str, Any]]
    #: repeats computed by this call (the others were resumed from ``out``)
    computed: int
    #: the per-algorithm summary table in markdown (what ``makrl run`` prints)
    summary: str
    out: str
    algorithms: list[str] = field(init=False)

    def __post_init__(self) -> None:
        self.algorithms = sorted({r["algorithm"] for r in self.results})

    def of(self, algorithm: str) -> list[dict[str, Any]]:
        """The repeats of one algorithm, in repeat order."""
        if algorithm not in self.algorithms:
            raise KeyError(f"no algorithm {algorithm!r} (the run has {', '.join(self.algorithms)})")
        return [r for r in self.results if r["algorithm"] == algorithm]

    def test_reward_per_step(self, algorithm: str) -> list[float]:
        """Per repeat: the mean per-step reward over its test episodes and agents."""
        out = []
        for r in self.of(algorithm):
            values = [x for e in r["test"] for x in e["reward_per_step"]]
            out.append(sum(values) / len(values) if values else float("nan"))
        return out

    def __repr__(self) -> str:
        return f"RunResults({len(self.results)} repeats, {self.computed} computed, out={self.out!r})"


def run(scenario: str | os.PathLike[str], out: str | os.PathLike[str] | None = None, jobs: int | None = None,
        quick: bool = False, save_agents: bool = False, save_every: int | None = None,
        tensorboard: str | os.PathLike[str] | None = None) -> RunResults:
    """Run a scenario file: see the module docs. ``out`` defaults to ``results`` (a ``quick``
    smoke run: ``target/quick/results``), ``jobs`` to every core. ``save_agents`` keeps each
    repeat's agents (``repeat_NNN.agents``, also every ``save_every`` training episodes);
    ``tensorboard`` writes TensorBoard event files under that folder. A bad scenario file raises
    ``ValueError`` naming the file and key, a file that cannot be written ``OSError``."""
    if out is None:
        out = "target/quick/results" if quick else "results"
    if jobs is None:
        jobs = os.cpu_count() or 1
    text, computed, summary, unsaved_note = _native.run(
        os.fspath(scenario), os.fspath(out), int(jobs), bool(quick), bool(save_agents),
        None if save_every is None else int(save_every), None if tensorboard is None else os.fspath(tensorboard))
    results = json.loads(text)
    if unsaved_note is not None:
        warnings.warn(f"[makrl] {unsaved_note}")
    return RunResults(results, computed, summary, os.fspath(out))


def evaluate(scenario: str | os.PathLike[str], agents: str | os.PathLike[str], episodes: int = 10, seed: int = 0,
             quick: bool = False) -> dict[str, Any]:
    """Greedy episodes of saved runner agents on the scenario file's environment: a dict with
    ``per_agent`` statistics (mean, sd, IQM, min, max return; mean reward per step),
    ``episodes`` (every episode's record), ``mean_steps`` and the agents file's metadata
    (``agents``: scenario, algorithm, repeat, training episodes behind them, evaluation seed)."""
    return json.loads(_native.evaluate(os.fspath(scenario), os.fspath(agents), int(episodes), int(seed), bool(quick)))


__all__ = ["RunResults", "evaluate", "run"]
