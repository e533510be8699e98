//! Project automation: `cargo xtask <command>`.
//!
//! * `reproduce-tables [--quick] [--jobs N] [--shard i/n] ...`: the paper's four environments →
//!   `docs/results/` (tables, report and figures); the arguments go to `makrl tables`. With
//!   `--variants`, the rows of earlier presets on the same environments and seeds
//!   (`configs/paper_variants/`) → `results-variants/` and `docs/results/variants/`.
//! * `benchmark-suite [--quick] ...`: the benchmark suite (`configs/suite/`) with saved agents →
//!   results in `results-suite/`, then `makrl crossplay` of its competitive tasks →
//!   `docs/results/suite.md` and its figures; the arguments go to `makrl suite`. With
//!   `--variants`, the hand-chosen Kalman variants on the same tasks and seeds
//!   (`configs/suite-variants/`) → `results-suite-variants/` and `docs/results/suite-variants/`.
//! * `tune [--quick] ...`: equal-budget tuning of every family of the suite
//!   (`configs/tuning/suite.toml`) → results in `results-tuning/`, `docs/results/tuning.md`,
//!   `docs/results/tuned_rows.toml` and the best-so-far figure; the arguments go to `makrl tune`.
//! * `bench [criterion args]`: every criterion benchmark of the workspace, in release mode.
//! * `test`: the README's test command: `cargo test --workspace`, then `python-test`.
//! * `python-test`: build the `makrl` wheel (maturin, with the tests' profile settings) into a
//!   venv under `target/venv-py` (created, with python/requirements-test.txt, if missing) and
//!   run pytest on python/tests.
//! * `ci`: fmt, clippy `-D warnings`, the test command (Rust and Python), the benches in test
//!   mode and rustdoc with warnings denied: `.ci/run`'s checks, without its quick runs of the
//!   two run commands.
//!
//! The two run commands build `makrl` in the release profile; `--build-profile test` takes the
//! binary of the tests' build instead, which CI uses for the quick forms so that it compiles the
//! workspace once rather than twice.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

/// Run a program to completion; an error names it and its status.
fn program(name: &Path, args: &[&str]) -> Result<(), String> {
    eprintln!("$ {} {}", name.display(), args.join(" "));
    let status = Command::new(name)
        .args(args)
        .current_dir(root())
        .status()
        .map_err(|e| format!("could not start {}: {e}", name.display()))?;
    if status.success() { Ok(()) } else { Err(format!("`{} {}` failed ({status})", name.display(), args.join(" "))) }
}

/// The workspace root (xtask lives one folder below it).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// Build the wheel into target/venv-py and run the Python tests there.
fn python_tests() -> Result<(), String> {
    let root = root();
    let venv = root.join("target/venv-py");
    let python = venv.join("bin/python");
    if !python.exists() {
        let base = std::env::var("MAKRL_PYTHON").unwrap_or_else(|_| "python3".into());
        program(Path::new(&base), &["-m", "venv", &venv.to_string_lossy()])?;
    }
    let requirements = root.join("python/requirements-test.txt");
    program(&python, &["-m", "pip", "install", "-q", "-r", &requirements.to_string_lossy()])?;
    let wheels = root.join("target/wheels");
    let _ = std::fs::remove_dir_all(&wheels);
    // pyproject.toml at the root names the crate (crates/py) and the Python sources (python/).
    // The wheel under test is built with the settings of `[profile.test]` (the dev profile at
    // opt-level 2 with line tables), so it reuses the dependencies `cargo test` compiled instead
    // of a second, release build of the whole tree; debug assertions stay on under pytest too.
    let maturin = venv.join("bin/maturin");
    let status = Command::new(&maturin)
        .args(["build", "--profile", "dev", "-q", "-i", &python.to_string_lossy(), "-o", &wheels.to_string_lossy()])
        .env("CARGO_PROFILE_DEV_OPT_LEVEL", "2")
        .env("CARGO_PROFILE_DEV_DEBUG", "line-tables-only")
        .current_dir(&root)
        .status()
        .map_err(|e| format!("could not start {}: {e}", maturin.display()))?;
    if !status.success() {
        return Err(format!("`{} build` failed ({status})", maturin.display()));
    }
    let wheel = std::fs::read_dir(&wheels)
        .map_err(|e| format!("{}: {e}", wheels.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "whl"))
        .ok_or_else(|| format!("maturin wrote no wheel into {}", wheels.display()))?;
    program(&python, &["-m", "pip", "install", "-q", "--force-reinstall", "--no-deps", &wheel.to_string_lossy()])?;
    // one pytest worker per core (pytest-xdist): the tests are independent, each in its own
    // temporary folder
    let tests = root.join("python/tests");
    program(&python, &["-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "auto", &tests.to_string_lossy()])
}

/// Split `--build-profile NAME` (the cargo profile the `makrl` binary is built with; `release`
/// unless given) off a run command's arguments; the rest go to `makrl`.
fn build_profile(args: &[String]) -> Result<(&str, Vec<&str>), String> {
    let mut profile = "release";
    let mut rest = Vec::with_capacity(args.len());
    let mut it = args.iter();
    while let Some(arg) = it.next() {
        if arg == "--build-profile" {
            profile = it.next().ok_or("--build-profile needs a cargo profile name (release, test, …)")?;
        } else {
            rest.push(arg.as_str());
        }
    }
    Ok((profile, rest))
}

/// The value of `flag` among `args`: `flag value` or `flag=value`.
fn value_of<'a>(args: &[&'a str], flag: &str) -> Option<&'a str> {
    args.iter().enumerate().find_map(|(k, a)| match a.strip_prefix(flag) {
        Some("") => args.get(k + 1).copied(),
        Some(rest) => rest.strip_prefix('='),
        None => None,
    })
}

/// Whether `flag` is among `args`, alone or as `flag=value`.
fn given(args: &[&str], flag: &str) -> bool {
    args.iter().any(|a| a.strip_prefix(flag).is_some_and(|rest| rest.is_empty() || rest.starts_with('=')))
}

/// Run `makrl` with `args`, built in `profile`. The `test` profile takes the binary of the
/// tests' own build (`cargo test --workspace --no-run`, which the runner's tests need it in):
/// a `cargo run -p makrl-runner` would resolve other features and compile much of it again.
fn run_makrl(profile: &str, args: &[&str]) -> Result<(), String> {
    if profile != "test" {
        let mut a = vec!["run", "--profile", profile, "--quiet", "-p", "makrl-runner", "--bin", "makrl", "--"];
        a.extend(args);
        return cargo(&a);
    }
    cargo(&["test", "--workspace", "--no-run", "--quiet"])?;
    let target = std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| root().join("target"), PathBuf::from);
    program(&target.join("debug").join(format!("makrl{}", std::env::consts::EXE_SUFFIX)), args)
}

/// `cargo doc --workspace --no-deps` with rustdoc's warnings denied, as `.ci/run` runs it.
fn rustdoc_denying_warnings() -> Result<(), String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    eprintln!("$ RUSTDOCFLAGS=\"-D warnings\" cargo doc --workspace --no-deps");
    let status = Command::new(&cargo)
        .args(["doc", "--workspace", "--no-deps"])
        .env("RUSTDOCFLAGS", "-D warnings")
        .status()
        .map_err(|e| format!("could not start {cargo}: {e}"))?;
    if status.success() { Ok(()) } else { Err(format!("`cargo doc` failed ({status})")) }
}

fn cargo(args: &[&str]) -> Result<(), String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    eprintln!("$ cargo {}", args.join(" "));
    let status = Command::new(&cargo).args(args).status().map_err(|e| format!("could not start {cargo}: {e}"))?;
    if status.success() { Ok(()) } else { Err(format!("`cargo {}` failed ({status})", args.join(" "))) }
}

/// The paper's four environments (ambiguities.md item 36).
const PAPER_CONFIGS: [&str; 4] = [
    "configs/simple_cooperation.toml",
    "configs/simple_competition.toml",
    "configs/predator_prey_1v2.toml",
    "configs/predator_prey_2v1.toml",
];

/// The rows of earlier presets on the paper's environments, one file per main file (same stem,
/// environment and protocol, so the same seeds).
const PAPER_VARIANT_CONFIGS: [&str; 4] = [
    "configs/paper_variants/simple_cooperation.toml",
    "configs/paper_variants/simple_competition.toml",
    "configs/paper_variants/predator_prey_1v2.toml",
    "configs/paper_variants/predator_prey_2v1.toml",
];

/// The benchmark suite's tasks (configs/suite/README.md).
const SUITE_CONFIGS: [&str; 5] = [
    "configs/suite/simple.toml",
    "configs/suite/simple_spread.toml",
    "configs/suite/simple_adversary.toml",
    "configs/suite/simple_tag.toml",
    "configs/suite/simple_push.toml",
];

/// The hand-chosen Kalman variants of the suite's tasks, one file per task (same stem,
/// environment and protocol, so the same seeds; configs/suite-variants/README.md).
const SUITE_VARIANT_CONFIGS: [&str; 5] = [
    "configs/suite-variants/simple.toml",
    "configs/suite-variants/simple_spread.toml",
    "configs/suite-variants/simple_adversary.toml",
    "configs/suite-variants/simple_tag.toml",
    "configs/suite-variants/simple_push.toml",
];

/// The benchmark suite's tuning file (every family's search space).
const TUNING_FILE: &str = "configs/tuning/suite.toml";

fn usage() -> &'static str {
    "usage: cargo xtask <command>\n\n\
     commands:\n  \
     reproduce-tables [--quick] [--variants] [--jobs N] [--out DIR] [--tables DIR] [--shard i/n] [--no-figures]
                    [--save-agents [--save-every K]] [--tensorboard DIR] [--build-profile P]\n                    run the four paper environments; write docs/results/tables.md, .csv, report.md, figures/\n                    (--quick: a smoke run into target/quick/, never over a full run;\n                    --variants: the earlier presets' rows, configs/paper_variants/ → results-variants/,\n                    docs/results/variants/)\n  \
     benchmark-suite [--quick] [--variants] [--jobs N] [--out DIR] [--tables DIR] [--shard i/n] [--no-figures]
                    [--build-profile P]\n                    run configs/suite/ with saved agents (results-suite/), then cross-play of its\n                    competitive tasks; write docs/results/suite.md, suite-figures/\n                    (--variants: the hand-chosen Kalman variants, configs/suite-variants/ →\n                    results-suite-variants/, docs/results/suite-variants/)\n  \
     tune [--quick] [--jobs N] [--out DIR] [--tables DIR] [--shard i/n] [--build-profile P]\n                    equal-budget tuning of every family (configs/tuning/suite.toml, results-tuning/);\n                    write docs/results/tuning.md, tuned_rows.toml, tuning-figures/\n  \
     bench [ARGS]   run every criterion benchmark (ARGS go to criterion)\n  \
     test           cargo test --workspace, then python-test (the README's test command)\n  \
     python-test    build the makrl wheel into target/venv-py and run pytest on python/tests\n  \
     ci             fmt --check, clippy -D warnings, the test command, benches in test mode, rustdoc -D warnings"
}

fn run(args: &[String]) -> Result<(), String> {
    match args.first().map(String::as_str) {
        Some("reproduce-tables") => {
            let (profile, mut rest) = build_profile(&args[1..])?;
            let variants = rest.contains(&"--variants");
            rest.retain(|a| *a != "--variants");
            let mut a = vec!["tables"];
            if variants {
                a.extend(PAPER_VARIANT_CONFIGS);
                // the variants' results and pages live apart from the main protocol's: their own
                // tables and report, and a results folder (one run at a time holds its lock) that
                // a main run and a variants run can fill at once
                let quick = given(&rest, "--quick");
                let (out, tables) = if quick {
                    ("target/quick-variants/results", "target/quick-variants/tables")
                } else {
                    ("results-variants", "docs/results/variants")
                };
                if !given(&rest, "--out") {
                    a.extend(["--out", out]);
                }
                if !given(&rest, "--tables") {
                    a.extend(["--tables", tables]);
                }
            } else {
                a.extend(PAPER_CONFIGS);
            }
            a.extend(rest);
            run_makrl(profile, &a)
        }
        Some("benchmark-suite") => {
            let (profile, mut rest) = build_profile(&args[1..])?;
            let variants = rest.contains(&"--variants");
            rest.retain(|a| *a != "--variants");
            let configs = if variants { SUITE_VARIANT_CONFIGS } else { SUITE_CONFIGS };
            let mut a = vec!["suite"];
            a.extend(configs);
            // the suite's results live apart from the paper protocol's, and the variants' from
            // the suite's (their own folder, page and figures)
            let quick = given(&rest, "--quick");
            let out = value_of(&rest, "--out").unwrap_or(match (variants, quick) {
                (false, true) => "target/quick/results",
                (false, false) => "results-suite",
                (true, true) => "target/quick-suite-variants/results",
                (true, false) => "results-suite-variants",
            });
            if !given(&rest, "--out") {
                a.extend(["--out", out]);
            }
            if variants && !given(&rest, "--tables") {
                a.extend([
                    "--tables",
                    if quick { "target/quick-suite-variants/tables" } else { "docs/results/suite-variants" },
                ]);
            }
            // cross-play reads every row's agents
            if !given(&rest, "--save-agents") {
                a.push("--save-agents");
            }
            a.extend(rest.iter().copied());
            run_makrl(profile, &a)?;
            if given(&rest, "--shard") {
                eprintln!("a shard: run `makrl aggregate --suite`, then `makrl crossplay` on the merged folder");
                return Ok(());
            }
            // cross-play of the competitive tasks from the saved agents, then the page again
            let mut c = vec!["crossplay"];
            c.extend(configs);
            c.extend(["--results", out]);
            if variants && !given(&rest, "--tables") {
                c.extend([
                    "--tables",
                    if quick { "target/quick-suite-variants/tables" } else { "docs/results/suite-variants" },
                ]);
            }
            for flag in ["--tables", "--jobs", "--episodes"] {
                if let Some(v) = value_of(&rest, flag) {
                    c.extend([flag, v]);
                }
            }
            for flag in ["--quick", "--no-figures"] {
                if given(&rest, flag) {
                    c.push(flag);
                }
            }
            run_makrl(profile, &c)
        }
        Some("tune") => {
            let (profile, rest) = build_profile(&args[1..])?;
            let mut a = vec!["tune", TUNING_FILE];
            a.extend(rest);
            run_makrl(profile, &a)
        }
        Some("bench") => {
            let mut a = vec!["bench", "--workspace", "--"];
            a.extend(args[1..].iter().map(String::as_str));
            cargo(&a)
        }
        Some("test") => {
            cargo(&["test", "--workspace"])?;
            python_tests()
        }
        Some("python-test") => python_tests(),
        Some("ci") => {
            cargo(&["fmt", "--all", "--check"])?;
            cargo(&["clippy", "--workspace", "--all-targets", "--", "-D", "warnings"])?;
            cargo(&["test", "--workspace"])?;
            python_tests()?;
            // criterion runs each benchmark once when cargo test starts it (no `--bench` argument);
            // the test profile reuses the tests' build instead of a second, release one
            cargo(&["test", "--workspace", "--bench", "*"])?;
            rustdoc_denying_warnings()
        }
        Some("-h" | "--help" | "help") | None => {
            println!("{}", usage());
            Ok(())
        }
        Some(other) => Err(format!("unknown command `{other}`\n\n{}", usage())),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
