//! The `makrl` command line: `run`, `tables`, `aggregate`, `validate` and `render`.
//!
//! Exit codes: 0 success, 1 a run failed, 2 bad input (a scenario file, an argument).

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use makrl_runner::{
    PaperValues, Progress, RepeatResult, RunOptions, RunnerError, Scenario, Shard, collect_results, paper_tables,
    run_experiment, run_experiments, summary_markdown, work_list, write_atomic, write_figures,
};

#[derive(Parser)]
#[command(name = "makrl", about = "Kalman-filter multi-agent RL experiments from TOML scenario files")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Options shared by the commands that run experiments.
#[derive(Args)]
struct RunArgs {
    /// Output folder for the per-repeat results.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Worker threads (default: all cores); results do not depend on it.
    #[arg(long)]
    jobs: Option<usize>,
    /// A smoke run: at most 5 + 5 episodes, 2 repeats, a 50-step cap.
    #[arg(long)]
    quick: bool,
    /// Run only shard i of n (1-based, e.g. `--shard $SLURM_ARRAY_TASK_ID/8`); merge the shards'
    /// folders with `makrl aggregate`.
    #[arg(long)]
    shard: Option<String>,
}

/// Where tables and figures go.
#[derive(Args)]
struct TableArgs {
    /// Where the tables go (`<dir>/tables.md`, `<dir>/tables.csv`, figures in `<dir>/figures/`).
    #[arg(long, default_value = "docs/results")]
    tables: PathBuf,
    /// The paper's values.
    #[arg(long, default_value = "configs/paper_values.toml")]
    paper: PathBuf,
    /// Do not draw the figures.
    #[arg(long)]
    no_figures: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Run every algorithm and repeat of a scenario file (finished repeats are resumed).
    Run {
        /// The scenario file.
        scenario: PathBuf,
        #[command(flatten)]
        run: RunArgs,
    },
    /// Run several scenario files and write Tables 1–3 (markdown and CSV) beside the paper's,
    /// and the per-episode figures. With `--shard`, only run the slice (no tables).
    Tables {
        /// The scenario files (one per environment).
        scenarios: Vec<PathBuf>,
        #[command(flatten)]
        run: RunArgs,
        #[command(flatten)]
        tables: TableArgs,
    },
    /// Merge the result folders of sharded runs into `--out` and write the tables and figures,
    /// exactly as one unsharded `tables` run would.
    Aggregate {
        /// The shards' result folders.
        dirs: Vec<PathBuf>,
        /// The scenario files that were run (in table order).
        #[arg(long = "scenario", required = true)]
        scenarios: Vec<PathBuf>,
        /// The merged result folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Aggregate the `--quick` form of the scenarios.
        #[arg(long)]
        quick: bool,
        #[command(flatten)]
        tables: TableArgs,
    },
    /// Check a scenario file and exit.
    Validate {
        /// The scenario file.
        scenario: PathBuf,
    },
    /// Write SVG frames of one episode of one repeat (training episodes first, then test).
    Render {
        /// The scenario file.
        scenario: PathBuf,
        /// The episode (0-based, over training then test episodes).
        #[arg(long)]
        episode: usize,
        /// The algorithm (default: the first in the file).
        #[arg(long)]
        algorithm: Option<String>,
        /// The repeat.
        #[arg(long, default_value_t = 0)]
        repeat: usize,
        /// Output folder for the frames.
        #[arg(long, default_value = "frames")]
        out: PathBuf,
        /// Use the `--quick` form of the scenario.
        #[arg(long)]
        quick: bool,
    },
}

/// A failure and its exit code.
struct Failure {
    code: u8,
    message: String,
}

impl From<RunnerError> for Failure {
    fn from(e: RunnerError) -> Self {
        let code = match e {
            RunnerError::Config { .. } | RunnerError::Argument { .. } | RunnerError::Incomplete { .. } => 2,
            _ => 1,
        };
        Self { code, message: e.to_string() }
    }
}

/// The bars, by (scenario, algorithm).
type Bars = Mutex<BTreeMap<(String, String), ProgressBar>>;

/// Progress: one bar per algorithm with its ETA on a terminal, plain log lines otherwise.
struct Reporter {
    start: Instant,
    bars: Option<(MultiProgress, Bars)>,
}

impl Reporter {
    fn new() -> Self {
        let bars = std::io::stderr()
            .is_terminal()
            .then(|| (MultiProgress::with_draw_target(ProgressDrawTarget::stderr()), Mutex::new(BTreeMap::new())));
        Self { start: Instant::now(), bars }
    }

    /// Create the bars of a scenario's work items (of this shard).
    fn plan(&self, scenario: &Scenario, shard: Option<Shard>) {
        let Some((multi, bars)) = &self.bars else { return };
        let p = &scenario.file.protocol;
        let episodes = (p.train_episodes + p.test_episodes) as u64;
        let mut per_algorithm: BTreeMap<String, u64> = BTreeMap::new();
        for (k, (a, _)) in work_list(scenario).into_iter().enumerate() {
            if shard.is_none_or(|s| s.owns(k)) {
                *per_algorithm.entry(a).or_default() += episodes;
            }
        }
        let style = ProgressStyle::with_template("{prefix:>40} [{bar:30}] {pos}/{len} episodes, ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
        let mut map = bars.lock().unwrap_or_else(|p| p.into_inner());
        for (a, len) in per_algorithm {
            let bar = multi.add(ProgressBar::new(len).with_style(style.clone()));
            bar.set_prefix(format!("{}/{a}", scenario.name));
            map.insert((scenario.name.clone(), a), bar);
        }
    }

    fn bar(&self, scenario: &str, algorithm: &str) -> Option<ProgressBar> {
        let (_, bars) = self.bars.as_ref()?;
        bars.lock().unwrap_or_else(|p| p.into_inner()).get(&(scenario.to_string(), algorithm.to_string())).cloned()
    }

    fn log(&self, line: &str) {
        match &self.bars {
            Some((multi, _)) => {
                let _ = multi.println(line);
            }
            None => eprintln!("[{:7.1} s] {line}", self.start.elapsed().as_secs_f64()),
        }
    }

    fn finish(&self) {
        if let Some((multi, bars)) = &self.bars {
            for bar in bars.lock().unwrap_or_else(|p| p.into_inner()).values() {
                bar.finish();
            }
            let _ = multi.clear();
        }
    }
}

impl Progress for Reporter {
    fn repeat_started(&self, scenario: &str, algorithm: &str, repeat: usize, episodes: usize, resumed: bool) {
        if resumed {
            match self.bar(scenario, algorithm) {
                Some(bar) => bar.inc(episodes as u64),
                None => self.log(&format!("{scenario}/{algorithm} repeat {repeat}: finished earlier, resumed")),
            }
        }
    }

    fn episode_done(&self, scenario: &str, algorithm: &str, _repeat: usize, _done: usize) {
        if let Some(bar) = self.bar(scenario, algorithm) {
            bar.inc(1);
        }
    }

    fn repeat_finished(&self, scenario: &str, algorithm: &str, repeat: usize, seconds: f64) {
        if self.bars.is_none() {
            self.log(&format!("{scenario}/{algorithm} repeat {repeat}: done in {seconds:.1} s"));
        }
    }
}

fn load(path: &Path, quick: bool) -> Result<Scenario, Failure> {
    let s = Scenario::load(path)?;
    Ok(if quick { s.quick() } else { s })
}

fn options<'a>(run: &RunArgs, progress: &'a Reporter) -> Result<RunOptions<'a>, Failure> {
    let jobs = run.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        return Err(RunnerError::Argument { argument: "--jobs".into(), message: "must be at least 1".into() }.into());
    }
    let shard = run.shard.as_deref().map(Shard::parse).transpose()?;
    Ok(RunOptions { out: run.out.clone(), jobs, shard, progress: Some(progress) })
}

/// Tables (markdown, CSV) and figures of `envs` under `args.tables`.
fn write_outputs(envs: &[(String, Vec<RepeatResult>)], args: &TableArgs, reporter: &Reporter) -> Result<(), Failure> {
    let text = std::fs::read_to_string(&args.paper)
        .map_err(|e| Failure { code: 2, message: format!("{}: {e}", args.paper.display()) })?;
    let paper: PaperValues =
        toml::from_str(&text).map_err(|e| Failure { code: 2, message: format!("{}: {e}", args.paper.display()) })?;
    let (md, csv) = paper_tables(envs, &paper);
    write_atomic(&args.tables.join("tables.md"), md.as_bytes())?;
    write_atomic(&args.tables.join("tables.csv"), csv.as_bytes())?;
    reporter.log(&format!("wrote {0}/tables.md and {0}/tables.csv", args.tables.display()));
    if !args.no_figures {
        let files = write_figures(envs, &args.tables.join("figures"))?;
        reporter.log(&format!("wrote {} figure files (PNG + SVG) to {}/figures/", files.len(), args.tables.display()));
    }
    Ok(())
}

fn execute(command: Command) -> Result<(), Failure> {
    let reporter = Reporter::new();
    match command {
        Command::Validate { scenario } => {
            let s = Scenario::load(&scenario)?;
            println!(
                "{}: ok ({} algorithms, {} repeats)",
                scenario.display(),
                s.file.algorithms.len(),
                s.file.protocol.repeats
            );
        }
        Command::Run { scenario, run } => {
            let s = load(&scenario, run.quick)?;
            let opts = options(&run, &reporter)?;
            reporter.plan(&s, opts.shard);
            let (results, computed) = run_experiment(&s, &opts)?;
            reporter.finish();
            println!("{}", summary_markdown(&s.name, &results));
            reporter.log(&format!(
                "{} repeats ({computed} computed, {} resumed) with {} jobs; results in {}",
                results.len(),
                results.len() - computed,
                opts.jobs,
                run.out.display()
            ));
        }
        Command::Tables { scenarios, run, tables } => {
            let loaded = scenarios.iter().map(|p| load(p, run.quick)).collect::<Result<Vec<_>, _>>()?;
            let opts = options(&run, &reporter)?;
            let mut envs = Vec::new();
            for s in &loaded {
                reporter.plan(s, opts.shard);
            }
            // one pool for every file, so the cores stay busy across environments
            for (s, (results, computed)) in loaded.iter().zip(run_experiments(&loaded, &opts)?) {
                reporter.log(&format!("{}: {} repeats ({computed} computed)", s.name, results.len()));
                envs.push((s.name.clone(), results));
            }
            reporter.finish();
            match opts.shard {
                Some(sh) => reporter.log(&format!(
                    "shard {}/{} done in {}; merge all shards with `makrl aggregate`",
                    sh.index,
                    sh.count,
                    run.out.display()
                )),
                None => write_outputs(&envs, &tables, &reporter)?,
            }
            reporter.log(&format!(
                "finished in {:.1} s with {} jobs",
                reporter.start.elapsed().as_secs_f64(),
                opts.jobs
            ));
        }
        Command::Aggregate { dirs, scenarios, out, quick, tables } => {
            if dirs.is_empty() {
                return Err(RunnerError::Argument {
                    argument: "<dirs>".into(),
                    message: "name the shards' result folders".into(),
                }
                .into());
            }
            let mut envs = Vec::new();
            for path in &scenarios {
                let s = load(path, quick)?;
                envs.push((s.name.clone(), collect_results(&s, &dirs, &out)?));
            }
            reporter.log(&format!("merged {} folders into {}", dirs.len(), out.display()));
            write_outputs(&envs, &tables, &reporter)?;
        }
        Command::Render { scenario, episode, algorithm, repeat, out, quick } => {
            let s = load(&scenario, quick)?;
            let algorithm = match algorithm {
                Some(a) => a,
                None => s.file.algorithms.keys().next().cloned().unwrap_or_default(),
            };
            let frames = makrl_runner::render_episode(&s, &algorithm, repeat, episode)?;
            for (k, svg) in frames.iter().enumerate() {
                write_atomic(&out.join(format!("frame_{k:04}.svg")), svg.as_bytes())?;
            }
            reporter.log(&format!("wrote {} SVG frames of episode {episode} to {}", frames.len(), out.display()));
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match execute(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
