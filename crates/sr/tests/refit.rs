//! MAK-SR's batch refit (`MakSr::refit_head`) against its recursions: on a fixed feature map,
//! refitting from the very stream they saw, with constant noise levels and the bootstrap
//! actions they used, gives back θ's posterior, M̂, w and w's posterior (test R2).

// the stream itself is not used here: these tests record the bootstrap actions they refit with
#[allow(dead_code)]
#[path = "../../../tests/common/torso_stream.rs"]
mod torso_stream;
use torso_stream::{col, rel};

use makrl_core::{ActContext, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics, ValueModel};
use makrl_kalman::faer::Mat;
use makrl_rbf::GramTransition;
use makrl_sr::{MakSr, MakSrParams, PosteriorNoise, SrEstimator};
use rand::{RngExt, SeedableRng};

struct Stored {
    x: Vec<f64>,
    action: usize,
    reward: f64,
    next: Vec<f64>,
    next_action: usize,
    discount: f64,
}

fn run(beta: f64, steps: usize) -> (MakSr, Vec<Stored>) {
    let params = MakSrParams::principled_fourier()
        .gamma(0.9)
        .estimator(SrEstimator::Posterior { r: 1000.0, forgetting: beta, noise: PosteriorNoise::Bank })
        .check()
        .unwrap();
    assert_eq!(params.r_candidates.len(), 1, "a constant reward noise");
    let mut learner = MakSr::new(params, 2, 4, SeedTree::new(11)).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let draw = |rng: &mut rand_pcg::Pcg64| (0..4).map(|_| rng.random_range(-2.0..2.0)).collect::<Vec<f64>>();
    let mut s = draw(&mut rng);
    let mut stored = Vec::new();
    for k in 0..steps {
        let a = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
        let next = draw(&mut rng);
        let terminal = k % 37 == 36;
        let reward = s[0] - 0.5 * s[3] + rng.random_range(-1.0..1.0);
        // the SR's bootstrap action: greedy under w before the step
        let a_star = learner.greedy_action(&next).unwrap();
        let t = AgentTransition {
            agent: 0,
            observation: &s,
            action: a,
            reward,
            next_observation: &next,
            terminal,
            episode_end: terminal,
        };
        let mut diag = StepDiagnostics::default();
        learner.learn(&t, &mut diag).unwrap();
        assert!(diag.named.get(makrl_kalman::SKIPPED_STEP_DIAGNOSTIC).is_none(), "β {beta}: step {k} skipped");
        stored.push(Stored {
            x: s.clone(),
            action: a.discrete().unwrap(),
            reward,
            next: next.clone(),
            next_action: a_star,
            discount: if terminal { 0.0 } else { 0.9 },
        });
        if terminal {
            learner.begin_episode(Mode::Train);
            s = draw(&mut rng);
        } else {
            s = next;
        }
    }
    (learner, stored)
}

/// Q̂ and Var(Q) at a few states, every action: w and Σ_w seen through φ.
fn values(l: &mut MakSr) -> (Mat<f64>, Mat<f64>) {
    let states: Vec<Vec<f64>> =
        (0..6).map(|k| (0..4).map(|i| ((k * 4 + i) as f64 * 0.77).sin() * 1.8).collect()).collect();
    let mut q = Mat::zeros(2, states.len());
    let mut v = Mat::zeros(2, states.len());
    let mut model = l.q_function().clone();
    for (j, s) in states.iter().enumerate() {
        let (mut qs, mut vs) = ([0.0; 2], [0.0; 2]);
        model.q_values_and_variances(s, &mut qs, &mut vs).unwrap();
        for a in 0..2 {
            q[(a, j)] = qs[a];
            v[(a, j)] = vs[a];
        }
    }
    (q, v)
}

#[test]
fn a_refit_from_the_recursions_stream_reproduces_its_state() {
    for beta in [1.0, 0.99] {
        let (mut learner, stored) = run(beta, 300);
        let transitions: Vec<GramTransition<'_>> = stored
            .iter()
            .map(|t| GramTransition {
                x: &t.x,
                action: t.action,
                reward: t.reward,
                next: &t.next,
                next_action: t.next_action,
                discount: t.discount,
            })
            .collect();
        let mut refitted = learner.clone();
        refitted.refit_head(&transitions).unwrap();
        let ((qa, va), (qb, vb)) = (values(&mut learner), values(&mut refitted));
        for (what, e) in [
            ("θ̂", rel(&col(refitted.theta().mean()), &col(learner.theta().mean()))),
            ("P_θ", rel(refitted.theta().cov(), learner.theta().cov())),
            ("M̂", rel(&refitted.sr_mean(), &learner.sr_mean())),
            ("Q = wᵀφ", rel(&qb, &qa)),
            ("Var Q = φᵀΣ_wφ", rel(&vb, &va)),
        ] {
            assert!(e < 1e-9, "β = {beta}: {what} differs by {e:e} of its largest entry");
        }
        let mut partial = learner.clone();
        partial.refit_head(&transitions[100..]).unwrap();
        assert!(rel(&partial.sr_mean(), &learner.sr_mean()) > 1e-3);
    }
}
