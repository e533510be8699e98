//! Learners for an environment from an algorithm entry's resolved parameters.

use makrl_baselines::{Ddpg, Dqn, Maddpg};
use makrl_core::{Independent, LearnerError, MultiAgentLearner, SeedTree};
use makrl_mpe::Env;
use makrl_sr::MakSr;
use makrl_td::MakTd;

use crate::algorithms::{AlgorithmConfig, BaselinePreset, LearnerParams, PresetName};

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
    let params = cfg.resolve().map_err(|(key, message)| param_error(format!("`{key}`: {message}")))?;
    let dims = env.obs_dims();
    // agents that speak have `move + 5 · word` discrete actions (mpe2's layout)
    let n_actions: Vec<usize> = (0..dims.len()).map(|i| env.action_count(i)).collect();
    let agent_seed = |i: usize| seed.labelled("agent", i as u64);
    let lineage = cfg.preset() == PresetName::Baseline(BaselinePreset::PaperLineage);
    let bounds: Vec<f64> = (0..dims.len()).map(|i| if lineage && env.is_adversary(i) { 0.8 } else { 1.0 }).collect();
    Ok(match params {
        LearnerParams::Td(p) => {
            let agents = (0..dims.len())
                .map(|i| MakTd::new(p.clone(), n_actions[i], dims[i], agent_seed(i)).map_err(param_error))
                .collect::<Result<Vec<_>, _>>()?;
            Box::new(Independent::new(agents))
        }
        LearnerParams::Sr(p) => {
            let agents = (0..dims.len())
                .map(|i| MakSr::new(p.clone(), n_actions[i], dims[i], agent_seed(i)).map_err(param_error))
                .collect::<Result<Vec<_>, _>>()?;
            Box::new(Independent::new(agents))
        }
        LearnerParams::Dqn(p) => {
            let agents = (0..dims.len())
                .map(|i| Dqn::new(p.clone(), n_actions[i], dims[i], agent_seed(i)))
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
