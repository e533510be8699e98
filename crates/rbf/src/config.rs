//! Building a feature map from a few settings.

use rand::Rng;

use crate::{CovarianceKind, Features, RbfBank, RbfError, Sharing};

/// How RBF widths are initialised (ambiguities.md item 16).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WidthInit {
    /// Σ_n = σ₀² I (the paper: σ₀² = 1).
    Fixed(f64),
    /// Σ_n = (factor · d) I: widths that grow with the observation dimension so that φ_n is
    /// not vanishingly small in 10–12 dimensions.
    PerDimension(f64),
}

/// Settings of a state-action RBF feature map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RbfConfig {
    /// RBFs per bank N_b (paper: 9, plus a bias per block).
    pub n_rbf: usize,
    /// Full or diagonal Σ.
    pub kind: CovarianceKind,
    /// Shared across actions or per action (item 14).
    pub sharing: Sharing,
    /// Centres ~ N(0, I) clipped to this range per dimension (item 16 F).
    pub centre_range: (f64, f64),
    /// Width initialisation.
    pub width: WidthInit,
    /// Multiply every observation component by this before the RBFs (item 19); 1 = raw.
    pub input_scale: f64,
}

impl Default for RbfConfig {
    /// The paper's features: 9 shared full-covariance RBFs, Σ = I, raw inputs.
    fn default() -> Self {
        Self {
            n_rbf: 9,
            kind: CovarianceKind::Full,
            sharing: Sharing::Shared,
            centre_range: (-1.0, 1.0),
            width: WidthInit::Fixed(1.0),
            input_scale: 1.0,
        }
    }
}

impl RbfConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<(), RbfError> {
        if self.n_rbf == 0 {
            return Err(RbfError::Shape { what: "n_rbf", message: "at least one RBF is needed".into() });
        }
        let (lo, hi) = self.centre_range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(RbfError::Shape { what: "centre_range", message: format!("({lo}, {hi}) is not an interval") });
        }
        let w = match self.width {
            WidthInit::Fixed(v) | WidthInit::PerDimension(v) => v,
        };
        if !(w.is_finite() && w > 0.0) {
            return Err(RbfError::Shape { what: "width", message: format!("{w} must be positive") });
        }
        if !(self.input_scale.is_finite() && self.input_scale > 0.0) {
            return Err(RbfError::Shape {
                what: "input_scale",
                message: format!("{} must be positive", self.input_scale),
            });
        }
        Ok(())
    }

    /// The feature map for `n_actions` actions over `obs_dim`-dimensional observations.
    pub fn build<R: Rng>(&self, n_actions: usize, obs_dim: usize, rng: &mut R) -> Result<Features, RbfError> {
        self.validate()?;
        let sigma0_sq = match self.width {
            WidthInit::Fixed(v) => v,
            WidthInit::PerDimension(f) => f * obs_dim as f64,
        };
        let banks = match self.sharing {
            Sharing::Shared => 1,
            Sharing::PerAction => n_actions,
        };
        let banks = (0..banks)
            .map(|_| {
                let b = RbfBank::random(self.n_rbf, obs_dim, self.centre_range, sigma0_sq, self.kind, rng)?;
                if self.input_scale == 1.0 { Ok(b) } else { b.with_input_scale(vec![self.input_scale; obs_dim]) }
            })
            .collect::<Result<Vec<_>, _>>()?;
        Features::new(n_actions, self.sharing, banks)
    }
}
