//! A random 4-D stream for the torso learners' tests (crates/td/tests/torso.rs,
//! crates/sr/tests/torso.rs): episodes of 37 steps, a noisy linear reward, and the named
//! diagnostics each step reported.

use makrl_core::{ActContext, AgentLearner, AgentTransition, Mode, StepDiagnostics};
use makrl_kalman::faer::Mat;
use rand::RngExt;

/// `steps` transitions of the stream; returns (step, name) for every diagnostic of `names` a
/// step set.
pub fn drive(
    learner: &mut impl AgentLearner,
    rng: &mut rand_pcg::Pcg64,
    steps: usize,
    names: &[&'static str],
) -> Vec<(usize, &'static str)> {
    let draw = |rng: &mut rand_pcg::Pcg64| (0..4).map(|_| rng.random_range(-2.0..2.0)).collect::<Vec<f64>>();
    let mut s = draw(rng);
    let mut seen = Vec::new();
    for k in 0..steps {
        let a = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
        let next = draw(rng);
        let end = k % 37 == 36;
        let reward = s[0] - 0.5 * s[3] + rng.random_range(-1.0..1.0);
        let t = AgentTransition {
            agent: 0,
            observation: &s,
            action: a,
            reward,
            next_observation: &next,
            terminal: end,
            episode_end: end,
        };
        let mut diag = StepDiagnostics::default();
        learner.learn(&t, &mut diag).unwrap();
        seen.extend(names.iter().filter(|n| diag.named.get(n).is_some()).map(|n| (k, *n)));
        if end {
            learner.begin_episode(Mode::Train);
            s = draw(rng);
        } else {
            s = next;
        }
    }
    seen
}

/// max |x − y| over the largest |y|.
pub fn rel(x: &Mat<f64>, y: &Mat<f64>) -> f64 {
    let (mut scale, mut diff) = (0.0f64, 0.0f64);
    for j in 0..y.ncols() {
        for i in 0..y.nrows() {
            scale = scale.max(y[(i, j)].abs());
            diff = diff.max((x[(i, j)] - y[(i, j)]).abs());
        }
    }
    diff / scale
}

/// A vector as a column.
pub fn col(v: &[f64]) -> Mat<f64> {
    Mat::from_fn(v.len(), 1, |i, _| v[i])
}
