//! Restricted gradient descent on RBF centres and widths (paper Eq. 37–38; Barreto & Anderson
//! 2008; ambiguities.md items 11–13, 15).

use crate::bank::MAX_DIM;
use crate::features::{Features, GradTerm};
use crate::map::BlockFeatures;

/// The scalar in the paper-mode step (item 11 F).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum PaperCoefficient {
    /// The only dimensionally valid literal reading of Eq. 37/38: 2λ·√ℒ·Q with Q = θᵀφ(s,a).
    #[default]
    SqrtLossTimesQ,
    /// The authors' multi-agent code (R1): 2λ·e·Q with the signed error e.
    SignedErrorTimesQ,
}

/// How the step is chosen.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum RgdMode {
    /// Items 11 F, 12 F, 13 F: one global test c > 0 (c the paper coefficient); if it holds
    /// every Σ_n takes Eq. 38's step, otherwise every μ_n takes Eq. 37's step; a Σ step that
    /// fails a Cholesky check is rejected (Σ_n kept).
    Paper {
        /// Which literal coefficient.
        coefficient: PaperCoefficient,
    },
    /// Items 11 P, 12 P, 13 P: the exact gradient, per RBF: if every term's w·φ_n is ≥ 0 (and one
    /// is > 0) the Σ_n step subtracts a PSD matrix (the width shrinks) and is taken, halving the
    /// step until Σ_n stays SPD (at most `max_halvings` times, then the μ step instead);
    /// otherwise the μ_n step is taken. A width step is also halved while it would take any
    /// diagonal entry of Σ_n below `min_variance` (item 13 P's eigenvalue floor, on the axes):
    /// RGD only ever shrinks widths, and without a floor they collapse over long runs.
    Principled {
        /// Step halvings before falling back to the μ step.
        max_halvings: u32,
        /// Smallest variance a width step may leave on any axis (0 for no floor).
        min_variance: f64,
    },
}

/// Learning rates and mode (item 15: the paper gives no rates; R1 uses 100 / 200).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RgdParams {
    /// Step rule.
    pub mode: RgdMode,
    /// λ_μ.
    pub lr_mu: f64,
    /// λ_Σ.
    pub lr_sigma: f64,
}

impl RgdParams {
    /// The principled rule (exact gradient, Cholesky guard with 4 step halvings, axis-variance
    /// floor 0.05; items 11–13 P) with step size `lr` for both centres and widths.
    pub fn principled(lr: f64) -> Self {
        Self { mode: RgdMode::Principled { max_halvings: 4, min_variance: 0.05 }, lr_mu: lr, lr_sigma: lr }
    }
}

/// What one RGD step did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RgdReport {
    /// RBFs whose centre moved.
    pub mu_steps: usize,
    /// RBFs whose covariance changed.
    pub sigma_steps: usize,
    /// Σ steps rejected (paper mode) or fallen back to μ (principled) after the SPD guard.
    pub rejected_sigma_steps: usize,
    /// μ steps rejected because they were not finite.
    pub rejected_mu_steps: usize,
    /// Step halvings applied (principled).
    pub halvings: u32,
}

/// Bank indices touched by a step: at most two terms, so at most two banks.
#[derive(Default)]
struct BankList {
    len: usize,
    items: [usize; 2],
}

impl FromIterator<usize> for BankList {
    fn from_iter<I: IntoIterator<Item = usize>>(iter: I) -> Self {
        let mut out = BankList::default();
        for b in iter {
            if out.len < 2 {
                out.items[out.len] = b;
                out.len += 1;
            }
        }
        out
    }
}

impl BankList {
    fn as_slice(&self) -> &[usize] {
        &self.items[..self.len]
    }
}

/// One restricted-gradient step on the RBFs touched by `terms`.
///
/// `q` and `e` are φ(s,a)ᵀθ and the loss residual of the measurement (they define the paper
/// mode's coefficient and global test; the principled mode uses the exact per-RBF gradient).
pub fn rgd_step(
    features: &mut Features,
    terms: &[GradTerm<'_>],
    theta: &[f64],
    q: f64,
    e: f64,
    params: &RgdParams,
) -> RgdReport {
    let mut report = RgdReport::default();
    let d = features.rbf_dim();
    let nb = features.n_rbf();
    let mut g_mu = [0.0; MAX_DIM];
    // the gradient factors live in the feature map, so a step never allocates after the first
    let mut scratch = std::mem::take(&mut features.scratch);
    // banks touched by the terms (one when shared), in ascending order, without allocating
    let n_banks = features.banks().len();
    let touched = |b: usize| terms.iter().any(|t| features.bank_of(t.action) == b);
    let banks = (0..n_banks).filter(|&b| touched(b)).collect::<BankList>();
    match params.mode {
        RgdMode::Paper { coefficient } => {
            let c = match coefficient {
                PaperCoefficient::SqrtLossTimesQ => e.abs() * q,
                PaperCoefficient::SignedErrorTimesQ => e * q,
            };
            let sigma_phase = c > 0.0;
            for &bank in banks.as_slice() {
                for n in 0..nb {
                    // the literal step direction: Σ⁻¹d and Σ⁻¹ddᵀΣ⁻¹ of the first term's input,
                    // without the φ_n factor (Eq. 37/38)
                    let t = terms.iter().find(|t| features.bank_of(t.action) == bank).copied();
                    let Some(t) = t else { continue };
                    let b = &features.banks()[bank];
                    let mut x = [0.0; MAX_DIM];
                    b.scaled_input(t.x, &mut x);
                    let mut v = [0.0; MAX_DIM];
                    b.eval_one(n, &x[..d], Some(&mut v[..d]));
                    if sigma_phase {
                        // Σ ← Σ − 2λ_Σ c · vvᵀ: a rank-one downdate of the factor
                        if features.banks_mut()[bank].try_shrink(n, &v[..d], &[1.0], 2.0 * params.lr_sigma * c, 0.0) {
                            report.sigma_steps += 1;
                        } else {
                            report.rejected_sigma_steps += 1;
                        }
                    } else if features.banks_mut()[bank].shift_centre(n, &v[..d], 2.0 * params.lr_mu * c) {
                        report.mu_steps += 1;
                    } else {
                        report.rejected_mu_steps += 1;
                    }
                }
            }
        }
        RgdMode::Principled { max_halvings, min_variance } => {
            for &bank in banks.as_slice() {
                for n in 0..nb {
                    features.rbf_gradient_terms(bank, n, terms, theta, &mut g_mu, &mut scratch);
                    if scratch.cs.iter().all(|c| *c == 0.0) {
                        continue;
                    }
                    // every c_k ≥ 0: Σ − step·Σ c_k v_k v_kᵀ only shrinks (item 13 P)
                    let shrinks = scratch.cs.iter().all(|c| *c >= 0.0);
                    let mut done = false;
                    if shrinks {
                        let mut step = params.lr_sigma;
                        for h in 0..=max_halvings {
                            if features.banks_mut()[bank].try_shrink(n, &scratch.vs, &scratch.cs, step, min_variance) {
                                report.sigma_steps += 1;
                                report.halvings += h;
                                done = true;
                                break;
                            }
                            step *= 0.5;
                        }
                        if !done {
                            report.rejected_sigma_steps += 1;
                        }
                    }
                    if !done {
                        if features.banks_mut()[bank].shift_centre(n, &g_mu[..d], params.lr_mu) {
                            report.mu_steps += 1;
                        } else {
                            report.rejected_mu_steps += 1;
                        }
                    }
                }
            }
        }
    }
    features.scratch = scratch;
    report
}

/// The largest RGD step size a loaded learner may have: 10⁶ (the paper's are 100 and 200).
/// Larger steps carry centres beyond any observation in one step, and beyond makrl-core's
/// bound on stored magnitudes in a few.
pub const MAX_RGD_RATE: f64 = 1e6;

/// Decoded RGD parameters: rates in [0, [`MAX_RGD_RATE`]]; the principled rule's variance
/// floor finite and non-negative and at most 64 step halvings (each halving is a trial
/// factorisation, so the bound keeps one step's work bounded).
impl makrl_core::Validate for RgdParams {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        path.check_in("lr_mu", self.lr_mu, 0.0, MAX_RGD_RATE)?;
        path.check_in("lr_sigma", self.lr_sigma, 0.0, MAX_RGD_RATE)?;
        if let RgdMode::Principled { max_halvings, min_variance } = self.mode {
            if max_halvings > 64 {
                return Err(path.invalid("mode.max_halvings", format!("{max_halvings} is more than 64")));
            }
            path.check_non_negative("mode.min_variance", min_variance)?;
        }
        Ok(())
    }
}
