#!/bin/bash
# Before/after criterion medians on a noisy machine: run two builds of one bench binary in
# turn, ROUNDS times, and print each benchmark's median over the rounds and the ratio.
#
#   git stash && cargo bench -p makrl-baselines --bench baselines --no-run   # → the "before" binary
#   cp target/release/deps/baselines-<hash> /tmp/before && git stash pop
#   cargo bench -p makrl-baselines --bench baselines --no-run && cp target/release/deps/baselines-<hash> /tmp/after
#   tools/bench/ab_bench.sh /tmp/before /tmp/after [ROUNDS] [FILTER]
#
# Alternating the two matters here: this VM's speed drifts by up to 2× over minutes, so two
# sittings one after the other can differ more than the change being measured.
set -euo pipefail
before=$1 after=$2 rounds=${3:-3} filter=${4:-}
out=$(mktemp -d)
for r in $(seq "$rounds"); do
  for side in before after; do
    bin=$before; [ "$side" = after ] && bin=$after
    "$bin" --bench --warm-up-time 1 --measurement-time 2 --noplot $filter 2>&1 |
      awk '/^[A-Za-z_0-9\/]+$/{n=$1} /time:/ && !/%/{ if ($1!="time:") {n=$1}; print n, $0}' >"$out/$r-$side.txt"
  done
done
python3 - "$out" "$rounds" <<'PY'
import re, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
unit = {"ns": 1e-3, "µs": 1.0, "ms": 1e3, "s": 1e6}
res = {}
for r in range(1, rounds + 1):
    for side in ("before", "after"):
        for line in open(f"{out}/{r}-{side}.txt"):
            m = re.search(r"\[\S+ \S+ (\S+) (\S+)", line)
            res.setdefault(line.split()[0], {}).setdefault(side, []).append(float(m.group(1)) * unit[m.group(2)])
print(f"{'benchmark':48s} {'before µs':>12s} {'after µs':>12s} {'ratio':>7s}   (rounds: before | after)")
for name, d in res.items():
    if "before" in d and "after" in d:
        b, a = statistics.median(d["before"]), statistics.median(d["after"])
        rounds_txt = " ".join(f"{v:.1f}" for v in d["before"]) + " | " + " ".join(f"{v:.1f}" for v in d["after"])
        print(f"{name:48s} {b:12.1f} {a:12.1f} {b / a:6.2f}×   ({rounds_txt})")
PY
