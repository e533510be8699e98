//! Learners for an environment from an algorithm entry's resolved parameters.

use std::path::Path;

use makrl_baselines::{Ddpg, Dqn, Maddpg};
use makrl_core::{
    Action, FeatureUsage, FieldPath, Independent, InvalidState, JointTransition, LearnerError, Lookahead, Mode,
    MultiAgentLearner, SeedTree, StepDiagnostics, Validate,
};
use makrl_mpe::{Core, Env, ObsPart};
use makrl_rbf::BlockFeatures;
use makrl_sr::{MakSr, MakSrParams};
use makrl_td::{MakTd, MakTdParams};

use crate::RunnerError;
use crate::algorithms::{AlgorithmConfig, BaselinePreset, LearnerParams, PresetName, StopsOn};
use crate::reference::Reference;

/// The learners of one repeat: one per agent (MAK-TD, MAK-SR, DQN, DDPG), one joint learner
/// (MADDPG) or a reference policy. What [`build_learner`] makes, what the runner drives and
/// what an agents file ([`AgentsFile`]) holds: every parameter, filter, MMAE bank, RBF bank,
/// network, optimiser moment, replay memory, exploration state and random stream, so that a
/// loaded set acts and continues learning exactly as the saved one would have.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct Learners(Family);

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(tag = "family", content = "state", rename_all = "kebab-case")]
enum Family {
    MakTd(Independent<MakTd>),
    MakSr(Independent<MakSr>),
    Dqn(Independent<Dqn>),
    Ddpg(Independent<Ddpg>),
    Maddpg(Box<Maddpg>),
    Reference(Reference),
}

impl Learners {
    fn inner(&self) -> &dyn MultiAgentLearner {
        match &self.0 {
            Family::MakTd(l) => l,
            Family::MakSr(l) => l,
            Family::Dqn(l) => l,
            Family::Ddpg(l) => l,
            Family::Maddpg(l) => l.as_ref(),
            Family::Reference(l) => l,
        }
    }

    fn inner_mut(&mut self) -> &mut dyn MultiAgentLearner {
        match &mut self.0 {
            Family::MakTd(l) => l,
            Family::MakSr(l) => l,
            Family::Dqn(l) => l,
            Family::Ddpg(l) => l,
            Family::Maddpg(l) => l.as_mut(),
            Family::Reference(l) => l,
        }
    }

    /// The family's name as agents files write it (`mak-td`, `mak-sr`, `dqn`, `ddpg`,
    /// `maddpg`, `reference`).
    pub fn family(&self) -> &'static str {
        match self.0 {
            Family::MakTd(_) => "mak-td",
            Family::MakSr(_) => "mak-sr",
            Family::Dqn(_) => "dqn",
            Family::Ddpg(_) => "ddpg",
            Family::Maddpg(_) => "maddpg",
            Family::Reference(_) => "reference",
        }
    }
}

impl Learners {
    /// Check decoded learners against every invariant their code relies on
    /// ([`makrl_core::Validate`] of each family) and against `env`: one learner per agent, each
    /// built for its agent's observation length and action count (DDPG and MADDPG: the
    /// 5-dimensional movement action [`build_learner`] gives them), a reference's scripts
    /// those of `env`. The error names the field's path in the file's state, e.g.
    /// `state.agents[1].q.theta.posterior.gain.pth: length 12, expected 24`.
    pub fn validate_for(&self, env: &Env) -> Result<(), InvalidState> {
        let dims = env.obs_dims();
        let counts: Vec<usize> = (0..env.num_agents()).map(|i| env.action_count(i)).collect();
        let mut path = FieldPath::default();
        path.at("state", |path| {
            let shapes: Vec<(usize, usize)> = match &self.0 {
                Family::MakTd(l) => {
                    l.validate_state(path)?;
                    l.agents().iter().map(|a| (a.features().obs_dim(), a.features().n_actions())).collect()
                }
                Family::MakSr(l) => {
                    l.validate_state(path)?;
                    l.agents().iter().map(|a| (a.features().obs_dim(), a.features().n_actions())).collect()
                }
                Family::Dqn(l) => {
                    l.validate_state(path)?;
                    l.agents().iter().map(Dqn::shape).collect()
                }
                Family::Ddpg(l) => {
                    l.validate_state(path)?;
                    l.agents().iter().map(|a| (a.shape().0, a.shape().1)).zip(&counts).map(|(s, c)| (s.0, if s.1 == 5 { *c } else { s.1 })).collect()
                }
                Family::Maddpg(l) => {
                    l.validate_state(path)?;
                    let (obs, act) = l.shape();
                    obs.iter().zip(&counts).map(|(o, c)| (*o, if act == 5 { *c } else { act })).collect()
                }
                Family::Reference(r) => {
                    r.validate_for(path, env)?;
                    dims.iter().copied().zip(counts.iter().copied()).collect()
                }
            };
            path.check_len("agents", shapes.len(), dims.len())?;
            for (i, ((obs, actions), (want_obs, want_actions))) in shapes.iter().zip(dims.iter().zip(&counts)).enumerate() {
                if (obs, actions) != (want_obs, want_actions) {
                    return Err(path.invalid(
                        &format!("agents[{i}]"),
                        format!(
                            "built for observations of length {obs} and {actions} actions, agent {i} of this environment has {want_obs} and {want_actions}"
                        ),
                    ));
                }
            }
            Ok(())
        })
    }
}

impl MultiAgentLearner for Learners {
    fn num_agents(&self) -> usize {
        self.inner().num_agents()
    }

    fn act(
        &mut self,
        observations: &[Vec<f64>],
        mode: Mode,
        lookahead: Option<&mut dyn Lookahead>,
        actions: &mut [Action],
    ) -> Result<(), LearnerError> {
        self.inner_mut().act(observations, mode, lookahead, actions)
    }

    fn learn(
        &mut self,
        transition: &JointTransition<'_>,
        diagnostics: &mut [StepDiagnostics],
    ) -> Result<(), LearnerError> {
        self.inner_mut().learn(transition, diagnostics)
    }

    fn begin_episode(&mut self, mode: Mode) {
        self.inner_mut().begin_episode(mode)
    }

    fn named_vector(&self, agent: usize, name: &str) -> Option<&[f64]> {
        self.inner().named_vector(agent, name)
    }

    fn feature_usage(&self, agent: usize) -> Option<FeatureUsage> {
        self.inner().feature_usage(agent)
    }

    fn memory_bytes(&self, agent: usize) -> usize {
        self.inner().memory_bytes(agent)
    }
}

/// What a saved-agents file says about its agents besides their state (the snapshot's
/// metadata, readable with `head -2 <file>`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentsFile {
    /// The scenario (file stem) the agents were trained on.
    pub scenario: String,
    /// The algorithm entry of that scenario file.
    pub algorithm: String,
    /// The learner family (`mak-td`, `mak-sr`, `dqn`, `ddpg`, `maddpg`, `reference`).
    pub family: String,
    /// The repeat.
    pub repeat: usize,
    /// The config hash of (scenario, algorithm) the agents were trained under.
    pub config_hash: String,
    /// FNV-1a 64 of the environment's configuration (its JSON form).
    pub environment_hash: String,
    /// Training episodes behind the agents.
    pub train_episodes: usize,
    /// Training environment steps behind the agents.
    pub env_steps: u64,
    /// The seed of the repeat's learning-curve evaluations: `makrl evaluate --seed` with it and
    /// the protocol's `eval_episodes` reproduces the curve's point of these agents.
    pub evaluation_seed: u64,
    /// Per agent: the observation length.
    pub obs_dims: Vec<usize>,
    /// Per agent: the number of discrete actions.
    pub action_counts: Vec<usize>,
    /// The makrl version that wrote the file.
    pub makrl_version: String,
    /// The environment core the agents acted in: the cores give the same action indices
    /// opposite directions, so agents are refused on the other one. `None` in files written
    /// before it was recorded (they are loaded unchecked).
    #[serde(default)]
    pub core: Option<Core>,
}

/// The snapshot kind of an agents file.
pub const AGENTS_KIND: &str = "makrl-runner/learners";

/// The layout version of [`Learners`] this build writes and reads; raised whenever a learner's
/// stored fields change (2: DDPG and MADDPG no longer store the critic's parameter gradients
/// of the actor step, which were never applied; 3: the DQN, DDPG and MADDPG networks and their
/// Adam moments are f32).
pub const AGENTS_SCHEMA: u32 = 3;

/// FNV-1a 64 of an environment's configuration.
pub(crate) fn environment_hash(env: &Env) -> String {
    format!("{:016x}", crate::fnv1a(&serde_json::to_vec(env.config()).unwrap_or_default()))
}

impl AgentsFile {
    /// The metadata of agents for `env` (shapes and environment hash filled in).
    pub fn describe(env: &Env, learners: &Learners) -> Self {
        let n = env.num_agents();
        Self {
            scenario: String::new(),
            algorithm: String::new(),
            family: learners.family().to_string(),
            repeat: 0,
            config_hash: String::new(),
            environment_hash: environment_hash(env),
            train_episodes: 0,
            env_steps: 0,
            evaluation_seed: 0,
            obs_dims: env.obs_dims(),
            action_counts: (0..n).map(|i| env.action_count(i)).collect(),
            makrl_version: env!("CARGO_PKG_VERSION").to_string(),
            core: Some(env.config().core),
        }
    }

    /// The bytes of an agents file holding `learners` with this metadata.
    pub fn encode(&self, learners: &Learners) -> Result<Vec<u8>, makrl_snapshot::SnapshotError> {
        makrl_snapshot::write(AGENTS_KIND, AGENTS_SCHEMA, self, learners)
    }

    /// Read the agents file at `path`, checking that they fit `env` (agent count, observation
    /// lengths, action counts). The metadata says what the agents were trained on; an
    /// environment configured otherwise (e.g. another episode length) is allowed, and
    /// [`AgentsFile::environment_hash`] tells it apart.
    pub fn load(path: &Path, env: &Env) -> Result<(Self, Learners), RunnerError> {
        let bytes = std::fs::read(path).map_err(|source| RunnerError::Io { path: path.to_path_buf(), source })?;
        Self::decode(&bytes, path, env)
    }

    /// [`AgentsFile::load`] of the bytes of an agents file; `path` names it in errors. Any
    /// bytes give agents that pass every check of [`Learners::validate_for`], or a
    /// [`RunnerError::Agents`], never a panic.
    pub fn decode(bytes: &[u8], path: &Path, env: &Env) -> Result<(Self, Learners), RunnerError> {
        let err = |message: String| RunnerError::Agents { path: path.to_path_buf(), message };
        let (meta, learners): (Self, Learners) =
            makrl_snapshot::read(bytes, AGENTS_KIND, AGENTS_SCHEMA).map_err(|e| err(e.to_string()))?;
        let n = env.num_agents();
        let action_counts: Vec<usize> = (0..n).map(|i| env.action_count(i)).collect();
        if meta.obs_dims != env.obs_dims() || meta.action_counts != action_counts || learners.num_agents() != n {
            return Err(err(format!(
                "the agents were trained on {} agents with observation lengths {:?} and action counts {:?}; this environment has {n} agents with {:?} and {:?}",
                meta.obs_dims.len(),
                meta.obs_dims,
                meta.action_counts,
                env.obs_dims(),
                action_counts
            )));
        }
        if let Some(core) = meta.core
            && core != env.config().core
        {
            return Err(err(format!(
                "the agents were trained on the {core:?} core (`environment.core`), this environment is {:?}: the same action indices move the other way",
                env.config().core
            )));
        }
        if meta.family != learners.family() {
            return Err(err(format!("its header says {:?}, its state holds {:?}", meta.family, learners.family())));
        }
        learners.validate_for(env).map_err(|e| err(format!("invalid agent state: {e}")))?;
        Ok((meta, learners))
    }
}

fn param_error(e: impl std::fmt::Display) -> LearnerError {
    LearnerError::Unsupported(e.to_string())
}

/// The stopping points of agent `i` chosen from its observation layout: where its relative
/// positions start (`overrides.stopping_points_on = "relative-positions"`), and with
/// [`StopsOn::Positions`] also where its own position starts, returned as the own-position
/// stop. The observation must start with the agent's own velocity, from which the stops are
/// formed.
pub(crate) fn layout_stops(
    env: &Env,
    i: usize,
    on: StopsOn,
) -> Result<(makrl_rbf::OffsetSet, Option<usize>), LearnerError> {
    let layout = env.observation_layout(i);
    let name = env.agent_names().nth(i).unwrap_or("?").to_string();
    let refuse = |why: &str| param_error(format!("agent {i} ({name}) {why}"));
    if !matches!(layout.first(), Some(s) if s.part == ObsPart::OwnVelocity && s.start == 0) {
        return Err(refuse("has no own velocity at the start of its observation, to form stopping points from"));
    }
    let mut offsets: Vec<usize> =
        layout.iter().filter(|s| s.part == ObsPart::RelativePosition).map(|s| s.start).collect();
    if offsets.is_empty() {
        return Err(refuse("observes no relative position"));
    }
    let own = match on {
        StopsOn::Positions => {
            let Some(own) = layout.iter().find(|s| s.part == ObsPart::OwnPosition) else {
                return Err(refuse("does not observe its own position, for the stop of \"positions\""));
            };
            offsets.push(own.start);
            Some(own.start)
        }
        StopsOn::RelativePositions | StopsOn::EveryVector => None,
    };
    let set = makrl_rbf::OffsetSet::new(&offsets).map_err(|e| refuse(&e.to_string()))?;
    Ok((set, own))
}

/// The 2-D slices a Fourier basis reads from agent `i`'s observation: every kinematic segment
/// of `Env::observation_layout`, in pairs of components, each with the bounds of its kind.
/// `Other` segments (communication, colours, codes) are left out unless the observation has
/// nothing else (simple_speaker_listener's speaker sees only a colour). RBF features ignore
/// the slices.
pub(crate) fn fourier_slices(env: &Env, i: usize) -> Vec<makrl_rbf::Slice> {
    use makrl_rbf::SliceKind;
    let layout = env.observation_layout(i);
    let kinematic = layout.iter().any(|seg| seg.part != ObsPart::Other);
    let mut slices = Vec::new();
    for seg in layout {
        let kind = match seg.part {
            ObsPart::OwnVelocity => SliceKind::OwnVelocity,
            ObsPart::OtherVelocity => SliceKind::OtherVelocity,
            ObsPart::OwnPosition => SliceKind::OwnPosition,
            ObsPart::RelativePosition => SliceKind::RelativePosition,
            ObsPart::Other if kinematic => continue,
            ObsPart::Other => SliceKind::Other,
        };
        for start in (seg.start..seg.start + seg.len).step_by(2) {
            slices.push(makrl_rbf::Slice { start, len: (seg.start + seg.len - start).min(2), kind });
        }
    }
    slices
}

/// One learner for every agent of `env`, with random streams under `seed`, from an algorithm
/// entry (its preset with the overrides applied).
///
/// DDPG and MADDPG in the paper-lineage preset bound adversary actions to 0.8 (the lineage).
pub fn build_learner(cfg: &AlgorithmConfig, env: &Env, seed: SeedTree) -> Result<Learners, LearnerError> {
    let params = cfg.resolve().map_err(|(key, message)| param_error(format!("`{key}`: {message}")))?;
    let dims = env.obs_dims();
    // agents that speak have `move + 5 · word` discrete actions (mpe2's layout)
    let n_actions: Vec<usize> = (0..dims.len()).map(|i| env.action_count(i)).collect();
    let agent_seed = |i: usize| seed.labelled("agent", i as u64);
    let lineage = cfg.preset() == PresetName::Baseline(BaselinePreset::PaperLineage);
    let bounds: Vec<f64> = (0..dims.len()).map(|i| if lineage && env.is_adversary(i) { 0.8 } else { 1.0 }).collect();
    let layout_stops_on = cfg.stops_on().filter(|on| on.uses_layout());
    let rbf_for = |rbf: &makrl_rbf::RbfConfig, i: usize| -> Result<makrl_rbf::RbfConfig, LearnerError> {
        let Some(on) = layout_stops_on else {
            return Ok(*rbf);
        };
        let (offsets, own) = layout_stops(env, i, on)?;
        Ok(makrl_rbf::RbfConfig { stopping_point_offsets: Some(offsets), own_position_stop: own, ..*rbf })
    };
    Ok(Learners(match params {
        LearnerParams::Td(p) => {
            let agents = (0..dims.len())
                .map(|i| {
                    let p = MakTdParams { rbf: rbf_for(&p.rbf, i)?, ..p.clone() };
                    MakTd::with_layout(p, n_actions[i], dims[i], &fourier_slices(env, i), agent_seed(i))
                        .map_err(param_error)
                })
                .collect::<Result<Vec<_>, _>>()?;
            Family::MakTd(Independent::new(agents))
        }
        LearnerParams::Sr(p) => {
            let agents = (0..dims.len())
                .map(|i| {
                    let p = MakSrParams { rbf: rbf_for(&p.rbf, i)?, ..p.clone() };
                    MakSr::with_layout(p, n_actions[i], dims[i], &fourier_slices(env, i), agent_seed(i))
                        .map_err(param_error)
                })
                .collect::<Result<Vec<_>, _>>()?;
            Family::MakSr(Independent::new(agents))
        }
        LearnerParams::Dqn(p) => {
            let agents = (0..dims.len())
                .map(|i| Dqn::new(p.clone(), n_actions[i], dims[i], agent_seed(i)))
                .collect::<Result<Vec<_>, _>>()?;
            Family::Dqn(Independent::new(agents))
        }
        LearnerParams::Ddpg(p) => {
            let agents = (0..dims.len())
                .map(|i| Ddpg::new(p.clone(), dims[i], 5, bounds[i], agent_seed(i)))
                .collect::<Result<Vec<_>, _>>()?;
            Family::Ddpg(Independent::new(agents))
        }
        LearnerParams::Maddpg(p) => Family::Maddpg(Box::new(Maddpg::new(p, &dims, 5, &bounds, seed)?)),
        LearnerParams::Reference(policy) => Family::Reference(Reference::new(policy, env, seed)),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The MAK-* entry `overrides` built for the environment `env` (TOML).
    fn learners_on(learner: &str, overrides: &str, env: &str) -> Result<Learners, LearnerError> {
        let cfg: AlgorithmConfig =
            toml::from_str(&format!("learner = '{learner}'\npreset = 'principled'\noverrides = {overrides}")).unwrap();
        let env = Env::new(toml::from_str(env).unwrap()).unwrap();
        build_learner(&cfg, &env, makrl_core::SeedTree::new(1))
    }

    /// Each agent's first feature bank.
    fn banks(learners: &Learners) -> Vec<&makrl_rbf::RbfBank> {
        match &learners.0 {
            Family::MakTd(l) => l.agents().iter().map(|a| &a.features().rbf().unwrap().banks()[0]).collect(),
            Family::MakSr(l) => l.agents().iter().map(|a| &a.features().rbf().unwrap().banks()[0]).collect(),
            _ => unreachable!(),
        }
    }

    /// The MAK-* entry `overrides` on simple_push (a good agent and an adversary of different
    /// layouts), its stopping points' offsets per agent.
    fn stop_offsets(learner: &str, overrides: &str) -> Vec<Option<Vec<usize>>> {
        let learners = learners_on(learner, overrides, "scenario = { name = 'simple_push' }").unwrap();
        banks(&learners).into_iter().map(makrl_rbf::RbfBank::stop_offsets).collect()
    }

    #[test]
    fn stops_on_positions_add_the_own_position_ahead() {
        // guided tag 2v1 on the original core: the predator [vel, pos, 2 prey − pos, 2 prey
        // velocities], each prey [vel, pos, predator − pos, other prey − pos, its velocity]
        let env = "scenario = { name = 'guided_tag', variant = '2v1' }\ncore = 'legacy'";
        let positions = "{ stopping_points = 0.3, stopping_points_on = 'positions' }";
        let relative = "{ stopping_points = 0.3, stopping_points_on = 'relative-positions' }";
        for learner in ["mak-td", "mak-sr"] {
            let with = learners_on(learner, positions, env).unwrap();
            let stops: Vec<_> = banks(&with).iter().map(|b| (b.stop_offsets(), b.own_position_stop())).collect();
            assert_eq!(stops, vec![(Some(vec![2, 4, 6]), Some(2)); 3]);
            let without = learners_on(learner, relative, env).unwrap();
            let stops: Vec<_> = banks(&without).iter().map(|b| (b.stop_offsets(), b.own_position_stop())).collect();
            assert_eq!(stops, vec![(Some(vec![4, 6]), None); 3]);
        }
        // simple_push's observations hold no own position: refused, naming the agent
        let err = learners_on("mak-td", positions, "scenario = { name = 'simple_push' }").err().unwrap().to_string();
        assert!(err.contains("agent 0 (adversary_0) does not observe its own position"), "{err}");
    }

    #[test]
    fn stops_on_relative_positions_follow_each_agents_layout() {
        // the adversary: [vel, 2 landmarks − pos, other − pos]; the good agent: [vel, goal −
        // pos, colour (3), 2 landmarks − pos, 2 colours (6), other − pos]
        let relative = "{ stopping_points = 0.4, stopping_points_on = 'relative-positions' }";
        for learner in ["mak-td", "mak-sr"] {
            assert_eq!(stop_offsets(learner, relative), [Some(vec![2, 4, 6]), Some(vec![2, 7, 9, 17])]);
        }
        // every vector after the velocity, colours and all: 8 and 19 components
        let every = "{ stopping_points = 0.4 }";
        assert_eq!(stop_offsets("mak-td", every), [Some(vec![2, 4, 6]), Some((1..9).map(|k| 2 * k).collect())]);
        assert_eq!(
            stop_offsets("mak-td", "{ stopping_points = 0.4, stopping_points_on = 'every-vector' }")[1]
                .as_ref()
                .map(Vec::len),
            Some(8)
        );
    }

    #[test]
    fn a_fourier_basis_reads_each_agents_kinematic_slices() {
        use makrl_rbf::BlockFeatures;
        // F = m((n+1)² − 1) + 9(m − 1) at order 2 with anchor pairs, m the 2-D slices
        // (docs/design/learned-features.md §3); comm, colours and codes are left out
        let f = |m: usize| m * 8 + 9 * (m - 1);
        for (scenario, want) in [
            ("simple", vec![f(2)]),
            ("simple_spread", vec![f(7); 3]),
            ("simple_adversary", vec![f(4), f(5), f(5)]),
            ("simple_push", vec![f(4), f(5)]),
            ("simple_tag", vec![f(8), f(8), f(8), f(7)]),
        ] {
            for learner in ["mak-td", "mak-sr"] {
                let cfg: AlgorithmConfig =
                    toml::from_str(&format!("learner = '{learner}'\npreset = 'principled-fourier'")).unwrap();
                let env = Env::new(toml::from_str(&format!("scenario = {{ name = '{scenario}' }}")).unwrap()).unwrap();
                let learners = build_learner(&cfg, &env, makrl_core::SeedTree::new(1)).unwrap();
                let terms: Vec<usize> = match &learners.0 {
                    Family::MakTd(l) => l.agents().iter().map(|a| a.features().block_len() - 1).collect(),
                    Family::MakSr(l) => l.agents().iter().map(|a| a.features().block_len() - 1).collect(),
                    _ => unreachable!(),
                };
                assert_eq!(terms, want, "{scenario}, {learner}");
            }
        }
        // an observation of colours only keeps them (the speaker)
        let env = Env::new(toml::from_str("scenario = { name = 'simple_speaker_listener' }").unwrap()).unwrap();
        let speaker = fourier_slices(&env, 0);
        assert!(!speaker.is_empty() && speaker.iter().all(|s| s.kind == makrl_rbf::SliceKind::Other));
    }
}
