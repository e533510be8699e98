//! Model weights in the log domain.

/// The paper's candidate noise variances (ambiguities.md item 24).
pub const PAPER_R_CANDIDATES: [f64; 8] = [0.01, 0.1, 0.5, 1.0, 5.0, 10.0, 50.0, 100.0];

/// How the bank's weights are formed from the innovations (ambiguities.md items 20, 21).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum WeightRule {
    /// Paper Eq. 25: w_j ∝ exp(−e²/(2 s_j)) per step, without (2π s_j)^(−1/2). Monotone in R_j
    /// for every e (the documented flaw: a small R can never be preferred).
    PaperEq25,
    /// w_j ∝ N(e; 0, s_j) per step: exact GPB1 for a mode redrawn uniformly each step.
    PerStepLikelihood,
    /// ω_j ∝ ω⁻_j · N(e; 0, s_j) with ω⁻ = p·ω + (1 − p)/M (IMM stickiness p) and a floor.
    Recursive {
        /// Probability of staying in a mode (1 = pure recursive Bayes, AKF-SR Eq. 29).
        stickiness: f64,
        /// Smallest weight kept (then renormalised); 0 for none.
        floor: f64,
    },
}

impl WeightRule {
    /// The principled default: recursive, stickiness 0.97, floor 1e−4 (item 21 P).
    pub fn principled() -> Self {
        WeightRule::Recursive { stickiness: 0.97, floor: 1e-4 }
    }

    pub(crate) fn validate(&self) -> Result<(), String> {
        if let WeightRule::Recursive { stickiness, floor } = *self {
            if !(0.0..=1.0).contains(&stickiness) {
                return Err(format!("stickiness {stickiness} is outside [0, 1]"));
            }
            if !(0.0..1.0).contains(&floor) {
                return Err(format!("floor {floor} is outside [0, 1)"));
            }
        }
        Ok(())
    }
}

/// Normalised weights of a bank, kept with their logs.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Weights {
    log_w: Vec<f64>,
    w: Vec<f64>,
}

/// E_w[1/s] and V_w[1/s] over s_j = c + R_j: the two numbers the merged update needs
/// (algorithms.md §3a, §4).
pub(crate) fn inverse_variance_moments(w: &[f64], candidates: &[f64], c: f64) -> (f64, f64) {
    let mean: f64 = w.iter().zip(candidates).map(|(w, r)| w / (c + r)).sum();
    let var: f64 = w.iter().zip(candidates).map(|(w, r)| w * (1.0 / (c + r) - mean).powi(2)).sum();
    (mean, var)
}

fn log_sum_exp(x: &[f64]) -> f64 {
    let m = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + x.iter().map(|v| (v - m).exp()).sum::<f64>().ln()
}

impl Weights {
    /// Uniform weights over `m` models.
    pub fn uniform(m: usize) -> Self {
        let w = 1.0 / m as f64;
        Self { log_w: vec![w.ln(); m], w: vec![w; m] }
    }

    /// The normalised weights.
    pub fn values(&self) -> &[f64] {
        &self.w
    }

    /// Combine this step's log-likelihood terms `log_l` under `rule`.
    ///
    /// `log_l[j]` is the full log-likelihood of model j; `paper_log_l[j]` the exponent of
    /// Eq. 25 (used only by [`WeightRule::PaperEq25`]). Never NaN: if every term is −∞ or NaN
    /// the weights fall back to the prior (uniform for the per-step rules).
    pub(crate) fn update(&mut self, rule: WeightRule, log_l: &[f64], paper_log_l: &[f64]) {
        let m = self.w.len();
        let mut next: Vec<f64> = match rule {
            WeightRule::PaperEq25 => paper_log_l.to_vec(),
            WeightRule::PerStepLikelihood => log_l.to_vec(),
            WeightRule::Recursive { stickiness, .. } => {
                (0..m).map(|j| (stickiness * self.w[j] + (1.0 - stickiness) / m as f64).ln() + log_l[j]).collect()
            }
        };
        next.iter_mut().for_each(|v| {
            if v.is_nan() {
                *v = f64::NEG_INFINITY
            }
        });
        let z = log_sum_exp(&next);
        if !z.is_finite() {
            // every model's likelihood underflowed: keep the prior
            if !matches!(rule, WeightRule::Recursive { .. }) {
                *self = Weights::uniform(m);
            }
            return;
        }
        for ((lw, w), x) in self.log_w.iter_mut().zip(self.w.iter_mut()).zip(&next) {
            *lw = x - z;
            *w = lw.exp();
        }
        if let WeightRule::Recursive { floor, .. } = rule {
            if floor > 0.0 && self.w.iter().any(|w| *w < floor) {
                self.w.iter_mut().for_each(|w| *w = w.max(floor));
                let s: f64 = self.w.iter().sum();
                for (lw, w) in self.log_w.iter_mut().zip(self.w.iter_mut()) {
                    *w /= s;
                    *lw = w.ln();
                }
            }
        }
    }
}

/// Validation of a decoded weight rule: [`WeightRule::Recursive`]'s stickiness in [0, 1] and
/// floor in [0, 1).
impl makrl_core::Validate for WeightRule {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        self.validate().map_err(|m| path.invalid("", m))
    }
}

/// A decoded set of weights: at least one, a probability vector, and each log-weight the log
/// of its weight (within 1e-9). A log-weight may be −∞: the weight of a model whose
/// likelihood underflowed is exactly 0. It may not be NaN or positive.
impl makrl_core::Validate for Weights {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        path.check_weights("w", &self.w)?;
        path.check_len("log_w", self.log_w.len(), self.w.len())?;
        path.check_all("log_w", self.log_w.iter().copied(), |v| v <= 1e-12, "not a log-probability (NaN or > 0)")?;
        match self.log_w.iter().zip(&self.w).position(|(lw, w)| (lw.exp() - w).abs() > 1e-9) {
            None => Ok(()),
            Some(i) => Err(path.invalid(
                &format!("log_w[{i}]"),
                format!("{} is not the log of its weight {}", self.log_w[i], self.w[i]),
            )),
        }
    }
}

/// Candidate noise variances: at least one, each finite and positive.
pub(crate) fn check_candidates_state(
    path: &makrl_core::FieldPath,
    field: &str,
    candidates: &[f64],
) -> Result<(), makrl_core::InvalidState> {
    if candidates.is_empty() {
        return Err(path.invalid(field, "no candidate noise variances"));
    }
    path.check_all(field, candidates.iter().copied(), |r| r.is_finite() && r > 0.0, "not a positive number")
}

/// A bank's last log-likelihood terms (scratch): one per candidate, −∞ allowed (the
/// likelihood of a huge innovation underflows), NaN and +∞ not.
/// The checks a decoded bank of noise candidates shares (the noise bank and the merged SR
/// bank): candidates positive, the rule valid, one weight and one log-likelihood term of each
/// kind per candidate.
pub(crate) fn check_bank_state(
    path: &mut makrl_core::FieldPath,
    candidates: &[f64],
    rule: &crate::WeightRule,
    weights: &Weights,
    log_l: &[f64],
    paper_log_l: &[f64],
) -> Result<(), makrl_core::InvalidState> {
    check_candidates_state(path, "candidates", candidates)?;
    path.child("rule", rule)?;
    path.child("weights", weights)?;
    let m = candidates.len();
    path.check_len("weights.w", weights.values().len(), m)?;
    check_log_likelihoods(path, "log_l", log_l, m)?;
    check_log_likelihoods(path, "paper_log_l", paper_log_l, m)
}

pub(crate) fn check_log_likelihoods(
    path: &makrl_core::FieldPath,
    field: &str,
    values: &[f64],
    m: usize,
) -> Result<(), makrl_core::InvalidState> {
    path.check_len(field, values.len(), m)?;
    path.check_all(field, values.iter().copied(), |v| v < f64::INFINITY, "not a log-likelihood (NaN or +∞)")
}
