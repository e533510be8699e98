"""Read makrl's TensorBoard event files with TensorBoard's own reader and check them against
the run's metrics files.

    python3 -m venv target/venv-tb && target/venv-tb/bin/pip install tensorboard
    cargo run --release --bin makrl -- run configs/mpe2_simple.toml --quick \
        --out target/tb-check/results --tensorboard target/tb-check/tb
    target/venv-tb/bin/python tools/tensorboard/check_events.py target/tb-check/results target/tb-check/tb

For every repeat folder under the TensorBoard folder, TensorBoard's EventAccumulator must load
the scalars, and for every training episode in the repeat's `metrics.jsonl` the scalar
`train/return/agent_<i>` at step `env_steps` must equal the episode's return (as float32),
`train/steps` its length, and `train/loss/agent_<i>` its loss where it has one; every
learning-curve point must be `eval/return/agent_<i>` at its `env_steps`. Exits 1 on any
mismatch, printing it; prints one line per repeat otherwise.
"""

import json
import pathlib
import sys

import numpy as np
from tensorboard.backend.event_processing import event_accumulator


compared = [0]


def check_repeat(run_dir: pathlib.Path, metrics: pathlib.Path) -> list[str]:
    acc = event_accumulator.EventAccumulator(str(run_dir), size_guidance={event_accumulator.SCALARS: 0})
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    scalars = {t: {e.step: e.value for e in acc.Scalars(t)} for t in tags}
    problems = []

    def expect(tag, step, value):
        compared[0] += 1
        got = scalars.get(tag, {}).get(step)
        want = float(np.float32(value))
        if got is None:
            problems.append(f"{run_dir}: no {tag} at step {step}")
        elif got != want:
            problems.append(f"{run_dir}: {tag} at step {step} is {got}, the metrics say {want}")

    lines = [json.loads(line) for line in metrics.read_text().splitlines()]
    for line in lines:
        if line["phase"] == "train":
            step = line["env_steps"]
            expect("train/steps", step, line["steps"])
            for i, r in enumerate(line["returns"]):
                expect(f"train/return/agent_{i}", step, r)
            for i, loss in enumerate(line["loss"]):
                if loss is not None:
                    expect(f"train/loss/agent_{i}", step, loss)
        elif line["phase"] == "evaluation":
            for i, r in enumerate(line["returns"]):
                expect(f"eval/return/agent_{i}", line["env_steps"], r)
    if not lines:
        problems.append(f"{metrics}: empty")
    return problems


def main() -> int:
    results, tb = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
    problems, checked = [], 0
    for run_dir in sorted(p for p in tb.glob("*/*/repeat_*") if p.is_dir()):
        scenario, algorithm, repeat = run_dir.parts[-3:]
        metrics = results / scenario / algorithm / f"{repeat}.metrics.jsonl"
        found = check_repeat(run_dir, metrics)
        problems += found
        checked += 1
        print(f"{scenario}/{algorithm}/{repeat}: {'ok' if not found else f'{len(found)} mismatches'}")
    if checked == 0:
        problems.append(f"no repeat folders under {tb}")
    for p in problems[:20]:
        print(p, file=sys.stderr)
    print(f"{checked} repeats read by TensorBoard's EventAccumulator, {compared[0]} scalars compared, {len(problems)} mismatches")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
