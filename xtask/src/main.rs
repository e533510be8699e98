//! Project automation: `cargo xtask <command>`.
//!
//! * `reproduce-tables [--quick] [--jobs N] [--shard i/n] ...`: the paper's four environments →
//!   `docs/results/` (tables, report and figures); the arguments go to `makrl tables`.
//! * `benchmark-suite [--quick] ...`: the benchmark suite (`configs/suite/`) → results in
//!   `results-suite/`, `docs/results/suite.md` and its figures; the arguments go to `makrl suite`.
//! * `bench [criterion args]`: every criterion benchmark of the workspace, in release mode.
//! * `ci`: the checks of `.ci/run` (fmt, clippy, tests, benches in test mode, rustdoc).

use std::process::{Command, ExitCode};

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

/// The benchmark suite's tasks (configs/suite/README.md).
const SUITE_CONFIGS: [&str; 5] = [
    "configs/suite/simple.toml",
    "configs/suite/simple_spread.toml",
    "configs/suite/simple_adversary.toml",
    "configs/suite/simple_tag.toml",
    "configs/suite/simple_push.toml",
];

fn usage() -> &'static str {
    "usage: cargo xtask <command>\n\n\
     commands:\n  \
     reproduce-tables [--quick] [--jobs N] [--out DIR] [--tables DIR] [--shard i/n] [--no-figures]\n                    run the four paper environments; write docs/results/tables.md, .csv, report.md, figures/\n                    (--quick: a smoke run into target/quick/, never over a full run)\n  \
     benchmark-suite [--quick] [--jobs N] [--out DIR] [--tables DIR] [--shard i/n] [--no-figures]\n                    run configs/suite/ (results-suite/); write docs/results/suite.md, suite-figures/\n  \
     bench [ARGS]   run every criterion benchmark (ARGS go to criterion)\n  \
     ci             fmt --check, clippy -D warnings, tests, benches in test mode, rustdoc"
}

fn run(args: &[String]) -> Result<(), String> {
    match args.first().map(String::as_str) {
        Some("reproduce-tables") => {
            let mut a = vec!["run", "--release", "--quiet", "-p", "makrl-runner", "--bin", "makrl", "--", "tables"];
            a.extend(PAPER_CONFIGS);
            a.extend(args[1..].iter().map(String::as_str));
            cargo(&a)
        }
        Some("benchmark-suite") => {
            let mut a = vec!["run", "--release", "--quiet", "-p", "makrl-runner", "--bin", "makrl", "--", "suite"];
            a.extend(SUITE_CONFIGS);
            let rest: Vec<&str> = args[1..].iter().map(String::as_str).collect();
            // the suite's results live apart from the paper protocol's
            if !rest.contains(&"--out") && !rest.contains(&"--quick") {
                a.extend(["--out", "results-suite"]);
            }
            a.extend(rest);
            cargo(&a)
        }
        Some("bench") => {
            let mut a = vec!["bench", "--workspace", "--"];
            a.extend(args[1..].iter().map(String::as_str));
            cargo(&a)
        }
        Some("ci") => {
            cargo(&["fmt", "--all", "--check"])?;
            cargo(&["clippy", "--workspace", "--all-targets", "--", "-D", "warnings"])?;
            cargo(&["test", "--workspace"])?;
            cargo(&["bench", "--workspace", "--", "--test"])?;
            cargo(&["doc", "--workspace", "--no-deps"])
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
