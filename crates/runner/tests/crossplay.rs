//! Cross-play and the scripted references: greedy acting leaves every learner unchanged (so a
//! loaded learner can meet many opponents), the scripted opponents beat random ones at their own
//! goals, and `makrl crossplay` on a finished suite writes a matrix whose diagonal is each row's
//! own greedy self-play.

mod common;
use common::{makrl_ok, makrl_refuses, scratch, workspace};

use std::ffi::OsStr;
use std::path::Path;

use makrl_core::{Mode, SeedTree};
use makrl_mpe::Env;
use makrl_runner::{AgentsFile, CrossPlay, Scenario, build_learner, run_episode};

/// Every family on simple_tag (mpe2's core, two teams), the replay learners updating after 8
/// transitions so that their networks have moved.
const TAG: &str = r#"
[environment]
scenario = { name = "simple_tag", num_good = 1, num_adversaries = 2, num_obstacles = 1 }
core = "modern"
max_cycles = 25

[protocol]
train_episodes = 3
test_episodes = 2
repeats = 2
base_seed = 21

[algorithms.mak-td]
learner = "mak-td"
preset = "faithful"

[algorithms.mak-td-posterior]
learner = "mak-td"
preset = "principled"

[algorithms.mak-sr-posterior]
learner = "mak-sr"
preset = "principled"

[algorithms.mak-sr]
learner = "mak-sr"
preset = "faithful"

[algorithms.dqn]
learner = "dqn"
preset = "paper-lineage"
overrides = { learning_starts = 8, batch_size = 8 }

[algorithms.ddpg]
learner = "ddpg"
preset = "paper-lineage"
overrides = { learning_starts = 8, batch_size = 8 }

[algorithms.maddpg]
learner = "maddpg"
preset = "paper-lineage"
overrides = { learning_starts = 8, batch_size = 8 }

[algorithms.maddpg-openai]
learner = "maddpg"
preset = "openai-maddpg"
overrides = { learning_starts = 8, batch_size = 8, update_every = 4 }

[algorithms.random]
learner = "reference"
preset = "random"

[algorithms.greedy]
learner = "reference"
preset = "greedy"
"#;

fn encode(env: &Env, l: &makrl_runner::Learners) -> Vec<u8> {
    AgentsFile::describe(env, l).encode(l).unwrap()
}

/// Greedy (test-mode) episodes leave every learner as it was: after three of them a learner
/// acts and learns bit-identically to a copy saved before them, in test and training episodes
/// alike, and ends in the same state. What lets cross-play load a learner once and play it
/// against every opponent in any order. (The reference policies draw in test mode; cross-play
/// rebuilds them for every pairing instead.)
#[test]
fn greedy_acting_leaves_every_learner_unchanged() {
    let s = Scenario::parse(Path::new("tag.toml"), TAG).unwrap();
    let dir = scratch("greedy-acting");
    std::fs::create_dir_all(&dir).unwrap();
    let mut checked = 0;
    for (name, cfg) in &s.file.algorithms {
        if cfg.kind() == makrl_runner::LearnerKind::Reference {
            continue;
        }
        let mut env = Env::new(s.file.environment.clone()).unwrap();
        env.reset(Some(4));
        let mut l = build_learner(cfg, &env, SeedTree::new(3).child(name)).unwrap();
        for _ in 0..3 {
            run_episode(&mut env, &mut l, Mode::Train, None).unwrap();
        }
        let path = dir.join(format!("{name}.agents"));
        std::fs::write(&path, encode(&env, &l)).unwrap();
        let (_, mut saved) = AgentsFile::load(&path, &env).unwrap();
        let mut elsewhere = env.clone();
        elsewhere.reset(Some(99));
        for _ in 0..3 {
            run_episode(&mut elsewhere, &mut l, Mode::Test, None).unwrap();
        }
        let (mut env_a, mut env_b) = (env.clone(), env.clone());
        for mode in [Mode::Test, Mode::Train, Mode::Train, Mode::Test] {
            let a = run_episode(&mut env_a, &mut l, mode, None).unwrap();
            let b = run_episode(&mut env_b, &mut saved, mode, None).unwrap();
            assert_eq!(a, b, "{name}: a {mode:?} episode differs after greedy episodes");
        }
        assert!(encode(&env_a, &l) == encode(&env_b, &saved), "{name}: the final states differ");
        checked += 1;
    }
    assert_eq!(checked, 8);
    let _ = std::fs::remove_dir_all(dir);
}

/// The team returns of `episodes` greedy episodes of one reference policy against another, from
/// the suite file of `task` with its environment: (adversaries, good agents).
fn reference_returns(task: &str, adversaries: &str, good: &str, episodes: usize) -> [f64; 2] {
    let dir = scratch(&format!("refs-{task}-{adversaries}-{good}"));
    let text = std::fs::read_to_string(workspace().join(format!("configs/suite/{task}.toml"))).unwrap();
    let environment = &text[text.find("[environment]").unwrap()..text.find("[protocol]").unwrap()];
    let file = format!(
        "{environment}\n[protocol]\ntrain_episodes = 0\ntest_episodes = 1\nrepeats = 1\n\n\
         [algorithms.a]\nlearner = \"reference\"\npreset = \"{adversaries}\"\n\n\
         [algorithms.b]\nlearner = \"reference\"\npreset = \"{good}\"\n"
    );
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{task}.toml"));
    std::fs::write(&path, file).unwrap();
    let s = Scenario::load(&path).unwrap();
    let cp: CrossPlay = makrl_runner::crossplay(&s, &dir, episodes, 1).unwrap().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let cell = cp.cells.iter().find(|c| c.adversaries == "a" && c.agents == "b").unwrap();
    [cell.adversaries_return, cell.agents_return]
}

/// On each competitive task of the suite, each team's scripted policy returns more against
/// random opponents than a random team does (100 episodes on the same starting states): the
/// predators catch, the prey escape, and good agents and adversaries reach their landmarks.
#[test]
fn the_scripted_opponents_beat_random_ones_at_their_own_goals() {
    for task in ["simple_tag", "simple_push", "simple_adversary"] {
        let [random_adv, random_good] = reference_returns(task, "random", "random", 100);
        let [greedy_adv, _] = reference_returns(task, "greedy", "random", 100);
        let [_, greedy_good] = reference_returns(task, "random", "greedy", 100);
        assert!(greedy_adv > random_adv + 1.0, "{task}: greedy adversaries {greedy_adv} against random {random_adv}");
        assert!(
            greedy_good > random_good + 1.0,
            "{task}: greedy good agents {greedy_good} against random {random_good}"
        );
    }
}

/// `makrl run --save-agents`, then `makrl crossplay`: every pairing of every seed index is in
/// `crossplay.json`; the diagonal is each learner's own greedy self-play on the cross-play
/// seed (as `makrl evaluate` plays it); a rerun gives the same bytes, whatever the thread count;
/// missing agents are refused with exit code 2.
#[test]
fn crossplay_of_saved_agents_matches_their_own_greedy_episodes() {
    let dir = scratch("crossplay");
    std::fs::create_dir_all(dir.join("configs")).unwrap();
    let path = dir.join("configs/tag.toml");
    std::fs::write(&path, TAG).unwrap();
    let results = dir.join("results");
    let tables = dir.join("tables");
    let arg = |s: &Path| s.as_os_str().to_owned();
    // without saved agents the command refuses
    makrl_ok(&[OsStr::new("run"), &arg(&path), OsStr::new("--out"), &arg(&results)]);
    let refused = makrl_refuses(&[
        OsStr::new("crossplay"),
        &arg(&path),
        OsStr::new("--results"),
        &arg(&results),
        OsStr::new("--tables"),
        &arg(&tables),
    ]);
    assert!(refused.contains("--save-agents"), "{refused}");
    let _ = std::fs::remove_dir_all(&results);
    makrl_ok(&[OsStr::new("run"), &arg(&path), OsStr::new("--out"), &arg(&results), OsStr::new("--save-agents")]);
    let crossplay = |jobs: &str| {
        makrl_ok(&[
            OsStr::new("crossplay"),
            &arg(&path),
            OsStr::new("--results"),
            &arg(&results),
            OsStr::new("--tables"),
            &arg(&tables),
            OsStr::new("--episodes"),
            OsStr::new("4"),
            OsStr::new("--jobs"),
            OsStr::new(jobs),
            OsStr::new("--no-figures"),
        ]);
        std::fs::read(results.join("tag/crossplay.json")).unwrap()
    };
    let bytes = crossplay("1");
    assert_eq!(crossplay("2"), bytes, "the cross-play depends on the thread count");
    let cp: CrossPlay = serde_json::from_slice(&bytes).unwrap();
    let rows = cp.rows.len();
    assert_eq!(rows, 10);
    assert_eq!(cp.cells.len(), 2 * rows * rows);
    let s = Scenario::load(&path).unwrap();
    for repeat in 0..2 {
        for row in ["dqn", "mak-td-posterior", "maddpg"] {
            let agents = results.join(format!("tag/{row}/repeat_{repeat:03}.agents"));
            let seed = makrl_core::SeedTree::new(21).child("tag").child("crossplay").index(repeat as u64).seed_u64();
            let e = makrl_runner::evaluate_agents(&s, &agents, 4, seed).unwrap();
            let team = |adv: bool| {
                let members: Vec<usize> = (0..3).filter(|&i| (i < 2) == adv).collect();
                members.iter().map(|&i| e.per_agent[i].mean_return).sum::<f64>() / members.len() as f64
            };
            let cell = cp.cells.iter().find(|c| c.repeat == repeat && c.adversaries == row && c.agents == row).unwrap();
            assert!((cell.adversaries_return - team(true)).abs() < 1e-9, "{row} {repeat}: {cell:?}");
            assert!((cell.agents_return - team(false)).abs() < 1e-9, "{row} {repeat}: {cell:?}");
        }
    }
    // a team's cross-play score is its mean over the whole panel
    let scores = cp.team_scores();
    let dqn_adv = &scores["adversaries"]["dqn"];
    let by_hand: f64 =
        cp.cells.iter().filter(|c| c.repeat == 0 && c.adversaries == "dqn").map(|c| c.adversaries_return).sum::<f64>()
            / rows as f64;
    assert!((dqn_adv[0] - by_hand).abs() < 1e-12);
    // the page scores the competitive strata by cross-play and keeps the self-play table
    let page = std::fs::read_to_string(tables.join("suite.md")).unwrap();
    for section in
        ["## What changed the ranking", "## Self-play scores of the competitive teams", "## Cross-play matrices: tag"]
    {
        assert!(page.contains(section), "{section}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A one-task suite with two tuned rows, learning curves every 2 episodes.
const TUNED: &str = r#"
[environment]
scenario = { name = "simple" }
core = "modern"
max_cycles = 25

[protocol]
train_episodes = 20
test_episodes = 4
repeats = 4
base_seed = 5
eval_every = 2
eval_episodes = 2

[algorithms.dqn-tuned]
learner = "dqn"
preset = "paper-lineage"
overrides = { learning_starts = 8, batch_size = 8 }

[algorithms.mak-td-tuned]
learner = "mak-td"
preset = "faithful"

[algorithms.random]
learner = "reference"
preset = "random"
"#;

/// The first number of `line`'s cell `k` (split on `|`, so the first cell is 1): an interval's point estimate.
fn point_in(line: &str, k: usize) -> f64 {
    let cell = line.split('|').nth(k).unwrap().trim();
    cell.split_whitespace().next().unwrap().parse().unwrap()
}

/// The suite page's verdict section: its IQM after training and its P(X > Y) over all strata are
/// the across-tasks table's and the all-strata comparison's, and its IQM at 20 % and 50 % of the
/// budget is the per-task table's at that share (one task, so the same strata).
#[test]
fn the_suite_page_gives_the_tuned_rows_verdict() {
    let dir = scratch("verdict");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("simple.toml");
    std::fs::write(&path, TUNED).unwrap();
    let (results, tables) = (dir.join("results"), dir.join("tables"));
    let arg = |s: &Path| s.as_os_str().to_owned();
    makrl_ok(&[
        OsStr::new("suite"),
        &arg(&path),
        OsStr::new("--out"),
        &arg(&results),
        OsStr::new("--tables"),
        &arg(&tables),
        OsStr::new("--no-figures"),
    ]);
    let page = std::fs::read_to_string(tables.join("suite.md")).unwrap();
    let verdict = &page[page.find("## The verdict: the tuned rows").expect("a verdict section")..];
    let verdict = &verdict[..verdict.find("\n## ").unwrap()];
    let section = |title: &str| {
        let s = &page[page.find(title).unwrap_or_else(|| panic!("{title}"))..];
        s[..s[1..].find("\n## ").map_or(s.len(), |e| e + 1)].to_string()
    };
    let row = |text: &str, start: &str| {
        text.lines().find(|l| l.starts_with(start)).unwrap_or_else(|| panic!("{start} in {text}")).to_string()
    };
    let across = section("## Across tasks");
    let poi = section("## Probability of improvement, P(X > Y) [95 % CI], over all strata");
    let at20 = section("## Per task at 20 %");
    let at50 = section("## Per task at 50 %");
    for n in ["dqn-tuned", "mak-td-tuned"] {
        let v = row(verdict, &format!("| {n} |"));
        // cells: 1 the row, 2 at 20 %, 3 at 50 %, 4 after training
        assert_eq!(point_in(&v, 4), point_in(&row(&across, &format!("| {n} |")), 2), "{n}: {v}");
        assert!((point_in(&v, 2) - point_in(&row(&at20, &format!("| {n} |")), 2)).abs() < 0.006, "{n}: {v}");
        assert!((point_in(&v, 3) - point_in(&row(&at50, &format!("| {n} |")), 2)).abs() < 0.006, "{n}: {v}");
    }
    // cells: 1 the pair, 2 at 20 %, 3 at 50 %, 4 after training over all strata, 5 simple's
    let p = row(verdict, "| mak-td-tuned > dqn-tuned |");
    let cell = |line: &str, k: usize| line.split('|').nth(k).unwrap().trim().to_string();
    assert_eq!(cell(&p, 4), cell(&row(&poi, "| mak-td-tuned |"), 2), "{p}");
    assert_eq!(cell(&p, 4), cell(&p, 5), "one task: all strata are the task's");
    for k in 2..=5 {
        let x = point_in(&p, k);
        assert!((0.0..=1.0).contains(&x), "{p}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// mpe2's newer keywords in a scenario file: a partially observed simple_tag with a curriculum
/// trains and tests MAK-TD and DQN (their inputs sized by the shorter observations), and the
/// greedy scripts, which find bodies in the fully observed layout, are refused there, naming
/// the key.
#[test]
fn a_partially_observed_scenario_file_runs_and_refuses_greedy() {
    let dir = scratch("po-file");
    std::fs::create_dir_all(&dir).unwrap();
    let environment = "[environment]\nscenario = { name = \"simple_tag\", num_good = 1, num_adversaries = 2, \
                       num_obstacles = 2, num_agent_neighbors = 1, num_landmark_neighbors = 1, curriculum = true }\n\
                       core = \"modern\"\nmax_cycles = 10\n\n[protocol]\ntrain_episodes = 2\ntest_episodes = 1\nrepeats = 1\n\n";
    let path = dir.join("po.toml");
    std::fs::write(
        &path,
        format!("{environment}[algorithms.mak-td]\nlearner = \"mak-td\"\npreset = \"principled\"\n\n[algorithms.dqn]\nlearner = \"dqn\"\npreset = \"paper-lineage\"\n"),
    )
    .unwrap();
    let s = Scenario::load(&path).unwrap();
    for algorithm in ["mak-td", "dqn"] {
        let result = makrl_runner::run_repeat(&s, algorithm, 0).unwrap();
        assert_eq!(result.train.len(), 2, "{algorithm}");
        assert!(result.test.iter().all(|e| e.steps == 10), "{algorithm}");
    }
    std::fs::write(&path, format!("{environment}[algorithms.greedy]\nlearner = \"reference\"\npreset = \"greedy\"\n"))
        .unwrap();
    let err = Scenario::load(&path).unwrap_err().to_string();
    assert!(err.contains("algorithms.greedy.preset") && err.contains("num_agent_neighbors"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
