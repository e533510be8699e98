//! A fixed Fourier cosine basis (Konidaris, Osentoski and Thomas 2011) over the 2-D slices of
//! an observation, with couplings between slices.
//!
//! Each observation component i in a slice is mapped into [0, 1] by its slice's bounds,
//! x̃_i = clamp((x_i − lo_i) / (hi_i − lo_i), 0, 1), and every term is
//!
//! ```text
//!     ψ_c(s) = cos(π cᵀx̃),   c ∈ ℕ^d with at most four non-zero entries,
//! ```
//!
//! the block of action a being [1, ψ_{c_1}(s), …, ψ_{c_F}(s)] (Eq. 30n's layout; c = 0 is the
//! bias). The terms are, for [`FourierConfig`]'s `order` n:
//!
//! * **per slice S** (ℓ = 1 or 2 components): every c_S ∈ {0, …, n}^ℓ \ {0}, (n + 1)^ℓ − 1 terms
//!   (8 for a 2-D slice at n = 2): a full 2-D Fourier basis of that vector, which a sum of
//!   slice terms alone already gives (an additive value, as the RBF grids);
//! * **per coupled pair (A, S)**, order 1 in each: c_A ∈ {0, 1}^ℓ_A \ {0} times
//!   c_S ∈ {0, 1}^ℓ_S \ {0}, 9 terms for two 2-D slices: the interactions an additive basis
//!   cannot represent. With [`FourierPairs::Anchor`] the pairs are (anchor, S) for every other
//!   slice S, the anchor being the agent's own velocity (braking needs velocity × distance, the
//!   coupling stopping points hand-make) or, without one, the first relative position.
//!
//! With m 2-D slices the basis has F = m((n+1)² − 1) + 9(m − 1) terms under `Anchor`.
//! Components outside every slice (communication, colours) are not read.
//!
//! The bounds come from each slice's [`SliceKind`] times `range_scale`: velocities ±2 (MPE's
//! damped velocity v ← 0.75 v + 0.5 u stays inside ±2), the own position ±1.5, relative
//! positions ±2.5. Values beyond them are clamped, so the basis is constant outside.

use crate::bank::{MAX_DIM, RbfError};
use crate::config::MAX_FEATURES;
use crate::map::{BlockFeatures, check_action, check_obs, with_block};

/// Most non-zero entries of a term's c: two 2-D slices.
pub const MAX_TERM_DIMS: usize = 4;

/// The largest per-slice order [`FourierConfig`] accepts.
pub const MAX_FOURIER_ORDER: usize = 8;

/// What an observation slice holds, which sets its bounds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SliceKind {
    /// The agent's own velocity: ±2.
    OwnVelocity,
    /// Another body's velocity: ±2.
    OtherVelocity,
    /// The agent's own position: ±1.5.
    OwnPosition,
    /// A position relative to the agent: ±2.5.
    RelativePosition,
    /// Anything else (colours, codes, communication): ±1.
    Other,
}

impl SliceKind {
    /// The half-width of the slice's range before `range_scale`.
    pub fn half_range(self) -> f64 {
        match self {
            Self::OwnVelocity | Self::OtherVelocity => 2.0,
            Self::OwnPosition => 1.5,
            Self::RelativePosition => 2.5,
            Self::Other => 1.0,
        }
    }
}

/// A run of one or two consecutive observation components read as one vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Slice {
    /// The first component.
    pub start: usize,
    /// Components, 1 or 2.
    pub len: usize,
    /// What the slice holds.
    pub kind: SliceKind,
}

/// Which pairs of slices get order-1 coupling terms.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FourierPairs {
    /// None: an additive basis, a sum of per-slice terms.
    None,
    /// The anchor slice (the own velocity, else the first relative position) with every other.
    #[default]
    Anchor,
    /// Every pair of slices, m(m − 1)/2 of them.
    All,
}

/// How a Fourier basis is built: its per-slice order, its couplings and its bounds' scale.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FourierConfig {
    /// The per-slice order n: c_S ∈ {0, …, n}^ℓ (1 to [`MAX_FOURIER_ORDER`]; 2 by default).
    pub order: usize,
    /// Which slice pairs are coupled (at order 1 in each).
    pub pairs: FourierPairs,
    /// A factor on every slice's bounds (1 by default).
    pub range_scale: f64,
}

impl Default for FourierConfig {
    fn default() -> Self {
        Self { order: 2, pairs: FourierPairs::Anchor, range_scale: 1.0 }
    }
}

impl FourierConfig {
    /// Check the settings: the order in 1..=[`MAX_FOURIER_ORDER`], `range_scale` finite and
    /// in (0, 10⁶].
    pub fn validate(&self) -> Result<(), RbfError> {
        if !(1..=MAX_FOURIER_ORDER).contains(&self.order) {
            return Err(RbfError::Shape {
                what: "fourier.order",
                message: format!("{} is not in 1..={MAX_FOURIER_ORDER}", self.order),
            });
        }
        if !(self.range_scale > 0.0 && self.range_scale <= 1e6) {
            return Err(RbfError::Shape {
                what: "fourier.range_scale",
                message: format!("{} is not in (0, 1e6]", self.range_scale),
            });
        }
        Ok(())
    }

    /// The slices of an observation read as consecutive 2-D vectors (the last one 1-D when
    /// `obs_dim` is odd), the first being the own velocity and the others relative positions:
    /// MPE's layout when nothing better is known.
    pub fn consecutive_slices(obs_dim: usize) -> Vec<Slice> {
        (0..obs_dim)
            .step_by(2)
            .map(|start| Slice {
                start,
                len: (obs_dim - start).min(2),
                kind: if start == 0 { SliceKind::OwnVelocity } else { SliceKind::RelativePosition },
            })
            .collect()
    }

    /// The basis for `n_actions` actions on `obs_dim`-dimensional observations cut into
    /// `slices` (disjoint, each 1 or 2 components inside the observation).
    pub fn build(&self, n_actions: usize, obs_dim: usize, slices: &[Slice]) -> Result<FourierBasis, RbfError> {
        self.validate()?;
        if n_actions == 0 {
            return Err(RbfError::Shape { what: "actions", message: "at least one action is needed".into() });
        }
        if !(1..=MAX_DIM).contains(&obs_dim) {
            return Err(RbfError::Shape {
                what: "observation",
                message: format!("dimension {obs_dim} is not in 1..={MAX_DIM}"),
            });
        }
        if slices.is_empty() {
            return Err(RbfError::Shape { what: "slices", message: "a Fourier basis needs at least one slice".into() });
        }
        let mut lo = vec![0.0; obs_dim];
        let mut inv_span = vec![1.0; obs_dim];
        let mut used = vec![false; obs_dim];
        for (k, s) in slices.iter().enumerate() {
            if !(1..=2).contains(&s.len) || s.start + s.len > obs_dim {
                return Err(RbfError::Shape {
                    what: "slices",
                    message: format!(
                        "slice {k} ({} components from {}) is not 1 or 2 components inside {obs_dim}",
                        s.len, s.start
                    ),
                });
            }
            let h = s.kind.half_range() * self.range_scale;
            for i in s.start..s.start + s.len {
                if std::mem::replace(&mut used[i], true) {
                    return Err(RbfError::Shape { what: "slices", message: format!("component {i} is in two slices") });
                }
                lo[i] = -h;
                inv_span[i] = 1.0 / (2.0 * h);
            }
        }
        let mut terms = Vec::new();
        for s in slices {
            push_products(&mut terms, &[(*s, self.order)]);
        }
        let anchor = slices
            .iter()
            .position(|s| s.kind == SliceKind::OwnVelocity)
            .or_else(|| slices.iter().position(|s| s.kind == SliceKind::RelativePosition))
            .unwrap_or(0);
        for i in 0..slices.len() {
            for j in i + 1..slices.len() {
                let coupled = match self.pairs {
                    FourierPairs::None => false,
                    FourierPairs::Anchor => i == anchor || j == anchor,
                    FourierPairs::All => true,
                };
                if coupled {
                    push_products(&mut terms, &[(slices[i], 1), (slices[j], 1)]);
                }
            }
        }
        let basis = FourierBasis { n_actions, obs_dim, lo, inv_span, terms };
        if n_actions.checked_mul(basis.terms.len() + 1).is_none_or(|l| l > MAX_FEATURES) {
            return Err(RbfError::Shape {
                what: "fourier",
                message: format!(
                    "{n_actions} actions × ({} terms + 1) are more than {MAX_FEATURES} features",
                    basis.terms.len()
                ),
            });
        }
        Ok(basis)
    }
}

/// Append every term whose c is non-zero on each of `parts` (a slice and its order), c's
/// entries on a slice ranging over {0, …, order} and not all zero, in lexicographic order.
fn push_products(terms: &mut Vec<Term>, parts: &[(Slice, usize)]) {
    // every per-slice coefficient vector, non-zero, lexicographic
    let per_slice: Vec<Vec<Vec<u8>>> = parts
        .iter()
        .map(|&(s, order)| {
            let mut out = vec![vec![]];
            for _ in 0..s.len {
                out = out
                    .into_iter()
                    .flat_map(|prefix: Vec<u8>| {
                        (0..=order as u8).map(move |c| {
                            let mut v = prefix.clone();
                            v.push(c);
                            v
                        })
                    })
                    .collect();
            }
            out.retain(|c| c.iter().any(|&c| c != 0));
            out
        })
        .collect();
    let mut combos: Vec<Vec<(usize, u8)>> = vec![vec![]];
    for ((s, _), coefficients) in parts.iter().zip(&per_slice) {
        combos = combos
            .into_iter()
            .flat_map(|prefix| {
                coefficients.iter().map(move |c| {
                    let mut v = prefix.clone();
                    v.extend(c.iter().enumerate().map(|(k, &c)| (s.start + k, c)));
                    v
                })
            })
            .collect();
    }
    for combo in combos {
        let mut t = Term { idx: [0; MAX_TERM_DIMS], c: [0; MAX_TERM_DIMS], nnz: 0 };
        let mut entries: Vec<(usize, u8)> = combo.into_iter().filter(|&(_, c)| c != 0).collect();
        entries.sort_unstable();
        for (k, (i, c)) in entries.into_iter().enumerate() {
            t.idx[k] = i as u8;
            t.c[k] = c;
            t.nnz += 1;
        }
        terms.push(t);
    }
}

/// One term cos(π cᵀx̃): the non-zero entries of c, at `idx[..nnz]` (strictly increasing
/// observation components) with values `c[..nnz]`; the unused slots are zero.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
pub struct Term {
    /// The components c reads.
    pub idx: [u8; MAX_TERM_DIMS],
    /// c's entries there, 1 to [`MAX_FOURIER_ORDER`].
    pub c: [u8; MAX_TERM_DIMS],
    /// How many slots are used, 1 to [`MAX_TERM_DIMS`].
    pub nnz: u8,
}

/// The built basis: the map x ↦ x̃ and the terms, shared by every action.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FourierBasis {
    n_actions: usize,
    obs_dim: usize,
    /// x̃_i = clamp((x_i − lo_i) · inv_span_i, 0, 1)
    lo: Vec<f64>,
    inv_span: Vec<f64>,
    terms: Vec<Term>,
}

impl FourierBasis {
    /// The terms, in block order (after the bias).
    pub fn terms(&self) -> &[Term] {
        &self.terms
    }

    /// x̃_i for every component (components outside every slice map with lo 0 and span 1).
    pub fn normalise(&self, s: &[f64], out: &mut [f64]) {
        for ((o, x), (lo, inv)) in out.iter_mut().zip(s).zip(self.lo.iter().zip(&self.inv_span)) {
            *o = ((x - lo) * inv).clamp(0.0, 1.0);
        }
    }

    /// ψ(s) into `out` (length F), without checks.
    fn eval(&self, s: &[f64], out: &mut [f64]) {
        let mut x = [0.0; MAX_DIM];
        self.normalise(s, &mut x[..self.obs_dim]);
        for (o, t) in out.iter_mut().zip(&self.terms) {
            let mut z = 0.0;
            for k in 0..t.nnz as usize {
                z += f64::from(t.c[k]) * x[t.idx[k] as usize];
            }
            *o = (std::f64::consts::PI * z).cos();
        }
    }
}

impl BlockFeatures for FourierBasis {
    fn n_actions(&self) -> usize {
        self.n_actions
    }

    fn block_len(&self) -> usize {
        self.terms.len() + 1
    }

    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    fn block_into(&self, s: &[f64], a: usize, block: &mut [f64]) -> Result<(), RbfError> {
        check_obs(s, self.obs_dim)?;
        check_action(a, self.n_actions)?;
        block[0] = 1.0;
        self.eval(s, &mut block[1..]);
        Ok(())
    }

    /// ψ(s) is evaluated once for all actions; allocation-free for F < 256.
    fn for_each_block(&self, s: &[f64], mut f: impl FnMut(usize, &[f64])) -> Result<(), RbfError> {
        check_obs(s, self.obs_dim)?;
        with_block(self.block_len(), |block| {
            block[0] = 1.0;
            self.eval(s, &mut block[1..]);
            for a in 0..self.n_actions {
                f(a, block);
            }
            Ok(())
        })
    }

    fn memory_bytes(&self) -> usize {
        self.lo.len() * 16 + self.terms.len() * std::mem::size_of::<Term>()
    }
}

/// A decoded basis: at least one action, 1 ≤ obs_dim ≤ [`MAX_DIM`], finite bounds with
/// positive inverse spans, every term of 1 to 4 entries on strictly increasing components
/// inside the observation with coefficients in 1..=[`MAX_FOURIER_ORDER`] and zero unused
/// slots, no term twice, at least one term, at most [`MAX_FEATURES`] features.
impl makrl_core::Validate for FourierBasis {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        path.check_at_least("n_actions", self.n_actions, 1)?;
        path.check_in("obs_dim", self.obs_dim as f64, 1.0, MAX_DIM as f64)?;
        path.check_len("lo", self.lo.len(), self.obs_dim)?;
        path.check_len("inv_span", self.inv_span.len(), self.obs_dim)?;
        path.check_finite("lo", &self.lo)?;
        path.check_finite("inv_span", &self.inv_span)?;
        if let Some(i) = self.inv_span.iter().position(|v| *v <= 0.0) {
            return Err(path.invalid(&format!("inv_span[{i}]"), "not positive"));
        }
        path.check_at_least("terms (count)", self.terms.len(), 1)?;
        for (k, t) in self.terms.iter().enumerate() {
            let at = format!("terms[{k}]");
            let n = t.nnz as usize;
            if !(1..=MAX_TERM_DIMS).contains(&n) {
                return Err(path.invalid(&at, format!("{n} entries, not 1 to {MAX_TERM_DIMS}")));
            }
            if t.idx[..n].windows(2).any(|w| w[0] >= w[1]) || t.idx[n - 1] as usize >= self.obs_dim {
                return Err(path.invalid(&at, "components not strictly increasing inside the observation"));
            }
            if t.c[..n].iter().any(|&c| c == 0 || c as usize > MAX_FOURIER_ORDER) {
                return Err(path.invalid(&at, format!("a coefficient not in 1..={MAX_FOURIER_ORDER}")));
            }
            if t.idx[n..].iter().chain(&t.c[n..]).any(|&v| v != 0) {
                return Err(path.invalid(&at, "unused slots not zero"));
            }
        }
        let mut sorted = self.terms.clone();
        sorted.sort_unstable();
        if sorted.windows(2).any(|w| w[0] == w[1]) {
            return Err(path.invalid("terms", "a term appears twice"));
        }
        if self.n_actions.checked_mul(self.terms.len() + 1).is_none_or(|l| l > MAX_FEATURES) {
            return Err(path.invalid(
                "n_actions",
                format!(
                    "{} actions × ({} terms + 1) are more than {MAX_FEATURES} features",
                    self.n_actions,
                    self.terms.len()
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use makrl_core::validate_state as validate;

    fn spread_slices() -> Vec<Slice> {
        // simple_spread with 3 agents: own velocity, own position, 3 landmarks, 2 agents, comm
        let mut s = vec![
            Slice { start: 0, len: 2, kind: SliceKind::OwnVelocity },
            Slice { start: 2, len: 2, kind: SliceKind::OwnPosition },
        ];
        s.extend((4..14).step_by(2).map(|start| Slice { start, len: 2, kind: SliceKind::RelativePosition }));
        s
    }

    #[test]
    fn the_term_counts_follow_the_formula() {
        for (m, slices) in [(7, spread_slices()), (2, FourierConfig::consecutive_slices(4))] {
            let b = FourierConfig::default().build(5, if m == 7 { 18 } else { 4 }, &slices).unwrap();
            assert_eq!(b.terms().len(), m * 8 + 9 * (m - 1));
            let none = FourierConfig { pairs: FourierPairs::None, ..FourierConfig::default() };
            assert_eq!(none.build(5, 18, &spread_slices()).unwrap().terms().len(), 7 * 8);
            let all = FourierConfig { pairs: FourierPairs::All, order: 3, ..FourierConfig::default() };
            assert_eq!(all.build(5, 18, &spread_slices()).unwrap().terms().len(), 7 * 15 + 9 * 21);
        }
        // spread: F = 110, L = 5 · 111 = 555 (design table)
        let b = FourierConfig::default().build(5, 18, &spread_slices()).unwrap();
        assert_eq!(b.len(), 555);
        validate(&b).unwrap();
    }

    #[test]
    fn each_term_is_the_cosine_of_its_direct_formula() {
        let slices = spread_slices();
        let cfg = FourierConfig { range_scale: 1.25, ..FourierConfig::default() };
        let b = cfg.build(5, 18, &slices).unwrap();
        let s: Vec<f64> = (0..18).map(|i| ((i as f64) * 0.71).sin() * 2.2).collect();
        // x̃ from the slices' kinds directly
        let mut x = [0.0; 18];
        for sl in &slices {
            let h = sl.kind.half_range() * 1.25;
            for i in sl.start..sl.start + sl.len {
                x[i] = ((s[i] + h) / (2.0 * h)).clamp(0.0, 1.0);
            }
        }
        let mut block = vec![0.0; b.block_len()];
        b.block_into(&s, 3, &mut block).unwrap();
        assert_eq!(block[0], 1.0);
        for (t, v) in b.terms().iter().zip(&block[1..]) {
            let z: f64 = (0..t.nnz as usize).map(|k| f64::from(t.c[k]) * x[t.idx[k] as usize]).sum();
            let direct = (std::f64::consts::PI * z).cos();
            assert!((v - direct).abs() < 1e-13, "{t:?}: {v} vs {direct}");
        }
        // the first slice's terms are the 2-D basis over components 0, 1, in lexicographic order
        let first: Vec<([u8; 4], [u8; 4])> = b.terms()[..8].iter().map(|t| (t.idx, t.c)).collect();
        assert_eq!(first[0], ([1, 0, 0, 0], [1, 0, 0, 0]));
        assert_eq!(first[1], ([1, 0, 0, 0], [2, 0, 0, 0]));
        assert_eq!(first[2], ([0, 0, 0, 0], [1, 0, 0, 0]));
        assert_eq!(first[3], ([0, 1, 0, 0], [1, 1, 0, 0]));
        // a coupling term reads four components
        assert!(b.terms().iter().any(|t| t.nnz == 4 && t.idx == [0, 1, 4, 5]));
    }

    #[test]
    fn at_the_lower_bounds_every_term_is_one_and_beyond_them_it_is_clamped() {
        let b = FourierConfig::default().build(2, 18, &spread_slices()).unwrap();
        let lower: Vec<f64> = (0..18)
            .map(|i| {
                if i < 2 {
                    -2.0
                } else if i < 4 {
                    -1.5
                } else {
                    -2.5
                }
            })
            .collect();
        let mut block = vec![0.0; b.block_len()];
        b.block_into(&lower, 0, &mut block).unwrap();
        assert!(block.iter().all(|v| *v == 1.0));
        let beyond: Vec<f64> = lower.iter().map(|v| v * 3.0).collect();
        let mut far = vec![0.0; b.block_len()];
        b.block_into(&beyond, 1, &mut far).unwrap();
        assert_eq!(far, block);
        let upper: Vec<f64> = lower.iter().map(|v| -v).collect();
        let above: Vec<f64> = upper.iter().map(|v| v + 10.0).collect();
        let (mut at, mut over) = (vec![0.0; b.block_len()], vec![0.0; b.block_len()]);
        b.block_into(&upper, 0, &mut at).unwrap();
        b.block_into(&above, 0, &mut over).unwrap();
        assert_eq!(at, over);
        // cos(π c) = ±1 at the upper bounds
        assert!(at.iter().all(|v| (v.abs() - 1.0).abs() < 1e-12));
        // comm components (14..18) are in no slice and change nothing
        let mut talk = lower.clone();
        talk[15] = 7.0;
        b.block_into(&talk, 0, &mut far).unwrap();
        assert_eq!(far, block);
    }

    #[test]
    fn bad_settings_and_slices_are_refused() {
        let c = FourierConfig::default();
        assert!(FourierConfig { order: 0, ..c }.build(2, 4, &FourierConfig::consecutive_slices(4)).is_err());
        assert!(FourierConfig { order: 9, ..c }.validate().is_err());
        assert!(FourierConfig { range_scale: f64::NAN, ..c }.validate().is_err());
        assert!(FourierConfig { range_scale: 0.0, ..c }.validate().is_err());
        let overlap = [
            Slice { start: 0, len: 2, kind: SliceKind::OwnVelocity },
            Slice { start: 1, len: 2, kind: SliceKind::RelativePosition },
        ];
        assert!(c.build(2, 4, &overlap).is_err());
        assert!(c.build(2, 3, &[Slice { start: 2, len: 2, kind: SliceKind::OwnVelocity }]).is_err());
        assert!(c.build(2, 3, &[]).is_err());
        assert!(c.build(0, 4, &FourierConfig::consecutive_slices(4)).is_err());
        assert!(c.build(2, 65, &FourierConfig::consecutive_slices(65)).is_err());
        let odd = FourierConfig::consecutive_slices(5);
        assert_eq!(odd.last().unwrap().len, 1);
        // slices 2 + 2 + 1: 8 + 8 + 2 per-slice terms, anchor pairs 9 + 3
        assert_eq!(c.build(2, 5, &odd).unwrap().terms().len(), 8 + 8 + 2 + 9 + 3);
        let huge = FourierConfig { order: 8, pairs: FourierPairs::All, ..c };
        assert!(huge.build(200, 18, &spread_slices()).is_err());
    }

    #[test]
    fn a_broken_basis_is_refused_naming_the_field() {
        let good = FourierConfig::default().build(3, 18, &spread_slices()).unwrap();
        let check = |b: &FourierBasis| validate(b).map_err(|e| e.to_string());
        check(&good).unwrap();
        let mut cases: Vec<(FourierBasis, &str)> = Vec::new();
        let mut b = good.clone();
        b.n_actions = 0;
        cases.push((b, "n_actions"));
        let mut b = good.clone();
        b.lo.pop();
        cases.push((b, "lo"));
        let mut b = good.clone();
        b.inv_span[3] = -1.0;
        cases.push((b, "inv_span[3]"));
        let mut b = good.clone();
        b.inv_span[2] = f64::INFINITY;
        cases.push((b, "inv_span"));
        let mut b = good.clone();
        b.terms[4].nnz = 0;
        cases.push((b, "terms[4]"));
        let mut b = good.clone();
        b.terms[4].idx[1] = 0;
        cases.push((b, "terms[4]"));
        let mut b = good.clone();
        b.terms[0].idx[0] = 40;
        cases.push((b, "terms[0]"));
        let mut b = good.clone();
        b.terms[0].c[0] = 9;
        cases.push((b, "terms[0]"));
        let mut b = good.clone();
        b.terms[0].c[3] = 1;
        cases.push((b, "terms[0]"));
        let mut b = good.clone();
        b.terms[1] = b.terms[0];
        cases.push((b, "terms"));
        let mut b = good.clone();
        b.terms.clear();
        cases.push((b, "terms"));
        let mut b = good;
        b.n_actions = 10_000;
        cases.push((b, "n_actions"));
        for (b, field) in cases {
            let err = check(&b).unwrap_err();
            assert!(err.contains(field), "{field}: {err}");
        }
    }

    #[test]
    fn every_action_shares_one_evaluation() {
        let b = FourierConfig::default().build(4, 6, &FourierConfig::consecutive_slices(6)).unwrap();
        let s = [0.3, -1.2, 0.8, 2.0, -0.4, 0.1];
        let mut seen = Vec::new();
        b.for_each_block(&s, |a, block| seen.push((a, block.to_vec()))).unwrap();
        let mut direct = vec![0.0; b.block_len()];
        for (a, block) in &seen {
            b.block_into(&s, *a, &mut direct).unwrap();
            assert_eq!(block, &direct);
        }
        assert_eq!(seen.len(), 4);
        assert!(b.for_each_block(&[0.0; 5], |_, _| {}).is_err());
        assert!(b.block_into(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0], 0, &mut direct).is_err());
        assert!(b.block_into(&s, 4, &mut direct).is_err());
    }
}
