//! Saved agents at work: greedy episodes and their statistics (`makrl evaluate`), and the
//! states of one greedy episode for rendering (`makrl render --agents`).

use std::path::Path;

use makrl_core::Mode;
use makrl_mpe::{Env, WorldState};
use serde::{Deserialize, Serialize};

use crate::{AgentsFile, EpisodeRecord, RunnerError, Scenario, run_episode};

/// One agent's statistics over the greedy episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentStats {
    /// Mean return.
    pub mean_return: f64,
    /// Sample standard deviation of the return (0 for one episode).
    pub std_return: f64,
    /// Interquartile mean of the return.
    pub iqm_return: f64,
    /// Lowest return.
    pub min_return: f64,
    /// Highest return.
    pub max_return: f64,
    /// Mean per-step reward.
    pub mean_reward_per_step: f64,
}

/// What `makrl evaluate` reports: the agents' metadata, every greedy episode and per-agent
/// statistics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentsEvaluation {
    /// The scenario file's name the environment came from.
    pub scenario: String,
    /// The agents file's metadata.
    pub agents: AgentsFile,
    /// Whether the environment is configured as the one the agents were trained in.
    pub same_environment: bool,
    /// The seed of the first reset (later episodes continue its stream).
    pub seed: u64,
    /// Mean steps per episode.
    pub mean_steps: f64,
    /// Per agent: statistics of the episodes.
    pub per_agent: Vec<AgentStats>,
    /// Every episode's record.
    pub episodes: Vec<EpisodeRecord>,
}

fn environment(scenario: &Scenario) -> Result<Env, RunnerError> {
    Env::new(scenario.file.environment.clone()).map_err(|source| RunnerError::Env {
        algorithm: "(saved agents)".into(),
        repeat: 0,
        source,
    })
}

/// A failure of loaded agents or of their environment, named by the agents' algorithm and repeat.
fn failure(
    meta: &AgentsFile,
) -> impl Fn((Option<makrl_core::LearnerError>, Option<makrl_mpe::MpeError>)) -> RunnerError + '_ {
    move |(l, e)| {
        let (algorithm, repeat) = (format!("{} (saved agents)", meta.algorithm), meta.repeat);
        match (l, e) {
            (Some(source), _) => RunnerError::Learner { algorithm, repeat, source },
            (None, Some(source)) => RunnerError::Env { algorithm, repeat, source },
            (None, None) => RunnerError::Learner {
                algorithm,
                repeat,
                source: makrl_core::LearnerError::Unsupported("unknown failure".into()),
            },
        }
    }
}

/// `episodes` greedy (test-mode, never learning) episodes of the agents saved in `agents` on
/// `scenario`'s environment, the first reset seeded with `seed`.
pub fn evaluate_agents(
    scenario: &Scenario,
    agents: &Path,
    episodes: usize,
    seed: u64,
) -> Result<AgentsEvaluation, RunnerError> {
    if episodes == 0 || episodes > crate::config::MAX_EPISODES {
        return Err(RunnerError::Argument {
            argument: "episodes".into(),
            message: format!("{episodes}: between 1 and {}", crate::config::MAX_EPISODES),
        });
    }
    let mut env = environment(scenario)?;
    let (meta, mut learners) = AgentsFile::load(agents, &env)?;
    env.reset(Some(seed));
    let records = (0..episodes)
        .map(|_| run_episode(&mut env, &mut learners, Mode::Test, None).map_err(failure(&meta)))
        .collect::<Result<Vec<_>, _>>()?;
    let n = env.num_agents();
    let per_agent = (0..n)
        .map(|i| {
            let returns: Vec<f64> = records.iter().map(|r| r.returns[i]).collect();
            let mean = makrl_eval::mean(&returns);
            let var = if returns.len() > 1 {
                returns.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (returns.len() - 1) as f64
            } else {
                0.0
            };
            AgentStats {
                mean_return: mean,
                std_return: var.sqrt(),
                iqm_return: makrl_eval::iqm(&returns),
                min_return: returns.iter().copied().fold(f64::INFINITY, f64::min),
                max_return: returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                mean_reward_per_step: makrl_eval::mean(
                    &records.iter().map(|r| r.reward_per_step[i]).collect::<Vec<_>>(),
                ),
            }
        })
        .collect();
    Ok(AgentsEvaluation {
        scenario: scenario.name.clone(),
        same_environment: meta.environment_hash == crate::learners::environment_hash(&env),
        agents: meta,
        seed,
        mean_steps: records.iter().map(|r| r.steps as f64).sum::<f64>() / episodes as f64,
        per_agent,
        episodes: records,
    })
}

impl AgentsEvaluation {
    /// The evaluation as a markdown table, one row per agent, after a line on the agents.
    pub fn markdown(&self) -> String {
        let a = &self.agents;
        let mut out = format!(
            "{} · {} repeat {} after {} training episodes ({} steps), on {}{} · {} greedy episodes from seed {} · {:.2} steps per episode\n\n",
            a.scenario,
            a.algorithm,
            a.repeat,
            a.train_episodes,
            a.env_steps,
            self.scenario,
            if self.same_environment { "" } else { " (configured otherwise than the training environment)" },
            self.episodes.len(),
            self.seed,
            self.mean_steps
        );
        out.push_str(
            "| agent | mean return | sd | IQM | min | max | reward per step |\n|---|---|---|---|---|---|---|\n",
        );
        for (i, s) in self.per_agent.iter().enumerate() {
            out.push_str(&format!(
                "| {i} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.5} |\n",
                s.mean_return, s.std_return, s.iqm_return, s.min_return, s.max_return, s.mean_reward_per_step
            ));
        }
        out
    }
}

/// The states of greedy episode `episode` (0-based) of the agents saved in `agents`, the first
/// reset seeded with `seed`, and the environment whose bodies they belong to.
pub fn agents_episode_states(
    scenario: &Scenario,
    agents: &Path,
    seed: u64,
    episode: usize,
) -> Result<(Env, Vec<WorldState>), RunnerError> {
    let mut env = environment(scenario)?;
    let (meta, mut learners) = AgentsFile::load(agents, &env)?;
    env.reset(Some(seed));
    let mut frames = Vec::new();
    for k in 0..=episode {
        let watch = (k == episode).then_some(&mut frames);
        run_episode(&mut env, &mut learners, Mode::Test, watch).map_err(failure(&meta))?;
    }
    Ok((env, frames))
}
