//! # makrl-runner
//!
//! Scenario files ([`Scenario`]) to experiments: the episode loop ([`run_repeat`]), Monte-Carlo
//! repeats in parallel on rayon with results that are byte-identical for any thread count,
//! one JSON file per finished repeat written atomically and skipped on a rerun when its config
//! hash matches ([`run_experiment`]), and a summary table ([`summary_markdown`]).
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

mod algorithms;
mod analysis;
mod config;
mod crossplay;
mod episode;
mod evaluate;
mod experiment;
mod figures;
mod learners;
mod pages;
pub(crate) mod reference;
mod stored;
pub mod tensorboard;
mod tuning;

/// The user's guide's Rust page (docs/guide/rust.md), included so that its code blocks run as
/// doctests of this crate, which depends on every library crate.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/guide/rust.md")]
pub struct GuideRust;

use std::path::PathBuf;

/// FNV-1a, 64 bits: the resume hash and the result checksums.
pub(crate) use makrl_snapshot::fnv1a64 as fnv1a;

pub use algorithms::{
    AlgorithmConfig, BaselinePreset, EstimatorOverride, GridOverride, KalmanPreset, LearnerKind, LearnerParams,
    PresetName, ReplayOverrides, SrOverrides, TdOverrides, replay_warm_up,
};
pub use config::{Protocol, Scenario, ScenarioFile};
pub use crossplay::{CrossPlay, CrossPlayCell, MAX_CROSSPLAY_EPISODES, crossplay, crossplay_path, stored_crossplay};
pub use episode::{
    EpisodeRecord, EvalPoint, MAX_GIF_SIZE, MetricsLine, RepeatOutputs, RepeatResult, check_gif_size, checkpoint_path,
    episode_states, frames_gif, frames_svg, render_episode, render_episode_gif, run_episode, run_repeat,
    run_repeat_observed, run_repeat_with_outputs,
};
pub use evaluate::{AgentStats, AgentsEvaluation, agents_episode_states, evaluate_agents};
pub use experiment::{
    MAX_JOBS, PaperValues, Progress, QUICK_TENSORBOARD, RunOptions, Shard, Summary, check_results, collect_results,
    paper_tables, run_experiment, run_experiments, summarise, summary_markdown, work_list, write_atomic,
};
pub use figures::{write_figures, write_learning_curves};
pub use learners::{AgentsFile, Learners, build_learner};
pub use pages::{
    paper_report, suite_page, suite_page_with, write_crossplay_figures, write_suite_figures, write_suite_figures_with,
};
pub use reference::ReferencePolicy;
pub use tuning::{
    Distribution, FamilySpace, Rung, RungOutcome, Trial, TrialScore, Tuning, TuningFile, TuningOutcome, TuningProtocol,
    USED_SELECTION_SEEDS, run_tuning, tuned_rows_toml, tuning_page, write_tuning_figure,
};

/// Everything that can go wrong in a run; each names the file or the algorithm concerned.
#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    /// A scenario file is malformed or invalid.
    #[error("{}{}: {}{message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default(), key.as_ref().map(|k| format!("`{k}`: ")).unwrap_or_default())]
    Config {
        /// The file.
        path: PathBuf,
        /// The line, when known.
        line: Option<usize>,
        /// The key, when known.
        key: Option<String>,
        /// What is wrong, with a hint.
        message: String,
    },
    /// An argument is invalid.
    #[error("argument `{argument}`: {message}")]
    Argument {
        /// The argument, named as the caller's field or parameter (`save_every`, `episodes`); the
        /// `makrl` CLI shows it as its flag (`--save-every`).
        argument: String,
        /// What is wrong, with a hint.
        message: String,
    },
    /// Results to aggregate or resume from are missing, belong to another config, or are
    /// refused: a result, metrics or cross-play file that is damaged, edited or does not fit
    /// its scenario (docs/agents.md, "Result, metrics and resume files").
    #[error("{message}")]
    Incomplete {
        /// Which repeats are missing, and where they were looked for; or each refused file
        /// with the field's path in it and what is wrong.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A learner failed during a run.
    #[error("algorithm `{algorithm}`, repeat {repeat}: {source}")]
    Learner {
        /// The algorithm's name.
        algorithm: String,
        /// The repeat.
        repeat: usize,
        /// The cause.
        #[source]
        source: makrl_core::LearnerError,
    },
    /// A saved-agents file cannot be read, is damaged, or does not fit the environment.
    #[error("{}: {message}", path.display())]
    Agents {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The environment refused a step.
    #[error("algorithm `{algorithm}`, repeat {repeat}: environment: {source}")]
    Env {
        /// The algorithm's name.
        algorithm: String,
        /// The repeat.
        repeat: usize,
        /// The cause.
        #[source]
        source: makrl_mpe::MpeError,
    },
}
