//! numpy's `np.argsort` (default `kind="quicksort"`) for short `float64`
//! arrays, ties included, as numpy 2.4 computes it on x86-64 with AVX2 or
//! AVX-512.
//!
//! mpe2's partial observability keeps each agent's nearest entities with
//! `order = np.argsort(dists)[:n]`. When two distances are exactly equal the
//! order of their indices is whatever numpy's sort leaves, and numpy 2.4 on an
//! x86-64 CPU with AVX2 (`X86_V3`) or AVX-512 (`X86_V4`/`AVX512_SKX`) hands a
//! `float64` argsort to Intel's x86-simd-sort library, which is not stable.
//! [`numpy_argsort`] reproduces that library's permutation exactly for arrays
//! of up to [`MAX_LEN`] keys.
//!
//! # The algorithm (x86-simd-sort `argsort_n<vtype, argtype, 256>`)
//!
//! x86-simd-sort's `xss_argsort` returns the identity for arrays of length 0
//! or 1, sends arrays holding a NaN to `std::sort` (see below), returns the
//! identity for arrays that are already sorted (`std::is_sorted`), and sends
//! any other array of at most 256 keys to `argsort_n`, a bitonic sorting network run
//! in vector registers with the index carried alongside each key:
//!
//! 1. The keys are loaded into the smallest power-of-two number of registers
//!    (of 8 `f64` lanes on AVX-512) that holds them; unused lanes are padded
//!    with `+inf` keys (and the largest index).
//! 2. Each register is sorted by a 6-step in-register bitonic network
//!    (`sort_reg_8lanes`): every step compares each lane with a partner lane
//!    (`reverse_n<2>`, `reverse_n<4>`, `swap_n<2>`, `reverse_n<8>`,
//!    `swap_n<4>`, `swap_n<2>`) and a lane mask picks whether the lane takes
//!    the minimum or the maximum; a lane keeps its own index whenever the key
//!    it takes compares equal to the key it held (`cmp_merge`).
//! 3. Groups of 2, 4, 8, … registers are merged (`bitonic_fullmerge_n_vec`):
//!    the upper half of a group is lane-reversed and compare-exchanged with
//!    the lower half (`COEX`: minimum to the first register, and the indices
//!    are swapped only where the minimum differs from the first register's
//!    key), the halves are cleaned by register-level half-cleaners, and each
//!    register finishes with the in-register half-cleaners
//!    (`bitonic_merge_reg_8lanes`: `swap_n<8>`, `swap_n<4>`, `swap_n<2>`).
//!
//! Every comparator of the network is oriented ascending and exchanges only
//! when the keys compare strictly out of order, so equal keys never swap with
//! each other *at a comparator*, yet they do change relative order when one
//! of them is exchanged with a third key: that is where the non-stable tie
//! order comes from (e.g. `[1, 1, 0, 0]` gives `[3, 2, 1, 0]`).
//!
//! This module simulates those registers lane by lane in scalar code, with
//! the exact semantics of the instructions involved (`vminpd`/`vmaxpd`
//! return their second operand when the keys compare equal, the index
//! selection uses an ordered `==` compare). The AVX2 build of the same
//! library uses 4-lane registers, but its networks are the same bitonic
//! sorter cut at a different width and padding with `+inf` never changes the
//! outcome, so both paths give the same permutation; the golden corpus in
//! `tests/data/numpy_argsort.json` was checked on both.
//!
//! Provenance: x86-simd-sort (<https://github.com/intel/x86-simd-sort>),
//! `src/xss-common-argsort.h`, `src/xss-network-keyvaluesort.hpp`,
//! `src/xss-reg-networks.hpp` and `src/avx512-64bit-common.h`, as vendored by
//! numpy 2.4 (verified against numpy 2.4.6 on an AVX-512 machine). The code
//! here is an independent scalar rewrite.
//!
//! # NaN, infinities, long arrays
//!
//! mpe2's distances are finite and never NaN, but the other inputs follow
//! numpy too. numpy has x86-simd-sort check for NaN (`hasnan = true`):
//! an array holding a NaN is argsorted with `std::sort` and a NaN-last
//! comparator instead (`std_argsort_withnan`), which this module ports from
//! libstdc++ (introsort: median-of-three quicksort, heapsort past the depth
//! limit, insertion sort; stable only up to 16 keys). `+inf` and `-inf` go
//! through the network like any key (a padding lane can only move to a later
//! position, so the `+inf` padding stays behind the real keys even when some
//! of them are `+inf`); `-0.0` and `0.0` compare equal, as in numpy. Arrays
//! longer than [`MAX_LEN`] would take x86-simd-sort's quicksort partitioning,
//! which is not reproduced: the function panics on them.
//!
// Nothing outside the tests calls it yet: the scenarios' partial observability
// is to use it for mpe2's `np.argsort(dists)[:n]`.

/// Lanes of `f64` per simulated AVX-512 register.
const LANES: usize = 8;

/// The longest input [`numpy_argsort`] accepts: x86-simd-sort sorts arrays of
/// up to 256 keys with one bitonic network.
pub(crate) const MAX_LEN: usize = 256;

/// Registers needed for [`MAX_LEN`] keys.
const MAX_VECS: usize = MAX_LEN / LANES;

/// One simulated register: 8 keys and the 8 indices travelling with them.
#[derive(Clone, Copy)]
struct Reg {
    /// The keys, lane 0 first.
    key: [f64; LANES],
    /// The index carried by each lane.
    idx: [usize; LANES],
}

impl Reg {
    /// A register of padding lanes: `+inf` keys, largest indices.
    const PAD: Self = Self { key: [f64::INFINITY; LANES], idx: [usize::MAX; LANES] };

    /// Lane-reverses the register (`vtype::reverse`, `vpermq` with 7..0).
    fn reverse(&mut self) {
        self.key.reverse();
        self.idx.reverse();
    }

    /// `cmp_merge` against the register permuted by `partner` (lane `i` is
    /// paired with lane `partner(i)`): each lane takes the maximum of the
    /// pair when its bit of `max_mask` is set, the minimum otherwise, and
    /// keeps its own index unless the key it takes differs from its own.
    fn cmp_merge(&mut self, partner: impl Fn(usize) -> usize, max_mask: u8) {
        let old = *self;
        for lane in 0..LANES {
            let other = partner(lane);
            let in1 = old.key[lane];
            let in2 = old.key[other];
            // vtype::min(in2, in1) / vtype::max(in2, in1): vminpd/vmaxpd
            // return the second operand unless the first is strictly
            // smaller/larger.
            let min = if in2 < in1 { in2 } else { in1 };
            let max = if in2 > in1 { in2 } else { in1 };
            let taken = if max_mask >> lane & 1 == 1 { max } else { min };
            self.key[lane] = taken;
            // mask_mov(indexes2, eq(taken, in1), indexes1)
            self.idx[lane] = if taken == in1 { old.idx[lane] } else { old.idx[other] };
        }
    }

    /// `sort_reg_8lanes`: the in-register bitonic sorting network.
    fn sort(&mut self) {
        self.cmp_merge(swap_2, 0xAA); // reverse_n<2> is swap_n<2>
        self.cmp_merge(reverse_4, 0xCC);
        self.cmp_merge(swap_2, 0xAA);
        self.cmp_merge(reverse_8, 0xF0);
        self.cmp_merge(swap_4, 0xCC);
        self.cmp_merge(swap_2, 0xAA);
    }

    /// `bitonic_merge_reg_8lanes`: the in-register half-cleaners that sort a
    /// bitonic register.
    fn bitonic_merge(&mut self) {
        self.cmp_merge(swap_8, 0xF0);
        self.cmp_merge(swap_4, 0xCC);
        self.cmp_merge(swap_2, 0xAA);
    }
}

/// `swap_n<2>` (`vpshufd 0b01001110`): swaps neighbouring lanes.
fn swap_2(lane: usize) -> usize {
    lane ^ 1
}

/// `swap_n<4>` (`vshufi64x2 0b10110001`): swaps neighbouring lane pairs.
fn swap_4(lane: usize) -> usize {
    lane ^ 2
}

/// `swap_n<8>` (`vshufi64x2 0b01001110`): swaps the two register halves.
fn swap_8(lane: usize) -> usize {
    lane ^ 4
}

/// `reverse_n<4>` (`vpermq 0b00011011`): reverses each group of four lanes.
fn reverse_4(lane: usize) -> usize {
    lane ^ 3
}

/// `reverse_n<8>` (`vtype::reverse`): reverses the register.
fn reverse_8(lane: usize) -> usize {
    lane ^ 7
}

/// `COEX` between two registers, lane by lane: the minimum goes to `a`, the
/// maximum to `b`, and the indices swap where `a`'s new key differs from its
/// old one.
fn coex(a: &mut Reg, b: &mut Reg) {
    for lane in 0..LANES {
        let k1 = a.key[lane];
        let k2 = b.key[lane];
        // vminpd(key1, key2) / vmaxpd(key1, key2)
        let lo = if k1 < k2 { k1 } else { k2 };
        let hi = if k1 > k2 { k1 } else { k2 };
        a.key[lane] = lo;
        b.key[lane] = hi;
        if lo != k1 {
            std::mem::swap(&mut a.idx[lane], &mut b.idx[lane]);
        }
    }
}

/// Compare-exchanges registers `i < j` of `regs`.
fn coex_at(regs: &mut [Reg], i: usize, j: usize) {
    let (lo, hi) = regs.split_at_mut(j);
    coex(&mut lo[i], &mut hi[0]);
}

/// `bitonic_merge_n_vec`: merges a group of registers whose two halves are
/// each sorted (as one run of `regs.len() / 2 * 8` keys).
fn bitonic_merge_group(regs: &mut [Reg]) {
    let n = regs.len();
    // The reversed upper half against the lower half.
    for i in 0..n / 2 {
        let j = n - 1 - i;
        regs[j].reverse();
        coex_at(regs, i, j);
        regs[j].reverse();
    }
    // bitonic_clean_n_vec: register-level half-cleaners.
    let mut num = n / 2;
    while num >= 2 {
        for start in (0..n).step_by(num) {
            for i in 0..num / 2 {
                coex_at(regs, start + i, start + i + num / 2);
            }
        }
        num /= 2;
    }
    for reg in regs.iter_mut() {
        reg.bitonic_merge();
    }
}

/// Writes into `out` the permutation that numpy 2.4's default
/// `np.argsort(keys)` returns for a `float64` array on x86-64 with AVX2 or
/// AVX-512 (Intel x86-simd-sort's bitonic `argsort_n`; see the [module
/// documentation](self) for the algorithm and its provenance).
///
/// `out` is cleared first; once its capacity has reached `keys.len()` the
/// call does not allocate (the registers live on the stack).
///
/// Keys holding a NaN are argsorted like numpy does then (libstdc++'s
/// `std::sort`, NaN last).
///
/// # Panics
///
/// If `keys.len() > MAX_LEN` (256).
pub(crate) fn numpy_argsort(keys: &[f64], out: &mut Vec<usize>) {
    let n = keys.len();
    assert!(n <= MAX_LEN, "numpy_argsort reproduces numpy only up to {MAX_LEN} keys, got {n}");
    out.clear();
    // xss_argsort: nothing to do below two keys.
    if n < 2 {
        out.extend(0..n);
        return;
    }
    // numpy asks for the NaN check (`hasnan = true`): with a NaN anywhere
    // the whole array goes to `std::sort` with a NaN-last comparator.
    if keys.iter().any(|k| k.is_nan()) {
        out.extend(0..n);
        stdsort::sort(out, |a, b| nan_last_less(keys[a], keys[b]));
        return;
    }
    // Early exit for sorted keys (`std::is_sorted`, no NaN left here); the
    // network would return the identity for them anyway.
    if keys.windows(2).all(|w| w[0] <= w[1]) {
        out.extend(0..n);
        return;
    }
    // argsort_n_vec halves the register count while the keys fit in half.
    let mut vecs = MAX_VECS;
    while vecs > 1 && n * 2 <= vecs * LANES {
        vecs /= 2;
    }
    let mut regs = [Reg::PAD; MAX_VECS];
    let regs = &mut regs[..vecs];
    for (pos, &key) in keys.iter().enumerate() {
        regs[pos / LANES].key[pos % LANES] = key;
        regs[pos / LANES].idx[pos % LANES] = pos;
    }
    for reg in regs.iter_mut() {
        reg.sort();
    }
    // bitonic_fullmerge_n_vec: groups of 2, 4, ... registers.
    let mut group = 2;
    while group <= vecs {
        for chunk in regs.chunks_exact_mut(group) {
            bitonic_merge_group(chunk);
        }
        group *= 2;
    }
    out.extend(regs.iter().flat_map(|reg| reg.idx).take(n));
}

/// The comparator of x86-simd-sort's `std_argsort_withnan`: the usual `<`
/// between numbers, NaN after every number, two NaNs equivalent.
fn nan_last_less(a: f64, b: f64) -> bool {
    if !a.is_nan() && !b.is_nan() { a < b } else { !a.is_nan() }
}

/// libstdc++'s `std::sort` (introsort: median-of-three quicksort down to
/// runs of 16, heapsort past a depth of `2 * floor(log2(n))`, then one
/// insertion sort), step for step, for the NaN path of x86-simd-sort's
/// argsort. Not stable; its tie order is the one numpy returns when the keys
/// hold a NaN.
mod stdsort {
    /// `_S_threshold`: runs this short are left to the final insertion sort.
    const THRESHOLD: usize = 16;

    /// `std::sort(v.begin(), v.end(), less)`.
    pub(super) fn sort(v: &mut [usize], less: impl Fn(usize, usize) -> bool) {
        let n = v.len();
        if n < 2 {
            return;
        }
        let depth = 2 * n.ilog2() as usize;
        introsort_loop(v, depth, &less);
        final_insertion_sort(v, &less);
    }

    /// `std::__introsort_loop`: recurses on the right part, loops on the
    /// left one.
    fn introsort_loop(v: &mut [usize], mut depth: usize, less: &impl Fn(usize, usize) -> bool) {
        let mut last = v.len();
        while last > THRESHOLD {
            if depth == 0 {
                heap_sort(&mut v[..last], less);
                return;
            }
            depth -= 1;
            let cut = partition_pivot(&mut v[..last], less);
            introsort_loop(&mut v[cut..last], depth, less);
            last = cut;
        }
    }

    /// `std::__unguarded_partition_pivot`: the median of `v[1]`, `v[mid]`
    /// and `v[last - 1]` is moved to `v[0]` and used as the pivot.
    fn partition_pivot(v: &mut [usize], less: &impl Fn(usize, usize) -> bool) -> usize {
        let last = v.len();
        let mid = last / 2;
        move_median_to_first(v, 1, mid, last - 1, less);
        // std::__unguarded_partition(first + 1, last, first)
        let (mut lo, mut hi) = (1, last);
        loop {
            while less(v[lo], v[0]) {
                lo += 1;
            }
            hi -= 1;
            while less(v[0], v[hi]) {
                hi -= 1;
            }
            if lo >= hi {
                return lo;
            }
            v.swap(lo, hi);
            lo += 1;
        }
    }

    /// `std::__move_median_to_first(result = 0, a, b, c)`.
    fn move_median_to_first(v: &mut [usize], a: usize, b: usize, c: usize, less: &impl Fn(usize, usize) -> bool) {
        let median = if less(v[a], v[b]) {
            if less(v[b], v[c]) {
                b
            } else if less(v[a], v[c]) {
                c
            } else {
                a
            }
        } else if less(v[a], v[c]) {
            a
        } else if less(v[b], v[c]) {
            c
        } else {
            b
        };
        v.swap(0, median);
    }

    /// `std::__final_insertion_sort`: a guarded insertion sort of the first
    /// 16 elements, unguarded insertions for the rest.
    fn final_insertion_sort(v: &mut [usize], less: &impl Fn(usize, usize) -> bool) {
        let n = v.len();
        let guarded = n.min(THRESHOLD);
        // std::__insertion_sort(first, first + guarded)
        for i in 1..guarded {
            let val = v[i];
            if less(val, v[0]) {
                v.copy_within(0..i, 1);
                v[0] = val;
            } else {
                unguarded_linear_insert(v, i, less);
            }
        }
        // std::__unguarded_insertion_sort(first + 16, last)
        for i in guarded..n {
            unguarded_linear_insert(v, i, less);
        }
    }

    /// `std::__unguarded_linear_insert`: moves `v[pos]` left past every
    /// element it is less than (some element to its left is not greater).
    fn unguarded_linear_insert(v: &mut [usize], mut pos: usize, less: &impl Fn(usize, usize) -> bool) {
        let val = v[pos];
        while less(val, v[pos - 1]) {
            v[pos] = v[pos - 1];
            pos -= 1;
        }
        v[pos] = val;
    }

    /// `std::__partial_sort(first, last, last)`: `std::__make_heap` then
    /// `std::__sort_heap`.
    pub(super) fn heap_sort(v: &mut [usize], less: &impl Fn(usize, usize) -> bool) {
        let len = v.len();
        if len < 2 {
            return;
        }
        // std::__make_heap
        let mut parent = (len - 2) / 2;
        loop {
            let value = v[parent];
            adjust_heap(v, parent, len, value, less);
            if parent == 0 {
                break;
            }
            parent -= 1;
        }
        // std::__sort_heap: std::__pop_heap(first, last - 1, last - 1)
        let mut last = len;
        while last > 1 {
            last -= 1;
            let value = v[last];
            v[last] = v[0];
            adjust_heap(&mut v[..last], 0, last, value, less);
        }
    }

    /// `std::__adjust_heap`: sifts the hole at `hole` down to a leaf along
    /// the larger children, then `std::__push_heap`s `value` back up.
    fn adjust_heap(v: &mut [usize], mut hole: usize, len: usize, value: usize, less: &impl Fn(usize, usize) -> bool) {
        let top = hole;
        let mut child = hole;
        while child < (len - 1) / 2 {
            child = 2 * (child + 1);
            if less(v[child], v[child - 1]) {
                child -= 1;
            }
            v[hole] = v[child];
            hole = child;
        }
        if len % 2 == 0 && child == (len - 2) / 2 {
            child = 2 * (child + 1);
            v[hole] = v[child - 1];
            hole = child - 1;
        }
        // std::__push_heap(first, hole, top, value)
        while hole > top {
            let parent = (hole - 1) / 2;
            if !less(v[parent], value) {
                break;
            }
            v[hole] = v[parent];
            hole = parent;
        }
        v[hole] = value;
    }
}

#[cfg(test)]
mod tests {
    //! The golden corpus `tests/data/numpy_argsort.json` (recorded by
    //! `tools/golden/record_argsort.py` with numpy 2.4.6 on AVX-512) and
    //! property checks.

    use super::{MAX_LEN, nan_last_less, numpy_argsort};
    use serde_json::Value;

    const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

    fn corpus() -> Value {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/numpy_argsort.json");
        let text = std::fs::read_to_string(path).expect("read the argsort corpus");
        serde_json::from_str(&text).expect("parse the argsort corpus")
    }

    fn b64_value(c: u8) -> u8 {
        B64.iter().position(|&b| b == c).expect("base64 character") as u8
    }

    /// Standard base64 (with `=` padding) to bytes.
    fn b64_decode(s: &str) -> Vec<u8> {
        let mut out = Vec::new();
        for chunk in s.as_bytes().chunks(4) {
            let pad = chunk.iter().filter(|&&c| c == b'=').count();
            let mut acc = 0u32;
            for &c in chunk {
                acc = acc << 6 | if c == b'=' { 0 } else { u32::from(b64_value(c)) };
            }
            let bytes = acc.to_be_bytes();
            out.extend_from_slice(&bytes[1..4 - pad]);
        }
        out
    }

    fn case_keys(case: &Value) -> Vec<f64> {
        let values: Vec<f64> =
            case["values"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().parse().unwrap()).collect();
        let codes: Vec<usize> = match &case["codes"] {
            Value::String(s) => s.bytes().map(|c| usize::from(b64_value(c))).collect(),
            Value::Array(a) => a.iter().map(|c| c.as_u64().unwrap() as usize).collect(),
            other => panic!("bad codes {other}"),
        };
        codes.into_iter().map(|c| values[c]).collect()
    }

    #[test]
    fn argsort_matches_numpy_corpus() {
        let corpus = corpus();
        assert_eq!(corpus["generator"]["numpy"], "2.4.6");
        let cases = corpus["cases"].as_array().unwrap();
        let mut out = Vec::new();
        let mut lengths = [false; MAX_LEN + 1];
        let mut failures = Vec::new();
        for (i, case) in cases.iter().enumerate() {
            let keys = case_keys(case);
            let expected: Vec<usize> =
                b64_decode(case["argsort"].as_str().unwrap()).into_iter().map(usize::from).collect();
            assert_eq!(expected.len(), keys.len());
            lengths[keys.len()] = true;
            numpy_argsort(&keys, &mut out);
            if out != expected {
                failures.push(format!(
                    "case {i} ({}, n = {}): got {out:?}, numpy {expected:?}",
                    case["kind"],
                    keys.len()
                ));
            }
        }
        assert!(failures.is_empty(), "{} mismatches:\n{}", failures.len(), failures.join("\n"));
        assert!(lengths[1..].iter().all(|&seen| seen), "every length 1..=256 is in the corpus");
        assert!(cases.len() >= 600);
    }

    /// splitmix64, as in the recorder.
    struct SplitMix64(u64);

    impl SplitMix64 {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }

        fn below(&mut self, m: usize) -> usize {
            (self.next() % m as u64) as usize
        }
    }

    /// The recorder's `bulk_keys(n, r)`.
    fn bulk_keys(n: usize, r: usize) -> Vec<f64> {
        let mut g = SplitMix64(((n as u64) << 32) | r as u64);
        let draw = |m: usize, g: &mut SplitMix64| -> Vec<f64> { (0..n).map(|_| g.below(m) as f64).collect() };
        match r % 8 {
            0 => draw(3, &mut g),
            1 => draw(2, &mut g),
            2 => draw((n / 3).max(2), &mut g),
            3 => {
                let mut k = draw(4, &mut g);
                k.sort_by(|a, b| b.total_cmp(a));
                k
            }
            4 => draw(4 * n, &mut g),
            5 => (0..n).map(|_| (g.below(7) as f64).sqrt()).collect(),
            6 => (0..n).map(|_| if g.below(4) == 0 { f64::NAN } else { g.below(5) as f64 }).collect(),
            _ => {
                let mut k = draw(8, &mut g);
                k.sort_by(f64::total_cmp);
                for _ in 0..1 + n / 16 {
                    let (i, j) = (g.below(n), g.below(n));
                    k.swap(i, j);
                }
                k
            }
        }
    }

    #[test]
    fn argsort_matches_numpy_bulk_hashes() {
        let corpus = corpus();
        let bulk = &corpus["bulk"];
        let per_length = bulk["per_length"].as_u64().unwrap() as usize;
        let hashes = bulk["hashes"].as_array().unwrap();
        assert_eq!(hashes.len(), MAX_LEN);
        let mut out = Vec::new();
        let mut bad = Vec::new();
        for n in 1..=MAX_LEN {
            let mut h = FNV_OFFSET;
            for r in 0..per_length {
                numpy_argsort(&bulk_keys(n, r), &mut out);
                for &i in &out {
                    h = (h ^ i as u64).wrapping_mul(FNV_PRIME);
                }
                h = (h ^ 0xffff).wrapping_mul(FNV_PRIME);
            }
            if format!("{h:016x}") != hashes[n - 1].as_str().unwrap() {
                bad.push(n);
            }
        }
        assert!(bad.is_empty(), "bulk hash mismatch at lengths {bad:?}");
    }

    #[test]
    fn argsort_is_a_sorting_permutation() {
        let mut g = SplitMix64(0x5eed);
        let mut out = Vec::new();
        for round in 0..4000 {
            let n = 1 + g.below(MAX_LEN);
            let distinct = 1 + g.below(if round % 2 == 0 { 4 } else { n + 1 });
            let with_nan = round % 5 == 0;
            let keys: Vec<f64> = (0..n)
                .map(|_| if with_nan && g.below(6) == 0 { f64::NAN } else { g.below(distinct) as f64 * 0.25 })
                .collect();
            numpy_argsort(&keys, &mut out);
            let mut seen = vec![false; n];
            for &i in &out {
                assert!(i < n && !seen[i], "not a permutation: {out:?}");
                seen[i] = true;
            }
            assert_eq!(out.len(), n);
            // Sorted (NaN last): equal keys can only have been permuted
            // among themselves.
            for w in out.windows(2) {
                assert!(!nan_last_less(keys[w[1]], keys[w[0]]), "not sorted at {w:?}: {keys:?} -> {out:?}");
            }
        }
    }

    #[test]
    fn argsort_known_values_and_no_allocation() {
        let mut out = Vec::with_capacity(MAX_LEN);
        numpy_argsort(&[1.0, 1.0, 0.0, 0.0], &mut out);
        assert_eq!(out, [3, 2, 1, 0]); // a stable sort gives [2, 3, 0, 1]
        numpy_argsort(&[], &mut out);
        assert!(out.is_empty());
        numpy_argsort(&[5.0], &mut out);
        assert_eq!(out, [0]);
        let ptr = out.as_ptr();
        let keys: Vec<f64> = (0..MAX_LEN).map(|i| ((i * 37) % 5) as f64).collect();
        for n in 0..=MAX_LEN {
            numpy_argsort(&keys[..n], &mut out);
        }
        assert_eq!(out.as_ptr(), ptr, "the output buffer was reallocated");
        assert_eq!(out.capacity(), MAX_LEN);
    }

    #[test]
    #[should_panic(expected = "up to 256 keys")]
    fn argsort_rejects_long_input() {
        numpy_argsort(&[0.0; MAX_LEN + 1], &mut Vec::new());
    }
}
