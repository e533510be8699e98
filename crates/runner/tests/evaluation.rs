//! Evaluation: learning curves, reference policies, per-episode diagnostics, the suite and
//! report pages, warm-ups of the shipped configs, and smoke runs that never clobber a full run.

mod common;
use common::{files, scratch, workspace};

use std::path::Path;
use std::process::Command;

use makrl_runner::{RepeatResult, RunOptions, Scenario, replay_warm_up, run_experiment, run_repeat, suite_page};

const TAG: &str = r#"
[environment]
scenario = { name = "guided_tag", variant = "2v1" }
core = "legacy"
max_cycles = 30
done_penalty = -50.0
adversary_action_scale = 0.9

[protocol]
train_episodes = 4
test_episodes = 2
repeats = 2
base_seed = 5
EVAL

[algorithms.mak-td]
learner = "mak-td"
preset = "faithful"

[algorithms.mak-sr-principled]
learner = "mak-sr"
preset = "principled"

[algorithms.dqn]
learner = "dqn"
preset = "paper-lineage"
"#;

fn tag(eval: &str) -> Scenario {
    Scenario::parse(Path::new("tag.toml"), &TAG.replace("EVAL", eval)).unwrap()
}

/// Greedy evaluations before training, every K episodes and at the end; each point's steps
/// count the training steps before it; the training run is the same with and without them.
#[test]
fn learning_curves_record_every_point_and_leave_training_unchanged() {
    let plain = tag("");
    let curved = tag("eval_every = 3\neval_episodes = 2");
    for algorithm in ["mak-td", "mak-sr-principled", "dqn"] {
        let a = run_repeat(&plain, algorithm, 1).unwrap();
        let b = run_repeat(&curved, algorithm, 1).unwrap();
        assert!(a.evaluations.is_empty());
        assert_eq!(a.train, b.train, "{algorithm}: evaluation changed the training episodes");
        assert_eq!(a.test, b.test, "{algorithm}: evaluation changed the test episodes");
        let at: Vec<usize> = b.evaluations.iter().map(|p| p.train_episodes).collect();
        assert_eq!(at, vec![0, 3, 4], "{algorithm}");
        let mut steps = 0u64;
        let cumulative: Vec<u64> = std::iter::once(0)
            .chain(b.train.iter().map(|e| {
                steps += e.steps as u64;
                steps
            }))
            .collect();
        for p in &b.evaluations {
            assert_eq!(p.env_steps, cumulative[p.train_episodes], "{algorithm}");
            assert_eq!(p.returns.len(), 3);
            assert!(p.steps >= 1.0 && p.steps <= 30.0);
            for (ret, per_step) in p.returns.iter().zip(&p.reward_per_step) {
                assert!(ret.is_finite() && per_step.is_finite());
            }
        }
        // the same starting states at every point: an untrained learner's point 0 is the same
        // in another repeat file layout, and the point is reproducible
        assert_eq!(b.evaluations, run_repeat(&curved, algorithm, 1).unwrap().evaluations);
    }
}

/// The Kalman learners record their RBFs alive and their reward-model error every episode;
/// the DNN learner records neither.
#[test]
fn kalman_learners_record_rbfs_alive_and_reward_model_error() {
    let s = tag("");
    let td = run_repeat(&s, "mak-td", 0).unwrap();
    for e in td.train.iter().chain(&td.test) {
        assert_eq!(e.features_alive.len(), 3);
        for u in e.features_alive.iter() {
            let [alive, total] = u.unwrap();
            // faithful MAK-TD: 9 RBFs a bank, one bank per action (item 14 F) or shared
            assert!(total == 9 || total == 45, "{total}");
            assert!(alive <= total);
        }
    }
    for e in &td.train {
        // MAK-TD's reward model is the TD one: its error is the TD error, the loss is Eq. 30's
        assert_eq!(e.reward_prediction_sq_error, e.td_sq_error);
        assert!(e.loss.iter().all(|l| l.is_some()));
    }
    let sr = run_repeat(&s, "mak-sr-principled", 0).unwrap();
    assert!(sr.train.iter().all(|e| e.reward_prediction_sq_error.iter().all(|x| x.is_some_and(f64::is_finite))));
    assert!(sr.train.iter().all(|e| e.features_alive.iter().all(|u| u.is_some_and(|[a, t]| a >= 1 && a <= t))));
    let dqn = run_repeat(&s, "dqn", 0).unwrap();
    assert!(dqn.train.iter().all(|e| e.features_alive.iter().all(Option::is_none)));
    assert!(dqn.train.iter().all(|e| e.reward_prediction_sq_error.iter().all(Option::is_none)));
}

const COOPERATION: &str = r#"
[environment]
scenario = { name = "simple_spread", n = 3, local_ratio = 0.5, reward = "original" }
done_rule = { rule = "arena_exit", bound = 1.0 }
core = "CORE"
dt = 0.1
max_cycles = 200
done_penalty = -50.0

[protocol]
train_episodes = 0
test_episodes = 20
repeats = 1

[algorithms.still]
learner = "reference"
preset = "still"

[algorithms.nearest-wall]
learner = "reference"
preset = "nearest-wall"

[algorithms.random]
learner = "reference"
preset = "random"
"#;

/// On the paper's cooperation task, heading for the nearest wall leaves the arena within a
/// few steps on either core, standing still never does, and the random policy is seeded.
#[test]
fn reference_policies_behave_as_named() {
    for core in ["legacy", "modern"] {
        let s = Scenario::parse(Path::new("coop.toml"), &COOPERATION.replace("CORE", core)).unwrap();
        let wall = run_repeat(&s, "nearest-wall", 0).unwrap();
        let still = run_repeat(&s, "still", 0).unwrap();
        for e in &wall.test {
            // start positions are uniform in [−1, 1]²: full force reaches a wall in a few steps
            assert!(e.steps <= 12, "{core}: nearest-wall took {} steps", e.steps);
            assert!(e.returns.iter().any(|r| *r <= -50.0), "{core}: nobody paid the exit penalty");
        }
        // standing still leaves only when a collision pushes an agent near the edge out
        let still_steps: Vec<usize> = still.test.iter().map(|e| e.steps).collect();
        let full = still_steps.iter().filter(|s| **s == 200).count();
        assert!(full >= 15, "{core}: standing still left the arena too often: {still_steps:?}");
        let random = run_repeat(&s, "random", 0).unwrap();
        assert_eq!(random, run_repeat(&s, "random", 0).unwrap());
        assert_ne!(random.test, run_repeat(&s, "random", 1).unwrap().test, "{core}: the repeat seeds the policy");
    }
}

/// The suite page's per-task IQM is the IQM of the repeats' mean test returns, per team, and
/// every section is there.
#[test]
fn the_suite_page_reports_iqm_intervals_and_comparisons() {
    let text = r#"
[environment]
scenario = { name = "simple_tag", num_good = 1, num_adversaries = 2, num_obstacles = 1 }
core = "modern"
max_cycles = 10

[protocol]
train_episodes = 3
test_episodes = 2
repeats = 4
eval_every = 1
eval_episodes = 1

[algorithms.random]
learner = "reference"
preset = "random"

[algorithms.mak-td-principled]
learner = "mak-td"
preset = "principled"

[algorithms.mak-td-principled-epsilon]
learner = "mak-td"
preset = "principled"
overrides = { action_rule = { rule = "epsilon-greedy", epsilon = 0.1, min_epsilon = 0.1, decay = 1.0 } }

[algorithms.dqn]
learner = "dqn"
preset = "paper-lineage"
"#;
    let s = Scenario::parse(Path::new("tagsuite.toml"), text).unwrap();
    // a second task whose name extends the first's (its strata must not be taken for the
    // first's), where the ε-greedy row runs the preset unchanged (no ablation pair there)
    let plain = text.replace("overrides = { action_rule", "# overrides = { action_rule");
    let s2 = Scenario::parse(Path::new("tagsuite_x.toml"), &plain).unwrap();
    let out = scratch("suite");
    let (results, _) = run_experiment(&s, &RunOptions::new(out.clone(), 2)).unwrap();
    let (results2, _) = run_experiment(&s2, &RunOptions::new(out.clone(), 2)).unwrap();
    let page = suite_page(&[(s.name.clone(), results.clone()), (s2.name.clone(), results2)], &[s.clone(), s2.clone()])
        .unwrap();
    for section in [
        "## Per task",
        "## Across tasks (4 strata",
        "## Probability of improvement",
        "## Performance profiles",
        "## Probability of improvement per task",
        "## Sample efficiency",
        "## Per task at 33 % of the training budget",
        "## Warm-ups against the budget",
    ] {
        assert!(page.contains(section), "missing {section}:\n{page}");
    }
    // the per-task cell of dqn on the prey's stratum, recomputed here
    let team_score = |r: &RepeatResult, adversary: bool| {
        let members: Vec<usize> = (0..r.adversary.len()).filter(|i| r.adversary[*i] == adversary).collect();
        let per_agent = |i: usize| r.test.iter().map(|e| e.returns[i]).sum::<f64>() / r.test.len() as f64;
        members.iter().map(|i| per_agent(*i)).sum::<f64>() / members.len() as f64
    };
    let prey: Vec<f64> = results.iter().filter(|r| r.algorithm == "dqn").map(|r| team_score(r, false)).collect();
    let iqm = makrl_eval::aggregate_iqm(&makrl_eval::Scores::single_task(prey).unwrap());
    let row = page.lines().find(|l| l.starts_with("| dqn |")).unwrap();
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    // the strata in name order: "tagsuite (adversaries)", "tagsuite (agents)"
    assert!(cells[3].starts_with(&format!("{iqm:.2} [")), "{row} vs {iqm}");
    // per task: P(X > Y) is the Mann–Whitney probability per team, averaged over the two teams
    let of = |name: &str, adversary: bool| -> Vec<f64> {
        results.iter().filter(|r| r.algorithm == name).map(|r| team_score(r, adversary)).collect()
    };
    let mann_whitney = |x: &[f64], y: &[f64]| {
        let wins: f64 = x
            .iter()
            .flat_map(|a| {
                y.iter().map(move |b| {
                    if a > b {
                        1.0
                    } else if a == b {
                        0.5
                    } else {
                        0.0
                    }
                })
            })
            .sum();
        wins / (x.len() * y.len()) as f64
    };
    let poi = |x: &str, y: &str| {
        (mann_whitney(&of(x, true), &of(y, true)) + mann_whitney(&of(x, false), &of(y, false))) / 2.0
    };
    for (x, y) in [
        ("mak-td-principled", "dqn"),
        ("mak-td-principled-epsilon", "dqn"),
        ("mak-td-principled", "mak-td-principled-epsilon"),
    ] {
        let row = page
            .lines()
            .find(|l| l.starts_with(&format!("| {x} > {y} |")))
            .unwrap_or_else(|| panic!("no {x} > {y} row:\n{page}"));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        assert!(cells[2].starts_with(&format!("{:.2} [", poi(x, y))), "{row} vs {}", poi(x, y));
    }
    // at the point nearest 20 % (one of three episodes): DQN's greedy returns normalised per
    // team (0 = random's mean final score, 1 = the best final score), IQM over both teams' runs
    let normalised_at = |name: &str, point: usize, adversary: bool| -> Vec<f64> {
        let finals: Vec<f64> = results.iter().map(|r| team_score(r, adversary)).collect();
        let best = finals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let random = of("random", adversary).iter().sum::<f64>() / 4.0;
        results
            .iter()
            .filter(|r| r.algorithm == name)
            .map(|r| {
                let members: Vec<usize> = (0..r.adversary.len()).filter(|i| r.adversary[*i] == adversary).collect();
                let v = members.iter().map(|i| r.evaluations[point].returns[*i]).sum::<f64>() / members.len() as f64;
                (v - random) / (best - random)
            })
            .collect()
    };
    let early = makrl_eval::aggregate_iqm(
        &makrl_eval::Scores::new(vec![normalised_at("dqn", 1, true), normalised_at("dqn", 1, false)]).unwrap(),
    );
    let section = page.split("## Per task at 33 %").nth(1).unwrap();
    let row = section.lines().find(|l| l.starts_with("| dqn |")).unwrap();
    assert!(row.split('|').nth(2).unwrap().trim().starts_with(&format!("{early:.2} [")), "{row} vs {early}");
    // the ablation pair applies on the first task only
    let row = page.lines().find(|l| l.starts_with("| mak-td-principled > mak-td-principled-epsilon |")).unwrap();
    assert_eq!(row.split('|').map(str::trim).nth(3), Some("–"), "{row}");
    // an ablation is reported one way only, and DQN is never an X
    assert!(!page.contains("| mak-td-principled-epsilon > mak-td-principled |"));
    assert!(!page.contains("| dqn > "));
    let _ = std::fs::remove_dir_all(out);
}

/// Every replay learner of every shipped config starts learning inside its training budget
/// (its warm-up is at most the transitions training collects, with the step cap), and the
/// check is not vacuous: the openai-maddpg warm-up alone would fail a 1000 × 25-step run.
#[test]
fn every_shipped_config_lets_its_learners_start_learning() {
    let mut checked = 0;
    for dir in ["configs", "configs/suite", "configs/suite-variants", "configs/paper_variants"] {
        for entry in std::fs::read_dir(workspace().join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "toml") || path.ends_with("paper_values.toml") {
                continue;
            }
            let s = Scenario::load(&path).unwrap();
            let cap = s.file.environment.max_cycles.expect("every shipped config has a step cap");
            let budget = s.file.protocol.train_episodes * cap;
            for (name, a) in &s.file.algorithms {
                if let Some(w) = replay_warm_up(a) {
                    assert!(w <= budget, "{}: {name} waits for {w} transitions of at most {budget}", path.display());
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 30, "{checked} replay learners checked");
    let openai = Scenario::parse(
        Path::new("openai.toml"),
        "[environment]\nscenario = { name = \"simple\" }\ncore = \"modern\"\nmax_cycles = 25\n[protocol]\ntrain_episodes = 1000\ntest_episodes = 1\nrepeats = 1\n[algorithms.m]\nlearner = \"maddpg\"\npreset = \"openai-maddpg\"\n",
    )
    .unwrap();
    assert!(replay_warm_up(&openai.file.algorithms["m"]).unwrap() > 1000 * 25);
}

/// A full run, then `--quick` runs: the full run's results and pages are untouched byte for
/// byte, the smoke run writes under target/quick/, and a smoke run pointed at the full run's
/// folders is refused (exit code 2) before any work.
#[test]
fn quick_never_clobbers_a_full_run() {
    let root = scratch("clobber");
    std::fs::create_dir_all(&root).unwrap();
    let scenario = TAG
        .replace("EVAL", "eval_every = 2")
        .replace("[algorithms.mak-sr-principled]\nlearner = \"mak-sr\"\npreset = \"principled\"\n", "");
    // in the folder's configs/, whose pages the default docs/results is for
    std::fs::create_dir_all(root.join("configs")).unwrap();
    std::fs::write(root.join("configs/tag.toml"), scenario).unwrap();
    let paper = workspace().join("configs/paper_values.toml");
    let makrl = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_makrl"))
            .current_dir(&root)
            .arg("tables")
            .arg("configs/tag.toml")
            .args(["--jobs", "2", "--paper"])
            .arg(&paper)
            .args(args)
            .output()
            .unwrap()
    };
    let full = makrl(&[]);
    assert!(full.status.success(), "{}", String::from_utf8_lossy(&full.stderr));
    let (results, pages) = (root.join("results"), root.join("docs/results"));
    let before = (files(&results), files(&pages));
    assert_eq!(before.0.len(), 8, "2 algorithms × 2 repeats, a result and a metrics file each");
    assert!(before.1.iter().any(|(p, _)| p.ends_with("report.md")));
    assert!(before.1.iter().any(|(p, _)| p.ends_with("tag_greedy_steps.png")));
    let quick = makrl(&["--quick"]);
    assert!(quick.status.success(), "{}", String::from_utf8_lossy(&quick.stderr));
    assert!(root.join("target/quick/results/tag/dqn/repeat_000.json").exists());
    assert!(
        std::fs::read_to_string(root.join("target/quick/tables/tables.md")).unwrap().starts_with("<!-- makrl --quick")
    );
    assert_eq!((files(&results), files(&pages)), before, "the smoke run changed the full run's files");
    for args in [&["--quick", "--out", "results"][..], &["--quick", "--tables", "docs/results"][..]] {
        let refused = makrl(args);
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert_eq!(refused.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains("never writes over"), "{stderr}");
        assert_eq!((files(&results), files(&pages)), before, "{args:?} changed the full run's files");
    }
    let _ = std::fs::remove_dir_all(root);
}
