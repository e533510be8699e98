//! The batch refit of θ's posterior (`MakTd::refit_head`) against the recursion it replaces:
//! on a fixed feature map, refitting from the very stream the recursion saw, with a constant
//! noise level and the bootstrap actions it used, gives back θ̂, P, the meat C and Σ.

// the stream itself is not used here: these tests record the bootstrap actions they refit with
#[allow(dead_code)]
#[path = "../../../tests/common/torso_stream.rs"]
mod torso_stream;
use torso_stream::{col, rel};

use makrl_core::{ActContext, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use makrl_rbf::GramTransition;
use makrl_td::{Estimator, MakTd, MakTdParams, PosteriorNoise, ThetaEstimate};
use rand::{RngExt, SeedableRng};

struct Stored {
    x: Vec<f64>,
    action: usize,
    reward: f64,
    next: Vec<f64>,
    next_action: usize,
    discount: f64,
}

fn run(beta: f64, steps: usize) -> (MakTd, Vec<Stored>) {
    let params = MakTdParams::principled_fourier()
        .gamma(0.9)
        .estimator(Estimator::Posterior { r: 1000.0, forgetting: beta, noise: PosteriorNoise::Bank })
        .r_candidates(vec![4.0])
        .terminal(makrl_core::Terminal::Cut)
        .check()
        .unwrap();
    let mut learner = MakTd::new(params, 2, 4, SeedTree::new(11)).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let draw = |rng: &mut rand_pcg::Pcg64| (0..4).map(|_| rng.random_range(-2.0..2.0)).collect::<Vec<f64>>();
    let mut s = draw(&mut rng);
    let mut stored = Vec::new();
    let mut diag;
    for k in 0..steps {
        let a = learner.act(&s, Mode::Train, ActContext { agent: 0, lookahead: None }).unwrap();
        let next = draw(&mut rng);
        let terminal = k % 37 == 36;
        let reward = s[0] - 0.5 * s[3] + rng.random_range(-1.0..1.0);
        // the bootstrap action the update uses: greedy under θ̂ before the step
        let (a_star, _) = learner.q_function().greedy_value(&next).unwrap();
        let t = AgentTransition {
            agent: 0,
            observation: &s,
            action: a,
            reward,
            next_observation: &next,
            terminal,
            episode_end: terminal,
        };
        diag = StepDiagnostics::default();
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

#[test]
fn a_refit_from_the_recursions_stream_reproduces_its_posterior() {
    for beta in [1.0, 0.99] {
        let (learner, stored) = run(beta, 300);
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
        let (ThetaEstimate::Posterior(a), ThetaEstimate::Posterior(b)) = (learner.theta(), refitted.theta()) else {
            panic!("posterior estimates")
        };
        let errors = [
            ("θ̂", rel(&col(b.mean()), &col(a.mean()))),
            ("P", rel(b.gain_matrix(), a.gain_matrix())),
            ("C", rel(&b.meat().meat(), &a.meat().meat())),
            ("Σ", rel(&b.covariance(), &a.covariance())),
        ];
        for (what, e) in errors {
            assert!(e < 1e-9, "β = {beta}: {what} differs by {e:e} of its largest entry");
        }
        // a refit from part of the stream is another posterior
        let mut partial = learner.clone();
        partial.refit_head(&transitions[100..]).unwrap();
        let ThetaEstimate::Posterior(c) = partial.theta() else { unreachable!() };
        assert!(rel(&col(c.mean()), &col(a.mean())) > 1e-3);
    }
}

#[test]
fn a_refit_needs_a_batch_form() {
    let (learner, stored) = run(1.0, 10);
    let t: Vec<GramTransition<'_>> = stored
        .iter()
        .map(|t| GramTransition {
            x: &t.x,
            action: t.action,
            reward: t.reward,
            next: &t.next,
            next_action: 0,
            discount: 0.9,
        })
        .collect();
    let kalman = MakTdParams::principled_fourier()
        .estimator(Estimator::Kalman)
        .action_rule(makrl_core::ActionRule::constant_epsilon(0.1));
    let mut k = MakTd::new(kalman.check().unwrap(), 2, 4, SeedTree::new(1)).unwrap();
    assert!(k.refit_head(&t).unwrap_err().to_string().contains("Kalman"));
    let lstd = MakTdParams::principled_fourier()
        .estimator(Estimator::Instrumental { r: 100.0 })
        .action_rule(makrl_core::ActionRule::constant_epsilon(0.1));
    let mut i = MakTd::new(lstd.clone().q_theta(1e-4).check().unwrap(), 2, 4, SeedTree::new(1)).unwrap();
    assert!(i.refit_head(&t).unwrap_err().to_string().contains("process noise"));
    let mut i = MakTd::new(lstd.q_theta(0.0).check().unwrap(), 2, 4, SeedTree::new(1)).unwrap();
    i.refit_head(&t).unwrap();
    assert!(learner.clone().refit_head(&t).is_ok());
}
