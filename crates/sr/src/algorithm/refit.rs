//! MAK-SR's state refitted exactly, in batch, from stored transitions on the current features:
//! the reward weights' posterior, the successor matrix at the SR's TD fixed point and w's
//! sandwich posterior.
//!
//! For transitions j = 1..N (chronological, newest last) with φ_j = φ(x_j, a_j), g_j = φ_j −
//! γ_j φ(x'_j, a*_j) and ω_j = β^{N−j}, the posterior estimator's recursions from θ̂₀ = 0,
//! P_θ,0 = p₀ I, M̂₀ = 0, P₀ = p_M,0 I hold (makrl-kalman's batch forms, docs/algorithms.md):
//!
//! ```text
//!     θ:  P_θ = (I/p₀ + Σ_j φ_j φ_jᵀ / r_θ)⁻¹,   θ̂ = P_θ Σ_j φ_j r_j / r_θ      (no forgetting, q_θ = 0)
//!     M:  A = β^N I/p_M,0 + Σ ω_j φ_j g_jᵀ / r,   P = A⁻¹,   M̂ᵀ = P Σ ω_j φ_j φ_jᵀ / r
//!     w = M̂ᵀ θ̂,   C_w = β^N I/p_M,0 + Σ ω_j (v̂_j² / r²) φ_j φ_jᵀ,   Σ_w = P C_w Pᵀ
//! ```
//!
//! r_θ is the reward bank's effective noise and v̂² the noise estimate's current level (both
//! constant when each has one candidate: the refit then reproduces the recursions); with the
//! robust noise v̂_j² = robust(e_j) of the refitted TD errors e_j = r_j − g_jᵀw.

use makrl_core::{LearnerError, Theta0};
use makrl_kalman::faer::Mat;
use makrl_kalman::{Gaussian, InstrumentalRls, InstrumentalSr, SandwichMeat};
use makrl_rbf::{BlockGrams, FeatureKind, GramTransition, weighted_gram};

use super::{MakSr, SrFilter, num};
use crate::{M0, SrEstimator};

impl MakSr {
    /// Replace the reward weights' posterior, the successor matrix and w's posterior by those
    /// the recursions hold after exactly `transitions` (chronological) on the current
    /// features, from their priors (module docs). Needs the posterior estimator (or the
    /// instrumental one without process noise), θ̂₀ = 0, M̂₀ = 0, the SR transition 1 and no
    /// process noise on θ; errors otherwise, or for a singular system (the state is then left
    /// as it was).
    pub fn refit_head(&mut self, transitions: &[GramTransition<'_>]) -> Result<(), LearnerError> {
        let unsupported = |m: &str| Err(LearnerError::Unsupported(format!("refit_head: {m}")));
        let p = &self.params;
        if p.theta0 != Theta0::Zero || p.m0 != M0::Zero {
            return unsupported("the batch forms start from θ̂₀ = 0 and M̂₀ = 0");
        }
        if p.q_theta != 0.0 || p.sr_transition != 1.0 {
            return unsupported("process noise on θ or an SR transition other than 1 has no batch form");
        }
        let (r, beta) = match p.estimator {
            SrEstimator::Posterior { r, forgetting, .. } => (r, forgetting),
            SrEstimator::Instrumental { r } if p.q_m == 0.0 => (r, 1.0),
            _ => return unsupported("needs the posterior estimator, or the instrumental one with q_m = 0"),
        };
        let q = &mut self.q;
        let grams = BlockGrams::accumulate(&q.features, transitions, beta).map_err(num)?;
        let l = grams.len;
        let eye = |k: f64| move |i: usize, j: usize| if i == j { k } else { 0.0 };
        // θ: the reward model's information form
        let r_theta = self.reward_bank.effective_noise();
        let lambda = Mat::from_fn(l, l, |i, k| grams.g1[k * l + i] / r_theta + eye(1.0 / p.p0)(i, k));
        let b1: Vec<f64> = grams.b1.iter().map(|v| v / r_theta).collect();
        let reward = InstrumentalRls::from_system(&lambda, &b1).map_err(num)?;
        let theta = Gaussian::new(reward.mean().to_vec(), reward.gain_matrix().clone()).map_err(num)?;
        // M at the SR's TD fixed point
        let prior = beta.powi(grams.count as i32) / p.p_m0;
        let a = Mat::from_fn(l, l, |i, k| grams.a[k * l + i] / r + eye(prior)(i, k));
        let bt = Mat::from_fn(l, l, |i, k| grams.g[k * l + i] / r);
        let sr = InstrumentalSr::from_system(&a, &bt).map_err(num)?;
        let mut w = vec![0.0; l];
        sr.transpose_times(theta.mean(), &mut w);
        let filter = match &q.sr {
            SrFilter::Posterior(..) => {
                let level = self.noise.as_ref().and_then(|n| n.current());
                let c = weighted_gram(&q.features, transitions, beta, |t, u, v| {
                    let v2 = level.unwrap_or_else(|| {
                        let (oa, ob, m) = (t.action * u.len(), t.next_action * v.len(), u.len());
                        let fitted: f64 = u.iter().zip(&w[oa..oa + m]).map(|(x, y)| x * y).sum::<f64>()
                            - t.discount * v.iter().zip(&w[ob..ob + m]).map(|(x, y)| x * y).sum::<f64>();
                        makrl_kalman::robust(t.reward - fitted)
                    });
                    v2 / (r * r)
                })
                .map_err(num)?;
                let c = Mat::from_fn(l, l, |i, k| c[k * l + i] + eye(prior)(i, k));
                let meat = SandwichMeat::from_meat(&c).map_err(num)?;
                SrFilter::Posterior(sr, r, beta, Box::new(meat))
            }
            SrFilter::Instrumental(..) => SrFilter::Instrumental(sr, r),
            _ => return unsupported("the Kalman SR filters have no batch form"),
        };
        q.theta = theta;
        q.sr = filter;
        q.w = w;
        q.decision.invalidate();
        self.pending = None;
        Ok(())
    }
}

/// A named diagnostic: 1 at a step whose episode end refitted the head on a new torso.
pub const HEAD_REFIT_DIAGNOSTIC: &str = "head_refit";
/// A named diagnostic: 1 at a step whose refit failed (a singular system); the head and its
/// features are then left as they were.
pub const HEAD_REFIT_FAILED_DIAGNOSTIC: &str = "head_refit_failed";
/// A named diagnostic: 1 at a step whose torso step was skipped (a non-finite loss, or a
/// gradient norm beyond [`makrl_rbf::MAX_TORSO_GRAD_NORM`]).
pub const TORSO_STEP_SKIPPED_DIAGNOSTIC: &str = "torso_step_skipped";
/// A named diagnostic: the torso step's TD loss (1/2B) Σ (q_j − y_j)², through w = M̂ᵀθ̂.
pub const TORSO_TD_LOSS_DIAGNOSTIC: &str = "torso_td_loss";

impl MakSr {
    /// The torso's part of a training step (docs/algorithms.md, "Learned features"): store the
    /// transition with the bootstrap action the SR used, step the online torso on the TD loss
    /// through w = M̂ᵀθ̂ and the reward loss through θ̂ when due, and at an episode end with
    /// `refit_every` transitions since the last refit, refit the head on the online torso.
    pub(super) fn torso_step(
        &mut self,
        t: &makrl_core::AgentTransition<'_>,
        a: usize,
        r: f64,
        diag: &mut makrl_core::StepDiagnostics,
    ) -> Result<(), LearnerError> {
        let (Some(trainer), FeatureKind::Torso(cfg)) = (self.trainer.as_mut(), &self.params.features) else {
            return Ok(());
        };
        let cut = self.params.terminal == makrl_core::Terminal::Cut;
        let (step, refit_due) = trainer.observe(
            cfg,
            t.observation,
            (a, self.q.pair.next_action()),
            r,
            t.next_observation,
            t.terminal,
            (&self.q.w, Some(self.q.theta.mean())),
            (self.params.gamma, cut, t.episode_end),
        );
        match step {
            // a diverging torso keeps its weights; the head goes on with the features it has
            Some(step) if step.skipped => diag.named.set(TORSO_STEP_SKIPPED_DIAGNOSTIC, 1.0),
            Some(step) => diag.named.set(TORSO_TD_LOSS_DIAGNOSTIC, step.td_loss),
            None => {}
        }
        if refit_due {
            let ok = self.refit_from_replay()?;
            diag.named.set(if ok { HEAD_REFIT_DIAGNOSTIC } else { HEAD_REFIT_FAILED_DIAGNOSTIC }, 1.0);
        }
        Ok(())
    }

    /// Refit now: the head's torso becomes the online torso, and θ's posterior, M̂ and w's
    /// posterior are rebuilt from the replay on it ([`MakSr::refit_head`]), with the
    /// bootstrap actions of the torso's `refit_target` (greedy under the pre-refit w). Returns
    /// false, leaving the head and its features as they were, when a system is singular; an
    /// error for learners without a torso.
    pub fn refit_from_replay(&mut self) -> Result<bool, LearnerError> {
        let (Some(trainer), FeatureKind::Torso(cfg), Some(head)) =
            (self.trainer.as_mut(), &self.params.features, self.q.features.torso_mut())
        else {
            return Err(LearnerError::Unsupported("refit_from_replay: the features are not a torso".into()));
        };
        let (old, batch) = trainer.begin_refit(head, &self.q.w, cfg.refit_target).map_err(num)?;
        let cut = self.params.terminal == makrl_core::Terminal::Cut;
        match self.refit_head(&batch.transitions(self.params.gamma, cut)) {
            Ok(()) => Ok(true),
            Err(LearnerError::Numerical { .. }) => {
                if let Some(head) = self.q.features.torso_mut() {
                    head.set_net(&old);
                }
                self.q.decision.invalidate();
                Ok(false)
            }
            Err(e) => Err(e),
        }
    }
}
