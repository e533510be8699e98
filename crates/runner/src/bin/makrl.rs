//! The `makrl` command line: `run`, `tables`, `suite`, `aggregate`, `validate`, `evaluate` and
//! `render`.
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
    PaperValues, Progress, RepeatResult, RunOptions, RunnerError, Scenario, Shard, collect_results, paper_report,
    paper_tables, run_experiment, run_experiments, summary_markdown, work_list, write_atomic, write_figures,
    write_learning_curves,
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
    /// Output folder for the per-repeat results (default: `results`, with `--quick`
    /// `target/quick/results`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker threads (default: all cores); results do not depend on it.
    #[arg(long)]
    jobs: Option<usize>,
    /// A smoke run: at most 5 + 5 episodes, 2 repeats, a 50-step cap. Its outputs go under
    /// `target/quick/` unless told otherwise, and never over a full run's.
    #[arg(long)]
    quick: bool,
    /// Run only shard i of n (1-based, e.g. `--shard $SLURM_ARRAY_TASK_ID/8`); merge the shards'
    /// folders with `makrl aggregate`.
    #[arg(long)]
    shard: Option<String>,
    /// Save each computed repeat's agents, as training left them, beside its result
    /// (`repeat_<r>.agents`; `makrl evaluate` and `makrl render --agents` read them).
    #[arg(long)]
    save_agents: bool,
    /// With `--save-agents`, also save them every K training episodes
    /// (`repeat_<r>.episode_<k>.agents`).
    #[arg(long, value_name = "K", requires = "save_agents")]
    save_every: Option<usize>,
    /// Write TensorBoard scalars of each computed repeat under
    /// `<DIR>/<scenario>/<algorithm>/repeat_<r>/` (`tensorboard --logdir DIR`); a `--quick`
    /// run's under `<DIR>/quick/`, never over a full run's.
    #[arg(long, value_name = "DIR")]
    tensorboard: Option<PathBuf>,
}

/// Where tables and figures go.
#[derive(Args)]
struct TableArgs {
    /// Where the tables, the report and the figures go (`<dir>/tables.md`, `tables.csv`,
    /// `report.md`, `figures/`; default: `docs/results`, with `--quick` `target/quick/tables`).
    #[arg(long)]
    tables: Option<PathBuf>,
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
        #[arg(required = true)]
        scenarios: Vec<PathBuf>,
        #[command(flatten)]
        run: RunArgs,
        #[command(flatten)]
        tables: TableArgs,
    },
    /// Run the benchmark suite's files (one per task, `configs/suite/`) and write the suite
    /// page (`<tables>/suite.md`: IQM with bootstrap intervals per task and across tasks,
    /// optimality gap, probability of improvement, performance profiles, sample-efficiency
    /// curves). With `--shard`, only run the slice.
    Suite {
        /// The suite's scenario files (one per task).
        #[arg(required = true)]
        scenarios: Vec<PathBuf>,
        #[command(flatten)]
        run: RunArgs,
        #[command(flatten)]
        tables: TableArgs,
    },
    /// Merge the result folders of sharded runs into `--out` and write the tables and figures,
    /// exactly as one unsharded `tables` (or, with `--suite`, `suite`) run would.
    Aggregate {
        /// The shards' result folders.
        dirs: Vec<PathBuf>,
        /// The scenario files that were run (in table order).
        #[arg(long = "scenario", required = true)]
        scenarios: Vec<PathBuf>,
        /// The merged result folder (default: `results`, with `--quick` `target/quick/results`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Aggregate the `--quick` form of the scenarios.
        #[arg(long)]
        quick: bool,
        /// The scenarios are a benchmark suite: write the suite page instead of the paper's tables.
        #[arg(long)]
        suite: bool,
        #[command(flatten)]
        tables: TableArgs,
    },
    /// Equal-budget tuning (`configs/suite/tuning.toml`): every family's trials drawn by the
    /// same seeded random search and run through the same successive-halving schedule on the
    /// tuning seeds; writes `<tables>/tuning.md`, `tuned_rows.toml` and the best-so-far figure,
    /// and `<out>/tuning.json`. Finished repeats are resumed. With `--shard`, runs only that
    /// shard's part of the first unfinished rung (copy the shards' folders into one, then run
    /// again).
    Tune {
        /// The tuning file.
        tuning: PathBuf,
        /// Output folder of the trials' results (default: `results-tuning`, with `--quick`
        /// `target/quick/tuning`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (default: all cores); results do not depend on it.
        #[arg(long)]
        jobs: Option<usize>,
        /// A smoke run: two trials a family, rungs of at most 3 episodes, 2 seeds, a 50-step cap.
        #[arg(long)]
        quick: bool,
        /// Run only shard i of n of the first unfinished rung.
        #[arg(long)]
        shard: Option<String>,
        /// Where the page and the rows go (default: `docs/results`, with `--quick`
        /// `target/quick/tables`).
        #[arg(long)]
        tables: Option<PathBuf>,
        /// Do not draw the figure.
        #[arg(long)]
        no_figures: bool,
    },
    /// Cross-play of a finished suite (run with `--save-agents`): on every task with two teams,
    /// each row's adversaries against each row's good agents under the same seed index, from
    /// the saved agents, no training. Writes `<results>/<task>/crossplay.json` and the suite
    /// page with cross-play scores for the competitive teams, the matrices and their heatmaps.
    Crossplay {
        /// The suite's scenario files (one per task).
        #[arg(required = true)]
        scenarios: Vec<PathBuf>,
        /// The finished suite's results folder (default: `results`, with `--quick`
        /// `target/quick/results`).
        #[arg(long)]
        results: Option<PathBuf>,
        /// Greedy episodes per pairing (paired starting states).
        #[arg(long, default_value_t = 20)]
        episodes: usize,
        /// Worker threads (default: all cores); results do not depend on it.
        #[arg(long)]
        jobs: Option<usize>,
        /// Use the `--quick` form of the scenarios.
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
    /// Run greedy episodes of saved agents (`run --save-agents`) on a scenario file's
    /// environment and print their statistics per agent.
    Evaluate {
        /// The scenario file (its environment is used; it need not be the training one, but its
        /// agents must have the same observation lengths and action counts).
        scenario: PathBuf,
        /// The agents file.
        #[arg(long)]
        agents: PathBuf,
        /// Greedy episodes to run.
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// Seed of the first reset (the file's `evaluation_seed` with the protocol's
        /// `eval_episodes` reproduces the repeat's last learning-curve point).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Use the `--quick` form of the scenario.
        #[arg(long)]
        quick: bool,
        /// Print the statistics and every episode's record as JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Write SVG frames, or with `--gif` an animated GIF, of one episode of one repeat
    /// (training episodes first, then test), replayed from its seed; or with `--agents`, of
    /// one greedy episode of saved agents, without any training.
    Render {
        /// The scenario file.
        scenario: PathBuf,
        /// The episode (0-based, over training then test episodes; with `--agents`, over the
        /// greedy episodes from `--seed`, default 0).
        #[arg(long)]
        episode: Option<usize>,
        /// Render this saved agents file's greedy policy instead of replaying a repeat.
        #[arg(long, conflicts_with_all = ["algorithm", "repeat"])]
        agents: Option<PathBuf>,
        /// With `--agents`: the seed of the first reset.
        #[arg(long, default_value_t = 0, requires = "agents")]
        seed: u64,
        /// The algorithm (default: the first in the file).
        #[arg(long)]
        algorithm: Option<String>,
        /// The repeat (default 0).
        #[arg(long)]
        repeat: Option<usize>,
        /// Output folder for the SVG frames or, with `--gif`, the GIF.
        #[arg(long, default_value = "frames")]
        out: PathBuf,
        /// Use the `--quick` form of the scenario.
        #[arg(long)]
        quick: bool,
        /// Write `<out>/episode_<episode>.gif` (mpe2's look, 10 frames per second) instead of
        /// SVG frames.
        #[arg(long)]
        gif: bool,
        /// Width and height of the GIF in pixels.
        #[arg(long, default_value_t = 480)]
        size: u16,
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
            RunnerError::Config { .. }
            | RunnerError::Argument { .. }
            | RunnerError::Incomplete { .. }
            | RunnerError::Agents { .. } => 2,
            _ => 1,
        };
        Self { code, message: named_as_flag(e).to_string() }
    }
}

/// The library names a bad argument as its callers' field or parameter (`save_every`, as the
/// Python binding's keyword is); the CLI names it as its flag (`--save-every`). Flags and
/// positional arguments (`<dirs>`) named by the CLI itself stay as they are.
fn named_as_flag(e: RunnerError) -> RunnerError {
    let is_field = |name: &str| !name.is_empty() && name.bytes().all(|b| b.is_ascii_lowercase() || b == b'_');
    match e {
        RunnerError::Argument { argument, message } if is_field(&argument) => {
            RunnerError::Argument { argument: format!("--{}", argument.replace('_', "-")), message }
        }
        other => other,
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
    let shard = run.shard.as_deref().map(Shard::parse).transpose()?;
    let opts = RunOptions {
        out: results_dir(run.out.as_ref(), run.quick),
        jobs,
        shard,
        progress: Some(progress),
        save_agents: run.save_agents,
        save_every: run.save_every,
        tensorboard: run.tensorboard.clone(),
    };
    opts.check()?;
    Ok(opts)
}

/// Where results go: as given, else `results` (a smoke run: `target/quick/results`).
fn results_dir(given: Option<&PathBuf>, quick: bool) -> PathBuf {
    given.cloned().unwrap_or_else(|| PathBuf::from(if quick { "target/quick/results" } else { "results" }))
}

/// Where tables, reports and figures go: as given, else `docs/results` (a smoke run:
/// `target/quick/tables`).
fn tables_dir(given: Option<&PathBuf>, quick: bool) -> PathBuf {
    given.cloned().unwrap_or_else(|| PathBuf::from(if quick { "target/quick/tables" } else { "docs/results" }))
}

/// Refuse, before any work, a full run or merge that would write its pages into the default
/// `docs/results` from scenario files outside `./configs/` (of the working directory, against
/// which the default folder is resolved too): that folder holds the published
/// pages of the repository's own files, and a run of scratch copies elsewhere would replace
/// them with pages of other results. With `--tables` any folder may be written.
fn guard_default_tables(scenarios: &[PathBuf], tables: &TableArgs, quick: bool) -> Result<(), Failure> {
    if quick || tables.tables.is_some() {
        return Ok(());
    }
    let configs = std::fs::canonicalize("configs").ok();
    for path in scenarios {
        let inside = match (&configs, std::fs::canonicalize(path)) {
            (Some(configs), Ok(path)) => path.starts_with(configs),
            _ => false,
        };
        if !inside {
            return Err(Failure {
                code: 2,
                message: format!(
                    "{}: the default `--tables` folder, {}, holds the pages of the scenario files in ./configs/; give `--tables DIR` for files elsewhere",
                    path.display(),
                    tables_dir(None, false).display()
                ),
            });
        }
    }
    Ok(())
}

/// The first line of every page a smoke run writes; a smoke run only writes over such pages.
const QUICK_MARK: &str = "<!-- makrl --quick smoke run: not a result -->";

/// Refuse to let a smoke run write `page` over a full run's page.
fn guard_page(page: &Path, quick: bool) -> Result<(), Failure> {
    if !quick {
        return Ok(());
    }
    match std::fs::read_to_string(page) {
        Ok(text) if !text.starts_with(QUICK_MARK) => Err(Failure {
            code: 2,
            message: format!(
                "{} holds a full run's output; a --quick smoke run never writes over one (give it another --tables)",
                page.display()
            ),
        }),
        _ => Ok(()),
    }
}

/// What a run's pages are: the paper's tables and report, or a benchmark suite's page.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Pages {
    Paper,
    Suite,
}

/// The pages (tables, report or suite page), and their figures, of `envs` under the tables folder.
fn write_outputs(
    envs: &[(String, Vec<RepeatResult>)],
    scenarios: &[Scenario],
    results: &Path,
    args: &TableArgs,
    quick: bool,
    pages: Pages,
    reporter: &Reporter,
) -> Result<(), Failure> {
    let dir = tables_dir(args.tables.as_ref(), quick);
    let mark = |text: String| if quick { format!("{QUICK_MARK}\n{text}") } else { text };
    let crossplay: Vec<makrl_runner::CrossPlay> = match pages {
        Pages::Suite => scenarios
            .iter()
            .filter_map(|s| makrl_runner::stored_crossplay(s, results).transpose())
            .collect::<Result<Vec<_>, _>>()?,
        Pages::Paper => Vec::new(),
    };
    let files: Vec<(PathBuf, String)> = match pages {
        Pages::Paper => {
            let text = std::fs::read_to_string(&args.paper)
                .map_err(|e| Failure { code: 2, message: format!("{}: {e}", args.paper.display()) })?;
            let paper: PaperValues = toml::from_str(&text)
                .map_err(|e| Failure { code: 2, message: format!("{}: {e}", args.paper.display()) })?;
            let (md, csv) = paper_tables(envs, &paper);
            let report = paper_report(envs, scenarios, &paper);
            vec![
                (dir.join("tables.md"), mark(md)),
                (dir.join("tables.csv"), csv),
                (dir.join("report.md"), mark(report)),
            ]
        }
        Pages::Suite => {
            if !crossplay.is_empty() {
                let tasks: Vec<&str> = crossplay.iter().map(|c| c.task.as_str()).collect();
                reporter.log(&format!("cross-play of {} from {}", tasks.join(", "), results.display()));
            }
            vec![(dir.join("suite.md"), mark(makrl_runner::suite_page_with(envs, scenarios, &crossplay)?))]
        }
    };
    // every page is checked before any is written
    for (path, _) in &files {
        if path.extension().is_some_and(|e| e == "md") {
            guard_page(path, quick)?;
        }
    }
    if quick && pages == Pages::Paper {
        guard_page(&dir.join("tables.md"), quick)?;
    }
    for (path, text) in &files {
        write_atomic(path, text.as_bytes())?;
        reporter.log(&format!("wrote {}", path.display()));
    }
    if !args.no_figures {
        let figures = dir.join(if pages == Pages::Suite { "suite-figures" } else { "figures" });
        let mut written = Vec::new();
        match pages {
            Pages::Paper => {
                written.extend(write_figures(envs, &figures)?);
                written.extend(write_learning_curves(envs, &figures)?);
            }
            // the suite's learning curves (default rows and `_all`) are among its figures
            Pages::Suite => {
                written.extend(makrl_runner::write_suite_figures_with(envs, scenarios, &crossplay, &figures)?);
                written.extend(makrl_runner::write_crossplay_figures(&crossplay, &figures)?);
            }
        }
        reporter.log(&format!("wrote {} figure files (PNG + SVG) to {}", written.len(), figures.display()));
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
                opts.out.display()
            ));
            warn_unsaved_agents(&opts, results.len() - computed, &reporter);
        }
        Command::Tables { scenarios, run, tables } => run_files(&scenarios, &run, &tables, Pages::Paper, &reporter)?,
        Command::Suite { scenarios, run, tables } => run_files(&scenarios, &run, &tables, Pages::Suite, &reporter)?,
        Command::Aggregate { dirs, scenarios, out, quick, suite, tables } => {
            if dirs.is_empty() {
                return Err(RunnerError::Argument {
                    argument: "<dirs>".into(),
                    message: "name the shards' result folders".into(),
                }
                .into());
            }
            guard_default_tables(&scenarios, &tables, quick)?;
            let out = results_dir(out.as_ref(), quick);
            let mut envs = Vec::new();
            let mut loaded = Vec::new();
            for path in &scenarios {
                loaded.push(load(path, quick)?);
            }
            // every scenario complete and verified before anything is merged
            for s in &loaded {
                makrl_runner::check_results(s, &dirs)?;
            }
            for s in &loaded {
                envs.push((s.name.clone(), collect_results(s, &dirs, &out)?));
            }
            reporter.log(&format!("merged {} folders into {}", dirs.len(), out.display()));
            write_outputs(
                &envs,
                &loaded,
                &out,
                &tables,
                quick,
                if suite { Pages::Suite } else { Pages::Paper },
                &reporter,
            )?;
        }
        Command::Crossplay { scenarios, results, episodes, jobs, quick, tables } => {
            guard_default_tables(&scenarios, &tables, quick)?;
            guard_page(&tables_dir(tables.tables.as_ref(), quick).join("suite.md"), quick)?;
            let results = results_dir(results.as_ref(), quick);
            let loaded = scenarios.iter().map(|p| load(p, quick)).collect::<Result<Vec<_>, _>>()?;
            for s in &loaded {
                makrl_runner::check_results(s, std::slice::from_ref(&results))?;
            }
            let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            for s in &loaded {
                let started = Instant::now();
                if let Some(cp) = makrl_runner::crossplay(s, &results, episodes, jobs)? {
                    let path = makrl_runner::crossplay_path(&results, &s.name);
                    let json = serde_json::to_vec_pretty(&cp)
                        .map_err(|e| Failure { code: 1, message: format!("cannot write the cross-play: {e}") })?;
                    write_atomic(&path, &json)?;
                    reporter.log(&format!(
                        "{}: {} pairings in {:.1} s, {}",
                        s.name,
                        cp.cells.len(),
                        started.elapsed().as_secs_f64(),
                        path.display()
                    ));
                }
            }
            // the finished results, read back (nothing is computed: every repeat is there)
            let opts = RunOptions::new(results.clone(), jobs);
            let mut envs = Vec::new();
            for (s, (rs, _)) in loaded.iter().zip(run_experiments(&loaded, &opts)?) {
                envs.push((s.name.clone(), rs));
            }
            write_outputs(&envs, &loaded, &results, &tables, quick, Pages::Suite, &reporter)?;
        }
        Command::Tune { tuning, out, jobs, quick, shard, tables, no_figures } => {
            // the default docs/results holds the pages of ./configs/'s tuning file only
            let table_args = TableArgs { tables: tables.clone(), paper: PathBuf::new(), no_figures };
            guard_default_tables(std::slice::from_ref(&tuning), &table_args, quick)?;
            let t = makrl_runner::Tuning::load(&tuning)?;
            let t = if quick { t.quick() } else { t };
            let dir = tables_dir(tables.as_ref(), quick);
            let page = dir.join("tuning.md");
            guard_page(&page, quick)?;
            let run = RunArgs {
                out: Some(
                    out.unwrap_or_else(|| PathBuf::from(if quick { "target/quick/tuning" } else { "results-tuning" })),
                ),
                jobs,
                quick,
                shard,
                save_agents: false,
                save_every: None,
                tensorboard: None,
            };
            let opts = options(&run, &reporter)?;
            let Some(outcome) = makrl_runner::run_tuning(&t, &opts)? else {
                reporter.log(&format!(
                    "shard done in {}; copy every shard's folder into one and run `makrl tune` on it again",
                    opts.out.display()
                ));
                return Ok(());
            };
            let mark = |text: String| if quick { format!("{QUICK_MARK}\n{text}") } else { text };
            write_atomic(&page, mark(makrl_runner::tuning_page(&t, &outcome)).as_bytes())?;
            let rows = dir.join("tuned_rows.toml");
            write_atomic(&rows, makrl_runner::tuned_rows_toml(&t, &outcome).as_bytes())?;
            reporter.log(&format!("wrote {} and {}", page.display(), rows.display()));
            if !no_figures {
                let written = makrl_runner::write_tuning_figure(&outcome, &dir.join("tuning-figures"))?;
                reporter.log(&format!("wrote {} figure files", written.len()));
            }
            for (family, trial) in &outcome.chosen {
                println!("{family}: {trial}");
            }
            reporter.log(&format!("finished in {:.1} s", reporter.start.elapsed().as_secs_f64()));
        }
        Command::Evaluate { scenario, agents, episodes, seed, quick, json } => {
            let s = load(&scenario, quick)?;
            let evaluation = makrl_runner::evaluate_agents(&s, &agents, episodes, seed)?;
            if json {
                let text = serde_json::to_string_pretty(&evaluation)
                    .map_err(|e| Failure { code: 1, message: format!("cannot write the evaluation: {e}") })?;
                println!("{text}");
            } else {
                print!("{}", evaluation.markdown());
            }
        }
        Command::Render { scenario, episode, agents, seed, algorithm, repeat, out, quick, gif, size } => {
            let s = load(&scenario, quick)?;
            if gif {
                // refused before the episode is computed
                makrl_runner::check_gif_size(size)?;
            }
            let episode = match (&agents, episode) {
                (Some(_), e) => e.unwrap_or(0),
                (None, Some(e)) => e,
                (None, None) => {
                    return Err(RunnerError::Argument {
                        argument: "--episode".into(),
                        message: "name the episode to render (or render saved agents with --agents)".into(),
                    }
                    .into());
                }
            };
            enum Drawn {
                Gif(Vec<u8>),
                Svg(Vec<String>),
            }
            let drawn = match agents {
                Some(agents) => {
                    let (env, frames) = makrl_runner::agents_episode_states(&s, &agents, seed, episode)?;
                    if gif {
                        Drawn::Gif(makrl_runner::frames_gif(&env, &frames, size)?)
                    } else {
                        let file = agents.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                        let caption = format!("{} · {file} · greedy episode {episode} from seed {seed}", s.name);
                        Drawn::Svg(makrl_runner::frames_svg(&env, &frames, &caption))
                    }
                }
                None => {
                    let algorithm = match algorithm {
                        Some(a) => a,
                        None => s.file.algorithms.keys().next().cloned().unwrap_or_default(),
                    };
                    let repeat = repeat.unwrap_or(0);
                    if gif {
                        Drawn::Gif(makrl_runner::render_episode_gif(&s, &algorithm, repeat, episode, size)?)
                    } else {
                        Drawn::Svg(makrl_runner::render_episode(&s, &algorithm, repeat, episode)?)
                    }
                }
            };
            let svgs = match drawn {
                Drawn::Gif(bytes) => {
                    let path = out.join(format!("episode_{episode}.gif"));
                    write_atomic(&path, &bytes)?;
                    reporter.log(&format!("wrote {} ({} bytes)", path.display(), bytes.len()));
                    return Ok(());
                }
                Drawn::Svg(svgs) => svgs,
            };
            for (k, svg) in svgs.iter().enumerate() {
                write_atomic(&out.join(format!("frame_{k:04}.svg")), svg.as_bytes())?;
            }
            let stale = remove_frames_from(&out, svgs.len())?;
            reporter.log(&format!(
                "wrote {} SVG frames of episode {episode} to {}{}",
                svgs.len(),
                out.display(),
                if stale > 0 {
                    format!(" (and removed {stale} frames of a longer episode drawn there before)")
                } else {
                    String::new()
                }
            ));
        }
    }
    Ok(())
}

/// Say that `--save-agents` saved nothing for the `resumed` repeats: they were read from
/// their results, not trained again.
fn warn_unsaved_agents(opts: &RunOptions, resumed: usize, reporter: &Reporter) {
    if let Some(note) = opts.unsaved_agents_note(resumed) {
        reporter.log(&format!("note: {note}"));
    }
}

/// Remove the files `frame_<k>.svg` of `dir` with `k ≥ first`: the frames of a longer episode
/// rendered there before, which would otherwise follow this episode's. Returns how many.
fn remove_frames_from(dir: &Path, first: usize) -> Result<usize, Failure> {
    let io = |source| RunnerError::Io { path: dir.to_path_buf(), source };
    let mut removed = 0;
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let index = name.strip_prefix("frame_").and_then(|n| n.strip_suffix(".svg"));
        if let Some(k) = index.filter(|k| k.bytes().all(|b| b.is_ascii_digit())).and_then(|k| k.parse::<usize>().ok())
            && k >= first
        {
            std::fs::remove_file(&path).map_err(|source| RunnerError::Io { path: path.clone(), source })?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// `tables` and `suite`: run every file in one pool, then write the pages (not for a shard).
fn run_files(
    scenarios: &[PathBuf],
    run: &RunArgs,
    tables: &TableArgs,
    pages: Pages,
    reporter: &Reporter,
) -> Result<(), Failure> {
    let loaded = scenarios.iter().map(|p| load(p, run.quick)).collect::<Result<Vec<_>, _>>()?;
    let opts = options(run, reporter)?;
    if opts.shard.is_none() {
        guard_default_tables(scenarios, tables, run.quick)?;
        // a smoke run refuses a full run's pages before any work starts
        let dir = tables_dir(tables.tables.as_ref(), run.quick);
        for page in ["tables.md", "report.md", "suite.md"] {
            guard_page(&dir.join(page), run.quick)?;
        }
    }
    let mut envs = Vec::new();
    for s in &loaded {
        reporter.plan(s, opts.shard);
    }
    // one pool for every file, so the cores stay busy across environments
    let mut resumed = 0;
    for (s, (results, computed)) in loaded.iter().zip(run_experiments(&loaded, &opts)?) {
        reporter.log(&format!("{}: {} repeats ({computed} computed)", s.name, results.len()));
        resumed += results.len() - computed;
        envs.push((s.name.clone(), results));
    }
    reporter.finish();
    warn_unsaved_agents(&opts, resumed, reporter);
    match opts.shard {
        Some(sh) => reporter.log(&format!(
            "shard {}/{} done in {}; merge all shards with `makrl aggregate`",
            sh.index,
            sh.count,
            opts.out.display()
        )),
        None => write_outputs(&envs, &loaded, &opts.out, tables, run.quick, pages, reporter)?,
    }
    reporter.log(&format!("finished in {:.1} s with {} jobs", reporter.start.elapsed().as_secs_f64(), opts.jobs));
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
