"""Record numpy's default `np.argsort` permutations of float64 arrays, ties included.

mpe2's partial observability (`mpe2/_mpe_utils/partial_observability.py`) picks
each agent's nearest entities with `np.argsort(dists)[:n]`. numpy 2.4 on x86-64
with AVX2 or AVX-512 sorts float64 with Intel's x86-simd-sort, which is not
stable, so equal distances come out in an order of its own. This script writes
`crates/mpe/tests/data/numpy_argsort.json`, the corpus the unit tests of
`crates/mpe/src/scenario/argsort.rs` replay. Run it with the mpe2 venv (any
Python with numpy 2.4 works):

    target/venv-mpe2/bin/python tools/golden/record_argsort.py

It also re-runs itself with `NPY_DISABLE_CPU_FEATURES` set to turn AVX-512 off
(leaving the AVX2 path) and records whether both paths give the same file.

File layout (compact JSON, one trailing newline):

    { "schema_version": 1,
      "generator": {"numpy": str, "python": str, "machine": str,
                    "cpu_dispatch_found": [str], "npy_disable_cpu_features": str | null,
                    "avx2_path_identical": bool | null},
      "cases": [ {"kind": str, "values": [str], "codes": str | [int], "argsort": str} ],
      "bulk": {"rng": "splitmix64", "per_length": int, "hashes": [str]} }

* A case's keys are `values[code]` for each code (an array of length n). `values`
  holds Python `repr`s of float64 (parse them as f64: exact, and they may be
  "nan", "inf", "-inf", "-0.0"). `codes` is a string of one character per key
  from the standard base64 alphabet (A = 0, ..., / = 63) when there are at most
  64 values, otherwise a list of ints. `argsort` is numpy's output as standard
  base64 (with padding) of one byte per index (n <= 256, so indices fit).
* `bulk`: for every length n in 1..=256 (hashes[n - 1]) and r in 0..per_length,
  the keys come from `bulk_keys(n, r)` below (a splitmix64 stream, easy to port),
  and the hash is FNV-1a-like over all permutations of that length, in r order:
  h = 0xcbf29ce484222325; for each index i: h = (h ^ i) * 0x100000001b3 mod 2^64;
  after each permutation: h = (h ^ 0xffff) * 0x100000001b3. Written as 16 hex digits.

The output is deterministic (fixed seeds).
"""

import argparse
import base64
import json
import os
import platform
import subprocess
import sys

import numpy as np

B64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/"
MASK = (1 << 64) - 1
FNV_OFFSET = 0xCBF29CE484222325
FNV_PRIME = 0x100000001B3
MAX_N = 256
BULK_PER_LENGTH = 48
AVX2_ONLY = "AVX512_SPR AVX512_ICL X86_V4"


class SplitMix64:
    def __init__(self, seed):
        self.state = seed & MASK

    def next(self):
        self.state = (self.state + 0x9E3779B97F4A7C15) & MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        return z ^ (z >> 31)

    def below(self, m):
        return self.next() % m


def bulk_keys(n, r):
    """Keys of bulk array (n, r): the kind is r % 8, the stream is seeded with n << 32 | r."""
    g = SplitMix64((n << 32) | r)
    kind = r % 8
    if kind == 0:
        return [float(g.below(3)) for _ in range(n)]
    if kind == 1:
        return [float(g.below(2)) for _ in range(n)]
    if kind == 2:
        m = max(2, n // 3)
        return [float(g.below(m)) for _ in range(n)]
    if kind == 3:
        return sorted((float(g.below(4)) for _ in range(n)), reverse=True)
    if kind == 4:
        return [float(g.below(4 * n)) for _ in range(n)]
    if kind == 5:
        # float keys with exact ties: sqrt is correctly rounded everywhere
        return [float(np.sqrt(float(g.below(7)))) for _ in range(n)]
    if kind == 6:
        return [float("nan") if g.below(4) == 0 else float(g.below(5)) for _ in range(n)]
    # kind 7: ascending with ties, then a few random swaps
    keys = sorted(float(g.below(8)) for _ in range(n))
    for _ in range(1 + n // 16):
        i, j = g.below(n), g.below(n)
        keys[i], keys[j] = keys[j], keys[i]
    return keys


def argsort(keys):
    return [int(i) for i in np.argsort(np.array(keys, dtype=np.float64))]


def encode_case(kind, keys):
    table, codes = {}, []
    for k in keys:
        s = repr(float(k))
        codes.append(table.setdefault(s, len(table)))
    values = list(table)
    perm = argsort(keys)
    assert sorted(perm) == list(range(len(keys)))
    return {
        "kind": kind,
        "values": values,
        "codes": "".join(B64[c] for c in codes) if len(values) <= 64 else codes,
        "argsort": base64.b64encode(bytes(perm)).decode("ascii"),
    }


def explicit_cases():
    rng = np.random.default_rng(0x61726773)  # "args"
    cases = []
    tie_kinds = ["ints3", "two_values", "dups", "reverse_sorted", "mostly_zero", "ints5"]
    for n in range(1, MAX_N + 1):
        per = 3 if n <= 64 else (2 if n <= 128 else 1)
        for t in range(per):
            kind = tie_kinds[(n * per + t) % len(tie_kinds)]
            if kind == "ints3":
                a = rng.integers(0, 3, n)
            elif kind == "two_values":
                a = rng.integers(0, 2, n) * 7
            elif kind == "dups":
                a = rng.integers(0, min(64, max(2, n // 3)), n)
            elif kind == "reverse_sorted":
                a = np.sort(rng.integers(0, 5, n))[::-1]
            elif kind == "mostly_zero":
                a = np.where(rng.random(n) < 0.7, 0, rng.integers(1, 4, n))
            else:
                a = rng.integers(0, 5, n)
            cases.append(encode_case(kind, a.astype(np.float64)))
        if n <= 16 or n % 32 == 0:
            # numpy's early exit for sorted input (std::is_sorted) returns the identity
            cases.append(encode_case("all_equal", np.full(n, 1.5)))
            cases.append(encode_case("sorted", np.sort(rng.integers(0, 5, n)).astype(np.float64)))
        if n <= 40 or n in (64, 128, 200, 255, 256):
            # distinct keys (any sort agrees): random floats for short arrays, a shuffled range beyond
            a = rng.random(n) if n <= 24 else rng.permutation(n).astype(np.float64)
            cases.append(encode_case("distinct", a))
        if n <= 32 or n in (48, 64, 100, 128, 200, 256):
            # Euclidean distances the way mpe2 computes them, on an integer grid: exact ties
            me = rng.integers(-3, 4, 2).astype(np.float64)
            pts = rng.integers(-3, 4, (n, 2)).astype(np.float64)
            cases.append(encode_case("grid_distances", [np.linalg.norm(p - me) for p in pts]))
        if n <= 40 or n in (64, 100, 129, 200, 256):
            vals = np.array([0.0, -0.0, 1.0, np.inf, -np.inf, np.nan])
            cases.append(encode_case("specials", vals[rng.integers(0, 5, n)]))  # no NaN
            cases.append(encode_case("with_nan", vals[rng.integers(0, 6, n)]))
    cases.extend(encode_case("introsort_heapsort", k) for k in heapsort_killers())
    return cases


def heapsort_killers():
    """Arrays with a NaN whose libstdc++ std::sort hits the heapsort fallback (depth limit).

    Built from McIlroy's "killer adversary" against libstdc++'s introsort for n in
    (64, 100, 200, 256), the largest key replaced by NaN, then keys collapsed into
    ties with (key + off) // d. With numpy 2.4.6, 4 of the 20 arrays reach the heapsort
    (one per n) and come out differently than without the depth limit: they check the NaN
    path's heapsort tie order.
    """
    out = []
    for n in (64, 100, 200, 256):
        base = adversary_values(n)
        for d, off in ((2, 0), (3, 1), (4, 0), (4, 2), (8, 1)):
            out.append([np.nan if v == n - 1 else float((v + off) // d) for v in base])
    return out


def adversary_values(n):
    """McIlroy's antiqsort run against a port of libstdc++'s std::sort."""
    gas = n
    val = [gas] * n
    st = {"solid": 0, "cand": -1}

    def less(x, y):
        if val[x] == gas and val[y] == gas:
            f = x if x == st["cand"] else y
            val[f] = st["solid"]
            st["solid"] += 1
        if val[x] == gas:
            st["cand"] = x
        elif val[y] == gas:
            st["cand"] = y
        return val[x] < val[y]

    std_sort(list(range(n)), less)
    for i in range(n):
        if val[i] == gas:
            val[i] = st["solid"]
            st["solid"] += 1
    return val


def std_sort(v, less):
    """libstdc++'s std::sort partitioning loop (introsort without its final insertion sort), enough for the adversary."""
    n = len(v)
    if n < 2:
        return

    def move_median_to_first(r, a, b, c):
        if less(v[a], v[b]):
            m = b if less(v[b], v[c]) else (c if less(v[a], v[c]) else a)
        else:
            m = a if less(v[a], v[c]) else (c if less(v[b], v[c]) else b)
        v[r], v[m] = v[m], v[r]

    def loop(first, last, depth):
        while last - first > 16:
            if depth == 0:
                return  # the heapsort fallback: past here the adversary's answers no longer matter
            depth -= 1
            mid = first + (last - first) // 2
            move_median_to_first(first, first + 1, mid, last - 1)
            lo, hi = first + 1, last
            while True:
                while less(v[lo], v[first]):
                    lo += 1
                hi -= 1
                while less(v[first], v[hi]):
                    hi -= 1
                if lo >= hi:
                    break
                v[lo], v[hi] = v[hi], v[lo]
                lo += 1
            loop(lo, last, depth)
            last = lo

    loop(0, n, 2 * (n.bit_length() - 1))


def bulk_hashes():
    hashes = []
    for n in range(1, MAX_N + 1):
        h = FNV_OFFSET
        for r in range(BULK_PER_LENGTH):
            for i in argsort(bulk_keys(n, r)):
                h = ((h ^ i) * FNV_PRIME) & MASK
            h = ((h ^ 0xFFFF) * FNV_PRIME) & MASK
        hashes.append(f"{h:016x}")
    return {"rng": "splitmix64", "per_length": BULK_PER_LENGTH, "hashes": hashes}


def corpus():
    return {"cases": explicit_cases(), "bulk": bulk_hashes()}


def cpu_dispatch_found():
    """numpy's dispatch targets that this process may use (X86_V4 is the AVX-512 path)."""
    from numpy._core import _multiarray_umath as mu

    return [d for d in mu.__cpu_dispatch__ if mu.__cpu_features__.get(d)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="crates/mpe/tests/data/numpy_argsort.json")
    ap.add_argument("--corpus-only", action="store_true", help="print the corpus JSON to stdout (internal)")
    args = ap.parse_args()
    data = corpus()
    if args.corpus_only:
        json.dump(data, sys.stdout, separators=(",", ":"))
        return
    found = cpu_dispatch_found()
    identical = None
    if "X86_V4" in found and "X86_V3" in found:
        env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=AVX2_ONLY)
        child = subprocess.run(
            [sys.executable, __file__, "--corpus-only"], env=env, check=True, capture_output=True, text=True
        )
        identical = json.loads(child.stdout) == data
        print(f"AVX2 path (NPY_DISABLE_CPU_FEATURES={AVX2_ONLY!r}) identical: {identical}")
    doc = {
        "schema_version": 1,
        "generator": {
            "numpy": np.__version__,
            "python": platform.python_version(),
            "machine": platform.machine(),
            "cpu_dispatch_found": found,
            "npy_disable_cpu_features": os.environ.get("NPY_DISABLE_CPU_FEATURES"),
            "avx2_path_identical": identical,
        },
        **data,
    }
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(doc, f, separators=(",", ":"))
        f.write("\n")
    n_cases = len(data["cases"])
    print(f"wrote {args.out}: {n_cases} arrays + {MAX_N * BULK_PER_LENGTH} hashed, {os.path.getsize(args.out)} bytes")


if __name__ == "__main__":
    main()
