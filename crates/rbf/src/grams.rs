//! The sums a batch refit of the LSTD head needs, accumulated block by block from a stored
//! stream of transitions on a fixed feature map.
//!
//! For transitions j = 1..N in chronological order, with φ_j = φ(x_j, a_j),
//! φ'_j = φ(x'_j, a*_j), the TD feature difference h_j = φ_j − γ_j φ'_j and the forgetting
//! weights ω_j = β^{N−j} (the newest transition weighs 1, as in the recursion):
//!
//! ```text
//!     A = Σ ω_j φ_j h_jᵀ      G = Σ ω_j φ_j φ_jᵀ      b = Σ ω_j φ_j r_j
//!     G₁ = Σ φ_j φ_jᵀ         b₁ = Σ φ_j r_j          (unweighted: a reward model without forgetting)
//! ```
//!
//! φ_j is zero outside the block of a_j and φ'_j outside that of a*_j, so a transition touches
//! the (a_j, a_j) block of A and G and, when γ_j ≠ 0, the (a_j, a*_j) block of A: O(m²) per
//! transition with blocks of length m, not O(L²). A shared bank is evaluated once per
//! observation.

use crate::bank::RbfError;
use crate::map::{BlockFeatures, check_action};

/// One stored transition, as the refit reads it.
#[derive(Clone, Copy, Debug)]
pub struct GramTransition<'a> {
    /// The observation x_j.
    pub x: &'a [f64],
    /// The action a_j taken there.
    pub action: usize,
    /// The reward r_j.
    pub reward: f64,
    /// The next observation x'_j.
    pub next: &'a [f64],
    /// The bootstrap action a*_j at x'_j.
    pub next_action: usize,
    /// γ_j: the discount, 0 at a cut terminal.
    pub discount: f64,
}

/// The refit's sums (dense L × L, column-major: entry (i, k) at `k · L + i`).
#[derive(Clone, Debug, PartialEq)]
pub struct BlockGrams {
    /// L.
    pub len: usize,
    /// N, the transitions summed.
    pub count: usize,
    /// A = Σ ω_j φ_j h_jᵀ.
    pub a: Vec<f64>,
    /// G = Σ ω_j φ_j φ_jᵀ (block-diagonal).
    pub g: Vec<f64>,
    /// b = Σ ω_j φ_j r_j.
    pub b: Vec<f64>,
    /// G₁ = Σ φ_j φ_jᵀ.
    pub g1: Vec<f64>,
    /// b₁ = Σ φ_j r_j.
    pub b1: Vec<f64>,
}

impl BlockGrams {
    /// The sums over `transitions` (chronological) on `features`, forgetting factor `beta`
    /// in (0, 1].
    pub fn accumulate<'a, F: BlockFeatures>(
        features: &F,
        transitions: &[GramTransition<'a>],
        beta: f64,
    ) -> Result<Self, RbfError> {
        if !(beta > 0.0 && beta <= 1.0) {
            return Err(RbfError::Shape { what: "forgetting", message: format!("{beta} is not in (0, 1]") });
        }
        let (l, m, n) = (features.len(), features.block_len(), transitions.len());
        let mut out = Self {
            len: l,
            count: n,
            a: vec![0.0; l * l],
            g: vec![0.0; l * l],
            b: vec![0.0; l],
            g1: vec![0.0; l * l],
            b1: vec![0.0; l],
        };
        let (mut u, mut v) = (vec![0.0; m], vec![0.0; m]);
        for (j, t) in transitions.iter().enumerate() {
            check_action(t.action, features.n_actions())?;
            check_action(t.next_action, features.n_actions())?;
            if !t.reward.is_finite() || !t.discount.is_finite() {
                return Err(RbfError::NonFinite { what: "transition" });
            }
            let w = beta.powi((n - 1 - j) as i32);
            features.block_into(t.x, t.action, &mut u)?;
            let (oa, ob) = (t.action * m, t.next_action * m);
            for k in 0..m {
                let col = (oa + k) * l + oa;
                for i in 0..m {
                    let uu = u[i] * u[k];
                    out.g[col + i] += w * uu;
                    out.g1[col + i] += uu;
                    out.a[col + i] += w * uu;
                }
                out.b[oa + k] += w * u[k] * t.reward;
                out.b1[oa + k] += u[k] * t.reward;
            }
            if t.discount != 0.0 {
                features.block_into(t.next, t.next_action, &mut v)?;
                for (k, vk) in v.iter().enumerate() {
                    let col = (ob + k) * l + oa;
                    let c = w * t.discount * vk;
                    for (x, ui) in out.a[col..col + m].iter_mut().zip(&u) {
                        *x -= c * ui;
                    }
                }
            }
        }
        Ok(out)
    }
}

/// Σ ω_j c_j φ_j φ_jᵀ over `transitions` (dense L × L, column-major), c_j = `weight(t_j, u_j,
/// u'_j)` from the transition and its two blocks (u'_j is φ'_j's block when γ_j ≠ 0, else
/// zeros): the sandwich meat of a batch refit, whose weights may depend on each residual.
pub fn weighted_gram<F: BlockFeatures>(
    features: &F,
    transitions: &[GramTransition<'_>],
    beta: f64,
    mut weight: impl FnMut(&GramTransition<'_>, &[f64], &[f64]) -> f64,
) -> Result<Vec<f64>, RbfError> {
    let (l, m, n) = (features.len(), features.block_len(), transitions.len());
    let mut out = vec![0.0; l * l];
    let (mut u, mut v) = (vec![0.0; m], vec![0.0; m]);
    for (j, t) in transitions.iter().enumerate() {
        check_action(t.action, features.n_actions())?;
        features.block_into(t.x, t.action, &mut u)?;
        if t.discount != 0.0 {
            check_action(t.next_action, features.n_actions())?;
            features.block_into(t.next, t.next_action, &mut v)?;
        } else {
            v.fill(0.0);
        }
        let c = beta.powi((n - 1 - j) as i32) * weight(t, &u, &v);
        if !c.is_finite() {
            return Err(RbfError::NonFinite { what: "meat weight" });
        }
        let oa = t.action * m;
        for k in 0..m {
            let col = (oa + k) * l + oa;
            for i in 0..m {
                out[col + i] += c * u[i] * u[k];
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FourierConfig, RbfConfig};
    use rand::{RngExt, SeedableRng};

    /// The sums from dense φ's, entry by entry.
    fn dense<F: BlockFeatures>(f: &F, ts: &[GramTransition<'_>], beta: f64) -> BlockGrams {
        let l = f.len();
        let n = ts.len();
        let mut out = BlockGrams {
            len: l,
            count: n,
            a: vec![0.0; l * l],
            g: vec![0.0; l * l],
            b: vec![0.0; l],
            g1: vec![0.0; l * l],
            b1: vec![0.0; l],
        };
        let (mut phi, mut nxt) = (vec![0.0; l], vec![0.0; l]);
        for (j, t) in ts.iter().enumerate() {
            let w = beta.powi((n - 1 - j) as i32);
            f.dense_into(t.x, t.action, &mut phi).unwrap();
            f.dense_into(t.next, t.next_action, &mut nxt).unwrap();
            for k in 0..l {
                let h = phi[k] - t.discount * nxt[k];
                for i in 0..l {
                    out.a[k * l + i] += w * phi[i] * h;
                    out.g[k * l + i] += w * phi[i] * phi[k];
                    out.g1[k * l + i] += phi[i] * phi[k];
                }
                out.b[k] += w * phi[k] * t.reward;
                out.b1[k] += phi[k] * t.reward;
            }
        }
        out
    }

    fn max_diff(x: &[f64], y: &[f64]) -> f64 {
        let scale = y.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        x.iter().zip(y).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / scale
    }

    #[test]
    fn the_block_sums_equal_the_dense_ones() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let rbf = RbfConfig { n_rbf: 5, ..RbfConfig::default() }.build(3, 4, &mut rng).unwrap();
        let fourier = FourierConfig::default().build(3, 4, &FourierConfig::consecutive_slices(4)).unwrap();
        let obs: Vec<Vec<f64>> = (0..61).map(|_| (0..4).map(|_| rng.random_range(-1.5..1.5)).collect()).collect();
        let ts: Vec<GramTransition<'_>> = (0..60)
            .map(|j| GramTransition {
                x: &obs[j],
                action: j % 3,
                reward: (j as f64 * 0.3).sin(),
                next: &obs[j + 1],
                next_action: (j * 7 + 1) % 3,
                discount: if j % 11 == 10 { 0.0 } else { 0.9 },
            })
            .collect();
        for beta in [1.0, 0.97] {
            let (got, want) = (BlockGrams::accumulate(&rbf, &ts, beta).unwrap(), dense(&rbf, &ts, beta));
            for (x, y) in
                [(&got.a, &want.a), (&got.g, &want.g), (&got.b, &want.b), (&got.g1, &want.g1), (&got.b1, &want.b1)]
            {
                assert!(max_diff(x, y) < 1e-12, "rbf, β {beta}: {}", max_diff(x, y));
            }
            let (got, want) = (BlockGrams::accumulate(&fourier, &ts, beta).unwrap(), dense(&fourier, &ts, beta));
            for (x, y) in
                [(&got.a, &want.a), (&got.g, &want.g), (&got.b, &want.b), (&got.g1, &want.g1), (&got.b1, &want.b1)]
            {
                assert!(max_diff(x, y) < 1e-12, "fourier, β {beta}: {}", max_diff(x, y));
            }
            assert_eq!(got.count, 60);
        }
        assert!(BlockGrams::accumulate(&rbf, &ts, 0.0).is_err());
        let bad = [GramTransition { next_action: 3, ..ts[0] }];
        assert!(BlockGrams::accumulate(&rbf, &bad, 1.0).is_err());
    }
}
