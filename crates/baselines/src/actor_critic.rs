//! What DDPG and MADDPG share: an actor and a critic with their targets and Adam optimisers,
//! the critic's regression step, the deterministic policy-gradient step of the actor, and the
//! soft target update. The two differ only in what the critic sees (own observation and action,
//! or every agent's) and in how the actor's output becomes an action; those stay with them.

use faer::Mat;

use crate::mlp::{Adam, Backprop, Cache, Grads, Mlp, Real, empty_mat, mse_into};

/// Layer sizes `[input, hidden…, output]`.
pub(crate) fn layer_sizes(input: usize, hidden: &[usize], output: usize) -> Vec<usize> {
    let mut s = vec![input];
    s.extend(hidden);
    s.push(output);
    s
}

/// Matrices an update reuses (never part of a saved agent).
#[derive(Clone, Debug)]
struct Scratch {
    backprop: Backprop,
    /// ∂ℒ/∂(critic output).
    d_q: Mat<f32>,
    /// ∂ℒ/∂(actor output).
    d_actor: Mat<f32>,
}

impl Default for Scratch {
    fn default() -> Self {
        Self { backprop: Backprop::default(), d_q: empty_mat(), d_actor: empty_mat() }
    }
}

/// An actor, a critic, their targets (initialised as copies) and their optimisers.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub(crate) struct ActorCritic {
    pub actor: Mlp,
    pub actor_target: Mlp,
    pub critic: Mlp,
    pub critic_target: Mlp,
    actor_opt: Adam,
    critic_opt: Adam,
    actor_grads: Grads,
    critic_grads: Grads,
    #[serde(skip)]
    scratch: Scratch,
}

impl ActorCritic {
    /// Targets start as copies of `actor` and `critic`.
    pub fn new(actor: Mlp, critic: Mlp, actor_lr: f64, critic_lr: f64) -> Self {
        Self {
            actor_target: actor.clone(),
            critic_target: critic.clone(),
            actor_opt: Adam::new(&actor, actor_lr),
            critic_opt: Adam::new(&critic, critic_lr),
            actor_grads: Grads::zeros_like(&actor),
            critic_grads: Grads::zeros_like(&critic),
            scratch: Scratch::default(),
            actor,
            critic,
        }
    }

    /// The critic's regression step on targets `y` (1 × batch) at the inputs already in
    /// `cache` ([`Cache::input_mut`]): the MSE, its gradient (norm-clipped to `grad_clip`),
    /// one Adam step. Returns the MSE.
    pub fn critic_step(&mut self, y: &Mat<f32>, grad_clip: Option<f64>, cache: &mut Cache) -> f64 {
        self.critic.forward_cached(cache);
        let loss = mse_into(cache.output(), y, &mut self.scratch.d_q);
        let s = &mut self.scratch;
        self.critic.backward_into(cache, &s.d_q, Some(&mut self.critic_grads), &mut s.backprop, false);
        if let Some(c) = grad_clip {
            self.critic_grads.clip_norm(f32::of(c));
        }
        self.critic_opt.step(&mut self.critic, &self.critic_grads);
        loss.f64()
    }

    /// The deterministic policy-gradient step: minimise −mean_j Q(x_j) where the critic input
    /// already in `cache` holds the actor's actions in rows `action_rows`, the actor's forward
    /// pass of the batch being in `actor_cache`. ∂(−mean Q)/∂a comes back through the critic;
    /// `to_actor_output` turns it, in place, into the gradient at the actor's output (the
    /// action bound's scale, or the Gumbel-softmax's Jacobian). Norm clip, one Adam step.
    /// Returns the actor loss −mean Q.
    pub fn actor_step(
        &mut self,
        action_rows: std::ops::Range<usize>,
        actor_cache: &Cache,
        cache: &mut Cache,
        grad_clip: Option<f64>,
        to_actor_output: impl FnOnce(&mut Mat<f32>),
    ) -> f64 {
        self.critic.forward_cached(cache);
        let q = cache.output();
        let b = q.ncols();
        let actor_loss = -(0..b).map(|j| f64::from(q[(0, j)])).sum::<f64>() / b as f64;
        let s = &mut self.scratch;
        crate::mlp::resize(&mut s.d_q, 1, b);
        s.d_q.fill(f32::of(-1.0 / b as f64));
        // ∂(−mean Q)/∂(critic input) alone: the critic's own parameter gradients are not needed
        self.critic.backward_into(cache, &s.d_q, None, &mut s.backprop, true);
        let d_in = s.backprop.input_gradient();
        let rows = action_rows.len();
        crate::mlp::resize(&mut s.d_actor, rows, b);
        for c in 0..b {
            s.d_actor.col_as_slice_mut(c).copy_from_slice(&d_in.col_as_slice(c)[action_rows.clone()]);
        }
        to_actor_output(&mut s.d_actor);
        self.actor.backward_into(actor_cache, &s.d_actor, Some(&mut self.actor_grads), &mut s.backprop, false);
        if let Some(c) = grad_clip {
            self.actor_grads.clip_norm(f32::of(c));
        }
        self.actor_opt.step(&mut self.actor, &self.actor_grads);
        actor_loss
    }

    /// θ′ ← τθ + (1 − τ)θ′ for the actor's and the critic's targets.
    pub fn soft_update_targets(&mut self, tau: f64) {
        self.actor_target.soft_update_from(&self.actor, f32::of(tau));
        self.critic_target.soft_update_from(&self.critic, f32::of(tau));
    }

    /// Bytes of the four networks and the two optimisers' moments.
    pub fn memory_bytes(&self) -> usize {
        4 * self.actor.memory_bytes() + 4 * self.critic.memory_bytes()
    }
}

/// Scale every entry of `m` by `c` (the tanh actor's action bound).
pub(crate) fn scale_in_place(m: &mut Mat<f32>, c: f32) {
    for j in 0..m.ncols() {
        m.col_as_slice_mut(j).iter_mut().for_each(|x| *x *= c);
    }
}

impl ActorCritic {
    /// Check decoded networks at `path`: the actor of layer widths `actor_sizes`, the critic
    /// of `critic_sizes`, the targets of their shapes, optimisers and gradients shaped like
    /// their networks, everything finite.
    pub fn validate_for(
        &self,
        path: &mut makrl_core::FieldPath,
        actor_sizes: &[usize],
        critic_sizes: &[usize],
    ) -> Result<(), makrl_core::InvalidState> {
        path.at("actor", |p| self.actor.validate_sizes(p, actor_sizes))?;
        path.at("critic", |p| self.critic.validate_sizes(p, critic_sizes))?;
        path.at("actor_target", |p| self.actor.validate_copy(p, &self.actor_target))?;
        path.at("critic_target", |p| self.critic.validate_copy(p, &self.critic_target))?;
        path.at("actor_opt", |p| self.actor_opt.validate_for(p, &self.actor))?;
        path.at("critic_opt", |p| self.critic_opt.validate_for(p, &self.critic))?;
        path.at("actor_grads", |p| self.actor_grads.validate_like(p, &self.actor, false))?;
        path.at("critic_grads", |p| self.critic_grads.validate_like(p, &self.critic, false))
    }
}

/// A gradient-norm clip, if any, finite and positive.
pub(crate) fn check_grad_clip(path: &makrl_core::FieldPath, clip: Option<f64>) -> Result<(), makrl_core::InvalidState> {
    match clip {
        Some(c) => path.check_positive("grad_clip", c),
        None => Ok(()),
    }
}
