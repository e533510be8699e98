//! `makrl tune`: the same trials and choice from scratch, whatever the sharding; bad tuning
//! files refused with exit code 2 naming the key.

mod common;
use common::{files, makrl_ok, makrl_refuses, scratch, workspace};

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

/// Two families on two tasks (one cooperative, one with teams), three trials each, two rungs.
fn tuning_file(base_seed: u64, extra: &str) -> String {
    let suite = workspace().join("configs/suite");
    format!(
        r#"
[tuning]
tasks = ["{}", "{}"]
trials = 3
sampler_seed = 5
base_seed = {base_seed}
repeats = 2
test_episodes = 2
crossplay_episodes = 2
rungs = [{{ train_episodes = 2, trials = 3 }}, {{ train_episodes = 3, trials = 1 }}]

[families.dqn]
learner = "dqn"
preset = "paper-lineage"
overrides = {{ learning_starts = 16, batch_size = 8 }}

[families.dqn.space]
lr = {{ log-uniform = [1e-4, 1e-2] }}
epsilon_end = {{ choice = [0.05, 0.1] }}
{extra}

[families.mak-td]
learner = "mak-td"
preset = "principled"
overrides = {{ estimator = {{ kind = "posterior", r = 100.0 }}, rbf_grid = {{ per_axis = 2, range = 1.5 }} }}

[families.mak-td.space]
"estimator.r" = {{ log-uniform = [10.0, 1000.0] }}
grid = {{ one-of = [{{}}, {{ stopping_points = 0.4 }}] }}
"#,
        suite.join("simple.toml").display(),
        suite.join("simple_tag.toml").display()
    )
}

fn write(dir: &Path, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("tuning.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `makrl tune FILE --out OUT --tables TABLES [extra]`.
fn tune(file: &Path, out: &Path, tables: &Path, extra: &[&str]) {
    let mut args: Vec<&OsStr> = vec![
        OsStr::new("tune"),
        file.as_os_str(),
        OsStr::new("--out"),
        out.as_os_str(),
        OsStr::new("--tables"),
        tables.as_os_str(),
        OsStr::new("--no-figures"),
    ];
    args.extend(extra.iter().map(OsStr::new));
    makrl_ok(&args);
}

#[test]
fn tuning_reproduces_its_choice_from_scratch_and_across_shards() {
    let dir = scratch("tune");
    let file = write(&dir, &tuning_file(38_001, ""));
    let (a, b) = (dir.join("a"), dir.join("b"));
    tune(&file, &a.join("results"), &a.join("tables"), &["--jobs", "2"]);
    tune(&file, &b.join("results"), &b.join("tables"), &["--jobs", "1"]);
    let read = |p: PathBuf| std::fs::read(p).unwrap();
    let outcome = read(a.join("results/tuning.json"));
    assert_eq!(outcome, read(b.join("results/tuning.json")), "tuning.json differs between two runs");
    let rows = read(a.join("tables/tuned_rows.toml"));
    assert_eq!(rows, read(b.join("tables/tuned_rows.toml")));
    let rows = String::from_utf8(rows).unwrap();
    assert!(rows.contains("[algorithms.dqn-tuned]") && rows.contains("[algorithms.mak-td-tuned]"), "{rows}");
    // the rows are scenario-file entries as they stand: a file with them is valid
    let text = std::fs::read_to_string(workspace().join("configs/suite/simple_tag.toml")).unwrap();
    // the suite file without its own tuned rows
    let text = text.split("# ---- The tuned rows").next().unwrap();
    let scenario_dir = dir.join("scenario");
    std::fs::create_dir_all(&scenario_dir).unwrap();
    let with_rows = scenario_dir.join("simple_tag.toml");
    std::fs::write(&with_rows, format!("{text}\n{rows}")).unwrap();
    makrl_ok(&[OsStr::new("validate"), with_rows.as_os_str()]);
    let outcome: makrl_runner::TuningOutcome = serde_json::from_slice(&outcome).unwrap();
    assert_eq!(outcome.rungs.len(), 2);
    assert_eq!(outcome.rungs[0].scores.len(), 6);
    assert_eq!(outcome.rungs[1].scores.len(), 2);
    // the one trial a family that goes on is its best of rung 0, and it is the chosen one
    for family in ["dqn", "mak-td"] {
        let best = outcome.rungs[0]
            .scores
            .iter()
            .filter(|s| s.family == family)
            .max_by(|x, y| x.score.unwrap_or(f64::MIN).total_cmp(&y.score.unwrap_or(f64::MIN)))
            .unwrap();
        assert_eq!(outcome.chosen[family], best.trial);
        assert!(outcome.rungs[1].scores.iter().any(|s| s.trial == best.trial));
    }
    // competitive teams are scored against the references, cooperative tasks in their episodes
    assert!(outcome.rungs[0].normalisers.contains_key("simple_tag (adversaries)"));
    assert!(outcome.rungs[0].normalisers.contains_key("simple"));
    // two shards of rung 0 in their own folders, merged by copying, then the rest
    let c = dir.join("c");
    tune(&file, &c.join("s1"), &c.join("tables"), &["--shard", "1/2"]);
    tune(&file, &c.join("s2"), &c.join("tables"), &["--shard", "2/2"]);
    assert!(!c.join("s1/tuning.json").exists());
    for (path, bytes) in files(&c.join("s2")) {
        let to = c.join("s1").join(path);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::write(to, bytes).unwrap();
    }
    tune(&file, &c.join("s1"), &c.join("tables"), &[]);
    assert_eq!(read(c.join("s1/tuning.json")), serde_json::to_vec_pretty(&outcome).unwrap());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_tuning_files_are_refused_naming_the_key() {
    let dir = scratch("tune-bad");
    for (text, key) in [
        (tuning_file(7000, ""), "tuning.base_seed"),
        (tuning_file(0, ""), "tuning.base_seed"),
        (tuning_file(38_001, "no_such_key = { choice = [1] }"), "families.dqn"),
        (tuning_file(38_001, "batch_size = { log-uniform = [0.0, 3.0] }"), "families.dqn.space.batch_size"),
        (tuning_file(38_001, "").replace("trials = 1 }", "trials = 5 }"), "tuning.rungs[1].trials"),
    ] {
        let file = write(&dir, &text);
        let err = makrl_refuses(&[
            OsStr::new("tune"),
            file.as_os_str(),
            OsStr::new("--out"),
            dir.join("r").as_os_str(),
            OsStr::new("--tables"),
            dir.join("t").as_os_str(),
        ]);
        assert!(err.contains(key), "{key}: {err}");
    }
    // a full run of a tuning file outside ./configs/ may not write the default docs/results
    let file = write(&dir, &tuning_file(38_001, ""));
    let err = makrl_refuses(&[OsStr::new("tune"), file.as_os_str(), OsStr::new("--out"), dir.join("r").as_os_str()]);
    assert!(err.contains("--tables"), "{err}");
    let _ = std::fs::remove_dir_all(dir);
}

/// Every suite file carries the `-tuned` rows of docs/results/tuned_rows.toml (what `cargo xtask
/// tune` chose), entry for entry, and no other `-tuned` row.
#[test]
fn the_suite_files_carry_the_tuned_rows() {
    let rows: toml::Table =
        toml::from_str(&std::fs::read_to_string(workspace().join("docs/results/tuned_rows.toml")).unwrap()).unwrap();
    let tuned = rows["algorithms"].as_table().unwrap();
    // one row per family of the tuning file
    let tuning: toml::Table =
        toml::from_str(&std::fs::read_to_string(workspace().join("configs/tuning/suite.toml")).unwrap()).unwrap();
    let families: std::collections::BTreeSet<String> =
        tuning["families"].as_table().unwrap().keys().map(|f| format!("{f}-tuned")).collect();
    assert_eq!(tuned.keys().cloned().collect::<std::collections::BTreeSet<_>>(), families, "{tuned:?}");
    for task in ["simple", "simple_spread", "simple_adversary", "simple_tag", "simple_push"] {
        let text = std::fs::read_to_string(workspace().join(format!("configs/suite/{task}.toml"))).unwrap();
        let file: toml::Table = toml::from_str(&text).unwrap();
        let algorithms = file["algorithms"].as_table().unwrap();
        let in_file: toml::Table =
            algorithms.iter().filter(|(k, _)| k.ends_with("-tuned")).map(|(k, v)| (k.clone(), v.clone())).collect();
        assert_eq!(&in_file, tuned, "{task}");
    }
}
