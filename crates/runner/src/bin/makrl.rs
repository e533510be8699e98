//! The `makrl` command line: `makrl run <scenario.toml>`, `makrl validate <scenario.toml>`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use makrl_runner::{RunOptions, Scenario, run_experiment, summary_markdown};

#[derive(Parser)]
#[command(name = "makrl", about = "Kalman-filter multi-agent RL experiments from TOML scenario files")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run every algorithm and repeat of a scenario file (finished repeats are resumed).
    Run {
        /// The scenario file.
        scenario: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// A smoke run: at most 5 + 5 episodes, 2 repeats, a 50-step cap.
        #[arg(long)]
        quick: bool,
    },
    /// Check a scenario file and exit.
    Validate {
        /// The scenario file.
        scenario: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Validate { scenario } => match Scenario::load(&scenario) {
            Ok(s) => {
                println!(
                    "{}: ok ({} algorithms, {} repeats)",
                    scenario.display(),
                    s.file.algorithms.len(),
                    s.file.protocol.repeats
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Command::Run { scenario, out, jobs, quick } => {
            let s = match Scenario::load(&scenario) {
                Ok(s) if quick => s.quick(),
                Ok(s) => s,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let opts = RunOptions { out: out.clone(), jobs };
            let start = std::time::Instant::now();
            match run_experiment(&s, &opts) {
                Ok((results, computed)) => {
                    let table = summary_markdown(&s.name, &results);
                    println!("{table}");
                    eprintln!(
                        "{} repeats ({} computed, {} resumed) in {:.1} s with {jobs} jobs; results in {}",
                        results.len(),
                        computed,
                        results.len() - computed,
                        start.elapsed().as_secs_f64(),
                        out.display()
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
