//! Banks over the successor-matrix noise r_M on the matrix-normal filter
//! (algorithms.md §2, §3a, §3b).

use makrl_kalman::faer::Mat;
use makrl_kalman::{CovarianceForm, MatrixNormal};

use crate::scalar::MmaeError;
use crate::weights::{WeightRule, Weights, inverse_variance_moments};

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// What an SR bank update reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SrMmaeUpdate {
    /// ‖φ − M⁻g‖².
    pub innovation_sq_norm: f64,
    /// gᵀS⁻g.
    pub g_s_g: f64,
}

fn check_candidates(c: &[f64]) -> Result<(), MmaeError> {
    if c.is_empty() {
        return Err(MmaeError::Config("the set of candidate noise variances r_M is empty".into()));
    }
    if let Some(r) = c.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
        return Err(MmaeError::Config(format!("candidate noise variance {r} is not a positive number")));
    }
    Ok(())
}

/// Vector log-likelihoods of §2: −(L/2) ln(2π s_j) − ‖e‖²/(2 s_j), and the Eq. 25 exponents.
fn sr_log_likelihoods(l: usize, c: f64, e2: f64, r: &[f64], log_l: &mut [f64], paper: &mut [f64]) {
    for (j, rj) in r.iter().enumerate() {
        let s = c + rj;
        paper[j] = -0.5 * e2 / s;
        log_l[j] = -0.5 * l as f64 * (LN_2PI + s.ln()) + paper[j];
    }
}

/// Merged bank (§3a): all filters share (M⁻, S⁻); the merged covariance is projected on
/// {X ⊗ I_L} by the KL-optimal partial trace, S′ = S⁻ − (E_w[1/s] − (‖e‖²/L) V_w[1/s]) uuᵀ.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SrMergedBank {
    candidates: Vec<f64>,
    rule: WeightRule,
    weights: Weights,
    log_l: Vec<f64>,
    paper_log_l: Vec<f64>,
}

impl SrMergedBank {
    /// A merged bank over candidates r_j.
    pub fn new(candidates: Vec<f64>, rule: WeightRule) -> Result<Self, MmaeError> {
        check_candidates(&candidates)?;
        rule.validate().map_err(MmaeError::Config)?;
        let m = candidates.len();
        Ok(Self { candidates, rule, weights: Weights::uniform(m), log_l: vec![0.0; m], paper_log_l: vec![0.0; m] })
    }

    /// The candidate variances r_M,j.
    pub fn candidates(&self) -> &[f64] {
        &self.candidates
    }

    /// The weight rule.
    pub fn rule(&self) -> WeightRule {
        self.rule
    }

    /// The current weights.
    pub fn weights(&self) -> &[f64] {
        self.weights.values()
    }

    /// One merged update of `state` with φ = M g + n.
    pub fn update(&mut self, state: &mut MatrixNormal, g: &[f64], phi: &[f64]) -> Result<SrMmaeUpdate, MmaeError> {
        let p = state.project(g, phi)?;
        let (c, e2) = (p.g_s_g, p.innovation_sq_norm);
        let l = state.dim();
        sr_log_likelihoods(l, c, e2, &self.candidates, &mut self.log_l, &mut self.paper_log_l);
        let saved = self.weights.clone();
        self.weights.update(self.rule, &self.log_l, &self.paper_log_l);
        let (mean, var) = inverse_variance_moments(self.weights.values(), &self.candidates, c);
        if let Err(err) = state.apply(mean, mean - (e2 / l as f64) * var) {
            self.weights = saved;
            return Err(err.into());
        }
        Ok(SrMmaeUpdate { innovation_sq_norm: e2, g_s_g: c })
    }
}

/// Static bank (§3b): each filter keeps its own (M_j, S_j) with its own r_j; recursive weights;
/// nothing is approximated.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SrStaticBank {
    candidates: Vec<f64>,
    filters: Vec<MatrixNormal>,
    weights: Weights,
    log_l: Vec<f64>,
    paper_log_l: Vec<f64>,
}

impl SrStaticBank {
    /// One copy of `prior` per candidate r_j.
    pub fn new(prior: &MatrixNormal, candidates: Vec<f64>) -> Result<Self, MmaeError> {
        check_candidates(&candidates)?;
        let m = candidates.len();
        Ok(Self {
            filters: vec![prior.clone(); m],
            candidates,
            weights: Weights::uniform(m),
            log_l: vec![0.0; m],
            paper_log_l: vec![0.0; m],
        })
    }

    /// The filters.
    pub fn filters(&self) -> &[MatrixNormal] {
        &self.filters
    }

    /// The filters, mutably (to predict each).
    pub fn filters_mut(&mut self) -> &mut [MatrixNormal] {
        &mut self.filters
    }

    /// The current weights.
    pub fn weights(&self) -> &[f64] {
        self.weights.values()
    }

    /// Update every filter with its own r_j and reweigh recursively (AKF-SR Eq. 29).
    pub fn update(&mut self, g: &[f64], phi: &[f64], form: CovarianceForm) -> Result<(), MmaeError> {
        let mut next = self.filters.clone();
        for (j, f) in next.iter_mut().enumerate() {
            let up = f.update(g, phi, self.candidates[j], form)?;
            self.log_l[j] = up.log_likelihood;
        }
        self.filters = next;
        self.weights.update(WeightRule::Recursive { stickiness: 1.0, floor: 0.0 }, &self.log_l, &self.paper_log_l);
        Ok(())
    }

    /// M̄ = Σ ω_j M_j.
    pub fn mean(&self) -> Mat<f64> {
        let l = self.filters[0].dim();
        let mut m = Mat::<f64>::zeros(l, l);
        for (w, f) in self.weights.values().iter().zip(&self.filters) {
            for j in 0..l {
                for i in 0..l {
                    m[(i, j)] += w * f.mean()[(i, j)];
                }
            }
        }
        m
    }
}

/// A decoded merged SR bank: candidates positive, the rule valid, one weight and one
/// log-likelihood term per candidate (−∞ allowed in both logs, see [`Weights`]).
impl makrl_core::Validate for SrMergedBank {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        crate::weights::check_bank_state(
            path,
            &self.candidates,
            &self.rule,
            &self.weights,
            &self.log_l,
            &self.paper_log_l,
        )
    }
}

/// A decoded static SR bank: one valid filter per candidate, all of one dimension, and one
/// weight and log-likelihood term per candidate.
impl makrl_core::Validate for SrStaticBank {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        use crate::weights::{check_candidates_state, check_log_likelihoods};
        check_candidates_state(path, "candidates", &self.candidates)?;
        let m = self.candidates.len();
        path.check_len("filters", self.filters.len(), m)?;
        path.children("filters", &self.filters)?;
        if let Some(i) = self.filters.iter().position(|f| f.dim() != self.filters[0].dim()) {
            return Err(path.invalid(&format!("filters[{i}]"), "a filter of another dimension than the first"));
        }
        path.child("weights", &self.weights)?;
        path.check_len("weights.w", self.weights.values().len(), m)?;
        check_log_likelihoods(path, "log_l", &self.log_l, m)?;
        check_log_likelihoods(path, "paper_log_l", &self.paper_log_l, m)
    }
}
