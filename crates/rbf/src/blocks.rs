//! Block views of the features a TD-style update needs, so that learners never do block index
//! arithmetic themselves.
//!
//! φ(s, a) is zero outside the block of action a (Eq. 30n), so a TD feature difference
//! h = φ(s, a) − γ φ(s', a') has at most two non-zero blocks. [`TdBlocks`] holds them, with
//! the two actions, and answers what an update asks of h: its dense form, its squared norm and
//! the two values φ(s, a)ᵀθ and φ(s', a')ᵀθ. [`BlockCache`] keeps every action's block at one
//! observation, so that a decision which evaluated them at s hands them to the update at s.

use crate::map::block_dot;
use crate::{BlockFeatures, RbfError, td_feature_sq_norm};

/// The two non-zero blocks of h = φ(s, a) − γ φ(s', a'): φ(s, a)'s block (the *current* one)
/// and φ(s', a')'s (the *next* one).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TdBlocks {
    current: Vec<f64>,
    action: usize,
    next: Vec<f64>,
    next_action: usize,
}

impl TdBlocks {
    /// Zero blocks sized for `features`.
    pub fn new(features: &impl BlockFeatures) -> Self {
        let bl = features.block_len();
        Self { current: vec![0.0; bl], action: 0, next: vec![0.0; bl], next_action: 0 }
    }

    /// Evaluate φ(s, a)'s block, or take it from `cache` when the cache holds observation `s`.
    pub fn set_current(
        &mut self,
        features: &impl BlockFeatures,
        cache: Option<&BlockCache>,
        s: &[f64],
        a: usize,
    ) -> Result<(), RbfError> {
        match cache.and_then(|c| c.block(s, a)) {
            Some(block) => self.current.copy_from_slice(block),
            None => features.block_into(s, a, &mut self.current)?,
        }
        self.action = a;
        Ok(())
    }

    /// φ(s, a)'s block from `cache`, which is made to hold `s` first ([`BlockCache::hold`]): a
    /// decision that scores every action at s evaluates the features there once.
    pub fn set_current_held(
        &mut self,
        features: &impl BlockFeatures,
        cache: &mut BlockCache,
        s: &[f64],
        a: usize,
    ) -> Result<(), RbfError> {
        cache.hold(features, s)?;
        self.set_current(features, Some(cache), s, a)
    }

    /// Evaluate φ(s', a')'s block for a given a'.
    pub fn set_next(&mut self, features: &impl BlockFeatures, s_next: &[f64], a_next: usize) -> Result<(), RbfError> {
        features.block_into(s_next, a_next, &mut self.next)?;
        self.next_action = a_next;
        Ok(())
    }

    /// a* = argmax_a' φ(s', a')ᵀθ (lowest index on ties) with its block as the next one;
    /// returns (a*, φ(s', a*)ᵀθ).
    pub fn set_greedy_next(
        &mut self,
        features: &impl BlockFeatures,
        s_next: &[f64],
        theta: &[f64],
    ) -> Result<(usize, f64), RbfError> {
        let (a, q) = features.greedy_into(s_next, theta, &mut self.next)?;
        self.next_action = a;
        Ok((a, q))
    }

    /// Take φ(s', a')'s block from elsewhere (a SARSA step's φ(s', a') is the next step's
    /// φ(s, a), already evaluated).
    pub fn set_next_block(&mut self, block: &[f64], a_next: usize) {
        self.next.copy_from_slice(block);
        self.next_action = a_next;
    }

    /// The current block (φ(s, a) at its action's offset).
    pub fn current(&self) -> &[f64] {
        &self.current
    }

    /// a.
    pub fn action(&self) -> usize {
        self.action
    }

    /// a'.
    pub fn next_action(&self) -> usize {
        self.next_action
    }

    /// φ(s, a)ᵀθ.
    pub fn current_value(&self, theta: &[f64]) -> f64 {
        block_dot(&self.current, self.action, theta)
    }

    /// φ(s', a')ᵀθ.
    pub fn next_value(&self, theta: &[f64]) -> f64 {
        block_dot(&self.next, self.next_action, theta)
    }

    /// ‖φ(s, a) − γ φ(s', a')‖² in O(N_b) (algorithms.md §6).
    pub fn sq_norm(&self, gamma: f64) -> f64 {
        td_feature_sq_norm(&self.current, self.action, &self.next, self.next_action, gamma)
    }

    /// Dense φ(s, a) into `out` (length L).
    pub fn write_current(&self, out: &mut [f64]) {
        let bl = self.current.len();
        out.fill(0.0);
        out[self.action * bl..(self.action + 1) * bl].copy_from_slice(&self.current);
    }

    /// Dense h = φ(s, a) − γ φ(s', a') into `out` (length L).
    pub fn write_difference(&self, gamma: f64, out: &mut [f64]) {
        self.write_current(out);
        let bl = self.next.len();
        for (x, b) in out[self.next_action * bl..(self.next_action + 1) * bl].iter_mut().zip(&self.next) {
            *x -= gamma * b;
        }
    }
}

/// Every action's block at one observation, kept until the features change.
///
/// The default cache is empty; [`fill`](Self::fill) sizes it for the features it is given.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BlockCache {
    obs: Vec<f64>,
    blocks: Vec<f64>,
    block_len: usize,
    valid: bool,
}

impl BlockCache {
    /// An empty cache sized for `features`.
    pub fn new(features: &impl BlockFeatures) -> Self {
        Self {
            obs: vec![0.0; features.obs_dim()],
            blocks: vec![0.0; features.len()],
            block_len: features.block_len(),
            valid: false,
        }
    }

    /// Evaluate every action's block at `s` (a shared bank once).
    pub fn fill(&mut self, features: &impl BlockFeatures, s: &[f64]) -> Result<(), RbfError> {
        self.valid = false;
        // no-ops once sized: a cache made by `new` or filled before never reallocates
        self.block_len = features.block_len();
        self.blocks.resize(features.len(), 0.0);
        self.obs.resize(features.obs_dim(), 0.0);
        let (blocks, bl) = (&mut self.blocks, self.block_len);
        features.for_each_block(s, |a, block| blocks[a * bl..(a + 1) * bl].copy_from_slice(block))?;
        self.obs.copy_from_slice(s);
        self.valid = true;
        Ok(())
    }

    /// Make the cache hold `s`: [`fill`](Self::fill) unless it already does. A decision that
    /// scores every action at one observation evaluates the features there once this way.
    pub fn hold(&mut self, features: &impl BlockFeatures, s: &[f64]) -> Result<(), RbfError> {
        if self.holds(s) { Ok(()) } else { self.fill(features, s) }
    }

    /// Whether the cache holds the blocks of observation `s`.
    pub fn holds(&self, s: &[f64]) -> bool {
        self.valid && self.obs == s
    }

    /// Forget the blocks (call whenever the features change).
    pub fn invalidate(&mut self) {
        self.valid = false;
    }

    /// The block of action `a` if the cache holds observation `s`.
    pub fn block(&self, s: &[f64], a: usize) -> Option<&[f64]> {
        self.holds(s).then(|| &self.blocks[a * self.block_len..(a + 1) * self.block_len])
    }

    /// The blocks of every action in order, with their actions (after [`fill`](Self::fill));
    /// none for a cache that was never sized.
    pub fn blocks(&self) -> impl Iterator<Item = (usize, &[f64])> {
        // an unsized (default) cache holds no blocks; `max(1)` keeps the chunk size legal
        self.blocks.chunks_exact(self.block_len.max(1)).enumerate()
    }

    /// argmax_a φ(s, a)ᵀθ over the cached blocks (lowest index on ties).
    pub fn greedy(&self, theta: &[f64]) -> usize {
        let mut best = (0, f64::NEG_INFINITY);
        for (a, block) in self.blocks() {
            let q = block_dot(block, a, theta);
            if a == 0 || q > best.1 {
                best = (a, q);
            }
        }
        best.0
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        (self.obs.len() + self.blocks.len()) * 8
    }
}

impl TdBlocks {
    /// Check a decoded pair, at `path`, for `features`: both blocks of the feature map's block
    /// length and finite, both actions among its actions.
    pub fn validate_for(
        &self,
        path: &makrl_core::FieldPath,
        features: &impl BlockFeatures,
    ) -> Result<(), makrl_core::InvalidState> {
        let bl = features.block_len();
        path.check_len("current", self.current.len(), bl)?;
        path.check_len("next", self.next.len(), bl)?;
        path.check_finite("current", &self.current)?;
        path.check_finite("next", &self.next)?;
        path.check_index("action", self.action, features.n_actions())?;
        path.check_index("next_action", self.next_action, features.n_actions())
    }
}

impl BlockCache {
    /// Check a decoded cache, at `path`, for `features`: empty (never filled), or holding an
    /// observation and every action's block of the feature map, all finite.
    pub fn validate_for(
        &self,
        path: &makrl_core::FieldPath,
        features: &impl BlockFeatures,
    ) -> Result<(), makrl_core::InvalidState> {
        let empty = self.obs.is_empty() && self.blocks.is_empty() && self.block_len == 0 && !self.valid;
        if !empty {
            path.check_len("obs", self.obs.len(), features.obs_dim())?;
            path.check_len("blocks", self.blocks.len(), features.len())?;
            path.check_eq("block_len", self.block_len, features.block_len())?;
        }
        path.check_finite("obs", &self.obs)?;
        path.check_finite("blocks", &self.blocks)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Features, RbfConfig};
    use rand::SeedableRng;

    fn features() -> Features {
        RbfConfig { n_rbf: 4, ..RbfConfig::default() }.build(3, 2, &mut rand_pcg::Pcg64::seed_from_u64(5)).unwrap()
    }

    #[test]
    fn an_unsized_cache_has_no_blocks_until_filled() {
        let f = features();
        let mut cache = BlockCache::default();
        assert_eq!(cache.blocks().count(), 0);
        let s: Vec<f64> = (0..f.obs_dim()).map(|i| 0.1 * i as f64 - 0.2).collect();
        assert!(cache.block(&s, 0).is_none());
        cache.fill(&f, &s).unwrap();
        assert_eq!(cache.blocks().count(), f.len() / f.block_len());
        assert!(cache.blocks().all(|(_, b)| b.len() == f.block_len()));
    }

    #[test]
    fn td_blocks_match_the_dense_difference() {
        let f = features();
        let (s, s2) = ([0.3, -0.2], [0.1, 0.4]);
        let theta: Vec<f64> = (0..f.len()).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut pair = TdBlocks::new(&f);
        pair.set_current(&f, None, &s, 1).unwrap();
        let (a_star, q_star) = pair.set_greedy_next(&f, &s2, &theta).unwrap();
        assert_eq!((a_star, q_star), f.greedy(&s2, &theta).unwrap());
        let mut dense_s = vec![0.0; f.len()];
        let mut dense_n = vec![0.0; f.len()];
        f.dense_into(&s, 1, &mut dense_s).unwrap();
        f.dense_into(&s2, a_star, &mut dense_n).unwrap();
        let mut h = vec![0.0; f.len()];
        pair.write_difference(0.9, &mut h);
        for i in 0..f.len() {
            assert!((h[i] - (dense_s[i] - 0.9 * dense_n[i])).abs() < 1e-15);
        }
        let sq: f64 = h.iter().map(|x| x * x).sum();
        assert!((pair.sq_norm(0.9) - sq).abs() < 1e-12);
        let dot = |x: &[f64]| x.iter().zip(&theta).map(|(a, b)| a * b).sum::<f64>();
        assert!((pair.current_value(&theta) - dot(&dense_s)).abs() < 1e-12);
        assert!((pair.next_value(&theta) - dot(&dense_n)).abs() < 1e-12);
    }

    #[test]
    fn the_cache_serves_only_its_observation() {
        let f = features();
        let theta: Vec<f64> = (0..f.len()).map(|i| (i as f64 * 0.11).cos()).collect();
        let mut cache = BlockCache::new(&f);
        let s = [0.5, 0.5];
        assert!(cache.block(&s, 0).is_none());
        cache.fill(&f, &s).unwrap();
        assert_eq!(cache.greedy(&theta), f.greedy(&s, &theta).unwrap().0);
        let mut direct = vec![0.0; f.block_len()];
        f.block_into(&s, 2, &mut direct).unwrap();
        assert_eq!(cache.block(&s, 2).unwrap(), &direct[..]);
        assert!(cache.block(&[0.5, 0.6], 2).is_none());
        cache.invalidate();
        assert!(cache.block(&s, 2).is_none());
    }

    #[test]
    fn holding_an_observation_fills_once_and_refills_when_stale() {
        let f = features();
        let (s, t) = ([0.5, 0.5], [-0.2, 0.9]);
        // an empty default cache sizes itself on its first fill
        let mut cache = BlockCache::default();
        cache.hold(&f, &s).unwrap();
        let mut made = BlockCache::new(&f);
        made.fill(&f, &s).unwrap();
        assert_eq!(cache, made);
        // holding s again keeps its blocks even if the features have changed meanwhile:
        // the owner must invalidate the cache when it changes them
        let mut moved = f.clone();
        moved.banks_mut()[0] = features_with_width(3.0).banks()[0].clone();
        cache.hold(&moved, &s).unwrap();
        assert_eq!(cache, made);
        cache.invalidate();
        cache.hold(&moved, &s).unwrap();
        let mut direct = vec![0.0; moved.block_len()];
        moved.block_into(&s, 1, &mut direct).unwrap();
        assert_eq!(cache.block(&s, 1).unwrap(), &direct[..]);
        assert_ne!(cache.block(&s, 1).unwrap(), made.block(&s, 1).unwrap());
        // another observation is evaluated afresh
        cache.hold(&moved, &t).unwrap();
        assert!(!cache.holds(&s) && cache.holds(&t));
        moved.block_into(&t, 1, &mut direct).unwrap();
        assert_eq!(cache.block(&t, 1).unwrap(), &direct[..]);
        // a non-finite observation is refused and leaves nothing held
        assert!(cache.hold(&moved, &[f64::NAN, 0.0]).is_err());
        assert!(!cache.holds(&t));
    }

    fn features_with_width(width: f64) -> Features {
        RbfConfig { n_rbf: 4, width: crate::WidthInit::Fixed(width), ..RbfConfig::default() }
            .build(3, 2, &mut rand_pcg::Pcg64::seed_from_u64(5))
            .unwrap()
    }
}
