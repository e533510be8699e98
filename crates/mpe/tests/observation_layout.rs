//! `Env::observation_layout`: what each stretch of an observation holds, checked against the
//! layouts the scenario modules document (mpe.md §5) and against the observation's values.

use makrl_mpe::{Env, EnvConfig, ObsPart, ObsSegment, Scenario};

fn env(scenario: &str) -> Env {
    let scenario: Scenario = toml::from_str(scenario).unwrap();
    let mut env = Env::new(EnvConfig::mpe2(scenario)).unwrap();
    env.reset(Some(3));
    // a few steps, so that velocities are not all zero
    for t in 0..3 {
        let actions: Vec<makrl_mpe::MpeAction> =
            (0..env.obs_dims().len()).map(|i| makrl_mpe::MpeAction::Discrete((i + t) % env.action_count(i))).collect();
        env.step(&actions).unwrap();
    }
    env
}

/// The layout written as (part, length) runs.
fn runs(layout: &[ObsSegment]) -> Vec<(ObsPart, usize)> {
    layout.iter().map(|s| (s.part, s.len)).collect()
}

use ObsPart::{Other, OtherVelocity, OwnPosition, OwnVelocity, RelativePosition as Rel};

#[test]
fn layouts_follow_the_documented_observations() {
    let two = |part| (part, 2);
    // simple: [vel, landmark − pos]
    assert_eq!(runs(&env("name = 'simple'").observation_layout(0)), [two(OwnVelocity), two(Rel)]);
    // simple_spread (3 agents): [vel, pos, 3 landmarks − pos, 2 agents − pos, 2 × 2 comm]
    let spread = env("name = 'simple_spread'");
    let mut want = vec![two(OwnVelocity), two(OwnPosition)];
    want.extend([two(Rel); 5]);
    want.push((Other, 4));
    assert_eq!(runs(&spread.observation_layout(1)), want);
    // simple_push: the adversary [vel, 2 landmarks − pos, other − pos]; the good agent [vel,
    // goal − pos, colour (3), 2 landmarks − pos, 2 colours (6), other − pos]
    let push = env("name = 'simple_push'");
    assert_eq!(runs(&push.observation_layout(0)), [two(OwnVelocity), two(Rel), two(Rel), two(Rel)]);
    assert_eq!(
        runs(&push.observation_layout(1)),
        [two(OwnVelocity), two(Rel), (Other, 3), two(Rel), two(Rel), (Other, 6), two(Rel)]
    );
    // simple_tag (3 predators, 1 prey, 2 obstacles): the predators see the prey's velocity
    let tag = env("name = 'simple_tag'");
    let mut predator = vec![two(OwnVelocity), two(OwnPosition)];
    predator.extend([two(Rel); 5]);
    predator.push(two(OtherVelocity));
    assert_eq!(runs(&tag.observation_layout(0)), predator);
    assert_eq!(runs(&tag.observation_layout(3)), &predator[..7]);
    // simple_adversary has no velocity at all: [(goal − pos), 2 landmarks − pos, 2 agents − pos]
    let adversary = env("name = 'simple_adversary'");
    assert_eq!(runs(&adversary.observation_layout(0)), [two(Rel); 4]);
    assert_eq!(runs(&adversary.observation_layout(1)), [two(Rel); 5]);
}

#[test]
fn a_layout_is_there_before_the_first_reset_and_does_not_reset_the_env() {
    // simple_reference and collect_treasure observe draws (goals, treasures) made at reset
    for scenario in ["name = 'simple_reference'", "name = 'collect_treasure'", "name = 'simple_push'"] {
        let fresh = Env::new(EnvConfig::mpe2(toml::from_str(scenario).unwrap())).unwrap();
        let reset = env(scenario);
        for i in 0..fresh.obs_dims().len() {
            assert_eq!(fresh.observation_layout(i), reset.observation_layout(i), "{scenario}, agent {i}");
        }
        assert_eq!(fresh.steps(), 0);
        assert!(fresh.observations().iter().all(|o| o.iter().all(|v| *v == 0.0)), "{scenario}: untouched");
    }
}

#[test]
fn every_layout_tiles_its_observation_and_its_parts_hold_what_they_say() {
    for scenario in [
        "name = 'simple'",
        "name = 'simple_spread'",
        "name = 'simple_push'",
        "name = 'simple_tag'",
        "name = 'simple_adversary'",
        "name = 'simple_reference'",
        "name = 'simple_speaker_listener'",
        "name = 'simple_crypto'",
        "name = 'simple_world_comm'",
        "name = 'collect_treasure'",
        "name = 'simple_formation'",
        "name = 'simple_line'",
        "name = 'guided_tag'\nvariant = '2v1'",
    ] {
        let env = env(scenario);
        let world = env.world();
        for (i, dim) in env.obs_dims().into_iter().enumerate() {
            let layout = env.observation_layout(i);
            let mut at = 0;
            for s in &layout {
                assert_eq!(s.start, at, "{scenario}, agent {i}: {layout:?}");
                assert!(s.len == 2 || s.part == Other, "{scenario}, agent {i}: {s:?}");
                at += s.len;
            }
            assert_eq!(at, dim, "{scenario}, agent {i}");
            // the own velocity and position are the agent's; every relative position is some
            // body's position minus the agent's (or zeros, a hidden body)
            let obs = &env.observations()[i];
            let me = world.state.agents[i];
            let velocities: Vec<[f64; 2]> = world.state.agents.iter().map(|b| b.p_vel).collect();
            let bodies: Vec<[f64; 2]> =
                world.state.agents.iter().chain(&world.state.landmarks).map(|b| b.p_pos).collect();
            for s in &layout {
                let v = [obs[s.start], obs.get(s.start + 1).copied().unwrap_or(f64::NAN)];
                match s.part {
                    OwnVelocity => assert_eq!(v, me.p_vel, "{scenario}, agent {i}"),
                    OwnPosition => assert_eq!(v, me.p_pos, "{scenario}, agent {i}"),
                    Rel => assert!(
                        v == [0.0, 0.0] || bodies.iter().any(|p| [p[0] - me.p_pos[0], p[1] - me.p_pos[1]] == v),
                        "{scenario}, agent {i}: {v:?} at {} is no body's relative position",
                        s.start
                    ),
                    OtherVelocity => assert!(
                        v == [0.0, 0.0] || velocities.iter().enumerate().any(|(k, u)| k != i && *u == v),
                        "{scenario}, agent {i}: {v:?} at {} is no other agent's velocity",
                        s.start
                    ),
                    Other => {}
                }
            }
        }
    }
}
