//! One interface over every feature map the Kalman learners read.
//!
//! Every map has the block layout of Eq. 30n: φ(s, a) = e_a ⊗ [1, ψ(s)], zero outside the block
//! of action a, with a bias first in each block. The learners' sparse structures rely on it:
//! [`crate::TdBlocks`] keeps the two non-zero blocks of a TD difference,
//! [`crate::BlockCache`] one block per action, and the LSTD posterior's block variances and the
//! sandwich factor's Givens sweeps start at a block's offset. [`BlockFeatures`] is that layout
//! as a trait; [`FeatureMap`] is the enum of the maps a learner can hold:
//!
//! * [`FeatureMap::Rbf`]: Gaussian RBF banks ([`Features`]), adapted by restricted gradient
//!   descent;
//! * [`FeatureMap::Fourier`]: a fixed Fourier cosine basis over the observation's 2-D slices
//!   ([`crate::FourierBasis`]);
//! * [`FeatureMap::Torso`]: the last hidden layer of a small ReLU network
//!   ([`crate::TorsoFeatures`]), learnt beside the head and changed only at exact refits.
//!
//! A saved RBF map is the bare [`Features`] map, as before the other maps existed, so old
//! snapshots decode unchanged; the others are one-key maps `{ fourier: … }`, `{ torso: … }`.

use crate::bank::{RbfBank, RbfError};
use crate::config::RbfConfig;
use crate::features::{Features, RgdScratch, Sharing, SparseFeature};
use crate::fourier::{FourierBasis, FourierConfig, Slice};
use crate::rgd::RgdParams;
use crate::torso::{TorsoConfig, TorsoFeatures};

/// Check an observation's length and finiteness for a map over `obs_dim` components.
pub(crate) fn check_obs(s: &[f64], obs_dim: usize) -> Result<(), RbfError> {
    if s.len() != obs_dim {
        return Err(RbfError::Shape {
            what: "observation",
            message: format!("expected length {obs_dim}, got {}", s.len()),
        });
    }
    if !s.iter().all(|v| v.is_finite()) {
        return Err(RbfError::NonFinite { what: "observation" });
    }
    Ok(())
}

/// Check an action index against a map's action count.
pub(crate) fn check_action(a: usize, n_actions: usize) -> Result<(), RbfError> {
    if a >= n_actions {
        return Err(RbfError::Shape { what: "action", message: format!("{a} is not below {n_actions}") });
    }
    Ok(())
}

/// A state-action feature map with the block layout φ(s, a) = e_a ⊗ [1, ψ_b(a)(s)]: D blocks of
/// equal length, block a holding a bias and the units of the bank b(a) that serves a.
///
/// Maps whose ψ does not depend on the action have one bank; RBF features with
/// [`Sharing::PerAction`] have one per action.
pub trait BlockFeatures {
    /// Number of actions D.
    fn n_actions(&self) -> usize;

    /// Block length: 1 + the units of one bank.
    fn block_len(&self) -> usize;

    /// Observation dimension (what [`BlockFeatures::block_into`] and the others take).
    fn obs_dim(&self) -> usize;

    /// Number of unit banks (1 unless ψ depends on the action).
    fn n_banks(&self) -> usize {
        1
    }

    /// Index of the bank that serves `action`.
    fn bank_of(&self, action: usize) -> usize {
        let _ = action;
        0
    }

    /// Write the block `[1, ψ(s)…]` of action `a` into `block` (length
    /// [`BlockFeatures::block_len`]).
    fn block_into(&self, s: &[f64], a: usize, block: &mut [f64]) -> Result<(), RbfError>;

    /// Call `f(a, block)` with the block of every action in order; a bank serving several
    /// actions is evaluated once.
    fn for_each_block(&self, s: &[f64], f: impl FnMut(usize, &[f64])) -> Result<(), RbfError>;

    /// Bytes held by the map's parameters.
    fn memory_bytes(&self) -> usize;

    /// Feature length L = D · block length.
    fn len(&self) -> usize {
        self.n_actions() * self.block_len()
    }

    /// Always false: a map has at least one action and a bias.
    fn is_empty(&self) -> bool {
        false
    }

    /// Units that can be alive or dead: banks × (block length − 1), bank-major.
    fn units(&self) -> usize {
        self.n_banks() * (self.block_len() - 1)
    }

    /// The sparse φ(s, a).
    fn sparse(&self, s: &[f64], a: usize) -> Result<SparseFeature, RbfError> {
        let mut block = vec![0.0; self.block_len()];
        self.block_into(s, a, &mut block)?;
        Ok(SparseFeature { action: a, block })
    }

    /// The dense φ(s, a) written into `out` (length L).
    fn dense_into(&self, s: &[f64], a: usize, out: &mut [f64]) -> Result<(), RbfError> {
        out.fill(0.0);
        let bl = self.block_len();
        check_action(a, self.n_actions())?;
        self.block_into(s, a, &mut out[a * bl..(a + 1) * bl])
    }

    /// φ(s,a)ᵀθ for every action, written into `q` (length D); a shared bank is evaluated once.
    fn all_q(&self, s: &[f64], theta: &[f64], q: &mut [f64]) -> Result<(), RbfError> {
        self.for_each_block(s, |a, block| q[a] = block_dot(block, a, theta))
    }

    /// The greedy action argmax_a φ(s,a)ᵀθ (lowest index on ties), its value, and its block
    /// written into `block_out` (length [`BlockFeatures::block_len`]).
    fn greedy_into(&self, s: &[f64], theta: &[f64], block_out: &mut [f64]) -> Result<(usize, f64), RbfError> {
        let mut best = (0, f64::NEG_INFINITY);
        self.for_each_block(s, |a, block| {
            let q = block_dot(block, a, theta);
            if a == 0 || q > best.1 {
                best = (a, q);
                block_out.copy_from_slice(block);
            }
        })?;
        Ok(best)
    }

    /// The greedy action argmax_a φ(s,a)ᵀθ (lowest index on ties) and its value.
    fn greedy(&self, s: &[f64], theta: &[f64]) -> Result<(usize, f64), RbfError> {
        let mut best = (0, f64::NEG_INFINITY);
        self.for_each_block(s, |a, block| {
            let q = block_dot(block, a, theta);
            if a == 0 || q > best.1 {
                best = (a, q);
            }
        })?;
        Ok(best)
    }
}

/// φ(x, a)ᵀθ from a's block.
pub(crate) fn block_dot(block: &[f64], action: usize, theta: &[f64]) -> f64 {
    let off = action * block.len();
    block.iter().zip(&theta[off..off + block.len()]).map(|(x, t)| x * t).sum()
}

/// Run `f` on a zeroed scratch block of length `len`: on the stack up to 256 entries, so the
/// maps' `for_each_block` never allocates at the sizes the learners use.
pub(crate) fn with_block<R>(len: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    let mut stack = [0.0; 256];
    if len <= stack.len() { f(&mut stack[..len]) } else { f(&mut vec![0.0; len]) }
}

/// The feature maps a MAK learner can hold.
#[derive(Clone, Debug, PartialEq)]
pub enum FeatureMap {
    /// Gaussian RBF banks, adapted by restricted gradient descent.
    Rbf(Features),
    /// A fixed Fourier cosine basis.
    Fourier(FourierBasis),
    /// A learnt torso's last hidden layer.
    Torso(TorsoFeatures),
}

impl FeatureMap {
    /// The RBF features, if this map is one.
    pub fn rbf(&self) -> Option<&Features> {
        match self {
            Self::Rbf(f) => Some(f),
            _ => None,
        }
    }

    /// The RBF features, mutably (what restricted gradient descent adapts).
    pub fn rbf_mut(&mut self) -> Option<&mut Features> {
        match self {
            Self::Rbf(f) => Some(f),
            _ => None,
        }
    }

    /// The Fourier basis, if this map is one.
    pub fn fourier(&self) -> Option<&FourierBasis> {
        match self {
            Self::Fourier(f) => Some(f),
            _ => None,
        }
    }

    /// The torso, if this map is one.
    pub fn torso(&self) -> Option<&TorsoFeatures> {
        match self {
            Self::Torso(f) => Some(f),
            _ => None,
        }
    }

    /// The torso, mutably (what a refit replaces).
    pub fn torso_mut(&mut self) -> Option<&mut TorsoFeatures> {
        match self {
            Self::Torso(f) => Some(f),
            _ => None,
        }
    }

    /// The map's kind, as parameters and messages name it: `"rbf"`, `"fourier"` or `"torso"`.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Rbf(_) => "rbf",
            Self::Fourier(_) => "fourier",
            Self::Torso(_) => "torso",
        }
    }
}

impl From<Features> for FeatureMap {
    fn from(f: Features) -> Self {
        Self::Rbf(f)
    }
}

impl From<FourierBasis> for FeatureMap {
    fn from(f: FourierBasis) -> Self {
        Self::Fourier(f)
    }
}

impl From<TorsoFeatures> for FeatureMap {
    fn from(f: TorsoFeatures) -> Self {
        Self::Torso(f)
    }
}

/// Which feature map a learner's parameters ask for.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum FeatureKind {
    /// Gaussian RBF banks from the parameters' [`RbfConfig`].
    #[default]
    Rbf,
    /// A Fourier basis over the observation's slices.
    Fourier(FourierConfig),
    /// A learnt torso's last hidden layer.
    Torso(TorsoConfig),
}

impl FeatureKind {
    /// Whether these are RBF features (the default, left out of saved parameters).
    pub fn is_rbf(&self) -> bool {
        matches!(self, Self::Rbf)
    }

    /// The kind's name, as [`FeatureMap::kind`] gives it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Rbf => "rbf",
            Self::Fourier(_) => "fourier",
            Self::Torso(_) => "torso",
        }
    }

    /// The torso's settings, if the features are a torso.
    pub fn torso(&self) -> Option<&TorsoConfig> {
        match self {
            Self::Torso(c) => Some(c),
            _ => None,
        }
    }

    /// Check the kind's own settings (an RBF kind's are the [`RbfConfig`]'s), and that `rgd`
    /// adapts nothing unless the features are RBFs: a fixed basis has no centres to move, and
    /// no saved file should claim otherwise.
    pub fn validate(&self, rgd: &RgdParams) -> Result<(), RbfError> {
        match self {
            Self::Rbf => return Ok(()),
            Self::Fourier(c) => c.validate()?,
            Self::Torso(c) => c.validate()?,
        }
        for (what, rate) in [("rgd.lr_mu", rgd.lr_mu), ("rgd.lr_sigma", rgd.lr_sigma)] {
            if rate != 0.0 {
                return Err(RbfError::Shape {
                    what,
                    message: format!("{rate}: must be 0 with {} features, which RGD does not adapt", self.name()),
                });
            }
        }
        Ok(())
    }

    /// Whether `map` is of this kind.
    pub fn describes(&self, map: &FeatureMap) -> bool {
        self.name() == map.kind()
    }

    /// [`FeatureKind::describes`] as an error naming both kinds.
    pub fn check_map(&self, map: &FeatureMap) -> Result<(), RbfError> {
        if self.describes(map) {
            return Ok(());
        }
        Err(RbfError::Shape {
            what: "features",
            message: format!("the parameters ask for {} features, the map given is {}", self.name(), map.kind()),
        })
    }

    /// The map for `n_actions` actions on `obs_dim`-dimensional observations: RBF banks from
    /// `rbf`, a Fourier basis over `slices` (by default [`FourierConfig::consecutive_slices`]),
    /// or a torso; RBF centres and torso weights are drawn from `rng`.
    pub fn build(
        &self,
        rbf: &RbfConfig,
        n_actions: usize,
        obs_dim: usize,
        slices: Option<&[Slice]>,
        rng: &mut makrl_core::MakrlRng,
    ) -> Result<FeatureMap, RbfError> {
        match self {
            Self::Torso(c) => TorsoFeatures::new(obs_dim, n_actions, c, rng).map(FeatureMap::Torso),
            Self::Rbf => rbf.build(n_actions, obs_dim, rng).map(FeatureMap::Rbf),
            Self::Fourier(c) => {
                let default;
                let slices = match slices {
                    Some(s) => s,
                    None => {
                        default = FourierConfig::consecutive_slices(obs_dim);
                        &default
                    }
                };
                c.build(n_actions, obs_dim, slices).map(FeatureMap::Fourier)
            }
        }
    }
}

/// Dispatch a [`BlockFeatures`] call to the map's variant.
macro_rules! dispatch {
    ($self:ident, $f:ident => $e:expr) => {
        match $self {
            FeatureMap::Rbf($f) => $e,
            FeatureMap::Fourier($f) => $e,
            FeatureMap::Torso($f) => $e,
        }
    };
}

impl BlockFeatures for FeatureMap {
    fn n_actions(&self) -> usize {
        dispatch!(self, m => BlockFeatures::n_actions(m))
    }

    fn block_len(&self) -> usize {
        dispatch!(self, m => BlockFeatures::block_len(m))
    }

    fn obs_dim(&self) -> usize {
        dispatch!(self, m => BlockFeatures::obs_dim(m))
    }

    fn n_banks(&self) -> usize {
        dispatch!(self, m => m.n_banks())
    }

    fn bank_of(&self, action: usize) -> usize {
        dispatch!(self, m => BlockFeatures::bank_of(m, action))
    }

    fn block_into(&self, s: &[f64], a: usize, block: &mut [f64]) -> Result<(), RbfError> {
        dispatch!(self, m => m.block_into(s, a, block))
    }

    fn for_each_block(&self, s: &[f64], f: impl FnMut(usize, &[f64])) -> Result<(), RbfError> {
        dispatch!(self, m => m.for_each_block(s, f))
    }

    fn memory_bytes(&self) -> usize {
        dispatch!(self, m => m.memory_bytes())
    }
}

/// A decoded map: its variant's invariants, at the same path (an RBF map's fields are where
/// they were before other maps existed).
impl makrl_core::Validate for FeatureMap {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        match self {
            Self::Rbf(f) => f.validate_state(path),
            Self::Fourier(f) => path.child("fourier", f),
            Self::Torso(f) => path.child("torso", f),
        }
    }
}

impl serde::Serialize for FeatureMap {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        match self {
            Self::Rbf(f) => f.serialize(serializer),
            Self::Fourier(f) => {
                let mut map = serializer.serialize_map(Some(1))?;
                map.serialize_entry("fourier", f)?;
                map.end()
            }
            Self::Torso(f) => {
                let mut map = serializer.serialize_map(Some(1))?;
                map.serialize_entry("torso", f)?;
                map.end()
            }
        }
    }
}

/// What a saved feature map may hold: the fields of [`Features`] (an RBF map) or one key
/// naming another map, never both.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredFeatureMap {
    n_actions: Option<usize>,
    sharing: Option<Sharing>,
    banks: Option<Vec<RbfBank>>,
    scratch: Option<RgdScratch>,
    fourier: Option<FourierBasis>,
    torso: Option<TorsoFeatures>,
}

impl<'de> serde::Deserialize<'de> for FeatureMap {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let s = StoredFeatureMap::deserialize(deserializer)?;
        let rbf = s.n_actions.is_some() || s.sharing.is_some() || s.banks.is_some() || s.scratch.is_some();
        let others = usize::from(s.fourier.is_some()) + usize::from(s.torso.is_some());
        if others + usize::from(rbf) > 1 {
            return Err(D::Error::custom(
                "features: more than one of RBF banks, a `fourier` basis and a `torso`; a feature map is one of them",
            ));
        }
        if let Some(t) = s.torso {
            return Ok(Self::Torso(t));
        }
        match (rbf, s.fourier) {
            (true, None) => {
                let (Some(n_actions), Some(sharing), Some(banks)) = (s.n_actions, s.sharing, s.banks) else {
                    return Err(D::Error::custom(
                        "features: an RBF feature map needs `n_actions`, `sharing` and `banks`",
                    ));
                };
                Ok(Self::Rbf(Features::from_parts(n_actions, sharing, banks, s.scratch.unwrap_or_default())))
            }
            (false, Some(f)) => Ok(Self::Fourier(f)),
            (true, Some(_)) => unreachable!("refused above"),
            (false, None) => Err(D::Error::custom("features: none of RBF banks, a `fourier` basis or a `torso`")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FourierConfig, RbfConfig};
    use rand::SeedableRng;

    fn rbf() -> Features {
        RbfConfig { n_rbf: 3, ..RbfConfig::default() }.build(2, 4, &mut rand_pcg::Pcg64::seed_from_u64(1)).unwrap()
    }

    #[test]
    fn an_rbf_map_is_saved_as_the_bare_features() {
        let f = rbf();
        let map = FeatureMap::Rbf(f.clone());
        assert_eq!(serde_json::to_string(&map).unwrap(), serde_json::to_string(&f).unwrap());
        let back: FeatureMap = serde_json::from_str(&serde_json::to_string(&f).unwrap()).unwrap();
        assert_eq!(back, map);
    }

    #[test]
    fn a_fourier_map_round_trips_under_its_key() {
        let basis = FourierConfig::default().build(3, 4, &FourierConfig::consecutive_slices(4)).unwrap();
        let map = FeatureMap::Fourier(basis);
        let text = serde_json::to_string(&map).unwrap();
        assert!(text.starts_with("{\"fourier\":"), "{text}");
        assert_eq!(serde_json::from_str::<FeatureMap>(&text).unwrap(), map);
    }

    #[test]
    fn a_map_with_two_kinds_or_none_is_refused_naming_features() {
        let f = serde_json::to_value(rbf()).unwrap();
        let basis = FourierConfig::default().build(2, 4, &FourierConfig::consecutive_slices(4)).unwrap();
        let mut both = f.clone();
        both["fourier"] = serde_json::to_value(&basis).unwrap();
        let err = serde_json::from_value::<FeatureMap>(both).unwrap_err().to_string();
        assert!(err.contains("features: more than one of"), "{err}");
        let err = serde_json::from_value::<FeatureMap>(serde_json::json!({})).unwrap_err().to_string();
        assert!(err.contains("features: none of"), "{err}");
        let mut partial = f.clone();
        partial.as_object_mut().unwrap().remove("banks");
        let err = serde_json::from_value::<FeatureMap>(partial).unwrap_err().to_string();
        assert!(err.contains("needs `n_actions`, `sharing` and `banks`"), "{err}");
        let mut unknown = f;
        unknown["torso"] = serde_json::json!(1);
        assert!(serde_json::from_value::<FeatureMap>(unknown).is_err());
    }

    #[test]
    fn the_enum_answers_as_its_variant() {
        let f = rbf();
        let map = FeatureMap::from(f.clone());
        let s = [0.1, -0.3, 0.7, 0.2];
        let theta: Vec<f64> = (0..f.len()).map(|i| (i as f64).sin()).collect();
        assert_eq!(map.greedy(&s, &theta).unwrap(), f.greedy(&s, &theta).unwrap());
        assert_eq!((map.len(), map.units(), map.n_banks()), (f.len(), f.units(), 1));
        assert_eq!(map.kind(), "rbf");
        assert!(map.rbf().is_some() && map.fourier().is_none());
        let mut dense = vec![0.0; f.len()];
        assert!(map.dense_into(&s, 2, &mut dense).is_err());
    }
}
