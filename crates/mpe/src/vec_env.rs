//! [`VecEnv`]: N environments of one scenario stepped together on rayon, with mpe2-style
//! auto-reset and flat buffers ready for a zero-copy hand-off to numpy, JAX or PyTorch.
//!
//! Layout: for every agent `a`, observations are one row-major `f32` buffer of shape
//! `[num_envs, obs_dim(a)]` (agents' sizes differ, so there is one buffer per agent), and
//! rewards (`f64`, as mpe2 returns them), terminations and truncations one `[num_envs]` buffer
//! each. Actions come in the same per-agent layout: `[num_envs]` indices, or
//! `[num_envs, action_dim(a)]` f32 entries.
//!
//! Seeds follow Gymnasium's vector environments: `reset(seed)` seeds sub-environment `k`
//! with `seed + k`. When a sub-environment's episode ends, [`VecEnv::step`] reports that
//! step's rewards and flags, copies its final observations into [`VecEnv::final_observations`],
//! marks it in [`VecEnv::ended`], and resets it at once from its own reset stream (as
//! `reset()` without a seed would), so [`VecEnv::observations`] hold the first observations
//! of its next episode (Gymnasium's "same-step" auto-reset). Each sub-environment owns its
//! streams, so results do not depend on the number of threads.
//!
//! ```
//! use makrl_mpe::{EnvConfig, Scenario, VecActions, VecEnv};
//! let spread = Scenario::simple_spread(3);
//! let mut vec = VecEnv::new(EnvConfig::mpe2(spread), 64).unwrap();
//! vec.reset(Some(0));
//! let actions = vec![vec![1u32; 64]; 3]; // per agent, one index per environment
//! let refs: Vec<&[u32]> = actions.iter().map(Vec::as_slice).collect();
//! for _ in 0..25 {
//!     vec.step(VecActions::Discrete(&refs)).unwrap();
//! }
//! assert_eq!(vec.observations(0).len(), 64 * 18);
//! assert!(vec.ended().iter().all(|e| *e)); // 25-step episodes: all ended and restarted
//! ```

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use thiserror::Error;

use crate::env::{ActionSpace, BoxAction, Env, EnvConfig, EnvState, MAX_ACTION_DIM, MpeAction, MpeError};

/// Shards of sub-environments are multiples of this many, so shard boundaries fall on whole
/// 64-byte lines of every output buffer counted from its start (rows of f32 observations, f64
/// rewards, bool flags): two threads share at most the one line a buffer's unaligned start
/// shifts across each boundary. Smaller shards gained nothing: below 128 environments the
/// hand-off costs more than a second thread saves.
const SHARD_MULTIPLE: usize = 64;

/// Fewest environments for which [`VecEnv::new`] uses more than one thread. With the
/// workers kept awake between batches and each thread keeping its own shard, two threads
/// beat one from 128 simple_spread environments on (≈ 27 µs of work per batch) on the
/// 2-core machine of docs/benchmarks.md; below that the hand-off costs more than it saves
/// ([`VecEnv::with_threads`] chooses explicitly).
pub const PARALLEL_MIN_ENVS: usize = 128;

/// How long the workers of a multi-threaded [`VecEnv`] stay awake after a batch, spinning,
/// unless [`VecEnv::set_keep_awake`] says otherwise. A parked worker takes about 70 µs to
/// wake on the machine of docs/benchmarks.md, a quarter of a 1024-environment step; a loop
/// that steps again within this window finds the workers awake. OpenMP runtimes do the same
/// between parallel regions (libgomp's `GOMP_SPINCOUNT`, Intel's `KMP_BLOCKTIME`).
pub const DEFAULT_KEEP_AWAKE: Duration = Duration::from_millis(1);

/// Errors of [`VecEnv`].
#[derive(Debug, Error, PartialEq)]
pub enum VecEnvError {
    /// `num_envs` is zero.
    #[error("num_envs must be at least 1")]
    NoEnvironments,
    /// `num_envs` or `threads` is beyond its limit ([`MAX_ENVS`], [`MAX_THREADS`]).
    #[error("{what} = {got} is more than the limit of {max}")]
    TooMany {
        /// `num_envs` or `threads`.
        what: &'static str,
        /// The number asked for.
        got: usize,
        /// The limit.
        max: usize,
    },
    /// The configuration is invalid.
    #[error(transparent)]
    Config(MpeError),
    /// An action buffer has the wrong number of agents or the wrong length.
    #[error("actions of agent {agent}: expected {expected} values ({what}), got {got}")]
    ActionBuffer {
        /// The agent.
        agent: usize,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
        /// What the length is made of.
        what: &'static str,
    },
    /// One sub-environment refused its actions (nothing was stepped).
    #[error("sub-environment {env}: {source}")]
    Action {
        /// The sub-environment.
        env: usize,
        /// Why.
        source: MpeError,
    },
    /// `step` before `reset`.
    #[error("step called before reset")]
    NotReset,
    /// The worker threads could not be started.
    #[error("could not start the worker threads: {0}")]
    Threads(String),
    /// A saved state does not fit together ([`VecEnv::from_state`]); names the field.
    #[error("invalid VecEnv state: {0}")]
    InvalidState(String),
}

/// Everything a [`VecEnv`] is, for serde: every sub-environment's [`EnvState`], the last
/// step's outputs and the thread settings. [`VecEnv::from_state`] gives a batch that continues
/// bit-identically (on any number of threads: results do not depend on them).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct VecEnvState {
    envs: Vec<EnvState>,
    ended_lengths: Vec<usize>,
    buffers: Buffers,
    ended: Vec<bool>,
    started: bool,
    threads: usize,
    keep_awake_ns: u64,
}

impl VecEnvState {
    /// The number of threads the batch stepped on.
    pub fn threads(&self) -> usize {
        self.threads
    }
}

/// One sub-environment and its action scratch.
#[derive(Clone, Debug)]
struct Slot {
    env: Env,
    actions: Vec<MpeAction>,
    /// Length of the episode that ended in the last step (0 if none ended).
    ended_length: usize,
}

/// The per-agent buffers of a [`VecEnv`].
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
struct Buffers {
    obs: Vec<Vec<f32>>,
    final_obs: Vec<Vec<f32>>,
    rewards: Vec<Vec<f64>>,
    terminations: Vec<Vec<bool>>,
    truncations: Vec<Vec<bool>>,
}

/// The output rows of one chunk of sub-environments (disjoint borrows of [`Buffers`]).
struct ChunkRows<'a> {
    obs: Vec<&'a mut [f32]>,
    final_obs: Vec<&'a mut [f32]>,
    rewards: Vec<&'a mut [f64]>,
    terminations: Vec<&'a mut [bool]>,
    truncations: Vec<&'a mut [bool]>,
    ended: &'a mut [bool],
}

/// The actions of one step for every sub-environment, per agent.
#[derive(Clone, Copy, Debug)]
pub enum VecActions<'a> {
    /// `[num_envs]` discrete indices per agent.
    Discrete(&'a [&'a [u32]]),
    /// `[num_envs, action_dim(a)]` f32 entries per agent (mpe2's Box layout).
    Continuous(&'a [&'a [f32]]),
}

/// N environments of one scenario (module docs).
#[derive(Clone, Debug)]
pub struct VecEnv {
    slots: Vec<Slot>,
    obs_dims: Vec<usize>,
    spaces: Vec<ActionSpace>,
    buffers: Buffers,
    ended: Vec<bool>,
    started: bool,
    /// `threads − 1` workers that help the calling thread (none with one thread).
    workers: Option<Arc<Workers>>,
}

/// The worker pool of a multi-threaded [`VecEnv`] and the signal that ends its keep-awake
/// jobs.
#[derive(Debug)]
struct Workers {
    pool: rayon::ThreadPool,
    /// Counts batches; a keep-awake job returns as soon as a newer batch starts.
    batch: Arc<AtomicU64>,
    /// The keep-awake window in nanoseconds (0: workers park at once).
    keep_awake_ns: AtomicU64,
}

impl Workers {
    /// A new batch starts: keep-awake jobs of earlier batches return.
    fn begin_batch(&self) {
        self.batch.fetch_add(1, Ordering::AcqRel);
    }

    /// Keep every worker spinning until the next batch starts or the window passes.
    fn keep_awake(&self) {
        let window = Duration::from_nanos(self.keep_awake_ns.load(Ordering::Relaxed));
        if window.is_zero() {
            return;
        }
        let batch = Arc::clone(&self.batch);
        let current = batch.load(Ordering::Acquire);
        self.pool.spawn_broadcast(move |_| {
            let start = Instant::now();
            while batch.load(Ordering::Acquire) == current && start.elapsed() < window {
                std::hint::spin_loop();
            }
        });
    }
}

impl Drop for Workers {
    fn drop(&mut self) {
        // the spinning jobs return now instead of at the end of their window
        self.begin_batch();
    }
}

/// Most environments one [`VecEnv`] holds (each holds its world; beyond this a batch is
/// gigabytes, and a typo of a few zeros would abort the process in the allocator).
pub const MAX_ENVS: usize = 1 << 20;
/// Most threads one [`VecEnv`] steps on.
pub const MAX_THREADS: usize = 1024;

impl VecEnv {
    /// `num_envs` environments of `config` (not yet reset): on one thread below
    /// [`PARALLEL_MIN_ENVS`] environments, else on as many threads as the global rayon pool
    /// has (`RAYON_NUM_THREADS`, else the number of cores).
    pub fn new(config: EnvConfig, num_envs: usize) -> Result<Self, VecEnvError> {
        let threads = if num_envs < PARALLEL_MIN_ENVS { 1 } else { rayon::current_num_threads() };
        Self::with_threads(config, num_envs, threads)
    }

    /// `num_envs` environments of `config` stepped on `threads` threads: the caller's and a
    /// private rayon pool of `threads − 1` workers. Results do not depend on `threads`.
    pub fn with_threads(config: EnvConfig, num_envs: usize, threads: usize) -> Result<Self, VecEnvError> {
        if num_envs == 0 {
            return Err(VecEnvError::NoEnvironments);
        }
        for (what, got, max) in [("num_envs", num_envs, MAX_ENVS), ("threads", threads, MAX_THREADS)] {
            if got > max {
                return Err(VecEnvError::TooMany { what, got, max });
            }
        }
        let workers = if threads > 1 {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads - 1)
                .thread_name(|i| format!("makrl-vec-env-{i}"))
                .build()
                .map_err(|e| VecEnvError::Threads(e.to_string()))?;
            let keep_awake_ns = AtomicU64::new(DEFAULT_KEEP_AWAKE.as_nanos() as u64);
            Some(Arc::new(Workers { pool, batch: Arc::new(AtomicU64::new(0)), keep_awake_ns }))
        } else {
            None
        };
        let env = Env::new(config).map_err(VecEnvError::Config)?;
        let n = env.num_agents();
        let obs_dims = env.obs_dims();
        let spaces = env.action_spaces().to_vec();
        let slot = Slot { env, actions: vec![MpeAction::Discrete(0); n], ended_length: 0 };
        let per_agent_f32 = |d: &usize| vec![0.0f32; num_envs * d];
        let buffers = Buffers {
            obs: obs_dims.iter().map(per_agent_f32).collect(),
            final_obs: obs_dims.iter().map(per_agent_f32).collect(),
            rewards: vec![vec![0.0; num_envs]; n],
            terminations: vec![vec![false; num_envs]; n],
            truncations: vec![vec![false; num_envs]; n],
        };
        Ok(Self {
            slots: vec![slot; num_envs],
            obs_dims,
            spaces,
            buffers,
            ended: vec![false; num_envs],
            started: false,
            workers,
        })
    }

    /// How long the worker threads spin after a batch before they park
    /// ([`DEFAULT_KEEP_AWAKE`]; zero parks them at once). Spinning spends the workers' cores
    /// between calls; a loop that steps again within the window saves their wake-up.
    /// Clones of this `VecEnv` share its workers and this setting.
    pub fn set_keep_awake(&mut self, window: Duration) {
        if let Some(w) = &self.workers {
            let ns = u64::try_from(window.as_nanos()).unwrap_or(u64::MAX);
            w.keep_awake_ns.store(ns, Ordering::Relaxed);
        }
    }

    /// The batch's whole state (see [`VecEnvState`]).
    pub fn save_state(&self) -> VecEnvState {
        VecEnvState {
            envs: self.slots.iter().map(|s| s.env.save_state()).collect(),
            ended_lengths: self.slots.iter().map(|s| s.ended_length).collect(),
            buffers: self.buffers.clone(),
            ended: self.ended.clone(),
            started: self.started,
            threads: self.threads(),
            keep_awake_ns: self
                .workers
                .as_ref()
                .map_or(DEFAULT_KEEP_AWAKE.as_nanos() as u64, |w| w.keep_awake_ns.load(Ordering::Relaxed)),
        }
    }

    /// A batch in `state`, stepped on `threads` threads (`None`: the state's), which continues
    /// exactly where the saved one was. Every sub-environment is checked by
    /// [`Env::from_state`]; they must share one configuration, and the buffers must have
    /// the shapes of that configuration and the batch size ([`VecEnvError::InvalidState`]).
    pub fn from_state(state: VecEnvState, threads: Option<usize>) -> Result<Self, VecEnvError> {
        let bad = |why: String| VecEnvError::InvalidState(why);
        let num_envs = state.envs.len();
        let first = state.envs.first().ok_or_else(|| bad("envs: empty".into()))?;
        let config = first.config().clone();
        let threads = threads.unwrap_or(state.threads).clamp(1, MAX_THREADS);
        let mut vec = Self::with_threads(config.clone(), num_envs, threads)?;
        if state.ended_lengths.len() != num_envs || state.ended.len() != num_envs {
            return Err(bad(format!("ended, ended_lengths: expected {num_envs} entries")));
        }
        let n = vec.num_agents();
        let b = &state.buffers;
        let per_agent = [b.obs.len(), b.final_obs.len(), b.rewards.len(), b.terminations.len(), b.truncations.len()];
        if per_agent.iter().any(|l| *l != n) {
            return Err(bad(format!("buffers: expected {n} agents, got {per_agent:?}")));
        }
        for a in 0..n {
            let d = vec.obs_dims[a];
            let lens = [b.obs[a].len(), b.final_obs[a].len()];
            if lens.iter().any(|l| *l != num_envs * d) {
                return Err(bad(format!("buffers.obs[{a}]: expected {} values, got {lens:?}", num_envs * d)));
            }
            let lens = [b.rewards[a].len(), b.terminations[a].len(), b.truncations[a].len()];
            if lens.iter().any(|l| *l != num_envs) {
                return Err(bad(format!("buffers.rewards[{a}]: expected {num_envs} entries, got {lens:?}")));
            }
        }
        if !b.rewards.iter().flatten().all(|r| r.is_finite()) {
            return Err(bad("buffers.rewards: a value that is not finite".into()));
        }
        for (k, (env, ended_length)) in state.envs.into_iter().zip(state.ended_lengths).enumerate() {
            if *env.config() != config {
                return Err(bad(format!("envs[{k}]: another configuration than envs[0]")));
            }
            let env = Env::from_state(env).map_err(|e| bad(format!("envs[{k}]: {e}")))?;
            vec.slots[k].env = env;
            vec.slots[k].ended_length = ended_length;
        }
        vec.buffers = state.buffers;
        vec.ended = state.ended;
        vec.started = state.started;
        vec.set_keep_awake(Duration::from_nanos(state.keep_awake_ns));
        Ok(vec)
    }

    /// Number of threads that step the sub-environments (the caller's included).
    pub fn threads(&self) -> usize {
        self.workers.as_ref().map_or(1, |w| w.pool.current_num_threads() + 1)
    }

    /// Number of sub-environments.
    pub fn num_envs(&self) -> usize {
        self.slots.len()
    }

    /// Number of agents per sub-environment.
    pub fn num_agents(&self) -> usize {
        self.obs_dims.len()
    }

    /// Agent names, in world order.
    pub fn agent_names(&self) -> impl Iterator<Item = &str> {
        self.slots[0].env.agent_names()
    }

    /// Observation length of every agent.
    pub fn obs_dims(&self) -> &[usize] {
        &self.obs_dims
    }

    /// Every agent's action space.
    pub fn action_spaces(&self) -> &[ActionSpace] {
        &self.spaces
    }

    /// One sub-environment, read-only (its state, its world).
    pub fn env(&self, k: usize) -> &Env {
        &self.slots[k].env
    }

    /// Put every environment in curriculum stage `stage` ([`Env::set_curriculum_stage`]).
    pub fn set_curriculum_stage(&mut self, stage: usize) {
        for slot in &mut self.slots {
            slot.env.set_curriculum_stage(stage);
        }
    }

    /// The curriculum stage of the environments (they share one).
    pub fn curriculum_stage(&self) -> usize {
        self.slots.first().map_or(0, |s| s.env.curriculum_stage())
    }

    /// Agent `a`'s observations, `[num_envs, obs_dim(a)]` row-major.
    pub fn observations(&self, a: usize) -> &[f32] {
        &self.buffers.obs[a]
    }

    /// Agent `a`'s last observations of the episodes that ended in the last step (rows of
    /// other sub-environments are stale).
    pub fn final_observations(&self, a: usize) -> &[f32] {
        &self.buffers.final_obs[a]
    }

    /// Agent `a`'s rewards of the last step, `[num_envs]`.
    pub fn rewards(&self, a: usize) -> &[f64] {
        &self.buffers.rewards[a]
    }

    /// Agent `a`'s termination flags of the last step.
    pub fn terminations(&self, a: usize) -> &[bool] {
        &self.buffers.terminations[a]
    }

    /// Agent `a`'s truncation flags of the last step.
    pub fn truncations(&self, a: usize) -> &[bool] {
        &self.buffers.truncations[a]
    }

    /// Which sub-environments ended an episode in the last step (and were reset).
    pub fn ended(&self) -> &[bool] {
        &self.ended
    }

    /// Length of the episode sub-environment `k` ended in the last step (0 if it did not).
    pub fn ended_length(&self, k: usize) -> usize {
        self.slots[k].ended_length
    }

    /// Split the buffers into the rows of each chunk of sub-environments.
    fn chunk_rows<'a>(
        buffers: &'a mut Buffers,
        ended: &'a mut [bool],
        dims: &[usize],
        chunk: usize,
    ) -> Vec<ChunkRows<'a>> {
        let chunks = ended.len().div_ceil(chunk);
        let mut rows: Vec<ChunkRows<'a>> = ended
            .chunks_mut(chunk)
            .map(|e| ChunkRows {
                obs: Vec::with_capacity(dims.len()),
                final_obs: Vec::with_capacity(dims.len()),
                rewards: Vec::with_capacity(dims.len()),
                terminations: Vec::with_capacity(dims.len()),
                truncations: Vec::with_capacity(dims.len()),
                ended: e,
            })
            .collect();
        debug_assert_eq!(rows.len(), chunks);
        let Buffers { obs, final_obs, rewards, terminations, truncations } = buffers;
        for (buf, &d) in obs.iter_mut().zip(dims) {
            for (r, part) in rows.iter_mut().zip(buf.chunks_mut(chunk * d.max(1))) {
                r.obs.push(part);
            }
        }
        for (buf, &d) in final_obs.iter_mut().zip(dims) {
            for (r, part) in rows.iter_mut().zip(buf.chunks_mut(chunk * d.max(1))) {
                r.final_obs.push(part);
            }
        }
        for buf in rewards.iter_mut() {
            for (r, part) in rows.iter_mut().zip(buf.chunks_mut(chunk)) {
                r.rewards.push(part);
            }
        }
        for buf in terminations.iter_mut() {
            for (r, part) in rows.iter_mut().zip(buf.chunks_mut(chunk)) {
                r.terminations.push(part);
            }
        }
        for buf in truncations.iter_mut() {
            for (r, part) in rows.iter_mut().zip(buf.chunks_mut(chunk)) {
                r.truncations.push(part);
            }
        }
        rows
    }

    /// Run `work` on every shard of sub-environments: with `t` threads the environments are
    /// split into `t` contiguous shards, and thread `i` always steps shard `i` (the caller
    /// shard 0, pool worker `j` shard `j + 1`). A fixed assignment keeps each environment's
    /// state in one core's cache from step to step; handing chunks to whichever thread is
    /// free moved them between cores and cost more than it balanced (docs/benchmarks.md).
    /// Afterwards the workers spin for the keep-awake window ([`VecEnv::set_keep_awake`]),
    /// so the next batch needs no wake-up.
    fn for_each_block<F>(&mut self, work: F) -> Result<(), VecEnvError>
    where
        F: Fn(usize, &mut [Slot], &mut ChunkRows<'_>) -> Result<(), VecEnvError> + Sync,
    {
        let threads = self.threads();
        let shard = self.num_envs().div_ceil(threads).next_multiple_of(SHARD_MULTIPLE);
        let dims = &self.obs_dims;
        let rows = Self::chunk_rows(&mut self.buffers, &mut self.ended, dims, shard);
        let shards: Vec<Mutex<(usize, &mut [Slot], ChunkRows<'_>)>> = self
            .slots
            .chunks_mut(shard)
            .zip(rows)
            .enumerate()
            .map(|(b, (slots, rows))| Mutex::new((b * shard, slots, rows)))
            .collect();
        let failure: Mutex<Option<VecEnvError>> = Mutex::new(None);
        let finished = AtomicUsize::new(0);
        let run = |i: usize| {
            let _count = Finished(&finished);
            let Some(cell) = shards.get(i) else { return };
            // each shard belongs to one thread, so the lock is never contended
            let mut guard = cell.lock().unwrap_or_else(PoisonError::into_inner);
            let (first, slots, rows) = &mut *guard;
            if let Err(e) = work(*first, slots, rows) {
                let mut f = failure.lock().unwrap_or_else(PoisonError::into_inner);
                if f.as_ref().is_none_or(|old| error_env(old) > error_env(&e)) {
                    *f = Some(e);
                }
            }
        };
        match &self.workers {
            Some(workers) if shards.len() > 1 => {
                workers.begin_batch();
                let helpers = workers.pool.current_num_threads();
                workers.pool.in_place_scope(|scope| {
                    scope.spawn_broadcast(|_, ctx| run(ctx.index() + 1));
                    run(0);
                    // wait for the workers here, spinning: a caller outside the pool that
                    // reaches the end of the scope first parks, and its wake-up costs as
                    // much as a worker's
                    while finished.load(Ordering::Acquire) < helpers + 1 {
                        std::hint::spin_loop();
                    }
                });
                workers.keep_awake();
            }
            _ => run(0),
        }
        match failure.into_inner().unwrap_or_else(PoisonError::into_inner) {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Reset every sub-environment: `k` from `seed + k`, or, without a seed, each from its
    /// own stream. Observations land in [`VecEnv::observations`].
    pub fn reset(&mut self, seed: Option<u64>) {
        let dims = self.obs_dims.clone();
        let outcome = self.for_each_block(|first, slots, rows| {
            for (j, slot) in slots.iter_mut().enumerate() {
                slot.env.reset(seed.map(|s| s.wrapping_add((first + j) as u64)));
                slot.ended_length = 0;
                write_observations(&slot.env, &mut rows.obs, &dims, j);
                rows.ended[j] = false;
                for a in 0..dims.len() {
                    rows.rewards[a][j] = 0.0;
                    rows.terminations[a][j] = false;
                    rows.truncations[a][j] = false;
                }
            }
            Ok(())
        });
        debug_assert!(outcome.is_ok(), "resets cannot fail");
        self.started = true;
    }

    /// Check the shape of `actions` (per agent: `num_envs` indices or `num_envs × dim`
    /// entries).
    fn check_buffers(&self, actions: VecActions<'_>) -> Result<(), VecEnvError> {
        let m = self.num_envs();
        let n = self.num_agents();
        let (count, lens): (usize, Vec<(usize, usize, &'static str)>) = match actions {
            VecActions::Discrete(a) => (a.len(), a.iter().map(|x| (x.len(), m, "num_envs")).collect()),
            VecActions::Continuous(a) => (
                a.len(),
                a.iter()
                    .zip(&self.spaces)
                    .map(|(x, s)| (x.len(), m * s.continuous(), "num_envs × action_dim"))
                    .collect(),
            ),
        };
        if count != n {
            return Err(VecEnvError::ActionBuffer { agent: count.min(n), expected: n, got: count, what: "agents" });
        }
        for (agent, (got, expected, what)) in lens.into_iter().enumerate() {
            if got != expected {
                return Err(VecEnvError::ActionBuffer { agent, expected, got, what });
            }
        }
        Ok(())
    }

    /// Check every action value (indices in range; Box entries finite and in [0, 1]) before
    /// anything steps: one pass over the flat buffers.
    fn check_values(&self, actions: VecActions<'_>) -> Result<(), VecEnvError> {
        let name = |a: usize| self.slots[0].env.agent_names().nth(a).unwrap_or_default().to_string();
        for (a, space) in self.spaces.iter().enumerate() {
            match actions {
                VecActions::Discrete(buf) => {
                    let n = space.discrete();
                    if let Some(k) = buf[a].iter().position(|x| *x as usize >= n) {
                        let source =
                            MpeError::ActionOutOfRange { agent: a, name: name(a), action: buf[a][k] as usize, n };
                        return Err(VecEnvError::Action { env: k, source });
                    }
                }
                VecActions::Continuous(buf) => {
                    let d = space.continuous();
                    if d > MAX_ACTION_DIM {
                        return Err(VecEnvError::ActionBuffer {
                            agent: a,
                            expected: MAX_ACTION_DIM,
                            got: d,
                            what: "action_dim",
                        });
                    }
                    if let Some(at) = buf[a].iter().position(|v| !(0.0..=1.0).contains(v)) {
                        let source = MpeError::InvalidContinuousAction {
                            agent: a,
                            name: name(a),
                            component: at % d,
                            value: f64::from(buf[a][at]),
                            why: "outside [0, 1] or not finite",
                        };
                        return Err(VecEnvError::Action { env: at / d, source });
                    }
                }
            }
        }
        Ok(())
    }

    /// Step every sub-environment once, auto-resetting the ones whose episode ends (module
    /// docs). If any sub-environment refuses its actions, nothing is stepped and the first
    /// such refusal is returned.
    pub fn step(&mut self, actions: VecActions<'_>) -> Result<(), VecEnvError> {
        if !self.started {
            return Err(VecEnvError::NotReset);
        }
        self.check_buffers(actions)?;
        self.check_values(actions)?;
        // one parallel pass: actions, step, rows, auto-reset
        let dims = self.obs_dims.clone();
        let spaces = self.spaces.clone();
        self.for_each_block(|first, slots, rows| {
            for (j, slot) in slots.iter_mut().enumerate() {
                let k = first + j;
                fill_actions(slot, &spaces, actions, k);
                let over = {
                    let out = slot.env.step(&slot.actions).map_err(|source| VecEnvError::Action { env: k, source })?;
                    for a in 0..dims.len() {
                        rows.rewards[a][j] = out.rewards[a];
                        rows.terminations[a][j] = out.terminations[a];
                        rows.truncations[a][j] = out.truncations[a];
                    }
                    out.episode_over
                };
                rows.ended[j] = over;
                if over {
                    slot.ended_length = slot.env.steps();
                    write_observations(&slot.env, &mut rows.final_obs, &dims, j);
                    slot.env.reset(None);
                } else {
                    slot.ended_length = 0;
                }
                write_observations(&slot.env, &mut rows.obs, &dims, j);
            }
            Ok(())
        })
    }
}

/// Counts a thread's share of a batch as finished when dropped (also when the share panics,
/// so the caller's wait ends).
struct Finished<'a>(&'a AtomicUsize);

impl Drop for Finished<'_> {
    fn drop(&mut self) {
        self.0.fetch_add(1, Ordering::Release);
    }
}

/// The sub-environment an error is about (for reporting the first one).
fn error_env(e: &VecEnvError) -> usize {
    match e {
        VecEnvError::Action { env, .. } => *env,
        _ => 0,
    }
}

/// Write `env`'s observations as f32 into row `j` of every agent's chunk.
fn write_observations(env: &Env, out: &mut [&mut [f32]], dims: &[usize], j: usize) {
    for (a, &d) in dims.iter().enumerate() {
        env.observation_f32(a, &mut out[a][j * d..(j + 1) * d]);
    }
}

/// Sub-environment `k`'s actions from the buffers (already checked by
/// [`VecEnv::check_values`]).
fn fill_actions(slot: &mut Slot, spaces: &[ActionSpace], actions: VecActions<'_>, k: usize) {
    for (a, space) in spaces.iter().enumerate() {
        slot.actions[a] = match actions {
            VecActions::Discrete(buf) => MpeAction::Discrete(buf[a][k] as usize),
            VecActions::Continuous(buf) => {
                let d = space.continuous();
                // d ≤ MAX_ACTION_DIM in every scenario (5 moves + at most 10 words)
                BoxAction::new(&buf[a][k * d..(k + 1) * d]).map_or(MpeAction::Discrete(0), MpeAction::Box)
            }
        };
    }
}
