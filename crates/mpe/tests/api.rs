//! API behaviour: errors, truncation, done rule and penalty, cloning for lookahead, rendering.

use makrl_mpe::render::{RenderOptions, render_episode};
use makrl_mpe::{Core, DoneRule, Env, EnvConfig, GuidedVariant, MpeAction, MpeError, Scenario};

fn spread() -> Env {
    Env::new(EnvConfig::mpe2(Scenario::simple_spread(3))).unwrap()
}

#[test]
fn bad_actions_are_typed_errors() {
    let mut env = spread();
    assert_eq!(env.step(&[MpeAction::Discrete(0); 3]).err(), Some(MpeError::NotReset));
    env.reset(Some(1));
    assert_eq!(env.step(&[MpeAction::Discrete(0); 2]).err(), Some(MpeError::WrongActionCount { expected: 3, got: 2 }));
    let err = env.step(&[MpeAction::Discrete(0), MpeAction::Discrete(5), MpeAction::Discrete(0)]).unwrap_err();
    assert!(err.to_string().contains("agent 1 (agent_1): action 5 is out of range"), "{err}");
    let err = env
        .step(&[MpeAction::Vector([0.0, 1.5, 0.0, 0.0, 0.0]), MpeAction::Discrete(0), MpeAction::Discrete(0)])
        .unwrap_err();
    assert!(matches!(err, MpeError::InvalidContinuousAction { component: 1, .. }), "{err}");
    // nothing moved: the failed steps did not advance the world
    assert_eq!(env.steps(), 0);
}

#[test]
fn truncates_after_max_cycles_then_refuses_to_step() {
    let mut env = spread();
    env.reset(Some(0));
    for t in 1..=25 {
        let out = env.step(&[MpeAction::Discrete(t % 5); 3]).unwrap();
        assert_eq!(out.truncations.iter().all(|x| *x), t == 25);
        assert_eq!(out.episode_over, t == 25);
    }
    assert_eq!(env.step(&[MpeAction::Discrete(0); 3]).err(), Some(MpeError::EpisodeOver));
    env.reset(None);
    assert!(env.step(&[MpeAction::Discrete(0); 3]).is_ok());
}

#[test]
fn continuous_modern_action_matches_discrete_equivalent() {
    let mut a = spread();
    let mut b = spread();
    a.reset(Some(3));
    b.reset(Some(3));
    // modern Box(0,1,5): u_x = a[2] - a[1]; discrete 2 is +x
    let out_a = a.step(&[MpeAction::Vector([0.0, 0.0, 1.0, 0.0, 0.0]); 3]).unwrap().observations.to_vec();
    let out_b = b.step(&[MpeAction::Discrete(2); 3]).unwrap().observations.to_vec();
    assert_eq!(out_a, out_b);
}

/// Rewards of the `steps`-th step of guided tag 2v1 from seed 5 with prey 1 running to +x.
fn rewards_after(done_penalty: f64, steps: usize) -> Vec<f64> {
    let mut c = EnvConfig::legacy(Scenario::GuidedTag { variant: GuidedVariant::TwoVsOne });
    c.done_penalty = done_penalty;
    let mut env = Env::new(c).unwrap();
    env.reset(Some(5));
    let run = [MpeAction::Discrete(0), MpeAction::Discrete(1), MpeAction::Discrete(0)];
    let mut last = Vec::new();
    for _ in 0..steps {
        last = env.step(&run).unwrap().rewards.to_vec();
    }
    last
}

#[test]
fn guided_tag_ends_on_exit_and_penalises_the_agent_that_left() {
    let mut config = EnvConfig::legacy(Scenario::GuidedTag { variant: GuidedVariant::TwoVsOne });
    config.done_penalty = -50.0;
    let mut env = Env::new(config).unwrap();
    assert_eq!(env.obs_dims(), vec![12, 10, 10]);
    assert_eq!(env.config().core, Core::Legacy);
    assert_eq!(env.config().effective_done_rule(), DoneRule::ArenaExit { bound: 1.0 });
    env.reset(Some(5));
    // prey 1 runs to +x (legacy one-hot index 1) until it leaves the arena
    let mut steps = 0;
    loop {
        steps += 1;
        let out = env.step(&[MpeAction::Discrete(0), MpeAction::Discrete(1), MpeAction::Discrete(0)]).unwrap();
        if out.episode_over {
            assert!(out.terminations[1]);
            assert_eq!(env.step(&[MpeAction::Discrete(0); 3]).err(), Some(MpeError::EpisodeOver));
            break;
        }
        assert!(steps < 200, "prey never left");
    }
    // the same run with and without the penalty: the leaving agent's reward differs by exactly 50
    let without = rewards_after(0.0, steps);
    let with = rewards_after(-50.0, steps);
    assert_eq!(with[1], without[1] - 50.0);
    assert_eq!(with[0], without[0]);
}

#[test]
fn clone_is_an_independent_lookahead() {
    let mut env = spread();
    env.reset(Some(9));
    env.step(&[MpeAction::Discrete(1); 3]).unwrap();
    let before = env.state().clone();
    let mut peek = env.clone();
    peek.step(&[MpeAction::Discrete(4); 3]).unwrap();
    assert_eq!(env.state(), &before);
    assert_ne!(peek.state(), &before);
    // stepping the original with the same action reproduces the peek exactly
    env.step(&[MpeAction::Discrete(4); 3]).unwrap();
    assert_eq!(env.state(), peek.state());
}

#[test]
fn reset_without_seed_continues_the_stream() {
    let mut a = spread();
    let mut b = spread();
    a.reset(Some(11));
    let first = a.state().clone();
    a.reset(None);
    let second = a.state().clone();
    assert_ne!(first, second);
    b.reset(Some(11));
    b.reset(None);
    assert_eq!(b.state(), &second);
}

#[test]
fn config_errors_name_the_field() {
    let mut c = EnvConfig::mpe2(Scenario::Simple {});
    c.dt = -0.1;
    let err = Env::new(c).unwrap_err();
    assert!(err.to_string().contains("`dt`"), "{err}");
    let err = Env::new(EnvConfig::mpe2(Scenario::simple_spread(0))).unwrap_err();
    assert!(err.to_string().contains("n must be at least 1"), "{err}");
    let toml_err =
        toml::from_str::<EnvConfig>("scenario = { name = \"simple_tag\", num_good = 2, bogus = 1 }").unwrap_err();
    assert!(toml_err.to_string().contains("bogus"), "{toml_err}");
    let ok: EnvConfig = toml::from_str(
        "scenario = { name = \"guided_tag\", variant = \"2v1\" }\ncore = \"legacy\"\ndone_penalty = -50.0",
    )
    .unwrap();
    assert_eq!(ok.scenario, Scenario::GuidedTag { variant: GuidedVariant::TwoVsOne });
}

#[test]
fn renders_an_episode_to_svg() {
    let mut env = Env::new(EnvConfig::mpe2(Scenario::simple_tag(1, 3, 2))).unwrap();
    env.reset(Some(2));
    let mut states = vec![env.state().clone()];
    for _ in 0..5 {
        env.step(&[MpeAction::Discrete(2); 4]).unwrap();
        states.push(env.state().clone());
    }
    let frames = render_episode(env.world(), &states, RenderOptions::default());
    assert_eq!(frames.len(), 6);
    let last = &frames[5];
    assert!(last.starts_with("<svg"));
    assert_eq!(last.matches("<circle").count(), 6, "4 agents + 2 obstacles");
    assert_eq!(last.matches("<polyline").count(), 4);
    // predator radius 0.075 at 480 px over 2.6 units
    assert!(last.contains(&format!("r=\"{:.2}\"", 0.075 * 480.0 / 2.6)));
    assert!(last.contains("#d95959"), "predators are red");
}
