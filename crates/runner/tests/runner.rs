//! The runner: malformed scenario files, determinism across thread counts, resume.

mod common;
use common::{files, makrl_refuses, scratch, workspace};

use std::path::{Path, PathBuf};
use std::process::Command;

use makrl_runner::{LearnerKind, RunOptions, Scenario, run_experiment};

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
    for name in ["simple_cooperation", "simple_competition", "predator_prey_1v2", "predator_prey_2v1"] {
        let s = Scenario::load(&workspace().join(format!("configs/{name}.toml"))).unwrap();
        assert_eq!(s.file.protocol.train_episodes, 1000, "{name}");
        assert_eq!(s.file.protocol.repeats, 10, "{name}");
        assert_eq!(
            s.file.algorithms.len(),
            10,
            "{name}: the five of the tables + two posterior rows + three reference policies"
        );
        assert_eq!(s.file.protocol.eval_every, Some(100), "{name}: a learning curve");
    }
}

/// Each file of configs/paper_variants/ runs on its main file's environment, protocol and seeds
/// (a seed derives from the base seed, the file stem and the row's name), so its rows reproduce
/// the published numbers of their presets; and no row is in both files.
#[test]
fn the_paper_variants_share_their_main_files_environment_and_seeds() {
    let mut checked = 0;
    for entry in std::fs::read_dir(workspace().join("configs/paper_variants")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let variant = Scenario::load(&path).unwrap();
        let main = Scenario::load(&workspace().join(format!("configs/{}.toml", variant.name))).unwrap();
        assert_eq!(variant.file.environment, main.file.environment, "{}", path.display());
        assert_eq!(variant.file.protocol, main.file.protocol, "{}", path.display());
        // the main file as it was with the row in it: the same config hash, so the same results
        let mut with_rows = main.clone();
        for (name, entry) in &variant.file.algorithms {
            assert!(!main.file.algorithms.contains_key(name), "{}: {name} is in the main file too", path.display());
            with_rows.file.algorithms.insert(name.clone(), entry.clone());
        }
        for name in variant.file.algorithms.keys() {
            assert_eq!(variant.config_hash(name), with_rows.config_hash(name), "{}: {name}", path.display());
        }
        checked += 1;
    }
    assert_eq!(checked, 4);
}

/// Each file of configs/suite-variants/ runs on its suite task's environment, protocol and seeds,
/// so its rows give the numbers they gave in the earlier suites; it carries the task's reference
/// rows (the same entries) for normalisation, and no learner row of the suite.
#[test]
fn the_suite_variants_share_their_tasks_environment_and_seeds() {
    let mut checked = 0;
    for entry in std::fs::read_dir(workspace().join("configs/suite-variants")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let variant = Scenario::load(&path).unwrap();
        let main = Scenario::load(&workspace().join(format!("configs/suite/{}.toml", variant.name))).unwrap();
        assert_eq!(variant.file.environment, main.file.environment, "{}", path.display());
        assert_eq!(variant.file.protocol, main.file.protocol, "{}", path.display());
        let mut with_rows = main.clone();
        let mut learners = 0;
        for (name, entry) in &variant.file.algorithms {
            match main.file.algorithms.get(name) {
                Some(m) => {
                    assert_eq!(
                        entry.kind(),
                        LearnerKind::Reference,
                        "{}: learner row {name} is in the suite too",
                        path.display()
                    );
                    assert_eq!(m, entry, "{}: reference {name} differs from the suite's", path.display());
                }
                None => learners += 1,
            }
            with_rows.file.algorithms.insert(name.clone(), entry.clone());
        }
        assert!(learners >= 5, "{}: {learners} variant rows", path.display());
        for name in main.file.algorithms.keys().filter(|n| main.file.algorithms[*n].kind() == LearnerKind::Reference) {
            assert!(variant.file.algorithms.contains_key(name), "{}: no reference row {name}", path.display());
        }
        for name in variant.file.algorithms.keys() {
            assert_eq!(variant.config_hash(name), with_rows.config_hash(name), "{}: {name}", path.display());
        }
        checked += 1;
    }
    assert_eq!(checked, 5);
}

/// Every other file in configs/ (the standard mpe2 scenarios) is valid and runs in its quick
/// form: every algorithm and repeat produces finite per-step rewards.
#[test]
fn the_mpe2_configs_run_in_their_quick_form() {
    let mut checked = 0;
    for entry in std::fs::read_dir(workspace().join("configs")).unwrap() {
        let path = entry.unwrap().path();
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        if !stem.starts_with("mpe2_") {
            continue;
        }
        let s = Scenario::load(&path).unwrap().quick();
        let out = scratch(&stem);
        let (results, computed) = run_experiment(&s, &RunOptions::new(out.clone(), 2)).unwrap();
        assert_eq!(computed, 2 * s.file.algorithms.len(), "{stem}");
        for r in &results {
            assert_eq!(r.test.len(), 5);
            assert!(r.test.iter().all(|e| e.reward_per_step.iter().all(|x| x.is_finite())), "{stem}/{}", r.algorithm);
        }
        let _ = std::fs::remove_dir_all(out);
        checked += 1;
    }
    assert!(checked >= 5, "{checked} mpe2 configs");
}

const TINY: &str = r#"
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

fn tiny() -> Scenario {
    Scenario::parse(Path::new("tiny.toml"), TINY).unwrap()
}

/// The tiny scenario with `lines` as the overrides of its `mak-td` entry.
fn tiny_with_td_overrides(lines: &str) -> Scenario {
    let table = format!("[algorithms.mak-td.overrides]\n{lines}\n\n[algorithms.dqn]");
    Scenario::parse(Path::new("tiny.toml"), &TINY.replace("[algorithms.dqn]", &table)).unwrap()
}

#[test]
fn results_are_byte_identical_for_any_number_of_jobs() {
    let s = tiny();
    let (a, b) = (scratch("jobs1"), scratch("jobs2"));
    let (ra, ca) = run_experiment(&s, &RunOptions::new(a.clone(), 1)).unwrap();
    let (rb, cb) = run_experiment(&s, &RunOptions::new(b.clone(), 2)).unwrap();
    assert_eq!((ca, cb), (9, 9));
    assert_eq!(ra, rb);
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(fa.len(), 2 * 9, "a result and a metrics file per repeat");
    assert!(fa == fb, "result files differ between --jobs 1 and --jobs 2");
    // different repeats really are different runs
    assert_ne!(ra[0].test, ra[1].test);
    let _ = (std::fs::remove_dir_all(a), std::fs::remove_dir_all(b));
}

/// An output that cannot be written is found before any work: every results folder of the run
/// is probed (created, a file written and removed) up front, so no repeat is computed only to
/// be thrown away. (A write that fails later anyway, e.g. on a full disk, stops the scheduling
/// of new repeats; that path has no test of its own, as nothing here can fill a disk on cue.)
#[test]
fn an_unwritable_results_folder_is_found_before_any_work() {
    let s = tiny();
    let out = scratch("write-error");
    std::fs::create_dir_all(out.join("tiny")).unwrap();
    // DQN's results folder is a file: its first write fails
    std::fs::write(out.join("tiny/dqn"), b"not a folder").unwrap();
    let err = run_experiment(&s, &RunOptions::new(out.clone(), 1)).unwrap_err();
    assert!(err.to_string().contains("dqn"), "{err}");
    let written: Vec<PathBuf> =
        files(&out).into_iter().map(|f| f.0).filter(|p| p.extension().is_some_and(|e| e == "json")).collect();
    assert!(written.is_empty(), "repeats ran after the failed write: {written:?}");
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn a_rerun_resumes_finished_repeats_and_recomputes_changed_ones() {
    let mut s = tiny();
    let out = scratch("resume");
    let opts = RunOptions::new(out.clone(), 2);
    let (first, computed) = run_experiment(&s, &opts).unwrap();
    assert_eq!(computed, 9);
    // a killed run leaves at most a temporary file: remove one result as if it never finished
    let victim = out.join("tiny/dqn/repeat_001.json");
    std::fs::remove_file(&victim).unwrap();
    let (again, computed) = run_experiment(&s, &opts).unwrap();
    assert_eq!(computed, 1, "only the missing repeat is recomputed");
    assert_eq!(first, again);
    // a changed algorithm entry recomputes that algorithm only
    *s.file.algorithms.get_mut("mak-td").unwrap() = makrl_runner::AlgorithmConfig::MakTd {
        preset: makrl_runner::KalmanPreset::Principled,
        overrides: Default::default(),
    };
    let (_, computed) = run_experiment(&s, &opts).unwrap();
    assert_eq!(computed, 3);
    let _ = std::fs::remove_dir_all(out);
}

/// Two shards of `makrl tables` plus `makrl aggregate` give, byte for byte, the result files,
/// tables and figures of one unsharded run.
#[test]
fn two_shards_and_aggregate_equal_one_unsharded_run() {
    let root = scratch("shards");
    std::fs::create_dir_all(&root).unwrap();
    let scenario = root.join("tiny.toml");
    std::fs::write(&scenario, TINY).unwrap();
    let paper = workspace().join("configs/paper_values.toml");
    let makrl = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_makrl")).args(args).output().unwrap();
        assert!(out.status.success(), "makrl {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    };
    let p = |d: &str| root.join(d).to_string_lossy().into_owned();
    let (sc, pp) = (scenario.to_string_lossy().into_owned(), paper.to_string_lossy().into_owned());
    makrl(&["tables", &sc, "--out", &p("whole"), "--tables", &p("whole_tables"), "--paper", &pp, "--jobs", "2"]);
    for shard in ["1/2", "2/2"] {
        let dir = p(&format!("shard{}", &shard[..1]));
        makrl(&["tables", &sc, "--out", &dir, "--shard", shard, "--jobs", "1", "--tables", &p("unused")]);
    }
    assert!(!root.join("unused").exists(), "a shard must not write tables");
    let (s1, s2) = (files(&root.join("shard1")), files(&root.join("shard2")));
    assert_eq!((s1.len(), s2.len()), (2 * 5, 2 * 4), "9 work items split round-robin, a result and metrics each");
    assert!(s1.iter().all(|f| !s2.iter().any(|g| g.0 == f.0)), "shards overlap");
    // agents an earlier run left in the merge's folder do not belong to the merged repeats
    let result = s1.iter().find(|f| f.0.extension().is_some_and(|e| e == "json")).unwrap().0.clone();
    let stale = root.join("merged").join(result.with_extension("agents"));
    std::fs::create_dir_all(stale.parent().unwrap()).unwrap();
    std::fs::write(&stale, "agents of another run").unwrap();
    makrl(&[
        "aggregate",
        &p("shard1"),
        &p("shard2"),
        "--scenario",
        &sc,
        "--out",
        &p("merged"),
        "--tables",
        &p("merged_tables"),
        "--paper",
        &pp,
    ]);
    assert!(!stale.exists(), "a stale companion of a merged repeat is removed");
    assert!(files(&root.join("whole")) == files(&root.join("merged")), "merged results differ");
    let (t1, t2) = (files(&root.join("whole_tables")), files(&root.join("merged_tables")));
    assert_eq!(t1.len(), 3 + 3 * 2, "tables.md, tables.csv, report.md and 3 figures as PNG + SVG");
    assert!(t1 == t2, "tables or figures differ");
    // an incomplete set of shards is refused, naming what is missing
    let out = Command::new(env!("CARGO_BIN_EXE_makrl"))
        .args([
            "aggregate",
            &p("shard1"),
            "--scenario",
            &sc,
            "--out",
            &p("partial"),
            "--tables",
            &p("pt"),
            "--paper",
            &pp,
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("4 of 9 repeats are missing"), "{stderr}");
    assert!(!root.join("pt").exists());
    // no folders at all: the positional argument is named as such
    let out = Command::new(env!("CARGO_BIN_EXE_makrl"))
        .args(["aggregate", "--scenario", &sc, "--out", &p("none"), "--tables", &p("nt"), "--paper", &pp])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("argument `<dirs>`: name the shards' result folders"), "{stderr}");
    assert!(!root.join("none").exists() && !root.join("nt").exists());
    let _ = std::fs::remove_dir_all(root);
}

/// A full run or merge of scenario files outside ./configs/ does not write its pages into the
/// default docs/results (the published pages): it is refused before any work unless `--tables`
/// is given.
#[test]
fn scratch_files_never_write_the_default_pages() {
    let root = scratch("default_tables");
    std::fs::create_dir_all(root.join("configs")).unwrap();
    let elsewhere = root.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    std::fs::write(elsewhere.join("tiny.toml"), TINY).unwrap();
    std::fs::write(root.join("configs/tiny.toml"), TINY).unwrap();
    let paper = workspace().join("configs/paper_values.toml").to_string_lossy().into_owned();
    let makrl =
        |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_makrl")).current_dir(&root).args(args).output().unwrap();
    for command in ["tables", "suite"] {
        let out = makrl(&[command, "elsewhere/tiny.toml", "--out", "r1", "--paper", &paper, "--no-figures"]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{command}: {stderr}");
        assert!(stderr.contains("elsewhere/tiny.toml") && stderr.contains("give `--tables DIR`"), "{stderr}");
        assert!(!root.join("docs").exists() && !root.join("r1").exists(), "{command}: refused before any work");
    }
    let out = makrl(&["aggregate", "r0", "--scenario", "elsewhere/tiny.toml", "--out", "m1", "--paper", &paper]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "aggregate: {stderr}");
    assert!(stderr.contains("give `--tables DIR`"), "{stderr}");
    assert!(!root.join("docs").exists() && !root.join("m1").exists(), "aggregate: refused before any work");
    // with --tables it runs; a file in ./configs/ may use the default folder
    let out =
        makrl(&["tables", "elsewhere/tiny.toml", "--out", "r2", "--tables", "t2", "--paper", &paper, "--no-figures"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(root.join("t2/tables.md").exists() && !root.join("docs").exists());
    let out = makrl(&["tables", "configs/tiny.toml", "--out", "r3", "--paper", &paper, "--no-figures"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(root.join("docs/results/tables.md").exists());
    let _ = std::fs::remove_dir_all(root);
}

#[test]
fn bad_shard_arguments_are_rejected_with_exit_code_2() {
    let sc = workspace().join("configs/simple_competition.toml");
    for (shard, fragment) in
        [("3/2", "between 1 and the shard count"), ("0/2", "between 1"), ("1-2", "i/n"), ("a/2", "not a whole number")]
    {
        let out = Command::new(env!("CARGO_BIN_EXE_makrl"))
            .args(["run", &sc.to_string_lossy(), "--quick", "--shard", shard, "--out", "/nonexistent/never"])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{shard}: {stderr}");
        assert!(stderr.contains("`--shard`") && stderr.contains(fragment), "{shard}: {stderr}");
        assert!(!stderr.contains("panicked"));
    }
}

/// `makrl render` replays a repeat to the chosen episode: one frame per state (steps + 1), and
/// the episode's length is the one the run recorded.
#[test]
fn render_writes_one_frame_per_state_of_the_recorded_episode() {
    let s = tiny();
    let result = makrl_runner::run_repeat(&s, "dqn", 1).unwrap();
    for k in [0, 2, 4] {
        let frames = makrl_runner::render_episode(&s, "dqn", 1, k).unwrap();
        let steps = if k < 3 { result.train[k].steps } else { result.test[k - 3].steps };
        assert_eq!(frames.len(), steps + 1, "episode {k}");
        assert!(frames[0].starts_with("<svg") && frames[steps].contains(&format!("step {steps}")));
    }
    let err = makrl_runner::render_episode(&s, "dqn", 1, 5).unwrap_err().to_string();
    assert!(err.contains("`episode`") && err.contains("past the last episode"), "{err}");
    let err = makrl_runner::render_episode(&s, "nope", 0, 0).unwrap_err().to_string();
    assert!(err.contains("no such algorithm"), "{err}");
}

/// `makrl render --gif`: one GIF frame per state, each equal (exact palette) to the raster
/// frame of that state, and the command writes the file.
#[test]
fn render_gif_has_one_raster_frame_per_state() {
    let s = tiny();
    let (env, states) = makrl_runner::episode_states(&s, "dqn", 1, 2).unwrap();
    let bytes = makrl_runner::render_episode_gif(&s, "dqn", 1, 2, 64).unwrap();
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options.read_info(bytes.as_slice()).unwrap();
    assert_eq!((decoder.width(), decoder.height()), (64, 64));
    let first = makrl_mpe::render::camera_range(states[0].agents.iter().chain(&states[0].landmarks).map(|e| e.p_pos));
    let mut k = 0;
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        let want = makrl_mpe::render::render_rgb(env.world(), &states[k], None, Some(first), 64, 64);
        let got: Vec<u8> = frame.buffer.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        assert_eq!(got, want, "frame {k}");
        assert_eq!(frame.delay, 10);
        k += 1;
    }
    assert_eq!(k, states.len());
    // the library names the parameter; the CLI names its flag
    assert!(makrl_runner::render_episode_gif(&s, "dqn", 1, 2, 8).unwrap_err().to_string().contains("`size`"));
    // 60000² pixels a frame would be 10.8 GB, every frame kept
    assert!(makrl_runner::render_episode_gif(&s, "dqn", 1, 2, 60000).unwrap_err().to_string().contains("`size`"));
    let dir = scratch("render-gif");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("tiny.toml"), TINY).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_makrl"))
        .args(["render", &dir.join("tiny.toml").to_string_lossy(), "--episode", "1", "--gif", "--size", "48", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let written = std::fs::read(dir.join("episode_1.gif")).unwrap();
    let tiny = Command::new(env!("CARGO_BIN_EXE_makrl"))
        .args(["render", &dir.join("tiny.toml").to_string_lossy(), "--episode", "1", "--gif", "--size", "8", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&tiny.stderr);
    assert_eq!(tiny.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("argument `--size`: 8 pixels"), "{stderr}");
    // SVG frames into a folder that holds a longer episode's: its extra frames go, other files stay
    std::fs::write(dir.join("frame_0999.svg"), "old").unwrap();
    std::fs::write(dir.join("frame_notes.svg"), "mine").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_makrl"))
        .args(["render", &dir.join("tiny.toml").to_string_lossy(), "--episode", "1", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let first = s.file.algorithms.keys().next().unwrap();
    let (_, drawn) = makrl_runner::episode_states(&s, first, 0, 1).unwrap();
    let frames = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name().into_string().unwrap();
            n.starts_with("frame_") && n[6..].trim_end_matches(".svg").bytes().all(|b| b.is_ascii_digit())
        })
        .count();
    assert_eq!(frames, drawn.len(), "one frame per state and none left over");
    assert!(!dir.join("frame_0999.svg").exists() && dir.join("frame_notes.svg").exists());
    assert!(written.starts_with(b"GIF89a"));
}

/// An override reaches the learner (fewer RBFs: a smaller state) and changes the config hash
/// of that algorithm only.
#[test]
fn overrides_change_the_learner_and_its_config_hash() {
    let base = tiny();
    let with = tiny_with_td_overrides("n_rbf = 3");
    assert_ne!(base.config_hash("mak-td"), with.config_hash("mak-td"));
    assert_eq!(base.config_hash("dqn"), with.config_hash("dqn"));
    let (a, b) =
        (makrl_runner::run_repeat(&base, "mak-td", 0).unwrap(), makrl_runner::run_repeat(&with, "mak-td", 0).unwrap());
    for (x, y) in a.memory_bytes.iter().zip(&b.memory_bytes) {
        assert!(y < x, "{y} < {x}");
    }
    // the feature-map overrides reach the learner too: same sizes, different runs
    let widths = tiny_with_td_overrides("input_scale = 1.0\nrbf_width = 0.1");
    assert_ne!(base.config_hash("mak-td"), widths.config_hash("mak-td"));
    let c = makrl_runner::run_repeat(&widths, "mak-td", 0).unwrap();
    assert_eq!(a.memory_bytes, c.memory_bytes);
    assert_ne!(a.train, c.train);
    // a 3×3 grid per pair of components: 9 · d/2 RBFs per block instead of 9, a larger state
    let grid = tiny_with_td_overrides("rbf_grid = { per_axis = 3, range = 1.5 }");
    assert_ne!(base.config_hash("mak-td"), grid.config_hash("mak-td"));
    let g = makrl_runner::run_repeat(&grid, "mak-td", 0).unwrap();
    for (x, y) in a.memory_bytes.iter().zip(&g.memory_bytes) {
        assert!(y > x, "{y} > {x}");
    }
    // the instrumental estimator has no MMAE bank: no weights are recorded
    let iv = tiny_with_td_overrides("estimator = { kind = \"instrumental\", r = 100.0 }");
    assert_ne!(base.config_hash("mak-td"), iv.config_hash("mak-td"));
    let v = makrl_runner::run_repeat(&iv, "mak-td", 0).unwrap();
    assert!(a.train.iter().all(|e| !e.mmae_weights.is_empty()));
    assert!(v.train.iter().all(|e| e.mmae_weights.is_empty()));
    assert_ne!(a.train, v.train);
}

/// MAK-SR's `estimator` override: the principled preset's instrumental SR estimator against the
/// paper's Kalman filter (single r_M) on the same scenario.
#[test]
fn the_sr_estimator_override_switches_the_successor_filter() {
    let sr = |lines: &str| {
        let table =
            format!("[algorithms.mak-sr]\nlearner = \"mak-sr\"\npreset = \"principled\"\n{lines}\n\n[algorithms.dqn]");
        Scenario::parse(Path::new("tiny.toml"), &TINY.replace("[algorithms.dqn]", &table)).unwrap()
    };
    let iv = sr("");
    let kalman = sr("overrides = { estimator = { kind = \"kalman\" } }");
    assert_ne!(iv.config_hash("mak-sr"), kalman.config_hash("mak-sr"));
    let a = makrl_runner::run_repeat(&iv, "mak-sr", 0).unwrap();
    let b = makrl_runner::run_repeat(&kalman, "mak-sr", 0).unwrap();
    assert_ne!(a.train, b.train);
    // the instrumental filter holds M and a full gain matrix P; the Kalman filter M and a packed S
    for (x, y) in a.memory_bytes.iter().zip(&b.memory_bytes) {
        assert!(x > y, "{x} > {y}");
    }
    // the principled reward filter is a bank of one: its weight is 1
    for e in &a.train {
        for w in e.mmae_weights.iter().map(|w| w.as_ref().unwrap()) {
            assert_eq!(w.as_slice(), &[1.0]);
        }
    }
}

/// `preset = "principled-kalman"` gives each MAK learner its `principled_kalman()` parameters:
/// the learners' state sizes match ones built from those presets directly (guided tag 2v1:
/// observations of 12, 10 and 10 components, 5 actions), and differ from `principled`.
#[test]
fn the_principled_kalman_preset_resolves_to_the_kalman_learners() {
    use makrl_core::AgentLearner;
    let entry = |learner: &str, preset: &str| {
        let table =
            format!("[algorithms.{learner}-x]\nlearner = \"{learner}\"\npreset = \"{preset}\"\n\n[algorithms.dqn]");
        Scenario::parse(Path::new("tiny.toml"), &TINY.replace("[algorithms.dqn]", &table)).unwrap()
    };
    let dims = [12, 10, 10];
    let seed = makrl_core::SeedTree::new(0);
    let td = makrl_td::MakTdParams::principled_kalman().check().unwrap();
    let sr = makrl_sr::MakSrParams::principled_kalman().check().unwrap();
    let want_td: Vec<usize> =
        dims.iter().map(|&d| makrl_td::MakTd::new(td.clone(), 5, d, seed).unwrap().memory_bytes()).collect();
    let want_sr: Vec<usize> =
        dims.iter().map(|&d| makrl_sr::MakSr::new(sr.clone(), 5, d, seed).unwrap().memory_bytes()).collect();
    for (learner, want) in [("mak-td", want_td), ("mak-sr", want_sr)] {
        let name = format!("{learner}-x");
        let kalman = makrl_runner::run_repeat(&entry(learner, "principled-kalman"), &name, 0).unwrap();
        let principled = makrl_runner::run_repeat(&entry(learner, "principled"), &name, 0).unwrap();
        assert_eq!(kalman.memory_bytes, want, "{learner}");
        assert_ne!(principled.memory_bytes, want, "{learner}");
    }
}

/// The scenario-file example of the guide (docs/guide/scenario-files.md) is a valid scenario
/// file whose override row has overrides.
#[test]
fn the_guides_scenario_example_is_valid() {
    let page = std::fs::read_to_string(workspace().join("docs/guide/scenario-files.md")).unwrap();
    let start = page.find("```toml\n[environment]").expect("the guide has a scenario example") + "```toml\n".len();
    let len = page[start..].find("```").unwrap();
    let s = Scenario::parse(Path::new("docs/guide/scenario-files.md"), &page[start..start + len]).unwrap();
    assert!(s.file.algorithms["mak-td-wide"].has_overrides());
}

/// Each training episode records every Kalman agent's MMAE weights over the 8 R candidates (a
/// distribution); the DNN baselines have none, and test episodes record none.
#[test]
fn episodes_record_the_mmae_weights_of_the_kalman_learners() {
    let s = tiny();
    let td = makrl_runner::run_repeat(&s, "mak-td", 0).unwrap();
    for e in &td.train {
        assert_eq!(e.mmae_weights.len(), 3);
        for w in e.mmae_weights.iter().map(|w| w.as_ref().unwrap()) {
            assert_eq!(w.len(), 8);
            assert!(w.iter().all(|x| *x >= 0.0) && (w.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{w:?}");
        }
    }
    assert!(td.test.iter().all(|e| e.mmae_weights.is_empty()));
    let dqn = makrl_runner::run_repeat(&s, "dqn", 0).unwrap();
    assert!(dqn.train.iter().all(|e| e.mmae_weights.is_empty()));
}

/// Scenario names come from file stems and become folders under `--out`: a stem outside the
/// safe alphabet is refused, and two files of one stem cannot run together (they would share
/// and overwrite one results folder).
#[test]
fn scenario_names_are_data_not_paths() {
    for bad in ["a b.toml", ".hidden.toml", "x|y.toml"] {
        let err = Scenario::parse(Path::new(bad), TINY).unwrap_err().to_string();
        assert!(err.contains("scenario name") && err.contains(bad), "{bad}: {err}");
    }
    let a = Scenario::parse(Path::new("one/tiny.toml"), TINY).unwrap().quick();
    let b = Scenario::parse(Path::new("two/tiny.toml"), TINY).unwrap().quick();
    let out = scratch("dup-stem");
    let opts = RunOptions::new(out.clone(), 1);
    let err = makrl_runner::run_experiments(&[a, b], &opts).unwrap_err().to_string();
    assert!(err.contains("two/tiny.toml") && err.contains("one/tiny.toml"), "{err}");
    assert!(!out.exists(), "refused before anything was written");
}

/// Hostile algorithm names (paths that climb out, absolute paths, aliases of one folder, empty,
/// newlines, `|`) are refused before anything is written, and nothing is written anywhere in
/// the whole tree around `--out` (its parents and siblings included); a good name writes under
/// `--out` only, so the scan sees the writes it is looking for.
#[test]
fn no_hostile_name_writes_outside_out() {
    let root = scratch("probes");
    let (cfg, out) = (root.join("cfg"), root.join("runs/out"));
    std::fs::create_dir_all(&cfg).unwrap();
    let absolute = root.join("absolute").to_string_lossy().into_owned();
    let probes =
        ["../../escaped", "../sibling/mak-td", absolute.as_str(), "a/b", "", "./a", "a//", "a\nb", "a|b", ".."];
    let run = |name: &str, stem: &str| {
        let text = TINY.replace("[algorithms.mak-td]", &format!("[algorithms.{name:?}]"));
        let path = cfg.join(format!("{stem}.toml"));
        std::fs::write(&path, text).unwrap();
        Command::new(env!("CARGO_BIN_EXE_makrl"))
            .args(["run", &path.to_string_lossy(), "--out", &out.to_string_lossy(), "--quick", "--jobs", "1"])
            .output()
            .unwrap()
    };
    for (k, name) in probes.iter().enumerate() {
        let status = run(name, &format!("probe{k}"));
        assert_eq!(status.status.code(), Some(2), "{name:?}: {}", String::from_utf8_lossy(&status.stderr));
    }
    let everything = |dir: &Path| files(dir).into_iter().map(|f| f.0).collect::<Vec<_>>();
    let written: Vec<PathBuf> = everything(&root).into_iter().filter(|p| !p.starts_with("cfg")).collect();
    assert!(written.is_empty(), "hostile names wrote {written:?}");
    assert!(!out.exists() && !root.join("escaped").exists() && !Path::new(&absolute).exists());
    // the control: a good name writes, and only under --out
    assert!(run("good-name", "control").status.success());
    let written: Vec<PathBuf> = everything(&root).into_iter().filter(|p| !p.starts_with("cfg")).collect();
    assert!(!written.is_empty() && written.iter().all(|p| p.starts_with("runs/out")), "{written:?}");
    let _ = std::fs::remove_dir_all(root);
}

/// `write_atomic` writes through a fresh temporary name of its own (so concurrent writers do
/// not collide and a planted `<file>.tmp` link is never followed), leaves nothing behind, and
/// replaces the file whole.
#[test]
fn atomic_writes_use_private_temporaries() {
    let dir = scratch("atomic");
    std::fs::create_dir_all(&dir).unwrap();
    let target = dir.join("r.json");
    // a link planted at the old fixed temporary name, pointing outside the folder
    let outside = scratch("atomic-outside");
    std::fs::write(&outside, b"untouched").unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(&outside, dir.join("r.json.tmp")).unwrap();
    std::thread::scope(|s| {
        for k in 0..8u8 {
            let t = &target;
            s.spawn(move || makrl_runner::write_atomic(t, &[k; 1000]).unwrap());
        }
    });
    let bytes = std::fs::read(&target).unwrap();
    assert_eq!(bytes.len(), 1000);
    assert!(bytes.iter().all(|b| *b == bytes[0]), "one writer's content, whole");
    assert_eq!(std::fs::read(&outside).unwrap(), b"untouched");
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "r.json" && n != "r.json.tmp")
        .collect();
    assert!(left.is_empty(), "temporaries left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&outside);
}

/// Absurd run options are refused before any work, with exit code 2 and the flag named:
/// `--jobs` beyond the limit or 0, and `--save-every 0`.
#[test]
fn absurd_run_options_are_refused_up_front() {
    let out = scratch("jobs");
    let cfg = workspace().join("configs/simple_cooperation.toml");
    let cases: [(&[&str], &str, &str); 3] = [
        (&["--jobs", "100000"], "--jobs", "1024"),
        (&["--jobs", "0"], "--jobs", "between 1 and"),
        (&["--save-agents", "--save-every", "0"], "--save-every", "at least 1"),
    ];
    for (flags, flag, says) in cases {
        let mut args: Vec<&std::ffi::OsStr> = vec!["run".as_ref(), "--quick".as_ref()];
        args.extend(flags.iter().map(std::ffi::OsStr::new));
        args.extend([std::ffi::OsStr::new("--out"), out.as_os_str(), cfg.as_os_str()]);
        let stderr = makrl_refuses(&args);
        assert!(stderr.contains(flag) && stderr.contains(says), "{flags:?}: {stderr}");
        assert!(!out.exists(), "{flags:?}");
    }
}

/// The library names bad run options by their fields (as the Python keywords are), and says
/// when resumed repeats had no agents saved; the CLI shows the fields as flags (above).
#[test]
fn run_options_name_their_fields_and_note_unsaved_agents() {
    let opts = RunOptions { save_every: Some(0), save_agents: true, ..RunOptions::new("unused", 1) };
    let err = opts.check().unwrap_err().to_string();
    assert!(err.contains("argument `save_every`: must be at least 1"), "{err}");
    let saving = RunOptions { save_agents: true, ..RunOptions::new("unused", 1) };
    let note = saving.unsaved_agents_note(3).unwrap();
    assert!(note.starts_with("3 repeats were resumed") && note.contains("no agents were saved"), "{note}");
    assert_eq!(saving.unsaved_agents_note(0), None);
    assert_eq!(RunOptions::new("unused", 1).unsaved_agents_note(3), None);
}

/// A results folder held by a running makrl (its lock names a live pid) is refused at once
/// with the holder named; a stale lock (its process is gone) is taken over; the lock is gone
/// after a run.
#[test]
fn a_second_writer_on_one_results_folder_is_refused() {
    let out = scratch("lock");
    std::fs::create_dir_all(&out).unwrap();
    let s = tiny().quick();
    let opts = RunOptions::new(out.clone(), 1);
    // this test's own process is alive: it stands for the other run
    std::fs::write(out.join(".makrl-run.lock"), format!("{}\n", std::process::id())).unwrap();
    let err = run_experiment(&s, &opts).unwrap_err().to_string();
    assert!(err.contains("another makrl run") && err.contains(&std::process::id().to_string()), "{err}");
    assert!(!out.join("tiny").exists(), "nothing computed");
    // a pid that cannot be running: stale, taken over
    std::fs::write(out.join(".makrl-run.lock"), "4294967295\n").unwrap();
    run_experiment(&s, &opts).unwrap();
    assert!(!out.join(".makrl-run.lock").exists(), "released after the run");
    // shards of one run lock separately
    let shard = makrl_runner::Shard::parse("1/2").unwrap();
    std::fs::write(out.join(".makrl-run-shard-2-of-2.lock"), format!("{}\n", std::process::id())).unwrap();
    let opts1 = RunOptions { shard: Some(shard), ..RunOptions::new(out.clone(), 1) };
    run_experiment(&s, &opts1).unwrap();
    let _ = std::fs::remove_dir_all(&out);
}

/// A missing or non-UTF-8 scenario file, or no scenario file at all, is bad input: exit code
/// 2 with the file named, and `tables` with no files writes nothing.
#[test]
fn unreadable_or_missing_scenario_files_exit_with_code_2() {
    let dir = scratch("unreadable");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("binary.toml");
    std::fs::write(&bad, b"\xff\xfe[environment]").unwrap();
    for (path, what) in [(dir.join("missing.toml"), "missing.toml"), (bad, "binary.toml")] {
        let stderr = makrl_refuses(&["validate".as_ref(), path.as_os_str()]);
        assert!(stderr.contains(what) && stderr.contains("cannot read"), "{stderr}");
    }
    let tables = dir.join("tables");
    makrl_refuses(&["tables".as_ref(), "--tables".as_ref(), tables.as_os_str()]);
    assert!(!tables.exists(), "no empty tables written");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `render` of a repeat the protocol does not run is refused (exit code 2) and draws nothing.
#[test]
fn render_refuses_a_repeat_that_never_ran() {
    let out = scratch("render");
    let cfg = workspace().join("configs/simple_cooperation.toml");
    let args = ["render", "--quick", "--episode", "0", "--repeat", "7", "--out"];
    let mut args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_ref()).collect();
    args.extend([out.as_os_str(), cfg.as_os_str()]);
    let stderr = makrl_refuses(&args);
    assert!(stderr.contains("--repeat") && stderr.contains("2 repeats"), "{stderr}");
    assert!(!out.exists());
}

/// Result files verify themselves: a copy of repeat 0 over repeat 1, an edited `algorithm`
/// field, a flipped digit or a truncated file is reported by resume and by `tables` (named,
/// not recomputed, not counted); removing it recomputes that repeat only; a changed config
/// still recomputes silently.
#[test]
fn damaged_or_misplaced_result_files_are_reported_not_used() {
    let out = scratch("verify");
    let s = tiny().quick();
    let opts = RunOptions::new(out.clone(), 1);
    let (first, _) = run_experiment(&s, &opts).unwrap();
    let dir = out.join("tiny/dqn");
    let (r0, r1) = (dir.join("repeat_000.json"), dir.join("repeat_001.json"));
    let original = std::fs::read_to_string(&r1).unwrap();
    type Edit<'a> = Box<dyn Fn(&str) -> String + 'a>;
    let edits: [(&str, Edit); 4] = [
        ("copied", Box::new(|_| std::fs::read_to_string(&r0).unwrap())),
        ("moved", Box::new(|t: &str| t.replacen("\"algorithm\": \"dqn\"", "\"algorithm\": \"maddpg\"", 1))),
        (
            "flipped",
            Box::new(|t: &str| {
                // one digit of the first episode's step count
                let at = t.find("\"steps\": ").unwrap() + "\"steps\": ".len();
                let d = t.as_bytes()[at] - b'0';
                format!("{}{}{}", &t[..at], (d + 1) % 10, &t[at + 1..])
            }),
        ),
        ("truncated", Box::new(|t: &str| t[..t.len() / 2].to_string())),
    ];
    for (what, edit) in &edits {
        let damaged = edit(&original);
        assert_ne!(damaged, original, "{what}: the edit changed nothing");
        std::fs::write(&r1, &damaged).unwrap();
        let err = run_experiment(&s, &opts).unwrap_err().to_string();
        assert!(err.contains("repeat_001.json") && err.contains("do not match"), "{what}: {err}");
        assert_eq!(std::fs::read_to_string(&r1).unwrap(), damaged, "{what}: the file is left as it was");
        let err = makrl_runner::collect_results(&s, std::slice::from_ref(&out), &out).unwrap_err().to_string();
        assert!(err.contains("repeat_001.json"), "{what}: tables: {err}");
    }
    std::fs::remove_file(&r1).unwrap();
    let (again, computed) = run_experiment(&s, &opts).unwrap();
    assert_eq!(computed, 1);
    assert_eq!(first, again);
    let _ = std::fs::remove_dir_all(&out);
}

/// A merge that fails (repeats missing) writes nothing: the found repeats are not copied.
#[test]
fn a_failed_merge_leaves_the_output_untouched() {
    let root = scratch("merge");
    let s = tiny().quick();
    let half = root.join("shard1");
    let opts =
        RunOptions { shard: Some(makrl_runner::Shard::parse("1/2").unwrap()), ..RunOptions::new(half.clone(), 1) };
    run_experiment(&s, &opts).unwrap();
    let merged = root.join("merged");
    let err = makrl_runner::collect_results(&s, std::slice::from_ref(&half), &merged).unwrap_err().to_string();
    assert!(err.contains("missing"), "{err}");
    assert!(!merged.exists(), "a failed merge wrote into its output");
    assert!(makrl_runner::check_results(&s, std::slice::from_ref(&half)).is_err());
    let _ = std::fs::remove_dir_all(&root);
}
