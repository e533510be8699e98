//! Reproducible, independent random streams.
//!
//! Every random number in makrl comes from a stream named by a path of labels from one base
//! seed, e.g. `seed → "repeat" 3 → "agent" 1 → Exploration`. Two different paths give
//! statistically independent streams; the same path always gives the same stream, whatever
//! the thread count or the order in which streams are created. That is what makes results
//! byte-identical for any `--jobs`.

/// The generator behind every makrl stream: PCG-XSL-RR 128/64 (`rand_pcg::Pcg64`).
pub type MakrlRng = rand_pcg::Pcg64;

/// What a stream is used for. Each purpose gets its own stream, so adding draws for one
/// purpose never shifts another's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Purpose {
    /// Parameter initialisation (RBF centres, network weights, θ₀ draws).
    Init,
    /// Action exploration (ε-greedy draws, Thompson samples, exploration noise).
    Exploration,
    /// Environment resets.
    Environment,
    /// Replay-buffer sampling.
    Replay,
    /// Anything else, named.
    Named(&'static str),
}

impl Purpose {
    fn label(self) -> &'static str {
        match self {
            Purpose::Init => "init",
            Purpose::Exploration => "exploration",
            Purpose::Environment => "environment",
            Purpose::Replay => "replay",
            Purpose::Named(s) => s,
        }
    }
}

/// A node in the tree of seeds. Cheap to copy; deriving a child never consumes randomness.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SeedTree {
    key: u64,
}

/// SplitMix64 finaliser: a bijective 64-bit mixer with full avalanche.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// FNV-1a over the label bytes: a stable (platform- and version-independent) string hash.
fn fnv1a(label: &str) -> u64 {
    label.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3))
}

impl SeedTree {
    /// The root of a tree.
    pub fn new(seed: u64) -> Self {
        Self { key: mix(seed ^ 0x6d61_6b72_6c00_0000) }
    }

    /// The child named `label`.
    pub fn child(self, label: &str) -> Self {
        Self { key: mix(self.key.rotate_left(17) ^ mix(fnv1a(label))) }
    }

    /// The `index`-th child (repeat number, agent index, ...).
    pub fn index(self, index: u64) -> Self {
        Self { key: mix(self.key.rotate_left(29) ^ mix(index.wrapping_add(0x9e37_79b9_7f4a_7c15))) }
    }

    /// `self → label → index`, the usual way to name "repeat 3" or "agent 1".
    pub fn labelled(self, label: &str, index: u64) -> Self {
        self.child(label).index(index)
    }

    /// The child for a purpose.
    pub fn purpose(self, purpose: Purpose) -> Self {
        self.child(purpose.label())
    }

    /// A 64-bit seed for libraries that want one.
    pub fn seed_u64(self) -> u64 {
        mix(self.key ^ 0x5eed)
    }

    /// The generator of this node.
    pub fn rng(self) -> MakrlRng {
        let a = mix(self.key ^ 1);
        let b = mix(self.key ^ 2);
        let c = mix(self.key ^ 3);
        let d = mix(self.key ^ 4);
        let state = (u128::from(a) << 64) | u128::from(b);
        let stream = (u128::from(c) << 64) | u128::from(d);
        MakrlRng::new(state, stream)
    }
}

/// A standard normal draw (Box–Muller) from any generator: every makrl crate that needs Gaussian
/// noise uses this one, so a seed fixes the same numbers everywhere.
pub fn standard_normal<R: rand::Rng + ?Sized>(rng: &mut R) -> f64 {
    use rand::RngExt;
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The stream for (seed, repeat, agent, purpose): `seed → "repeat" r → "agent" a → purpose`.
pub fn stream_rng(seed: u64, repeat: u64, agent: u64, purpose: Purpose) -> MakrlRng {
    SeedTree::new(seed).labelled("repeat", repeat).labelled("agent", agent).purpose(purpose).rng()
}

impl From<SeedTree> for MakrlRng {
    fn from(tree: SeedTree) -> Self {
        tree.rng()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;
    use std::collections::HashSet;

    fn first(mut r: MakrlRng) -> u64 {
        r.next_u64()
    }

    #[test]
    fn same_path_same_stream() {
        let a: Vec<u64> =
            (0..5).map(|_| 0).scan(stream_rng(7, 2, 1, Purpose::Init), |r, _| Some(r.next_u64())).collect();
        let b: Vec<u64> =
            (0..5).map(|_| 0).scan(stream_rng(7, 2, 1, Purpose::Init), |r, _| Some(r.next_u64())).collect();
        assert_eq!(a, b);
    }

    #[test]
    fn different_paths_differ() {
        let mut seen = HashSet::new();
        for seed in 0..4 {
            for repeat in 0..4 {
                for agent in 0..4 {
                    for p in [
                        Purpose::Init,
                        Purpose::Exploration,
                        Purpose::Environment,
                        Purpose::Replay,
                        Purpose::Named("x"),
                    ] {
                        assert!(seen.insert(first(stream_rng(seed, repeat, agent, p))));
                    }
                }
            }
        }
        // swapping repeat and agent must not collide either
        assert_ne!(first(stream_rng(0, 1, 2, Purpose::Init)), first(stream_rng(0, 2, 1, Purpose::Init)));
        assert_ne!(
            SeedTree::new(0).child("ab").child("c").seed_u64(),
            SeedTree::new(0).child("a").child("bc").seed_u64()
        );
    }

    /// Pins the derivation: every stored result depends on it, so a change must be deliberate.
    #[test]
    fn derivation_is_pinned() {
        let v = first(stream_rng(0, 0, 0, Purpose::Init));
        let w = first(SeedTree::new(42).child("scenario").index(3).rng());
        assert_eq!((v, w), (PINNED.0, PINNED.1), "stream derivation changed: {v:#x} {w:#x}");
    }
    const PINNED: (u64, u64) = (0x7f36_bb71_04ab_2bb5, 0xd849_90c2_0ec8_ef2c);

    #[test]
    fn streams_look_uniform() {
        // mean of 2^-64-scaled draws over 10^4 samples: within 5 sigma of 1/2
        let mut r = stream_rng(1, 0, 0, Purpose::Exploration);
        let n = 10_000;
        let mean: f64 = (0..n).map(|_| r.next_u64() as f64 / u64::MAX as f64).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 5.0 * (1.0 / 12.0f64).sqrt() / (n as f64).sqrt(), "{mean}");
    }
}
