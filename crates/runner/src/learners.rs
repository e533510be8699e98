//! Learners from (learner, preset, overrides).

use makrl_baselines::{Ddpg, DdpgParams, Dqn, DqnParams, Maddpg, MaddpgParams};
use makrl_core::{Independent, LearnerError, MultiAgentLearner, SeedTree};
use makrl_mpe::Env;
use makrl_sr::{MakSr, MakSrParams, SrError};
use makrl_td::{MakTd, MakTdParams, TdError};

use crate::config::EstimatorOverride;
use crate::{AlgorithmConfig, LearnerKind, Overrides, PresetName};

/// The validated parameters of one algorithm entry.
#[derive(Clone, Debug)]
pub(crate) enum LearnerParams {
    Td(MakTdParams),
    Sr(MakSrParams),
    Dqn(DqnParams),
    Ddpg(DdpgParams),
    Maddpg(MaddpgParams),
    Reference(crate::reference::ReferencePolicy),
}

/// A config problem: (key below `algorithms.<name>`, message).
type KeyError = (String, String);

fn not_for(key: &str, kind: LearnerKind) -> KeyError {
    (
        format!("overrides.{key}"),
        format!("{kind:?} has no parameter `{key}` (see the `Overrides` docs for which learner takes which)"),
    )
}

/// The overrides set in `o`, with the learners each applies to.
fn set_fields(o: &Overrides) -> Vec<(&'static str, &'static [LearnerKind])> {
    use LearnerKind::*;
    const KALMAN: &[LearnerKind] = &[MakTd, MakSr];
    const SR: &[LearnerKind] = &[MakSr];
    const DNN: &[LearnerKind] = &[Dqn, Ddpg, Maddpg];
    const ALL: &[LearnerKind] = &[MakTd, MakSr, Dqn, Ddpg, Maddpg];
    let fields: [(&str, bool, &[LearnerKind]); 22] = [
        ("gamma", o.gamma.is_some(), ALL),
        ("q_theta", o.q_theta.is_some(), KALMAN),
        ("p0", o.p0.is_some(), KALMAN),
        ("r_candidates", o.r_candidates.is_some(), KALMAN),
        ("n_rbf", o.n_rbf.is_some(), KALMAN),
        ("input_scale", o.input_scale.is_some(), KALMAN),
        ("rbf_width", o.rbf_width.is_some(), KALMAN),
        ("rbf_grid", o.rbf_grid.is_some(), KALMAN),
        ("rgd_lr_mu", o.rgd_lr_mu.is_some(), KALMAN),
        ("rgd_lr_sigma", o.rgd_lr_sigma.is_some(), KALMAN),
        ("action_rule", o.action_rule.is_some(), KALMAN),
        ("estimator", o.estimator.is_some(), KALMAN),
        ("q_m", o.q_m.is_some(), SR),
        ("r_m", o.r_m.is_some(), SR),
        ("sr_bank", o.sr_bank.is_some(), SR),
        ("lr", o.lr.is_some(), DNN),
        ("batch_size", o.batch_size.is_some(), DNN),
        ("replay_capacity", o.replay_capacity.is_some(), DNN),
        ("update_every", o.update_every.is_some(), DNN),
        ("tau", o.tau.is_some(), DNN),
        ("hidden", o.hidden.is_some(), DNN),
        ("learning_starts", o.learning_starts.is_some(), DNN),
    ];
    fields.into_iter().filter(|f| f.1).map(|(k, _, l)| (k, l)).collect()
}

/// Maps a learner's field name to the override key that sets it.
fn override_key(field: &str) -> String {
    let key = match field {
        "rgd.lr_mu" => "rgd_lr_mu",
        "rgd.lr_sigma" => "rgd_lr_sigma",
        "actor_lr" | "critic_lr" => "lr",
        "actor_hidden" | "critic_hidden" => "hidden",
        "width" => "rbf_width",
        "layout" => "rbf_grid",
        other => other,
    };
    format!("overrides.{key}")
}

fn td_error(e: TdError) -> KeyError {
    match e {
        TdError::Param(e) => (override_key(e.field), e.message),
        TdError::Rbf(makrl_rbf::RbfError::Shape { what, message }) => (override_key(what), message),
        other => ("overrides".into(), other.to_string()),
    }
}

fn sr_error(e: SrError) -> KeyError {
    match e {
        SrError::Param(e) => (override_key(e.field), e.message),
        SrError::Rbf(makrl_rbf::RbfError::Shape { what, message }) => (override_key(what), message),
        other => ("overrides".into(), other.to_string()),
    }
}

/// A baseline's parameter error, at the override key that sets its field.
fn baseline_error(e: LearnerError) -> KeyError {
    match e {
        LearnerError::Param(p) => (override_key(p.field), p.to_string()),
        other => ("overrides".into(), other.to_string()),
    }
}

/// The parameters of an algorithm entry: its preset with the overrides applied, validated.
pub(crate) fn resolve_params(cfg: &AlgorithmConfig) -> Result<LearnerParams, KeyError> {
    let o = &cfg.overrides;
    for (key, learners) in set_fields(o) {
        if !learners.contains(&cfg.learner) {
            return Err(not_for(key, cfg.learner));
        }
    }
    if o.rbf_grid.is_some() {
        for (key, set) in [("n_rbf", o.n_rbf.is_some()), ("rbf_width", o.rbf_width.is_some())] {
            if set {
                return Err((
                    format!("overrides.{key}"),
                    format!("`{key}` does not apply to grid features (`rbf_grid` sets their number and width)"),
                ));
            }
        }
    }
    let lineage = cfg.preset == PresetName::PaperLineage;
    // the overrides every Kalman learner shares, on its builder `b` with current values `cur`
    macro_rules! kalman_overrides {
        ($b:ident) => {{
            let cur = $b.current().clone();
            let (mut rbf, mut rgd) = (cur.rbf, cur.rgd);
            rbf.n_rbf = o.n_rbf.unwrap_or(rbf.n_rbf);
            if o.n_rbf.is_some() || o.rbf_width.is_some() {
                // a count or a width of random RBFs: the paper's random centres with full
                // covariances, whatever the preset's layout
                rbf.layout = makrl_rbf::Layout::Random;
                rbf.kind = makrl_rbf::CovarianceKind::Full;
            }
            rbf.input_scale = o.input_scale.unwrap_or(rbf.input_scale);
            if let Some(w) = o.rbf_width {
                rbf.width = makrl_rbf::WidthInit::PerDimension(w);
            }
            if let Some(g) = o.rbf_grid {
                rbf.layout = makrl_rbf::Layout::AdditiveGrid {
                    group: g.group,
                    per_axis: g.per_axis,
                    range: g.range,
                    width: g.width,
                };
            }
            rgd.lr_mu = o.rgd_lr_mu.unwrap_or(rgd.lr_mu);
            rgd.lr_sigma = o.rgd_lr_sigma.unwrap_or(rgd.lr_sigma);
            let b = $b
                .gamma(o.gamma.unwrap_or(cur.gamma))
                .q_theta(o.q_theta.unwrap_or(cur.q_theta))
                .p0(o.p0.unwrap_or(cur.p0))
                .r_candidates(o.r_candidates.clone().unwrap_or(cur.r_candidates.clone()))
                .action_rule(o.action_rule.unwrap_or(cur.action_rule))
                .rbf(rbf)
                .rgd(rgd);
            (b, cur)
        }};
    }
    // the overrides every replay-based network learner shares
    macro_rules! replay_overrides {
        ($p:ident) => {
            $p.gamma = o.gamma.unwrap_or($p.gamma);
            $p.batch_size = o.batch_size.unwrap_or($p.batch_size);
            $p.replay_capacity = o.replay_capacity.unwrap_or($p.replay_capacity);
            $p.update_every = o.update_every.unwrap_or($p.update_every);
            $p.tau = o.tau.unwrap_or($p.tau);
            $p.learning_starts = o.learning_starts.unwrap_or($p.learning_starts);
        };
    }
    Ok(match cfg.learner {
        LearnerKind::Reference => LearnerParams::Reference(match cfg.preset {
            PresetName::Still => crate::reference::ReferencePolicy::Still,
            PresetName::NearestWall => crate::reference::ReferencePolicy::NearestWall,
            _ => crate::reference::ReferencePolicy::Random,
        }),
        LearnerKind::MakTd => {
            let b = match cfg.preset {
                PresetName::Faithful => MakTdParams::faithful(),
                PresetName::PrincipledKalman => MakTdParams::principled_kalman(),
                _ => MakTdParams::principled(),
            };
            let (b, cur) = kalman_overrides!(b);
            let estimator = match o.estimator {
                None => cur.estimator,
                Some(EstimatorOverride::Kalman) => makrl_td::Estimator::Kalman,
                Some(EstimatorOverride::Instrumental { r }) => makrl_td::Estimator::Instrumental { r },
            };
            LearnerParams::Td(b.estimator(estimator).check().map_err(td_error)?)
        }
        LearnerKind::MakSr => {
            let b = match cfg.preset {
                PresetName::Faithful => MakSrParams::faithful(),
                PresetName::PrincipledKalman => MakSrParams::principled_kalman(),
                _ => MakSrParams::principled(),
            };
            let (b, cur) = kalman_overrides!(b);
            let estimator = match o.estimator {
                None => cur.estimator,
                Some(EstimatorOverride::Kalman) => makrl_sr::SrEstimator::Kalman,
                Some(EstimatorOverride::Instrumental { r }) => makrl_sr::SrEstimator::Instrumental { r },
            };
            let b = b
                .estimator(estimator)
                .q_m(o.q_m.unwrap_or(cur.q_m))
                .r_m(o.r_m.unwrap_or(cur.r_m))
                .sr_bank(o.sr_bank.clone().or(cur.sr_bank));
            LearnerParams::Sr(b.check().map_err(sr_error)?)
        }
        LearnerKind::Dqn => {
            let mut p = if lineage { DqnParams::paper_lineage() } else { DqnParams::openai_maddpg() };
            replay_overrides!(p);
            p.lr = o.lr.unwrap_or(p.lr);
            p.hidden = o.hidden.clone().unwrap_or(p.hidden);
            LearnerParams::Dqn(p.check().map_err(baseline_error)?)
        }
        LearnerKind::Ddpg => {
            let mut p = if lineage { DdpgParams::paper_lineage() } else { DdpgParams::openai_maddpg() };
            replay_overrides!(p);
            p.actor_lr = o.lr.unwrap_or(p.actor_lr);
            p.critic_lr = o.lr.unwrap_or(p.critic_lr);
            if let Some(h) = &o.hidden {
                p.actor_hidden = h.clone();
                p.critic_hidden = h.clone();
            }
            LearnerParams::Ddpg(p.check().map_err(baseline_error)?)
        }
        LearnerKind::Maddpg => {
            let mut p = if lineage { MaddpgParams::paper_lineage() } else { MaddpgParams::openai_maddpg() };
            replay_overrides!(p);
            p.lr = o.lr.unwrap_or(p.lr);
            if let Some(h) = &o.hidden {
                p.actor_hidden = h.clone();
                p.critic_hidden = h.clone();
            }
            LearnerParams::Maddpg(p.check().map_err(baseline_error)?)
        }
    })
}

/// The transitions a replay learner (DQN, DDPG, MADDPG) collects before its first update,
/// its preset and overrides applied; `None` for the other learners (which update from the
/// first step) and for an entry that does not resolve.
pub fn replay_warm_up(cfg: &AlgorithmConfig) -> Option<usize> {
    match resolve_params(cfg).ok()? {
        LearnerParams::Dqn(p) => Some(p.learning_starts.max(p.batch_size)),
        LearnerParams::Ddpg(p) => Some(p.learning_starts.max(p.batch_size)),
        LearnerParams::Maddpg(p) => Some(p.learning_starts.max(p.batch_size)),
        _ => None,
    }
}

fn param_error(e: impl std::fmt::Display) -> LearnerError {
    LearnerError::Unsupported(e.to_string())
}

/// One learner for every agent of `env`, with random streams under `seed`, from an algorithm
/// entry (its preset with the overrides applied).
///
/// DDPG and MADDPG in the paper-lineage preset bound adversary actions to 0.8 (the lineage).
pub fn build_learner(
    cfg: &AlgorithmConfig,
    env: &Env,
    seed: SeedTree,
) -> Result<Box<dyn MultiAgentLearner>, LearnerError> {
    let params = resolve_params(cfg).map_err(|(key, message)| param_error(format!("`{key}`: {message}")))?;
    let dims = env.obs_dims();
    let n_actions = env.action_count();
    let agent_seed = |i: usize| seed.labelled("agent", i as u64);
    let lineage = cfg.preset == PresetName::PaperLineage;
    let bounds: Vec<f64> = (0..dims.len()).map(|i| if lineage && env.is_adversary(i) { 0.8 } else { 1.0 }).collect();
    Ok(match params {
        LearnerParams::Td(p) => {
            let agents = (0..dims.len())
                .map(|i| MakTd::new(p.clone(), n_actions, dims[i], agent_seed(i)).map_err(param_error))
                .collect::<Result<Vec<_>, _>>()?;
            Box::new(Independent::new(agents))
        }
        LearnerParams::Sr(p) => {
            let agents = (0..dims.len())
                .map(|i| MakSr::new(p.clone(), n_actions, dims[i], agent_seed(i)).map_err(param_error))
                .collect::<Result<Vec<_>, _>>()?;
            Box::new(Independent::new(agents))
        }
        LearnerParams::Dqn(p) => {
            let agents = (0..dims.len())
                .map(|i| Dqn::new(p.clone(), n_actions, dims[i], agent_seed(i)))
                .collect::<Result<Vec<_>, _>>()?;
            Box::new(Independent::new(agents))
        }
        LearnerParams::Ddpg(p) => {
            let agents = (0..dims.len())
                .map(|i| Ddpg::new(p.clone(), dims[i], 5, bounds[i], agent_seed(i)))
                .collect::<Result<Vec<_>, _>>()?;
            Box::new(Independent::new(agents))
        }
        LearnerParams::Maddpg(p) => Box::new(Maddpg::new(p, &dims, 5, &bounds, seed)?),
        LearnerParams::Reference(policy) => Box::new(crate::reference::Reference::new(policy, env, seed)),
    })
}
