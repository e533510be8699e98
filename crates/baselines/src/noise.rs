//! Exploration noise for deterministic actors.

use makrl_core::{MakrlRng, standard_normal};

/// The noise process added to the actor's output in training.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum NoiseKind {
    /// Ornstein–Uhlenbeck: x += θ(μ − x)dt + σ√dt·N(0, 1) (the paper's lineage: μ 0, σ 0.3,
    /// θ 0.15, dt 0.01).
    OrnsteinUhlenbeck {
        /// Mean reversion rate θ.
        theta: f64,
        /// Scale σ.
        sigma: f64,
        /// Time step.
        dt: f64,
    },
    /// Independent N(0, σ²) per step.
    Gaussian {
        /// Standard deviation.
        sigma: f64,
    },
    /// No noise (e.g. Gumbel-softmax actors explore by sampling).
    None,
}

/// A noise process of a fixed dimension.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Noise {
    kind: NoiseKind,
    state: Vec<f64>,
}

impl Noise {
    /// A process of dimension `dim`, started at 0.
    pub fn new(kind: NoiseKind, dim: usize) -> Self {
        Self { kind, state: vec![0.0; dim] }
    }

    /// Restart at 0 (at every episode start).
    pub fn reset(&mut self) {
        self.state.fill(0.0);
    }

    /// Advance and return the next sample.
    pub fn sample(&mut self, rng: &mut MakrlRng) -> &[f64] {
        match self.kind {
            NoiseKind::OrnsteinUhlenbeck { theta, sigma, dt } => {
                for x in &mut self.state {
                    *x += theta * (0.0 - *x) * dt + sigma * dt.sqrt() * standard_normal(rng);
                }
            }
            NoiseKind::Gaussian { sigma } => {
                for x in &mut self.state {
                    *x = sigma * standard_normal(rng);
                }
            }
            NoiseKind::None => self.state.fill(0.0),
        }
        &self.state
    }
}

impl NoiseKind {
    /// Check decoded noise parameters at `path`: every parameter finite and non-negative.
    pub fn validate_at(&self, path: &makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        match *self {
            NoiseKind::OrnsteinUhlenbeck { theta, sigma, dt } => {
                path.check_non_negative("theta", theta)?;
                path.check_non_negative("sigma", sigma)?;
                path.check_non_negative("dt", dt)
            }
            NoiseKind::Gaussian { sigma } => path.check_non_negative("sigma", sigma),
            NoiseKind::None => Ok(()),
        }
    }
}

impl Noise {
    /// Check a decoded noise process at `path`: its kind `kind` (valid), its state
    /// `dim`-dimensional and finite.
    pub fn validate_for(
        &self,
        path: &mut makrl_core::FieldPath,
        kind: NoiseKind,
        dim: usize,
    ) -> Result<(), makrl_core::InvalidState> {
        path.at("kind", |p| self.kind.validate_at(p))?;
        if self.kind != kind {
            return Err(path.invalid("kind", "not the parameters' noise"));
        }
        path.check_len("state", self.state.len(), dim)?;
        path.check_finite("state", &self.state)
    }
}
