//! Which RBFs are in use: a unit is *alive* in a stretch of experience when its value exceeded
//! a threshold at one or more of the states visited. A dead RBF adds nothing to any value, so
//! counting the living ones tells whether a feature map has degenerated to its bias terms
//! (e.g. centres carried far outside the observed range by large gradient steps).

use crate::{BlockCache, BlockFeatures, RbfError};

/// The alive flags of every RBF of a feature map (bank-major: bank b's unit n is at
/// `b · N_b + n`), accumulated over the states passed to [`AliveTracker::visit`] since the last
/// [`AliveTracker::reset`].
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AliveTracker {
    threshold: f64,
    alive: Vec<bool>,
}

impl AliveTracker {
    /// A tracker for `features`: a unit counts as alive when φ_n(s) > `threshold` at a visited s.
    pub fn new(features: &impl BlockFeatures, threshold: f64) -> Self {
        Self { threshold, alive: vec![false; features.units()] }
    }

    /// Forget every visit.
    pub fn reset(&mut self) {
        self.alive.fill(false);
    }

    /// Record a training step's visited states: `s`, and `s_next` too when the episode ends
    /// there (no later step will visit it). The blocks of `s` come from `cache` when it holds
    /// them (the decision at `s` evaluated them with the same features).
    pub fn visit_step(
        &mut self,
        features: &impl BlockFeatures,
        cache: Option<&BlockCache>,
        s: &[f64],
        s_next: &[f64],
        episode_end: bool,
    ) -> Result<(), RbfError> {
        self.visit(features, cache, s)?;
        if episode_end {
            self.visit(features, None, s_next)?;
        }
        Ok(())
    }

    /// Record the visited state `s`: its blocks from `cache` when it holds them (evaluated
    /// with these features), else every bank is evaluated there (a shared bank once).
    /// Allocation-free for N_b < 256.
    pub fn visit(
        &mut self,
        features: &impl BlockFeatures,
        cache: Option<&BlockCache>,
        s: &[f64],
    ) -> Result<(), RbfError> {
        if let Some(held) = cache.filter(|c| c.holds(s)) {
            return self.visit_blocks(features, held.blocks());
        }
        self.check(features)?;
        let (threshold, nb, alive) = (self.threshold, features.block_len() - 1, &mut self.alive);
        features.for_each_block(s, |a, block| mark(alive, features.bank_of(a), nb, threshold, block))
    }

    /// Record a visited state from its blocks `[1, φ(s)…]`, one per action.
    fn visit_blocks<'a>(
        &mut self,
        features: &impl BlockFeatures,
        blocks: impl Iterator<Item = (usize, &'a [f64])>,
    ) -> Result<(), RbfError> {
        self.check(features)?;
        let (threshold, nb) = (self.threshold, features.block_len() - 1);
        for (a, block) in blocks {
            mark(&mut self.alive, features.bank_of(a), nb, threshold, block);
        }
        Ok(())
    }

    fn check(&self, features: &impl BlockFeatures) -> Result<(), RbfError> {
        if self.alive.len() != features.units() {
            return Err(RbfError::Shape {
                what: "alive tracker",
                message: format!("built for {} units, the features have {}", self.alive.len(), features.units()),
            });
        }
        Ok(())
    }

    /// (alive, total) units since the last reset.
    pub fn usage(&self) -> (usize, usize) {
        (self.alive.iter().filter(|a| **a).count(), self.alive.len())
    }
}

/// Flag bank `bank`'s units whose value in `block` (`[1, φ…]`) exceeds `threshold`.
fn mark(alive: &mut [bool], bank: usize, nb: usize, threshold: f64, block: &[f64]) {
    for (flag, phi) in alive[bank * nb..(bank + 1) * nb].iter_mut().zip(&block[1..]) {
        *flag |= *phi > threshold;
    }
}

impl AliveTracker {
    /// Check a decoded tracker, at `path`, for `features`: one flag per unit of every bank and
    /// a threshold in [0, 1].
    pub fn validate_for(
        &self,
        path: &makrl_core::FieldPath,
        features: &impl BlockFeatures,
    ) -> Result<(), makrl_core::InvalidState> {
        path.check_len("alive", self.alive.len(), features.units())?;
        path.check_in("threshold", self.threshold, 0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CovarianceKind, Features, RbfBank, Sharing};

    fn features(sharing: Sharing, banks: usize) -> Features {
        let bank =
            || RbfBank::new(vec![vec![0.0], vec![5.0], vec![-40.0]], vec![vec![1.0]; 3], CovarianceKind::Full).unwrap();
        Features::new(banks, sharing, (0..if sharing == Sharing::Shared { 1 } else { banks }).map(|_| bank()).collect())
            .unwrap()
    }

    #[test]
    fn a_unit_is_alive_once_it_exceeds_the_threshold_at_a_visited_state() {
        let f = features(Sharing::Shared, 2);
        let mut t = AliveTracker::new(&f, 1e-12);
        assert_eq!(t.usage(), (0, 3));
        // at s = 0: φ = (1, e^{−12.5} ≈ 3.7e−6, e^{−800} = 0)
        t.visit(&f, None, &[0.0]).unwrap();
        assert_eq!(t.usage(), (2, 3));
        // exp(−½·7.4²) ≈ 1.3e−12 > 1e−12 for the unit at 5 seen from 12.4, the unit at −40 still dead
        t.visit(&f, None, &[12.4]).unwrap();
        assert_eq!(t.usage(), (2, 3));
        t.visit(&f, None, &[-39.0]).unwrap();
        assert_eq!(t.usage(), (3, 3));
        t.reset();
        assert_eq!(t.usage(), (0, 3));
        // far from every centre: exp(−½·100²) underflows for all three
        t.visit(&f, None, &[100.0]).unwrap();
        assert_eq!(t.usage(), (0, 3));
    }

    #[test]
    fn per_action_banks_are_counted_separately() {
        let mut f = features(Sharing::PerAction, 2);
        f.banks_mut()[1].set_centre(0, &[1000.0]).unwrap();
        let mut t = AliveTracker::new(&f, 1e-12);
        t.visit(&f, None, &[0.0]).unwrap();
        // bank 0: units at 0 and 5 alive; bank 1: only the unit at 5
        assert_eq!(t.usage(), (3, 6));
        assert!(t.visit(&features(Sharing::Shared, 2), None, &[0.0]).is_err());
    }

    #[test]
    fn a_step_visited_through_a_cache_counts_what_an_evaluation_counts() {
        for sharing in [Sharing::Shared, Sharing::PerAction] {
            let mut f = features(sharing, 2);
            if sharing == Sharing::PerAction {
                f.banks_mut()[1].set_centre(0, &[1000.0]).unwrap();
            }
            let (s, s_next) = ([0.0], [-39.0]);
            let mut cache = BlockCache::new(&f);
            cache.fill(&f, &s).unwrap();
            for episode_end in [false, true] {
                let (mut cached, mut direct) = (AliveTracker::new(&f, 1e-12), AliveTracker::new(&f, 1e-12));
                cached.visit_step(&f, Some(&cache), &s, &s_next, episode_end).unwrap();
                direct.visit_step(&f, None, &s, &s_next, episode_end).unwrap();
                assert_eq!(cached, direct, "{sharing:?}, episode end {episode_end}");
                // a cache of another observation is not used for s
                let (mut elsewhere, mut fresh) = (AliveTracker::new(&f, 1e-12), AliveTracker::new(&f, 1e-12));
                elsewhere.visit_step(&f, Some(&cache), &[100.0], &s_next, episode_end).unwrap();
                fresh.visit_step(&f, None, &[100.0], &s_next, episode_end).unwrap();
                assert_eq!(elsewhere, fresh);
                assert_ne!(elsewhere, direct);
            }
        }
    }
}
