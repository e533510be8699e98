#!/usr/bin/env python3
"""Per-family cost of a `makrl tune` run, from its log (the lines `task/<family>-tNN repeat r:
done in X s` that makrl prints without a terminal): repeats, summed per-repeat seconds and share,
per family and in all. Usage: tuning_cost.py LOG [LOG ...]"""
import re
import sys
from collections import defaultdict

line = re.compile(r"\] (\S+?)/(\S+)-t\d\d repeat \d+: done in ([0-9.]+) s")
seconds, repeats = defaultdict(float), defaultdict(int)
for path in sys.argv[1:]:
    for m in map(line.search, open(path, encoding="utf-8")):
        if m:
            seconds[m.group(2)] += float(m.group(3))
            repeats[m.group(2)] += 1
total = sum(seconds.values()) or 1.0
print("| family | repeats | per-repeat seconds, summed | share |\n|---|---|---|---|")
for family in sorted(seconds):
    print(f"| {family} | {repeats[family]} | {seconds[family]:.0f} | {100 * seconds[family] / total:.0f} % |")
print(f"| all | {sum(repeats.values())} | {total:.0f} | 100 % |")
