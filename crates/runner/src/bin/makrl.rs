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
    /// Run several scenario files and write Tables 1–3 (markdown and CSV) beside the paper's.
    Tables {
        /// The scenario files (one per environment).
        scenarios: Vec<PathBuf>,
        /// Output folder for the per-repeat results.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Where the tables go (`<dir>/tables.md`, `<dir>/tables.csv`).
        #[arg(long, default_value = "docs/results")]
        tables: PathBuf,
        /// The paper's values.
        #[arg(long, default_value = "configs/paper_values.toml")]
        paper: PathBuf,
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
        Command::Tables { scenarios, out, tables, paper, jobs, quick } => {
            let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let paper_values: makrl_runner::PaperValues = match std::fs::read_to_string(&paper)
                .map_err(|e| e.to_string())
                .and_then(|t| toml::from_str(&t).map_err(|e| e.to_string()))
            {
                Ok(v) => v,
                Err(e) => {
                    eprintln!("error: {}: {e}", paper.display());
                    return ExitCode::from(2);
                }
            };
            let mut envs = Vec::new();
            let start = std::time::Instant::now();
            for path in &scenarios {
                let s = match Scenario::load(path) {
                    Ok(s) if quick => s.quick(),
                    Ok(s) => s,
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(2);
                    }
                };
                match run_experiment(&s, &RunOptions { out: out.clone(), jobs }) {
                    Ok((results, computed)) => {
                        eprintln!(
                            "{}: {} repeats ({computed} computed) after {:.1} s",
                            s.name,
                            results.len(),
                            start.elapsed().as_secs_f64()
                        );
                        envs.push((s.name.clone(), results));
                    }
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::FAILURE;
                    }
                }
            }
            let (md, csv) = makrl_runner::paper_tables(&envs, &paper_values);
            let write = |name: &str, text: &str| -> Result<(), String> {
                std::fs::create_dir_all(&tables).map_err(|e| format!("{}: {e}", tables.display()))?;
                let path = tables.join(name);
                let tmp = tables.join(format!("{name}.tmp"));
                std::fs::write(&tmp, text)
                    .and_then(|_| std::fs::rename(&tmp, &path))
                    .map_err(|e| format!("{}: {e}", path.display()))
            };
            if let Err(e) = write("tables.md", &md).and_then(|_| write("tables.csv", &csv)) {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
            eprintln!(
                "wrote {}/tables.md and tables.csv in {:.1} s with {jobs} jobs",
                tables.display(),
                start.elapsed().as_secs_f64()
            );
            ExitCode::SUCCESS
        }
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
