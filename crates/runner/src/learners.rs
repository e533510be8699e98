//! Learners from (learner, preset) names.

use makrl_baselines::{Ddpg, DdpgParams, Dqn, DqnParams, Maddpg, MaddpgParams};
use makrl_core::{Independent, LearnerError, MultiAgentLearner, SeedTree};
use makrl_mpe::Env;
use makrl_sr::{MakSr, MakSrParams};
use makrl_td::{MakTd, MakTdParams};

use crate::{LearnerKind, PresetName};

fn param_error(e: impl std::fmt::Display) -> LearnerError {
    LearnerError::Unsupported(e.to_string())
}

/// One learner for every agent of `env`, with random streams under `seed`.
///
/// DDPG and MADDPG in the paper-lineage preset bound adversary actions to 0.8 (the lineage).
pub fn build_learner(
    kind: LearnerKind,
    preset: PresetName,
    env: &Env,
    seed: SeedTree,
) -> Result<Box<dyn MultiAgentLearner>, LearnerError> {
    let dims = env.obs_dims();
    let n_actions = env.action_count();
    let agent_seed = |i: usize| seed.labelled("agent", i as u64);
    let lineage = preset == PresetName::PaperLineage;
    let bounds: Vec<f64> = (0..dims.len()).map(|i| if lineage && env.is_adversary(i) { 0.8 } else { 1.0 }).collect();
    Ok(match kind {
        LearnerKind::MakTd => {
            let p = match preset {
                PresetName::Faithful => MakTdParams::faithful(),
                _ => MakTdParams::principled(),
            }
            .check()
            .map_err(param_error)?;
            let agents = (0..dims.len())
                .map(|i| MakTd::new(p.clone(), n_actions, dims[i], agent_seed(i)).map_err(param_error))
                .collect::<Result<Vec<_>, _>>()?;
            Box::new(Independent::new(agents))
        }
        LearnerKind::MakSr => {
            let p = match preset {
                PresetName::Faithful => MakSrParams::faithful(),
                _ => MakSrParams::principled(),
            }
            .check()
            .map_err(param_error)?;
            let agents = (0..dims.len())
                .map(|i| MakSr::new(p.clone(), n_actions, dims[i], agent_seed(i)).map_err(param_error))
                .collect::<Result<Vec<_>, _>>()?;
            Box::new(Independent::new(agents))
        }
        LearnerKind::Dqn => {
            let p = if lineage { DqnParams::paper_lineage() } else { DqnParams::openai_maddpg() };
            let agents = (0..dims.len())
                .map(|i| Dqn::new(p.clone(), n_actions, dims[i], agent_seed(i)))
                .collect::<Result<Vec<_>, _>>()?;
            Box::new(Independent::new(agents))
        }
        LearnerKind::Ddpg => {
            let p = if lineage { DdpgParams::paper_lineage() } else { DdpgParams::openai_maddpg() };
            let agents = (0..dims.len())
                .map(|i| Ddpg::new(p.clone(), dims[i], 5, bounds[i], agent_seed(i)))
                .collect::<Result<Vec<_>, _>>()?;
            Box::new(Independent::new(agents))
        }
        LearnerKind::Maddpg => {
            let p = if lineage { MaddpgParams::paper_lineage() } else { MaddpgParams::openai_maddpg() };
            Box::new(Maddpg::new(p, &dims, 5, &bounds, seed)?)
        }
    })
}
