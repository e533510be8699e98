//! Reference policies: fixed behaviours that never learn, run through the same episode loop
//! as the learners. They anchor score normalisation (a uniformly random policy is the zero of
//! a normalised score) and give the results report its measured explanations (e.g. what
//! leaving the arena at once returns against standing still).

use makrl_core::{
    Action, FieldPath, InvalidState, LearnerError, Lookahead, MakrlRng, Mode, MultiAgentLearner, Purpose, SeedTree,
    StepDiagnostics,
};
use makrl_mpe::{Core, Env};
use rand::RngExt;

/// Which fixed behaviour (the `preset` of a `learner = "reference"` entry).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferencePolicy {
    /// Every discrete action equally likely at every step.
    Random,
    /// The no-op action at every step.
    Still,
    /// Full force along the axis of the nearest arena wall, towards it: on a task whose agents
    /// are done when they leave the arena, the quickest way out.
    NearestWall,
    /// A scripted opponent for each team, read off the agent's own observation
    /// (`reference::Script`): on `simple_tag` predators chase the nearest prey and prey flee the
    /// predators; on `simple_push` and `simple_adversary` good agents head for their goal and
    /// adversaries for the guard point, the landmark nearest the good agents; on `simple`
    /// the agent heads for the landmark. The fixed opponents of cross-play.
    Greedy,
}

/// Whether [`ReferencePolicy::Greedy`] has a script for this scenario. The scripts find the
/// bodies they steer by in a fully observed layout (every other agent in world order), so a
/// scenario under partial observability has none.
pub(crate) fn has_script(scenario: &makrl_mpe::Scenario) -> bool {
    use makrl_mpe::Scenario as S;
    match scenario {
        S::Simple {} | S::SimplePush {} => true,
        S::SimpleTag { num_agent_neighbors, num_landmark_neighbors, .. }
        | S::SimpleAdversary { num_agent_neighbors, num_landmark_neighbors, .. } => {
            num_agent_neighbors.is_none() && num_landmark_neighbors.is_none()
        }
        _ => false,
    }
}

/// Coasting distance per unit of velocity in MPE's damped physics (docs/algorithms.md's
/// stopping points): an agent moving at v comes to rest about 0.4·v further on, so a script
/// steers the point where it would stop, not where it is.
const COAST: f64 = 0.4;

/// Within this distance of its target (by the stopping point) a heading agent stays still.
const ARRIVED: f64 = 0.05;

/// A prey pushes back towards the centre beyond this coordinate (simple_tag penalises it
/// beyond 0.9).
const PREY_EDGE: f64 = 0.8;

/// One agent's script for [`ReferencePolicy::Greedy`]: which stretches of its observation it
/// reads (offsets of 2-D vectors) and what it does with them.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) enum Script {
    /// Steer the stopping point onto the vector at `target` (relative position); `velocity`
    /// is the offset of the own velocity when the agent observes it.
    HeadFor {
        /// Offset of the target's relative position.
        target: usize,
        /// Offset of the own velocity, if observed.
        velocity: Option<usize>,
    },
    /// Guard: head for the landmark (offsets `landmarks`) nearest the mean of the good agents'
    /// relative positions (offsets `goods`).
    Guard {
        /// Offsets of the landmarks' relative positions.
        landmarks: Vec<usize>,
        /// Offsets of the good agents' relative positions.
        goods: Vec<usize>,
        /// Offset of the own velocity, if observed.
        velocity: Option<usize>,
    },
    /// Chase: full force towards the nearest of the vectors at `preys`.
    Chase {
        /// Offsets of the prey's relative positions.
        preys: Vec<usize>,
    },
    /// Flee: away from the predators at `predators` (each weighted by 1 / distance²), and
    /// back towards the centre past [`PREY_EDGE`]; `position` is the offset of the own
    /// absolute position.
    Flee {
        /// Offsets of the predators' relative positions.
        predators: Vec<usize>,
        /// Offset of the own absolute position.
        position: usize,
    },
}

/// The 2-D vector at `at` of an observation.
fn vec2(obs: &[f64], at: usize) -> Result<[f64; 2], LearnerError> {
    match obs.get(at..at + 2) {
        Some(&[x, y]) => Ok([x, y]),
        _ => {
            Err(LearnerError::Dimension { what: "observation (scripted reference)", expected: at + 2, got: obs.len() })
        }
    }
}

fn norm2(v: [f64; 2]) -> f64 {
    v[0] * v[0] + v[1] * v[1]
}

/// The scripts of every agent of `env`, or `None` for a scenario without them.
pub(crate) fn scripts(env: &Env) -> Option<Vec<Script>> {
    use makrl_mpe::{ObsPart, Scenario};
    let scenario = &env.config().scenario;
    if !has_script(scenario) {
        return None;
    }
    let n = env.num_agents();
    let adversary: Vec<bool> = (0..n).map(|i| env.is_adversary(i)).collect();
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let layout = env.observation_layout(i);
        let at = |part: ObsPart| layout.iter().find(|s| s.part == part).map(|s| s.start);
        let rel: Vec<usize> = layout.iter().filter(|s| s.part == ObsPart::RelativePosition).map(|s| s.start).collect();
        let velocity = at(ObsPart::OwnVelocity);
        // the other agents' relative positions come last, in world order without the agent
        let others: Vec<usize> = (0..n).filter(|&k| k != i).collect();
        let tail = rel.len().checked_sub(others.len())?;
        let other_at = |pick: &dyn Fn(usize) -> bool| -> Vec<usize> {
            others.iter().zip(&rel[tail..]).filter(|&(&k, _)| pick(k)).map(|(_, &o)| o).collect()
        };
        let script = match scenario {
            Scenario::Simple {} => Script::HeadFor { target: *rel.first()?, velocity },
            Scenario::SimpleTag { .. } if adversary[i] => Script::Chase { preys: other_at(&|k| !adversary[k]) },
            Scenario::SimpleTag { .. } => {
                Script::Flee { predators: other_at(&|k| adversary[k]), position: at(ObsPart::OwnPosition)? }
            }
            // good agents observe the goal first, then every landmark
            Scenario::SimplePush {} | Scenario::SimpleAdversary { .. } if !adversary[i] => {
                Script::HeadFor { target: *rel.first()?, velocity }
            }
            Scenario::SimplePush {} | Scenario::SimpleAdversary { .. } => {
                Script::Guard { landmarks: rel[..tail].to_vec(), goods: other_at(&|k| !adversary[k]), velocity }
            }
            _ => return None,
        };
        out.push(script);
    }
    Some(out)
}

impl Script {
    /// The direction this script pushes in, or `None` to stay still.
    fn direction(&self, obs: &[f64]) -> Result<Option<[f64; 2]>, LearnerError> {
        let stop = |d: [f64; 2], velocity: Option<usize>| -> Result<Option<[f64; 2]>, LearnerError> {
            let v = velocity.map(|at| vec2(obs, at)).transpose()?.unwrap_or([0.0; 2]);
            let aim = [d[0] - COAST * v[0], d[1] - COAST * v[1]];
            Ok((norm2(aim) > ARRIVED * ARRIVED).then_some(aim))
        };
        match self {
            Self::HeadFor { target, velocity } => stop(vec2(obs, *target)?, *velocity),
            Self::Guard { landmarks, goods, velocity } => {
                let mut centre = [0.0; 2];
                for &g in goods {
                    let d = vec2(obs, g)?;
                    centre = [centre[0] + d[0] / goods.len() as f64, centre[1] + d[1] / goods.len() as f64];
                }
                let mut best: Option<([f64; 2], f64)> = None;
                for &l in landmarks {
                    let d = vec2(obs, l)?;
                    let gap = norm2([d[0] - centre[0], d[1] - centre[1]]);
                    if best.is_none_or(|(_, b)| gap < b) {
                        best = Some((d, gap));
                    }
                }
                match best {
                    Some((d, _)) => stop(d, *velocity),
                    None => Ok(None),
                }
            }
            Self::Chase { preys } => {
                let mut best: Option<[f64; 2]> = None;
                for &p in preys {
                    let d = vec2(obs, p)?;
                    if best.is_none_or(|b| norm2(d) < norm2(b)) {
                        best = Some(d);
                    }
                }
                Ok(best)
            }
            Self::Flee { predators, position } => {
                let mut away = [0.0; 2];
                for &p in predators {
                    let d = vec2(obs, p)?;
                    let r2 = norm2(d).max(1e-6);
                    away = [away[0] - d[0] / r2, away[1] - d[1] / r2];
                }
                let pos = vec2(obs, *position)?;
                for (a, x) in away.iter_mut().zip(pos) {
                    if x.abs() > PREY_EDGE {
                        // a pull back that outweighs a predator at distance 0.1
                        *a -= x.signum() * 100.0 * (x.abs() - PREY_EDGE) / (1.0 - PREY_EDGE);
                    }
                }
                Ok((norm2(away) > 0.0).then_some(away))
            }
        }
    }
}

/// Whether an observation of this scenario starts with the agent's velocity and then its
/// absolute position (mpe.md), which [`ReferencePolicy::NearestWall`] reads.
pub(crate) fn observes_position(scenario: &makrl_mpe::Scenario) -> bool {
    matches!(
        scenario,
        makrl_mpe::Scenario::SimpleSpread { .. }
            | makrl_mpe::Scenario::SimpleTag { .. }
            | makrl_mpe::Scenario::GuidedTag { .. }
    )
}

/// A reference policy for every agent of an environment.
#[derive(serde::Serialize, serde::Deserialize)]
pub(crate) struct Reference {
    policy: ReferencePolicy,
    n_agents: usize,
    n_actions: Vec<usize>,
    /// discrete actions that push along +x, −x, +y, −y on this environment's core
    push: [usize; 4],
    rng: MakrlRng,
    /// [`ReferencePolicy::Greedy`]'s script of every agent (empty for the other policies).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    scripts: Vec<Script>,
}

impl Reference {
    pub(crate) fn new(policy: ReferencePolicy, env: &Env, seed: SeedTree) -> Self {
        // mpe2 maps action 1 to −x, 2 to +x, 3 to −y, 4 to +y; the original core the reverse
        let push = match env.config().core {
            Core::Modern => [2, 1, 4, 3],
            Core::Legacy => [1, 2, 3, 4],
        };
        Self {
            policy,
            n_agents: env.num_agents(),
            n_actions: (0..env.num_agents()).map(|i| env.action_count(i)).collect(),
            push,
            rng: seed.purpose(Purpose::Exploration).rng(),
            scripts: match policy {
                ReferencePolicy::Greedy => scripts(env).unwrap_or_default(),
                _ => Vec::new(),
            },
        }
    }

    fn choose(&mut self, agent: usize, observation: &[f64]) -> Result<usize, LearnerError> {
        Ok(match self.policy {
            ReferencePolicy::Random => self.rng.random_range(0..self.n_actions[agent]),
            ReferencePolicy::Still => 0,
            ReferencePolicy::NearestWall => {
                let (x, y) = match observation {
                    [_, _, x, y, ..] => (*x, *y),
                    _ => {
                        return Err(LearnerError::Dimension {
                            what: "observation (velocity, position, …)",
                            expected: 4,
                            got: observation.len(),
                        });
                    }
                };
                self.towards([x, y])
            }
            ReferencePolicy::Greedy => {
                let script = self.scripts.get(agent).ok_or_else(|| {
                    LearnerError::Unsupported("the greedy reference has no script for this scenario".into())
                })?;
                script.direction(observation)?.map_or(0, |d| self.towards(d))
            }
        })
    }

    /// The discrete action that pushes along the dominant axis of `d`, towards it.
    fn towards(&self, [x, y]: [f64; 2]) -> usize {
        let [px, nx, py, ny] = self.push;
        if x.abs() >= y.abs() {
            if x >= 0.0 { px } else { nx }
        } else if y >= 0.0 {
            py
        } else {
            ny
        }
    }
}

impl Reference {
    /// Check a decoded reference at `path` against `env`: every agent count, action count,
    /// push direction and script is what `env` gives (only the policy and the random stream
    /// come from the file), so that every action index and observation offset it uses exists.
    pub(crate) fn validate_for(&self, path: &FieldPath, env: &Env) -> Result<(), InvalidState> {
        let fresh = Reference::new(self.policy, env, SeedTree::new(0));
        path.check_eq("n_agents", self.n_agents, fresh.n_agents)?;
        if self.n_actions != fresh.n_actions {
            return Err(
                path.invalid("n_actions", format!("{:?}, the environment has {:?}", self.n_actions, fresh.n_actions))
            );
        }
        if self.push != fresh.push {
            return Err(
                path.invalid("push", format!("{:?}, the environment's core pushes with {:?}", self.push, fresh.push))
            );
        }
        if self.scripts != fresh.scripts {
            return Err(path.invalid("scripts", "not the scripts of this environment's observations"));
        }
        Ok(())
    }
}

impl MultiAgentLearner for Reference {
    fn num_agents(&self) -> usize {
        self.n_agents
    }

    fn act(
        &mut self,
        observations: &[Vec<f64>],
        _mode: Mode,
        _lookahead: Option<&mut dyn Lookahead>,
        actions: &mut [Action],
    ) -> Result<(), LearnerError> {
        if observations.len() != self.n_agents || actions.len() != self.n_agents {
            return Err(LearnerError::Dimension {
                what: "agents",
                expected: self.n_agents,
                got: observations.len().min(actions.len()),
            });
        }
        for (i, (obs, action)) in observations.iter().zip(actions.iter_mut()).enumerate() {
            *action = Action::Discrete(self.choose(i, obs)?);
        }
        Ok(())
    }

    fn learn(
        &mut self,
        _transition: &makrl_core::JointTransition<'_>,
        _diagnostics: &mut [StepDiagnostics],
    ) -> Result<(), LearnerError> {
        Ok(())
    }

    fn memory_bytes(&self, _agent: usize) -> usize {
        0
    }
}
