//! θ's posterior refitted exactly, in batch, from stored transitions on the current features.
//!
//! For transitions j = 1..N (chronological, newest last) with φ_j = φ(x_j, a_j), h_j = φ_j −
//! γ_j φ(x'_j, a*_j) and ω_j = β^{N−j}, the posterior estimator's recursion from θ̂₀ = 0,
//! P₀ = p₀ I holds (makrl-kalman's batch forms, docs/algorithms.md):
//!
//! ```text
//!     A = β^N I/p₀ + Σ ω_j φ_j h_jᵀ / r,   P = A⁻¹,   θ̂ = P Σ ω_j φ_j r_j / r
//!     C = β^N I/p₀ + Σ ω_j (v̂_j² / r²) φ_j φ_jᵀ,      Σ = P C Pᵀ
//! ```
//!
//! [`MakTd::refit_head`] builds these from the transitions, so a learner whose features change
//! (a torso, later) gets the posterior its current features would have given on the stored
//! data. With a fixed map and the stream the recursion saw, the refit reproduces the recursion
//! when v̂² is constant: the bank's level is taken for every step (a single candidate keeps it
//! constant; otherwise the recursion's per-step levels differ from the refit's one). With the
//! robust noise, v̂_j² = robust(e_j) of the refitted residuals e_j = r_j − h_jᵀθ̂, which are
//! in-sample residuals, smaller than the recursion's innovations.

use makrl_core::{LearnerError, Theta0};
use makrl_kalman::faer::Mat;
use makrl_kalman::{InstrumentalRls, LstdPosterior, SandwichMeat};
use makrl_rbf::{BlockGrams, FeatureKind, GramTransition, weighted_gram};

use super::{MakTd, ThetaEstimate, num};
use crate::Estimator;

impl MakTd {
    /// Replace θ's estimate by the one the estimator holds after exactly `transitions`
    /// (chronological) on the current features, starting from its prior (module docs). The
    /// posterior estimator's noise level is the bank's current one; its skip count is kept.
    /// The instrumental estimator refits without process noise only (q_θ = 0). Errors: the
    /// Kalman estimator (no batch form), a random θ̂₀, a singular system (the estimate is then
    /// left as it was).
    pub fn refit_head(&mut self, transitions: &[GramTransition<'_>]) -> Result<(), LearnerError> {
        let unsupported = |m: &str| Err(LearnerError::Unsupported(format!("refit_head: {m}")));
        if self.params.theta0 != Theta0::Zero {
            return unsupported("the batch form starts from θ̂₀ = 0 (theta0 = Zero)");
        }
        let q = &mut self.q;
        let p0 = self.params.p0;
        let (r, beta) = match self.params.estimator {
            Estimator::Posterior { r, forgetting, .. } => (r, forgetting),
            Estimator::Instrumental { r } if self.params.q_theta == 0.0 => (r, 1.0),
            Estimator::Instrumental { .. } => return unsupported("process noise q_θ > 0 has no batch form"),
            Estimator::Kalman => return unsupported("the Kalman estimator has no batch form"),
        };
        let grams = BlockGrams::accumulate(&q.features, transitions, beta).map_err(num)?;
        let l = grams.len;
        let prior = beta.powi(grams.count as i32) / p0;
        let a = Mat::from_fn(l, l, |i, k| grams.a[k * l + i] / r + if i == k { prior } else { 0.0 });
        let b: Vec<f64> = grams.b.iter().map(|v| v / r).collect();
        let estimate = InstrumentalRls::from_system(&a, &b).map_err(num)?;
        let refitted = match &q.theta {
            ThetaEstimate::Posterior(old) => {
                let theta = estimate.mean().to_vec();
                let level = self.noise.as_ref().and_then(|n| n.current());
                let c = weighted_gram(&q.features, transitions, beta, |t, u, v| {
                    let v2 = level.unwrap_or_else(|| {
                        let (oa, ob, m) = (t.action * u.len(), t.next_action * v.len(), u.len());
                        let fitted: f64 = u.iter().zip(&theta[oa..oa + m]).map(|(x, w)| x * w).sum::<f64>()
                            - t.discount * v.iter().zip(&theta[ob..ob + m]).map(|(x, w)| x * w).sum::<f64>();
                        makrl_kalman::robust(t.reward - fitted)
                    });
                    v2 / (r * r)
                })
                .map_err(num)?;
                let c = Mat::from_fn(l, l, |i, k| c[k * l + i] + if i == k { prior } else { 0.0 });
                let meat = SandwichMeat::from_meat(&c).map_err(num)?;
                ThetaEstimate::Posterior(
                    LstdPosterior::from_parts(estimate, meat, r, beta, old.skipped()).map_err(num)?,
                )
            }
            ThetaEstimate::Instrumental(_) => ThetaEstimate::Instrumental(estimate),
            ThetaEstimate::Kalman(_) => return unsupported("the Kalman estimator has no batch form"),
        };
        q.theta = refitted;
        q.decision.invalidate();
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
/// A named diagnostic: the torso step's TD loss (1/2B) Σ (q_j − y_j)².
pub const TORSO_TD_LOSS_DIAGNOSTIC: &str = "torso_td_loss";

impl MakTd {
    /// The torso's part of a training step (docs/algorithms.md, "Learned features"): store the
    /// transition with the bootstrap action the head used, step the online torso when due,
    /// and at an episode end with `refit_every` transitions since the last refit, refit the
    /// head on the online torso.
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
            (self.q.theta.mean(), None),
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

    /// Refit now: the head's torso becomes the online torso, and θ's posterior is rebuilt
    /// from the replay on it ([`MakTd::refit_head`]), with the bootstrap actions of the
    /// torso's `refit_target`. Returns false, leaving the head and its features as they were,
    /// when the system is singular; an error for learners without a torso.
    pub fn refit_from_replay(&mut self) -> Result<bool, LearnerError> {
        let (Some(trainer), FeatureKind::Torso(cfg), Some(head)) =
            (self.trainer.as_mut(), &self.params.features, self.q.features.torso_mut())
        else {
            return Err(LearnerError::Unsupported("refit_from_replay: the features are not a torso".into()));
        };
        let (old, batch) = trainer.begin_refit(head, self.q.theta.mean(), cfg.refit_target).map_err(num)?;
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
