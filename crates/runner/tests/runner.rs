//! The runner: malformed scenario files, determinism across thread counts, resume.

use std::path::{Path, PathBuf};
use std::process::Command;

use makrl_runner::{RunOptions, Scenario, run_experiment};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Every file in tests/bad_configs is rejected by `makrl validate` with exit code 2, a message
/// that names the file and contains the expected fragment, and no panic.
#[test]
fn malformed_scenario_files_are_rejected_with_a_clear_message() {
    let dir = workspace().join("tests/bad_configs");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let expect = std::fs::read_to_string(path.with_extension("expect")).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_makrl")).arg("validate").arg(&path).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{}: {stderr}", path.display());
        assert!(!stderr.contains("panicked"), "{}: {stderr}", path.display());
        assert!(stderr.contains(expect.trim()), "{}: expected `{}` in: {stderr}", path.display(), expect.trim());
        let name = path.file_name().unwrap().to_string_lossy();
        assert!(stderr.contains(name.as_ref()), "{}: the message does not name the file: {stderr}", path.display());
        checked += 1;
    }
    assert!(checked >= 30, "only {checked} bad configs");
}

#[test]
fn the_paper_configs_are_valid() {
    for name in
        ["simple_cooperation", "simple_competition", "predator_prey_1v2", "predator_prey_2v1", "mpe2_simple_spread"]
    {
        let s = Scenario::load(&workspace().join(format!("configs/{name}.toml"))).unwrap();
        assert!(s.file.algorithms.len() >= 3, "{name}");
    }
}

fn tiny() -> Scenario {
    let text = r#"
[environment]
scenario = { name = "guided_tag", variant = "2v1" }
core = "legacy"
max_cycles = 30
done_penalty = -50.0
adversary_action_scale = 0.9

[protocol]
train_episodes = 3
test_episodes = 2
repeats = 3
base_seed = 11

[algorithms.mak-td]
learner = "mak-td"
preset = "faithful"

[algorithms.dqn]
learner = "dqn"
preset = "paper-lineage"

[algorithms.maddpg]
learner = "maddpg"
preset = "paper-lineage"
"#;
    Scenario::parse(Path::new("tiny.toml"), text).unwrap()
}

fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("makrl-runner-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn results_are_byte_identical_for_any_number_of_jobs() {
    let s = tiny();
    let (a, b) = (scratch("jobs1"), scratch("jobs2"));
    let (ra, ca) = run_experiment(&s, &RunOptions { out: a.clone(), jobs: 1 }).unwrap();
    let (rb, cb) = run_experiment(&s, &RunOptions { out: b.clone(), jobs: 2 }).unwrap();
    assert_eq!((ca, cb), (9, 9));
    assert_eq!(ra, rb);
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(fa.len(), 9);
    assert!(fa == fb, "result files differ between --jobs 1 and --jobs 2");
    // different repeats really are different runs
    assert_ne!(ra[0].test, ra[1].test);
    let _ = (std::fs::remove_dir_all(a), std::fs::remove_dir_all(b));
}

#[test]
fn a_rerun_resumes_finished_repeats_and_recomputes_changed_ones() {
    let mut s = tiny();
    let out = scratch("resume");
    let opts = RunOptions { out: out.clone(), jobs: 2 };
    let (first, computed) = run_experiment(&s, &opts).unwrap();
    assert_eq!(computed, 9);
    // a killed run leaves at most a temporary file: remove one result as if it never finished
    let victim = out.join("tiny/dqn/repeat_001.json");
    std::fs::remove_file(&victim).unwrap();
    let (again, computed) = run_experiment(&s, &opts).unwrap();
    assert_eq!(computed, 1, "only the missing repeat is recomputed");
    assert_eq!(first, again);
    // a changed algorithm entry recomputes that algorithm only
    s.file.algorithms.get_mut("mak-td").unwrap().preset = makrl_runner::PresetName::Principled;
    let (_, computed) = run_experiment(&s, &opts).unwrap();
    assert_eq!(computed, 3);
    let _ = std::fs::remove_dir_all(out);
}
