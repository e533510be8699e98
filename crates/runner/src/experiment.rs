//! Monte-Carlo repeats on rayon, atomic per-repeat results, resume, and the summary table.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

use serde::Serialize;

use crate::{LearnerKind, RepeatOutputs, RepeatResult, RunnerError, Scenario, run_repeat_with_outputs};

/// A deterministic slice of the work list for one job of a cluster array: shard `index` of
/// `count` (1-based, as `--shard i/n` and Slurm's array ids) takes every `count`-th work item
/// starting at item `index − 1`, so every shard gets a mix of algorithms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 1-based shard number.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Parse `i/n` with 1 ≤ i ≤ n.
    pub fn parse(text: &str) -> Result<Self, RunnerError> {
        let bad = |message: String| RunnerError::Argument { argument: "shard".into(), message };
        let (i, n) = text.split_once('/').ok_or_else(|| bad(format!("`{text}` is not of the form i/n (e.g. 1/4)")))?;
        let parse = |v: &str, what: &str| {
            v.trim().parse::<usize>().map_err(|_| bad(format!("{what} `{v}` in `{text}` is not a whole number")))
        };
        let (index, count) = (parse(i, "shard number")?, parse(n, "shard count")?);
        if count == 0 || index == 0 || index > count {
            return Err(bad(format!("`{text}`: the shard number must be between 1 and the shard count ({count})")));
        }
        Ok(Self { index, count })
    }

    /// Whether work item `k` belongs to this shard.
    pub fn owns(self, k: usize) -> bool {
        k % self.count == self.index - 1
    }
}

/// Receives progress events of a run (a progress bar, log lines). Results never depend on it.
pub trait Progress: Sync {
    /// A repeat starts (`episodes` in total) or is found finished (`resumed`).
    fn repeat_started(&self, scenario: &str, algorithm: &str, repeat: usize, episodes: usize, resumed: bool);
    /// A repeat finished an episode (`done` so far).
    fn episode_done(&self, scenario: &str, algorithm: &str, repeat: usize, done: usize);
    /// A repeat finished after `seconds` of wall time.
    fn repeat_finished(&self, scenario: &str, algorithm: &str, repeat: usize, seconds: f64);
}

/// How to run an experiment.
#[derive(Clone)]
pub struct RunOptions<'a> {
    /// Results go to `<out>/<scenario>/<algorithm>/repeat_<r>.json`.
    pub out: PathBuf,
    /// Worker threads (≥ 1); results do not depend on it.
    pub jobs: usize,
    /// Run only this slice of the work list.
    pub shard: Option<Shard>,
    /// Where progress goes.
    pub progress: Option<&'a dyn Progress>,
    /// Save each computed repeat's agents, as training left them, to
    /// `<out>/<scenario>/<algorithm>/repeat_<r>.agents`.
    pub save_agents: bool,
    /// With `save_agents`, also save them every this many training episodes
    /// ([`crate::checkpoint_path`]).
    pub save_every: Option<usize>,
    /// Write each computed repeat's TensorBoard scalars under
    /// `<dir>/<scenario>/<algorithm>/repeat_<r>/` (a `--quick` scenario's under
    /// `<dir>/quick/<scenario>/…`, [`QUICK_TENSORBOARD`]).
    pub tensorboard: Option<PathBuf>,
}

/// The folder, inside the TensorBoard directory, that a smoke run's event files go to: a
/// repeat's folder keeps one run's events, so a smoke run there would replace a full run's.
pub const QUICK_TENSORBOARD: &str = "quick";

/// The most worker threads a run takes (each repeat runs on one).
pub const MAX_JOBS: usize = 1024;

impl RunOptions<'_> {
    /// Refuse options that cannot mean what they say, naming the option: no or too many
    /// workers, a checkpoint interval of 0, or checkpoints without `save_agents`.
    pub fn check(&self) -> Result<(), RunnerError> {
        let refuse =
            |argument: &str, message: String| Err(RunnerError::Argument { argument: argument.into(), message });
        if self.jobs == 0 || self.jobs > MAX_JOBS {
            return refuse("jobs", format!("{} worker threads: between 1 and {MAX_JOBS}", self.jobs));
        }
        match self.save_every {
            Some(0) => refuse("save_every", "must be at least 1".into()),
            Some(_) if !self.save_agents => {
                refuse("save_every", "saves checkpoints of agents: it needs save_agents on".into())
            }
            _ => Ok(()),
        }
    }

    /// All work, `jobs` threads, no progress reports.
    pub fn new(out: impl Into<PathBuf>, jobs: usize) -> Self {
        Self {
            out: out.into(),
            jobs,
            shard: None,
            progress: None,
            save_agents: false,
            save_every: None,
            tensorboard: None,
        }
    }

    /// What to tell the user when a run that saves agents resumed `resumed` repeats from their
    /// finished results: those were read, not trained again, so no agents were saved for them.
    /// `None` when there is nothing to say.
    pub fn unsaved_agents_note(&self, resumed: usize) -> Option<String> {
        (self.save_agents && resumed > 0).then(|| {
            format!(
                "{resumed} repeats were resumed from their finished results, so no agents were saved for them \
                 (remove their repeat_*.json files to train and save them)"
            )
        })
    }
}

fn result_path(out: &Path, scenario: &str, algorithm: &str, repeat: usize) -> PathBuf {
    out.join(scenario).join(algorithm).join(format!("repeat_{repeat:03}.json"))
}

/// A repeat's file beside its result: `repeat_<r>.<suffix>`.
fn beside_result(out: &Path, scenario: &str, algorithm: &str, repeat: usize, suffix: &str) -> PathBuf {
    out.join(scenario).join(algorithm).join(format!("repeat_{repeat:03}.{suffix}"))
}

/// Write `bytes` to `path` atomically: a temporary file in the same folder, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunnerError> {
    use std::io::Write;
    replace_atomically(path, "tmp", |tmp| {
        let mut f = std::fs::OpenOptions::new().write(true).create_new(true).open(tmp)?;
        f.write_all(bytes)
    })
}

/// Replace `path` by what `fill` writes to a fresh temporary file beside it (named
/// `<path>.<pid>.<n>.<suffix>`, so that no other writer, thread or process, uses it), synced,
/// renamed over `path`, then the folder synced. On failure the temporary file is removed and
/// `path` is untouched. `fill` must create the file; [`write_atomic`] does so with
/// `create_new`, which refuses an existing file or a planted link rather than following it.
pub(crate) fn replace_atomically(
    path: &Path,
    suffix: &str,
    fill: impl FnOnce(&Path) -> std::io::Result<()>,
) -> Result<(), RunnerError> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let io = |source| RunnerError::Io { path: path.to_path_buf(), source };
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(dir) = dir {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".{}.{}.{suffix}", std::process::id(), NEXT.fetch_add(1, Ordering::Relaxed)));
    let tmp = PathBuf::from(tmp);
    let written = fill(&tmp).and_then(|()| std::fs::File::open(&tmp)?.sync_all());
    let renamed = written.and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = renamed {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    // the rename itself is durable once the folder is
    if let Some(dir) = dir {
        std::fs::File::open(dir).and_then(|d| d.sync_all()).map_err(io)?;
    }
    Ok(())
}

/// Create `dir` if needed and prove it writable: a probe file created (`create_new`) and
/// removed.
fn probe_writable(dir: &Path) -> Result<(), RunnerError> {
    let probe = dir.join(format!(".makrl-probe-{}", std::process::id()));
    let io = |source| RunnerError::Io { path: dir.to_path_buf(), source };
    std::fs::create_dir_all(dir).map_err(io)?;
    std::fs::OpenOptions::new().write(true).create_new(true).open(&probe).map_err(io)?;
    std::fs::remove_file(&probe).map_err(io)
}

/// An advisory lock on a results folder: the file `<out>/.makrl-run.lock` (or
/// `.makrl-run-shard-i-of-n.lock` for one shard, so that the shards of one run can share a
/// folder) holding the pid of the run that writes there. A second run on the same folder
/// gets a clear error at once; a lock left by a process that no longer runs is taken over.
/// Creating it also proves the folder writable before any work starts. Removed on drop.
struct RunLock {
    path: PathBuf,
}

impl RunLock {
    fn acquire(out: &Path, shard: Option<Shard>) -> Result<Self, RunnerError> {
        let name = match shard {
            Some(s) => format!(".makrl-run-shard-{}-of-{}.lock", s.index, s.count),
            None => ".makrl-run.lock".into(),
        };
        let path = out.join(name);
        let io = |source| RunnerError::Io { path: path.clone(), source };
        std::fs::create_dir_all(out).map_err(io)?;
        for _ in 0..2 {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    use std::io::Write;
                    writeln!(f, "{}", std::process::id()).map_err(io)?;
                    return Ok(Self { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&path).ok().and_then(|t| t.trim().parse::<u32>().ok());
                    if let Some(pid) = holder.filter(|pid| process_alive(*pid)) {
                        return Err(RunnerError::Argument {
                            argument: "out".into(),
                            message: format!(
                                "{} is being written by another makrl run (pid {pid}, lock {}); wait for it, or give this run another results folder",
                                out.display(),
                                path.display()
                            ),
                        });
                    }
                    // a stale lock: its run is gone
                    std::fs::remove_file(&path).map_err(io)?;
                }
                Err(e) => return Err(io(e)),
            }
        }
        Err(io(std::io::Error::other("could not take the run lock")))
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Whether a process with this pid runs (Linux: `/proc/<pid>`; elsewhere every holder counts
/// as running, so a stale lock must be removed by hand).
fn process_alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") { Path::new(&format!("/proc/{pid}")).exists() } else { true }
}

/// What the result file at a work item's place holds.
enum Stored {
    /// No file: the repeat is to be computed.
    Missing,
    /// A result of this repeat with another config: recomputed (the config changed).
    OtherConfig,
    /// This repeat's result, verified.
    Finished(Box<RepeatResult>),
    /// A file that is not this repeat's result: damaged, edited or copied from elsewhere.
    Foreign(String),
}

/// Read and verify the result file `path` of (`scenario`, `algorithm`, `repeat`): decoded, its
/// checksum, its place and, when its config hash is the scenario's, everything the scenario
/// implies ([`crate::stored::check_result`]). A file that fails any check is `Foreign`, with
/// the field's path in the reason: a run refuses it (it is neither used nor overwritten) and
/// so does a merge, so that no page is written from it. Never panics, whatever the bytes.
fn load_stored(path: &Path, scenario: &Scenario, algorithm: &str, repeat: usize) -> Stored {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Stored::Missing,
        Err(e) => return Stored::Foreign(format!("cannot be read: {e}")),
    };
    let r: RepeatResult = match serde_json::from_slice(&bytes) {
        Ok(r) => r,
        Err(e) => return Stored::Foreign(format!("is not a result file (truncated or damaged?): {e}")),
    };
    if let Some(why) = r.mismatch(&scenario.name, algorithm, repeat, &r.config_hash) {
        return Stored::Foreign(why);
    }
    if r.config_hash != scenario.config_hash(algorithm) {
        return Stored::OtherConfig;
    }
    match crate::stored::check_result(&r, scenario, algorithm, repeat) {
        Ok(()) => Stored::Finished(Box::new(r)),
        Err(why) => Stored::Foreign(format!("does not fit its scenario: {why}")),
    }
}

/// The error for result files that are not what their place says, listed.
fn foreign_files(problems: &[(PathBuf, String)]) -> RunnerError {
    let list: Vec<String> = problems.iter().take(8).map(|(p, why)| format!("{}: {why}", p.display())).collect();
    RunnerError::Incomplete {
        message: format!(
            "{} result file(s) do not match their place and are neither used nor overwritten; remove them to recompute those repeats:\n  {}{}",
            problems.len(),
            list.join("\n  "),
            if problems.len() > 8 { "\n  …" } else { "" }
        ),
    }
}

/// Whether `path` holds a result of a full (not `--quick`) run, whatever its config.
fn holds_full_result(path: &Path) -> bool {
    #[derive(serde::Deserialize)]
    struct Marker {
        #[serde(default)]
        quick: bool,
        config_hash: String,
    }
    std::fs::read(path)
        .ok()
        .and_then(|bytes| serde_json::from_slice::<Marker>(&bytes).ok())
        .is_some_and(|m| !m.quick && !m.config_hash.is_empty())
}

/// The (algorithm, repeat) work items of a scenario in their canonical order.
pub fn work_list(scenario: &Scenario) -> Vec<(String, usize)> {
    scenario
        .file
        .algorithms
        .keys()
        .flat_map(|a| (0..scenario.file.protocol.repeats).map(move |r| (a.clone(), r)))
        .collect()
}

/// Run every (algorithm, repeat) of `scenario` (of `opts.shard`, if set) that has no finished
/// result with a matching config hash, `opts.jobs` at a time. Returns the results of the run's
/// work items in (algorithm, repeat) order and how many were computed (the rest were resumed).
pub fn run_experiment(scenario: &Scenario, opts: &RunOptions) -> Result<(Vec<RepeatResult>, usize), RunnerError> {
    let mut out = run_experiments(std::slice::from_ref(scenario), opts)?;
    Ok(out.pop().unwrap_or_default())
}

/// The expected cost rank of a learner: a Kalman learner's step costs O(L²) in its features, so
/// its repeats are the longest of a run (tens to hundreds of seconds, the networks' a few;
/// docs/benchmarks.md). They start first, so that the cores do not idle behind one late repeat.
fn cost_rank(kind: LearnerKind) -> u8 {
    match kind {
        LearnerKind::MakTd => 0,
        LearnerKind::MakSr => 1,
        LearnerKind::Dqn => 2,
        LearnerKind::Maddpg => 3,
        LearnerKind::Ddpg => 4,
        LearnerKind::Reference => 5,
    }
}

/// What one work item of [`run_experiments`] gives: its result and whether it was computed
/// (not resumed), nothing when it was not started after a failed write, or its error.
type Outcome = Result<Option<(RepeatResult, bool)>, RunnerError>;

/// [`run_experiment`] for several scenarios in one pool: all their work items are scheduled
/// together, the expensive learners first (results do not depend on the order). Returns, per
/// scenario, its results in (algorithm, repeat) order and how many were computed.
pub fn run_experiments(
    scenarios: &[Scenario],
    opts: &RunOptions,
) -> Result<Vec<(Vec<RepeatResult>, usize)>, RunnerError> {
    opts.check()?;
    // every scenario writes to `<out>/<name>/`: two files of one name would share a folder
    for (i, s) in scenarios.iter().enumerate() {
        if let Some(other) = scenarios[..i].iter().find(|o| o.name == s.name) {
            return Err(RunnerError::Config {
                path: s.path.clone(),
                line: None,
                key: None,
                message: format!(
                    "has the scenario name {:?} of {} (the file stem names the results folder); rename one",
                    s.name,
                    other.path.display()
                ),
            });
        }
    }
    // (scenario index, position in its canonical list, algorithm, repeat)
    let mut work: Vec<(usize, usize, String, usize)> = Vec::new();
    for (si, scenario) in scenarios.iter().enumerate() {
        for (k, (algorithm, repeat)) in work_list(scenario).into_iter().enumerate() {
            if opts.shard.is_none_or(|s| s.owns(k)) {
                work.push((si, k, algorithm, repeat));
            }
        }
    }
    let rank = |w: &(usize, usize, String, usize)| {
        scenarios[w.0].file.algorithms.get(&w.2).map_or(u8::MAX, |a| cost_rank(a.kind()))
    };
    work.sort_by_key(|w| (rank(w), w.0, w.1));
    // a smoke run never writes over a full run's result: checked before any work starts
    for (si, _, algorithm, repeat) in &work {
        let path = result_path(&opts.out, &scenarios[*si].name, algorithm, *repeat);
        if scenarios[*si].quick && holds_full_result(&path) {
            return Err(RunnerError::Argument {
                argument: "out".into(),
                message: format!(
                    "{} holds a full run's result; a quick smoke run never writes over one (give it another results folder)",
                    path.display()
                ),
            });
        }
    }
    // every stored result is verified before any work: a file that is not what its place says
    // is reported, never silently recomputed or counted
    let mut foreign = Vec::new();
    for (si, _, algorithm, repeat) in &work {
        let s = &scenarios[*si];
        let path = result_path(&opts.out, &s.name, algorithm, *repeat);
        if let Stored::Foreign(why) = load_stored(&path, s, algorithm, *repeat) {
            foreign.push((path, why));
        }
    }
    if !foreign.is_empty() {
        return Err(foreign_files(&foreign));
    }
    // one writer per results folder (and shard), and a writable folder, before any work
    let _lock = RunLock::acquire(&opts.out, opts.shard)?;
    // and every results folder this run writes to, before any work
    let mut folders: Vec<PathBuf> =
        work.iter().map(|(si, _, a, _)| opts.out.join(&scenarios[*si].name).join(a)).collect();
    folders.sort();
    folders.dedup();
    for folder in &folders {
        probe_writable(folder)?;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()
        .map_err(|e| RunnerError::Io { path: opts.out.clone(), source: std::io::Error::other(e.to_string()) })?;
    // after the first failed write no new repeat starts (the ones in flight finish and are
    // kept); the failure is reported once, as the run's error
    let write_failed = AtomicBool::new(false);
    let run_item = |(si, _, algorithm, repeat): &(usize, usize, String, usize)| -> Outcome {
        if write_failed.load(Ordering::Relaxed) {
            return Ok(None);
        }
        let scenario = &scenarios[*si];
        let p = &scenario.file.protocol;
        let episodes = p.train_episodes + p.test_episodes;
        let name = scenario.name.as_str();
        let path = result_path(&opts.out, name, algorithm, *repeat);
        // verified again when its turn comes: what is used is what was checked
        if let Stored::Finished(done) = load_stored(&path, scenario, algorithm, *repeat) {
            if let Some(pr) = opts.progress {
                pr.repeat_started(name, algorithm, *repeat, episodes, true);
            }
            return Ok(Some((*done, false)));
        }
        if let Some(pr) = opts.progress {
            pr.repeat_started(name, algorithm, *repeat, episodes, false);
        }
        let report = |k: usize| {
            if let Some(pr) = opts.progress {
                pr.episode_done(name, algorithm, *repeat, k + 1);
            }
        };
        let started = std::time::Instant::now();
        let metrics = beside_result(&opts.out, name, algorithm, *repeat, "metrics.jsonl");
        let agents = beside_result(&opts.out, name, algorithm, *repeat, "agents");
        // a smoke run's scalars go to `<dir>/quick/`, so that it never replaces a full run's
        let tensorboard = opts.tensorboard.as_ref().map(|d| {
            let d = if scenario.quick { d.join(QUICK_TENSORBOARD) } else { d.clone() };
            d.join(name).join(algorithm).join(format!("repeat_{repeat:03}"))
        });
        let outputs = RepeatOutputs {
            metrics: Some(&metrics),
            tensorboard: tensorboard.as_deref(),
            agents: opts.save_agents.then_some(agents.as_path()),
            save_every: opts.save_every,
        };
        let result = match run_repeat_with_outputs(scenario, algorithm, *repeat, &report, outputs) {
            Ok(r) => r,
            Err(e) => {
                // a metrics, TensorBoard or agents file that cannot be written stops the
                // run like a result that cannot be written
                if matches!(e, RunnerError::Io { .. }) {
                    write_failed.store(true, Ordering::Relaxed);
                }
                return Err(e);
            }
        };
        let json = serde_json::to_vec_pretty(&result)
            .map_err(|e| RunnerError::Io { path: path.clone(), source: std::io::Error::other(e.to_string()) })?;
        if let Err(e) = write_atomic(&path, &json) {
            write_failed.store(true, Ordering::Relaxed);
            return Err(e);
        }
        if let Some(pr) = opts.progress {
            pr.repeat_finished(name, algorithm, *repeat, started.elapsed().as_secs_f64());
        }
        Ok(Some((result, true)))
    };
    // every worker claims the next unstarted item in work order, so the expensive repeats
    // start first and no worker idles while items remain (a `par_iter` hands each worker a
    // contiguous half to run in sequence, and the worker done first then idled for most of
    // the run: docs/benchmarks.md)
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<Outcome>>> = work.iter().map(|_| Mutex::new(None)).collect();
    pool.install(|| {
        rayon::scope(|scope| {
            for _ in 0..pool.current_num_threads() {
                scope.spawn(|_| {
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(item) = work.get(i) else { break };
                        let outcome = run_item(item);
                        *slots[i].lock().unwrap_or_else(PoisonError::into_inner) = Some(outcome);
                    }
                });
            }
        });
    });
    let outcomes: Vec<Outcome> =
        slots.into_iter().map(|m| m.into_inner().unwrap_or_else(PoisonError::into_inner).unwrap_or(Ok(None))).collect();
    // back to each scenario's canonical (algorithm, repeat) order
    let mut placed: Vec<Vec<(usize, RepeatResult)>> = vec![Vec::new(); scenarios.len()];
    let mut computed = vec![0usize; scenarios.len()];
    let mut first_error = None;
    for ((si, k, _, _), o) in work.iter().zip(outcomes) {
        match o {
            Ok(Some((r, fresh))) => {
                computed[*si] += usize::from(fresh);
                placed[*si].push((*k, r));
            }
            // not started after a failed write
            Ok(None) => {}
            // the first error in work order: a failed write, or a repeat that failed
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    if let Some(e) = first_error {
        return Err(e);
    }
    Ok(placed
        .into_iter()
        .zip(computed)
        .map(|(mut v, c)| {
            v.sort_by_key(|(k, _)| *k);
            (v.into_iter().map(|(_, r)| r).collect(), c)
        })
        .collect())
}

/// Gather every repeat of `scenario` from the result folders `dirs` (e.g. the outputs of the
/// shards of a cluster run), checking each against the scenario's config hash, and copy them
/// into `out` (atomically) so that it holds what one unsharded run would have written.
/// Every missing or stale repeat is listed in the error.
pub fn collect_results(scenario: &Scenario, dirs: &[PathBuf], out: &Path) -> Result<Vec<RepeatResult>, RunnerError> {
    // everything is verified before anything is written: a failed merge leaves `out` as it was
    let found = gather_results(scenario, dirs)?;
    // the repeats' metrics and saved agents go with them, read before anything is written
    let mut extra = Vec::new();
    // per repeat copied from elsewhere: its result in `out` and the companions that go with it
    let mut moved = Vec::new();
    for (r, _, source) in &found {
        let list = companions(source, r.repeat)?;
        let target = result_path(out, &scenario.name, &r.algorithm, r.repeat);
        if target != *source {
            let names: Vec<_> = list.iter().filter_map(|c| c.file_name().map(ToOwned::to_owned)).collect();
            moved.push((target, r.repeat, names));
        }
        for companion in list {
            let bytes =
                std::fs::read(&companion).map_err(|e| RunnerError::Io { path: companion.clone(), source: e })?;
            extra.push((r.algorithm.clone(), companion, bytes));
        }
    }
    let mut results = Vec::with_capacity(found.len());
    for (r, bytes, _) in found {
        let target = result_path(out, &scenario.name, &r.algorithm, r.repeat);
        if std::fs::read(&target).ok().as_deref() != Some(&bytes[..]) {
            write_atomic(&target, &bytes)?;
        }
        results.push(r);
    }
    for (algorithm, companion, bytes) in extra {
        let target = out.join(&scenario.name).join(algorithm).join(companion.file_name().unwrap_or_default());
        if target != companion && std::fs::read(&target).ok().as_deref() != Some(&bytes[..]) {
            write_atomic(&target, &bytes)?;
        }
    }
    // a repeat's metrics and agents that `out` held from another run would sit beside the
    // merged result as if they were its own
    for (target, repeat, names) in moved {
        for stale in companions(&target, repeat)? {
            if stale.file_name().is_some_and(|n| !names.iter().any(|k| k == n)) {
                std::fs::remove_file(&stale).map_err(|source| RunnerError::Io { path: stale.clone(), source })?;
            }
        }
    }
    Ok(results)
}

/// The files beside the result file `result` of repeat `repeat` that belong to it: its metrics
/// (`repeat_<r>.metrics.jsonl`) and its saved agents (`repeat_<r>.agents`,
/// `repeat_<r>.episode_<k>.agents`).
fn companions(result: &Path, repeat: usize) -> Result<Vec<PathBuf>, RunnerError> {
    let Some(dir) = result.parent() else { return Ok(Vec::new()) };
    let prefix = format!("repeat_{repeat:03}.");
    let entries = std::fs::read_dir(dir).map_err(|source| RunnerError::Io { path: dir.to_path_buf(), source })?;
    let mut out: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            name.starts_with(&prefix) && (name.ends_with(".metrics.jsonl") || name.ends_with(".agents"))
        })
        .collect();
    out.sort();
    Ok(out)
}

/// Check that `dirs` hold every repeat of `scenario`, verified, without writing anything (what
/// [`collect_results`] checks first; `aggregate` checks every scenario before merging any).
pub fn check_results(scenario: &Scenario, dirs: &[PathBuf]) -> Result<(), RunnerError> {
    gather_results(scenario, dirs).map(|_| ())
}

/// Every repeat of `scenario` from the first of `dirs` that holds it, verified, with the file's
/// bytes; an error lists the missing repeats or the files that do not match their place.
fn gather_results(scenario: &Scenario, dirs: &[PathBuf]) -> Result<Vec<(RepeatResult, Vec<u8>, PathBuf)>, RunnerError> {
    let mut results = Vec::new();
    let mut missing = Vec::new();
    let mut foreign = Vec::new();
    for (algorithm, repeat) in work_list(scenario) {
        let found = dirs.iter().find_map(|d| {
            let path = result_path(d, &scenario.name, &algorithm, repeat);
            match load_stored(&path, scenario, &algorithm, repeat) {
                Stored::Finished(r) => Some((*r, std::fs::read(&path).ok()?, path)),
                Stored::Foreign(why) => {
                    foreign.push((path, why));
                    None
                }
                Stored::Missing | Stored::OtherConfig => None,
            }
        });
        match found {
            Some(found) => {
                // the metrics lines go with the result when merged: they must say what it says
                let metrics = found.2.with_file_name(format!("repeat_{repeat:03}.metrics.jsonl"));
                if metrics.exists() {
                    crate::stored::check_metrics(&metrics, &found.0)?;
                }
                results.push(found)
            }
            None => missing.push(format!("{algorithm} repeat {repeat}")),
        }
    }
    if !foreign.is_empty() {
        return Err(foreign_files(&foreign));
    }
    if !missing.is_empty() {
        return Err(RunnerError::Incomplete {
            message: format!(
                "{}: {} of {} repeats are missing or belong to another config in {}: {}{}",
                scenario.path.display(),
                missing.len(),
                results.len() + missing.len(),
                dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", "),
                missing.iter().take(8).cloned().collect::<Vec<_>>().join(", "),
                if missing.len() > 8 { ", …" } else { "" }
            ),
        });
    }
    Ok(results)
}

/// mean ± 95 % confidence half-width of a sample (Student t).
fn mean_ci(xs: &[f64]) -> (f64, f64) {
    let n = xs.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, f64::NAN);
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    const T975: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    let t = T975.get(n - 2).copied().unwrap_or(1.96);
    (mean, t * (var / n as f64).sqrt())
}

/// Test-phase numbers of one algorithm over its repeats, each `(mean, 95 % half-width)`; a
/// repeat's value is the mean over its test episodes and agents.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// The algorithm's name.
    pub algorithm: String,
    /// Repeats.
    pub repeats: usize,
    /// Training-phase loss (the learner's own loss is only defined while learning).
    pub train_loss: (f64, f64),
    /// Per-step average reward (Table 2).
    pub reward: (f64, f64),
    /// Steps per episode (Table 3).
    pub steps: (f64, f64),
    /// Collisions per episode.
    pub collisions: (f64, f64),
}

fn per_repeat(results: &[&RepeatResult], f: impl Fn(&RepeatResult) -> Option<f64>) -> (f64, f64) {
    let xs: Vec<f64> = results.iter().filter_map(|r| f(r)).collect();
    mean_ci(&xs)
}

fn avg(xs: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Summaries of every algorithm in `results`, in name order.
pub fn summarise(results: &[RepeatResult]) -> Vec<Summary> {
    let mut names: Vec<&str> = results.iter().map(|r| r.algorithm.as_str()).collect();
    names.dedup();
    names
        .into_iter()
        .map(|name| {
            let rs: Vec<&RepeatResult> = results.iter().filter(|r| r.algorithm == name).collect();
            Summary {
                algorithm: name.to_string(),
                repeats: rs.len(),
                train_loss: per_repeat(&rs, |r| avg(r.train.iter().flat_map(|e| e.loss.iter().flatten().copied()))),
                reward: per_repeat(&rs, |r| avg(r.test.iter().flat_map(|e| e.reward_per_step.iter().copied()))),
                steps: per_repeat(&rs, |r| avg(r.test.iter().map(|e| e.steps as f64))),
                collisions: per_repeat(&rs, |r| {
                    avg(r.test.iter().flat_map(|e| e.collisions.iter().map(|c| *c as f64)))
                }),
            }
        })
        .collect()
}

fn cell((m, h): (f64, f64)) -> String {
    if m.is_nan() {
        "–".into()
    } else if h.is_nan() {
        format!("{m:.4}")
    } else {
        format!("{m:.4} ± {h:.4}")
    }
}

/// A markdown table of the summaries of `results` (mean ± 95 % CI over repeats).
pub fn summary_markdown(scenario: &str, results: &[RepeatResult]) -> String {
    let mut s = format!(
        "## {scenario}\n\n| algorithm | repeats | training loss | test reward per step | test steps | test collisions |\n|---|---|---|---|---|---|\n"
    );
    for x in summarise(results) {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            x.algorithm,
            x.repeats,
            cell(x.train_loss),
            cell(x.reward),
            cell(x.steps),
            cell(x.collisions)
        ));
    }
    s
}

/// The paper's Tables 1–3 (`configs/paper_values.toml`): table → environment → algorithm → value.
pub type PaperValues =
    std::collections::BTreeMap<String, std::collections::BTreeMap<String, std::collections::BTreeMap<String, f64>>>;

/// Which summary field a table shows.
type Pick = fn(&Summary) -> (f64, f64);

/// Tables 1–3 and a collisions table in the paper's layout (rows = environments, columns =
/// algorithms), each cell `mean ± 95 % CI` over repeats with the paper's value beside it.
pub fn paper_tables(envs: &[(String, Vec<RepeatResult>)], paper: &PaperValues) -> (String, String) {
    let mut algorithms: Vec<String> =
        envs.iter().flat_map(|(_, r)| summarise(r).into_iter().map(|s| s.algorithm)).collect();
    algorithms.sort();
    algorithms.dedup();
    let mut md = String::from("# Tables 1–3: ours (mean ± 95 % CI over repeats) and the paper's (in brackets)\n\n");
    let mut csv = String::from("table,environment,algorithm,mean,ci95,paper\n");
    let tables: [(&str, &str, Pick); 4] = [
        (
            "loss",
            "Table 1: loss (training; MAK-*: the paper's Eq. 30 loss (φᵀθ − r)², which for MAK-TD, whose θ weighs Q, is (Q(s,a) − r)² and grows as Q converges; MAK-SR: its reward-model MSE; DNNs: TD / critic MSE; report.md gives both Kalman learners' reward-model and TD errors)",
            |s| s.train_loss,
        ),
        ("reward", "Table 2: reward per step (test, including the −50 exit penalty)", |s| s.reward),
        ("steps", "Table 3: steps per episode (test)", |s| s.steps),
        ("collisions", "Collisions per episode (test)", |s| s.collisions),
    ];
    for (key, title, pick) in tables {
        md.push_str(&format!(
            "## {title}\n\n| environment | {} |\n|---|{}\n",
            algorithms.join(" | "),
            "---|".repeat(algorithms.len())
        ));
        for (env, results) in envs {
            let sums = summarise(results);
            md.push_str(&format!("| {env} |"));
            for a in &algorithms {
                let ours = sums.iter().find(|s| &s.algorithm == a).map(pick);
                let theirs = paper.get(key).and_then(|t| t.get(env)).and_then(|t| t.get(a)).copied();
                let cell = match ours {
                    Some(v) => cell(v),
                    None => "–".into(),
                };
                let paper_cell = theirs.map(|p| format!(" [{p}]")).unwrap_or_default();
                md.push_str(&format!(" {cell}{paper_cell} |"));
                if let Some((m, h)) = ours {
                    csv.push_str(&format!(
                        "{key},{env},{a},{m},{h},{}\n",
                        theirs.map(|p| p.to_string()).unwrap_or_default()
                    ));
                }
            }
            md.push('\n');
        }
        md.push('\n');
    }
    (md, csv)
}
