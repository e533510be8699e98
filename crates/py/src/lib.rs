//! `makrl._native`: the Rust side of the `makrl` Python package (python/makrl).
//!
//! Thin classes over makrl-mpe: `Env` (one environment; the PettingZoo layer in
//! `makrl.mpe` is built on it) and `VecEnv` (a batch, stepped with the GIL released); and
//! `Agent`, one MAK-TD, MAK-SR or DQN learner for `makrl.agents` (whole state to and from a
//! makrl snapshot); and `run` / `evaluate`, the runner on scenario files for `makrl.run` and
//! `makrl.evaluate`.
//! Arrays cross the boundary as little-endian `bytes` that the Python side views with
//! `numpy.frombuffer`: one copy per buffer, no Python object per environment or per agent
//! value. Scenarios arrive as the JSON of makrl-mpe's `Scenario` (`{"name": "simple_spread",
//! "n": 3}`), so a wrong key is refused by the same code as in a TOML file.

use makrl_baselines::{Dqn, DqnParams};
use makrl_core::{ActContext, Action, AgentLearner, AgentTransition, Mode, SeedTree, StepDiagnostics};
use makrl_mpe::{BoxAction, Env, EnvConfig, MpeAction, ObsPart, Scenario, VecActions, VecEnv};
use makrl_sr::{MakSr, MakSrParams};
use makrl_td::{BlockFeatures, MakTd, MakTdParams};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes};

/// An environment configuration from a scenario's JSON and mpe2's `max_cycles`.
fn config(scenario_json: &str, max_cycles: usize) -> PyResult<EnvConfig> {
    let scenario: Scenario =
        serde_json::from_str(scenario_json).map_err(|e| PyValueError::new_err(format!("scenario: {e}")))?;
    let mut config = EnvConfig::mpe2(scenario);
    config.max_cycles = Some(max_cycles);
    config.validate().map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(config)
}

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Little-endian bytes of a slice of f32, written straight into the new `bytes` object.
fn f32_bytes<'py>(py: Python<'py>, v: &[f32]) -> PyResult<Bound<'py, PyBytes>> {
    PyBytes::new_with(py, v.len() * 4, |buf| {
        for (out, x) in buf.chunks_exact_mut(4).zip(v) {
            out.copy_from_slice(&x.to_le_bytes());
        }
        Ok(())
    })
}

/// Little-endian bytes of a slice of f64, written straight into the new `bytes` object.
fn f64_bytes<'py>(py: Python<'py>, v: &[f64]) -> PyResult<Bound<'py, PyBytes>> {
    PyBytes::new_with(py, v.len() * 8, |buf| {
        for (out, x) in buf.chunks_exact_mut(8).zip(v) {
            out.copy_from_slice(&x.to_le_bytes());
        }
        Ok(())
    })
}

fn bool_bytes<'py>(py: Python<'py>, v: &[bool]) -> Bound<'py, PyBytes> {
    let bytes: Vec<u8> = v.iter().map(|b| u8::from(*b)).collect();
    PyBytes::new(py, &bytes)
}

/// One MPE environment (makrl-mpe's `Env` with mpe2's semantics).
#[pyclass(name = "Env", module = "makrl._native", skip_from_py_object)]
#[derive(Clone)]
struct PyEnv {
    env: Env,
    actions: Vec<MpeAction>,
    obs: Vec<f32>,
    rewards: Vec<f64>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
}

/// The snapshot kind of a pickled environment, and its layout version.
const ENV_KIND: &str = "makrl-mpe/env";
/// The snapshot kind of a pickled batch of environments (same layout version).
const VEC_ENV_KIND: &str = "makrl-mpe/vec-env";
const ENV_SCHEMA: u32 = 1;

/// A pickled environment's header metadata.
#[derive(serde::Serialize, serde::Deserialize)]
struct EnvMeta {
    makrl_version: String,
}

/// A pickled environment: the Rust environment's state and the last step's outputs as the
/// Python side reads them.
#[derive(serde::Serialize, serde::Deserialize)]
struct PyEnvState {
    env: makrl_mpe::EnvState,
    rewards: Vec<f64>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
}

impl PyEnv {
    /// The Python object around `env`, with its buffers sized.
    fn of(env: Env) -> Self {
        let n = env.num_agents();
        Self {
            env,
            actions: vec![MpeAction::Discrete(0); n],
            obs: Vec::new(),
            rewards: vec![0.0; n],
            terminations: vec![false; n],
            truncations: vec![false; n],
        }
    }
}

#[pymethods]
impl PyEnv {
    /// `Env(scenario_json, max_cycles)`.
    #[new]
    fn new(scenario_json: &str, max_cycles: usize) -> PyResult<Self> {
        let config = config(scenario_json, max_cycles)?;
        Self::from_config(&serde_json::to_string(&config).map_err(value_error)?)
    }

    /// An environment from the JSON of a whole makrl-mpe `EnvConfig` (`{"scenario": {...},
    /// "core": "legacy", "done_penalty": -50.0, "max_cycles": null}`): the original core and
    /// the paper's options, which mpe2's keyword arguments cannot express.
    #[staticmethod]
    fn from_config(config_json: &str) -> PyResult<Self> {
        let config: EnvConfig =
            serde_json::from_str(config_json).map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
        Ok(Self::of(Env::new(config).map_err(value_error)?))
    }

    /// The environment's whole state as a makrl snapshot (kind `makrl-mpe/env`): the
    /// configuration, bodies, positions, velocities, utterances, the scenario's draws, the
    /// reset stream, the last step's outputs and the counters (`makrl_mpe::EnvState`).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let state = PyEnvState {
            env: self.env.save_state(),
            rewards: self.rewards.clone(),
            terminations: self.terminations.clone(),
            truncations: self.truncations.clone(),
        };
        let meta = EnvMeta { makrl_version: env!("CARGO_PKG_VERSION").to_string() };
        let bytes = makrl_snapshot::write(ENV_KIND, ENV_SCHEMA, &meta, &state).map_err(value_error)?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// An environment from the bytes of `to_bytes`, continuing exactly where that one was; a
    /// damaged snapshot, one of another kind or version, or a state that does not fit its
    /// scenario raises `ValueError`.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        let (_, state): (EnvMeta, PyEnvState) =
            makrl_snapshot::read(data, ENV_KIND, ENV_SCHEMA).map_err(value_error)?;
        let mut out = Self::of(Env::from_state(state.env).map_err(value_error)?);
        let n = out.env.num_agents();
        for (field, len) in [
            ("rewards", state.rewards.len()),
            ("terminations", state.terminations.len()),
            ("truncations", state.truncations.len()),
        ] {
            if len != n {
                return Err(PyValueError::new_err(format!("environment state: {field}: length {len}, expected {n}")));
            }
        }
        if !state.rewards.iter().all(|r| r.is_finite()) {
            return Err(PyValueError::new_err("environment state: rewards: holds a value that is not finite"));
        }
        (out.rewards, out.terminations, out.truncations) = (state.rewards, state.terminations, state.truncations);
        Ok(out)
    }

    /// `copy.copy`: an independent environment in the same state (the Rust `Env` is cloned).
    fn __copy__(&self) -> Self {
        self.clone()
    }

    /// `copy.deepcopy`: as `copy.copy` (the environment holds no Python objects).
    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.clone()
    }

    /// Pickling: `Env.from_bytes(env.to_bytes())`.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let from_bytes = slf.get_type().getattr("from_bytes")?;
        Ok((from_bytes, (slf.borrow().to_bytes(slf.py())?,)))
    }

    /// Agent names in world order.
    fn agent_names(&self) -> Vec<String> {
        self.env.agent_names().map(str::to_string).collect()
    }

    /// Observation length of every agent.
    fn obs_dims(&self) -> Vec<usize> {
        self.env.obs_dims()
    }

    /// The curriculum stage (`Env::curriculum_stage`).
    fn curriculum_stage(&self) -> usize {
        self.env.curriculum_stage()
    }

    /// Go to curriculum stage `stage`, clamped to the scenario's stages (a negative stage is 0).
    fn set_curriculum_stage(&mut self, stage: i64) {
        self.env.set_curriculum_stage(usize::try_from(stage.max(0)).unwrap_or(usize::MAX));
    }

    /// Go to the next curriculum stage (stay at the last).
    fn advance_curriculum(&mut self) {
        self.env.advance_curriculum();
    }

    /// Agent `i`'s benchmark data for the current state (`Env::benchmark_data`) in plain
    /// Python values: `None` for a scenario without any, numbers, tuples of them, and lists
    /// for simple_crypto's arrays (the Python side gives them mpe2's numpy types).
    fn benchmark_data<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyAny>> {
        use makrl_mpe::BenchmarkData as B;
        use pyo3::IntoPyObjectExt;
        if i >= self.env.num_agents() {
            return Err(PyValueError::new_err(format!("agent {i} is not below {}", self.env.num_agents())));
        }
        match self.env.benchmark_data(i) {
            B::Spread { reward, collisions, min_dists, occupied_landmarks } => {
                (reward, collisions, min_dists, occupied_landmarks).into_bound_py_any(py)
            }
            B::Collisions(c) => c.into_bound_py_any(py),
            B::SquaredDistance(d) | B::Reward(d) => d.into_bound_py_any(py),
            B::SquaredDistances(ds) => pyo3::types::PyTuple::new(py, ds)?.into_bound_py_any(py),
            B::Crypto { comm, goal } => (comm, goal).into_bound_py_any(py),
            B::TreasureCollector { holding, alive } => (holding, alive).into_bound_py_any(py),
            B::TreasureDeposit { carrying, alive } => (carrying, alive).into_bound_py_any(py),
            _ => py.None().into_bound_py_any(py),
        }
    }

    /// `(discrete size, continuous length)` of every agent's action space.
    fn action_sizes(&self) -> Vec<(usize, usize)> {
        self.env.action_spaces().iter().map(|s| (s.discrete(), s.continuous())).collect()
    }

    /// What each stretch of agent `i`'s observation holds: `(part, start, length)` with part
    /// one of `own_velocity`, `own_position`, `relative_position`, `other_velocity`, `other`.
    fn observation_layout(&self, i: usize) -> PyResult<Vec<(&'static str, usize, usize)>> {
        if i >= self.env.num_agents() {
            return Err(PyValueError::new_err(format!("agent {i} is not below {}", self.env.num_agents())));
        }
        Ok(self
            .env
            .observation_layout(i)
            .into_iter()
            .map(|s| {
                let part = match s.part {
                    ObsPart::OwnVelocity => "own_velocity",
                    ObsPart::OwnPosition => "own_position",
                    ObsPart::RelativePosition => "relative_position",
                    ObsPart::OtherVelocity => "other_velocity",
                    ObsPart::Other => "other",
                };
                (part, s.start, s.len)
            })
            .collect())
    }

    /// Whether each agent speaks (has a word channel).
    fn speaks(&self) -> Vec<bool> {
        self.env.action_spaces().iter().map(|s| s.words > 0).collect()
    }

    /// Reset (seeded like mpe2's `reset(seed=…)`, else continuing the stream).
    #[pyo3(signature = (seed=None))]
    fn reset(&mut self, seed: Option<u64>) {
        self.env.reset(seed);
        self.rewards.fill(0.0);
        self.terminations.fill(false);
        self.truncations.fill(false);
    }

    /// Step with one action per agent in world order: an `int` (discrete) or `bytes` of
    /// little-endian f32 (continuous, mpe2's Box layout).
    fn step(&mut self, actions: Vec<Bound<'_, PyAny>>) -> PyResult<bool> {
        if actions.len() != self.actions.len() {
            return Err(PyValueError::new_err(format!(
                "expected {} actions, got {}",
                self.actions.len(),
                actions.len()
            )));
        }
        for (slot, a) in self.actions.iter_mut().zip(&actions) {
            *slot = if let Ok(k) = a.extract::<usize>() {
                MpeAction::Discrete(k)
            } else {
                let bytes = a
                    .cast::<PyBytes>()
                    .map_err(|_| PyValueError::new_err("an action must be an int or bytes of f32"))?
                    .as_bytes();
                let values: Vec<f32> =
                    bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
                MpeAction::Box(BoxAction::new(&values).ok_or_else(|| PyValueError::new_err("too many action entries"))?)
            };
        }
        let out = self.env.step(&self.actions).map_err(value_error)?;
        self.rewards.copy_from_slice(out.rewards);
        self.terminations.copy_from_slice(out.terminations);
        self.truncations.copy_from_slice(out.truncations);
        Ok(out.episode_over)
    }

    /// Termination flags of the last step.
    fn terminations(&self) -> Vec<bool> {
        self.terminations.clone()
    }

    /// Truncation flags of the last step.
    fn truncations(&self) -> Vec<bool> {
        self.truncations.clone()
    }

    /// Every agent's observation, concatenated in agent order, f32 in a fresh `bytearray`
    /// (so that numpy views it writable without another copy).
    fn observations<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyByteArray> {
        let dims = self.env.obs_dims();
        self.obs.resize(dims.iter().sum(), 0.0);
        let mut at = 0;
        for (i, d) in dims.iter().enumerate() {
            self.env.observation_f32(i, &mut self.obs[at..at + d]);
            at += d;
        }
        let bytes: Vec<u8> = self.obs.iter().flat_map(|x| x.to_le_bytes()).collect();
        PyByteArray::new(py, &bytes)
    }

    /// Step (as `step`) and return `(episode_over, rewards, terminations,
    /// truncations, observations)` in one call, the observations as
    /// `observations` gives them.
    #[allow(clippy::type_complexity)]
    fn step_all<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<Bound<'py, PyAny>>,
    ) -> PyResult<(bool, Vec<f64>, Vec<bool>, Vec<bool>, Bound<'py, PyByteArray>)> {
        let over = self.step(actions)?;
        let obs = self.observations(py);
        Ok((over, self.rewards.clone(), self.terminations.clone(), self.truncations.clone(), obs))
    }

    /// Agent `i`'s observation, f32 bytes.
    fn observation<'py>(&mut self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyBytes>> {
        let d = *self.env.obs_dims().get(i).ok_or_else(|| PyValueError::new_err("no such agent"))?;
        self.obs.resize(d, 0.0);
        self.env.observation_f32(i, &mut self.obs);
        f32_bytes(py, &self.obs)
    }

    /// Rewards of the last step.
    fn rewards(&self) -> Vec<f64> {
        self.rewards.clone()
    }

    /// Steps taken in this episode.
    fn steps(&self) -> usize {
        self.env.steps()
    }

    /// An RGB frame, `height × width × 3` bytes.
    fn render_rgb<'py>(
        &self,
        py: Python<'py>,
        width: u32,
        height: u32,
        dynamic_rescaling: bool,
    ) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.env.render_rgb(width, height, dynamic_rescaling))
    }
}

/// A batch of environments (makrl-mpe's `VecEnv`).
#[pyclass(name = "VecEnv", module = "makrl._native")]
struct PyVecEnv {
    vec: VecEnv,
    discrete: Vec<Vec<u32>>,
    continuous: Vec<Vec<f32>>,
}

impl PyVecEnv {
    /// `a` if it names an agent, else a ValueError.
    fn agent(&self, a: usize) -> PyResult<usize> {
        let n = self.discrete.len();
        if a < n { Ok(a) } else { Err(PyValueError::new_err(format!("agent {a}: there are {n} agents"))) }
    }
}

#[pymethods]
impl PyVecEnv {
    /// `VecEnv(scenario_json, max_cycles, num_envs, threads=None, keep_awake_us=None)`.
    #[new]
    #[pyo3(signature = (scenario_json, max_cycles, num_envs, threads=None, keep_awake_us=None))]
    fn new(
        scenario_json: &str,
        max_cycles: usize,
        num_envs: usize,
        threads: Option<usize>,
        keep_awake_us: Option<u64>,
    ) -> PyResult<Self> {
        let config = config(scenario_json, max_cycles)?;
        let mut vec = match threads {
            Some(t) => VecEnv::with_threads(config, num_envs, t.max(1)),
            None => VecEnv::new(config, num_envs),
        }
        .map_err(value_error)?;
        if let Some(us) = keep_awake_us {
            vec.set_keep_awake(std::time::Duration::from_micros(us));
        }
        let n = vec.num_agents();
        Ok(Self { vec, discrete: vec![Vec::new(); n], continuous: vec![Vec::new(); n] })
    }

    /// The batch's whole state as a makrl snapshot (kind `makrl-mpe/vec-env`): every
    /// sub-environment's state, the last step's outputs and the thread settings
    /// (`makrl_mpe::VecEnvState`).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let meta = EnvMeta { makrl_version: env!("CARGO_PKG_VERSION").to_string() };
        let state = self.vec.save_state();
        let bytes =
            py.detach(|| makrl_snapshot::write(VEC_ENV_KIND, ENV_SCHEMA, &meta, &state)).map_err(value_error)?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// A batch from the bytes of `to_bytes`, continuing exactly where that one was, on
    /// `threads` threads (default: the saved batch's); a damaged or mismatched snapshot raises
    /// `ValueError`.
    #[staticmethod]
    #[pyo3(signature = (data, threads=None))]
    fn from_bytes(py: Python<'_>, data: &[u8], threads: Option<usize>) -> PyResult<Self> {
        let vec = py
            .detach(|| {
                let (_, state): (EnvMeta, makrl_mpe::VecEnvState) =
                    makrl_snapshot::read(data, VEC_ENV_KIND, ENV_SCHEMA).map_err(|e| e.to_string())?;
                VecEnv::from_state(state, threads).map_err(|e| e.to_string())
            })
            .map_err(PyValueError::new_err)?;
        let n = vec.num_agents();
        Ok(Self { vec, discrete: vec![Vec::new(); n], continuous: vec![Vec::new(); n] })
    }

    /// `copy.copy` and `copy.deepcopy`: an independent batch in the same state, with its own
    /// worker threads.
    fn __copy__(&self, py: Python<'_>) -> PyResult<Self> {
        let bytes = self.to_bytes(py)?;
        Self::from_bytes(py, bytes.as_bytes(), None)
    }

    /// As `copy.copy`.
    fn __deepcopy__(&self, py: Python<'_>, _memo: &Bound<'_, PyAny>) -> PyResult<Self> {
        self.__copy__(py)
    }

    /// Pickling: `VecEnv.from_bytes(vec.to_bytes())`.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let from_bytes = slf.get_type().getattr("from_bytes")?;
        Ok((from_bytes, (slf.borrow().to_bytes(slf.py())?,)))
    }

    /// Agent names in world order.
    fn agent_names(&self) -> Vec<String> {
        self.vec.agent_names().map(str::to_string).collect()
    }

    /// Observation length of every agent.
    fn obs_dims(&self) -> Vec<usize> {
        self.vec.obs_dims().to_vec()
    }

    /// `(discrete size, continuous length)` of every agent's action space.
    fn action_sizes(&self) -> Vec<(usize, usize)> {
        self.vec.action_spaces().iter().map(|s| (s.discrete(), s.continuous())).collect()
    }

    /// The environments' curriculum stage.
    fn curriculum_stage(&self) -> usize {
        self.vec.curriculum_stage()
    }

    /// Put every environment in curriculum stage `stage` (clamped; a negative stage is 0).
    fn set_curriculum_stage(&mut self, stage: i64) {
        self.vec.set_curriculum_stage(usize::try_from(stage.max(0)).unwrap_or(usize::MAX));
    }

    /// Reset every environment (`k` from `seed + k`).
    #[pyo3(signature = (seed=None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) {
        let vec = &mut self.vec;
        py.detach(|| vec.reset(seed));
    }

    /// Step every environment: per agent, `bytes` of little-endian u32 indices
    /// (`continuous=False`) or f32 entries `[num_envs, action_dim]` (`continuous=True`).
    /// The GIL is released while the environments step.
    fn step(&mut self, py: Python<'_>, actions: Vec<Bound<'_, PyBytes>>, continuous: bool) -> PyResult<()> {
        if actions.len() != self.discrete.len() {
            return Err(PyValueError::new_err(format!(
                "expected one action buffer per agent ({}), got {}",
                self.discrete.len(),
                actions.len()
            )));
        }
        for (a, buffer) in actions.iter().enumerate() {
            // read the bytes object in place (a Vec<u8> extraction would go element by element)
            let bytes = buffer.as_bytes();
            if continuous {
                self.continuous[a].clear();
                self.continuous[a].extend(bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])));
            } else {
                self.discrete[a].clear();
                self.discrete[a].extend(bytes.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])));
            }
        }
        let (vec, discrete, boxes) = (&mut self.vec, &self.discrete, &self.continuous);
        py.detach(|| {
            if continuous {
                let refs: Vec<&[f32]> = boxes.iter().map(Vec::as_slice).collect();
                vec.step(VecActions::Continuous(&refs))
            } else {
                let refs: Vec<&[u32]> = discrete.iter().map(Vec::as_slice).collect();
                vec.step(VecActions::Discrete(&refs))
            }
        })
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Agent `a`'s observations, f32 bytes `[num_envs, obs_dim]`.
    fn observations<'py>(&self, py: Python<'py>, a: usize) -> PyResult<Bound<'py, PyBytes>> {
        f32_bytes(py, self.vec.observations(self.agent(a)?))
    }

    /// Agent `a`'s final observations of the episodes that ended in the last step.
    fn final_observations<'py>(&self, py: Python<'py>, a: usize) -> PyResult<Bound<'py, PyBytes>> {
        f32_bytes(py, self.vec.final_observations(self.agent(a)?))
    }

    /// Every agent's observations as rows `[num_envs, num_agents, width]` of f32 (environment
    /// major), each zero-padded to `width` (at least the longest observation): one pass that
    /// writes the new buffer straight from the batch's (`final_obs`: the final observations of
    /// the episodes that ended in the last step).
    #[pyo3(signature = (width, final_obs=false))]
    fn agent_rows<'py>(&self, py: Python<'py>, width: usize, final_obs: bool) -> PyResult<Bound<'py, PyByteArray>> {
        let dims = self.vec.obs_dims();
        if dims.iter().any(|d| *d > width) {
            return Err(PyValueError::new_err(format!("width {width} is below an observation length ({dims:?})")));
        }
        let (m, n) = (self.vec.num_envs(), self.vec.num_agents());
        let sources: Vec<&[f32]> =
            (0..n).map(|a| if final_obs { self.vec.final_observations(a) } else { self.vec.observations(a) }).collect();
        // the new bytearray starts zeroed, so only the observations are written
        PyByteArray::new_with(py, m * n * width * 4, |buf| {
            for (k, env_rows) in buf.chunks_exact_mut(n * width * 4).enumerate() {
                for ((out, src), &d) in env_rows.chunks_exact_mut(width * 4).zip(&sources).zip(dims) {
                    for (o, x) in out[..d * 4].chunks_exact_mut(4).zip(&src[k * d..(k + 1) * d]) {
                        o.copy_from_slice(&x.to_le_bytes());
                    }
                }
            }
            Ok(())
        })
    }

    /// Agent `a`'s rewards, f64 bytes `[num_envs]`.
    fn rewards<'py>(&self, py: Python<'py>, a: usize) -> PyResult<Bound<'py, PyBytes>> {
        f64_bytes(py, self.vec.rewards(self.agent(a)?))
    }

    /// Agent `a`'s termination flags, one byte per environment.
    fn terminations<'py>(&self, py: Python<'py>, a: usize) -> PyResult<Bound<'py, PyBytes>> {
        Ok(bool_bytes(py, self.vec.terminations(self.agent(a)?)))
    }

    /// Agent `a`'s truncation flags, one byte per environment.
    fn truncations<'py>(&self, py: Python<'py>, a: usize) -> PyResult<Bound<'py, PyBytes>> {
        Ok(bool_bytes(py, self.vec.truncations(self.agent(a)?)))
    }

    /// Which environments ended an episode in the last step, one byte each.
    fn ended<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        bool_bytes(py, self.vec.ended())
    }
}

/// One learner of any family the agent interface offers; serialisable whole (the snapshot of
/// `Agent.to_bytes`).
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(tag = "family", content = "state", rename_all = "kebab-case")]
enum Learner {
    MakTd(Box<MakTd>),
    MakSr(Box<MakSr>),
    Dqn(Box<Dqn>),
}

impl Learner {
    fn get_mut(&mut self) -> &mut dyn AgentLearner {
        match self {
            Learner::MakTd(l) => l.as_mut(),
            Learner::MakSr(l) => l.as_mut(),
            Learner::Dqn(l) => l.as_mut(),
        }
    }

    /// Check a decoded learner against every invariant its code relies on
    /// ([`makrl_core::Validate`]) and against the header's `obs_dim` and `n_actions`; the
    /// error names the field's path, e.g. `state.q.theta.kalman.cov: …`.
    fn validate_for(&self, obs_dim: usize, n_actions: usize) -> Result<(), makrl_core::InvalidState> {
        use makrl_core::Validate;
        let mut path = makrl_core::FieldPath::default();
        path.at("state", |path| {
            let shape = match self {
                Learner::MakTd(l) => {
                    l.validate_state(path)?;
                    (l.features().obs_dim(), l.features().n_actions())
                }
                Learner::MakSr(l) => {
                    l.validate_state(path)?;
                    (l.features().obs_dim(), l.features().n_actions())
                }
                Learner::Dqn(l) => {
                    l.validate_state(path)?;
                    l.shape()
                }
            };
            if shape == (obs_dim, n_actions) {
                Ok(())
            } else {
                Err(path.invalid(
                    "",
                    format!(
                        "built for observations of length {} and {} actions, the header says {obs_dim} and {n_actions}",
                        shape.0, shape.1
                    ),
                ))
            }
        })
    }

    fn family(&self) -> &'static str {
        match self {
            Learner::MakTd(_) => "mak-td",
            Learner::MakSr(_) => "mak-sr",
            Learner::Dqn(_) => "dqn",
        }
    }
}

/// What an agent snapshot says besides the learner's state (readable with `head -2 <file>`).
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct AgentMeta {
    family: String,
    preset: String,
    obs_dim: usize,
    n_actions: usize,
    seed: u64,
    /// Whether the next `act` begins an episode.
    episode_start: bool,
    makrl_version: String,
}

/// The snapshot kind of a Python agent.
const AGENT_KIND: &str = "makrl-py/agent";
/// The layout version of [`Learner`] and [`AgentMeta`] (2: the DQN networks are f32).
const AGENT_SCHEMA: u32 = 2;

/// A learner of `family` ("mak-td", "mak-sr", "dqn") and `preset` for a discrete action space.
fn learner(family: &str, preset: &str, obs_dim: usize, n_actions: usize, seed: u64) -> PyResult<Learner> {
    let seed = SeedTree::new(seed);
    let unknown =
        |what: &str, known: &str| PyValueError::new_err(format!("unknown {what} {preset:?} (one of {known})"));
    if preset == "faithful" && (family == "mak-td" || family == "mak-sr") {
        return Err(PyValueError::new_err(
            "preset \"faithful\" acts by the paper's rule, which simulates every action in the environment \
             (a lookahead that an agent in your own loop does not have): run it on a scenario file with \
             makrl.run, or pick principled, principled-lstd or principled-kalman",
        ));
    }
    Ok(match family {
        "mak-td" => {
            let builder = match preset {
                "principled" => MakTdParams::principled(),
                "principled-lstd" => MakTdParams::principled_lstd(),
                "principled-kalman" => MakTdParams::principled_kalman(),
                "principled-fourier" => MakTdParams::principled_fourier(),
                "principled-torso" => MakTdParams::principled_torso(),
                _ => {
                    return Err(unknown(
                        "MAK-TD preset",
                        "principled, principled-lstd, principled-kalman, principled-fourier, principled-torso",
                    ));
                }
            };
            let params = builder.check().map_err(value_error)?;
            Learner::MakTd(Box::new(MakTd::new(params, n_actions, obs_dim, seed).map_err(value_error)?))
        }
        "mak-sr" => {
            let builder = match preset {
                "principled" => MakSrParams::principled(),
                "principled-lstd" => MakSrParams::principled_lstd(),
                "principled-kalman" => MakSrParams::principled_kalman(),
                "principled-fourier" => MakSrParams::principled_fourier(),
                "principled-torso" => MakSrParams::principled_torso(),
                _ => {
                    return Err(unknown(
                        "MAK-SR preset",
                        "principled, principled-lstd, principled-kalman, principled-fourier, principled-torso",
                    ));
                }
            };
            let params = builder.check().map_err(value_error)?;
            Learner::MakSr(Box::new(MakSr::new(params, n_actions, obs_dim, seed).map_err(value_error)?))
        }
        "dqn" => {
            let params = match preset {
                "paper-lineage" => DqnParams::paper_lineage(),
                "openai-maddpg" => DqnParams::openai_maddpg(),
                _ => return Err(unknown("DQN preset", "paper-lineage, openai-maddpg")),
            };
            Learner::Dqn(Box::new(Dqn::new(params, n_actions, obs_dim, seed).map_err(value_error)?))
        }
        other => return Err(PyValueError::new_err(format!("unknown learner {other:?} (mak-td, mak-sr, dqn)"))),
    })
}

/// A single-agent learner over a discrete action space (the agents of `makrl.agents`).
#[pyclass(name = "Agent", module = "makrl._native")]
struct PyAgent {
    /// Behind a lock because Python objects may be shared between threads (free-threaded
    /// builds); the learner itself is single-threaded.
    learner: std::sync::Mutex<Learner>,
    preset: String,
    seed: u64,
    obs_dim: usize,
    n_actions: usize,
    episode_start: bool,
    diagnostics: StepDiagnostics,
}

#[pymethods]
impl PyAgent {
    /// `Agent(family, preset, obs_dim, n_actions, seed)`.
    #[new]
    fn new(family: &str, preset: &str, obs_dim: usize, n_actions: usize, seed: u64) -> PyResult<Self> {
        if obs_dim == 0 || n_actions == 0 {
            return Err(PyValueError::new_err("obs_dim and n_actions must be at least 1"));
        }
        Ok(Self {
            learner: std::sync::Mutex::new(learner(family, preset, obs_dim, n_actions, seed)?),
            preset: preset.to_string(),
            seed,
            obs_dim,
            n_actions,
            episode_start: true,
            diagnostics: StepDiagnostics::default(),
        })
    }

    /// An action for `observation`: the exploration rule with `explore`, else greedy.
    #[pyo3(signature = (observation, explore=true))]
    fn act(&mut self, observation: Vec<f64>, explore: bool) -> PyResult<usize> {
        if observation.len() != self.obs_dim {
            return Err(PyValueError::new_err(format!(
                "observation of length {}, expected {}",
                observation.len(),
                self.obs_dim
            )));
        }
        // refused before an episode would begin (which may draw from the posterior)
        if !observation.iter().all(|v| v.is_finite()) {
            return Err(PyValueError::new_err("observation: every entry must be finite"));
        }
        let mode = if explore { Mode::Train } else { Mode::Test };
        let learner = self.learner.get_mut().unwrap_or_else(std::sync::PoisonError::into_inner).get_mut();
        if self.episode_start {
            learner.begin_episode(mode);
            self.episode_start = false;
        }
        match learner.act(&observation, mode, ActContext { agent: 0, lookahead: None }).map_err(value_error)? {
            Action::Discrete(k) => Ok(k),
            Action::Continuous(_) => Err(PyRuntimeError::new_err("the learner chose a continuous action")),
        }
    }

    /// Learn from one transition; `terminated or truncated` starts a new episode at the next
    /// `act`. Returns the step's squared TD error, if the learner reports one.
    fn learn(
        &mut self,
        observation: Vec<f64>,
        action: usize,
        reward: f64,
        next_observation: Vec<f64>,
        terminated: bool,
        truncated: bool,
    ) -> PyResult<Option<f64>> {
        if observation.len() != self.obs_dim || next_observation.len() != self.obs_dim {
            return Err(PyValueError::new_err(format!("observations must have length {}", self.obs_dim)));
        }
        if action >= self.n_actions {
            return Err(PyValueError::new_err(format!("action {action} is outside 0..{}", self.n_actions)));
        }
        let transition = AgentTransition {
            agent: 0,
            observation: &observation,
            action: Action::Discrete(action),
            reward,
            next_observation: &next_observation,
            terminal: terminated,
            episode_end: terminated || truncated,
        };
        self.diagnostics = StepDiagnostics::default();
        let learner = self.learner.get_mut().unwrap_or_else(std::sync::PoisonError::into_inner).get_mut();
        learner.learn(&transition, &mut self.diagnostics).map_err(value_error)?;
        if terminated || truncated {
            self.episode_start = true;
        }
        Ok(self.diagnostics.td_sq_error)
    }

    /// The agent's whole state as a makrl snapshot (a `makrl-snapshot 1` line, a JSON header
    /// line, a checksum line and a CBOR body): filters, MMAE bank, RBF banks, networks,
    /// optimiser moments, replay memory, exploration state and random streams.
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let guard = self.learner.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let learner = &*guard;
        let meta = AgentMeta {
            family: learner.family().to_string(),
            preset: self.preset.clone(),
            obs_dim: self.obs_dim,
            n_actions: self.n_actions,
            seed: self.seed,
            episode_start: self.episode_start,
            makrl_version: env!("CARGO_PKG_VERSION").to_string(),
        };
        let bytes = makrl_snapshot::write(AGENT_KIND, AGENT_SCHEMA, &meta, learner).map_err(value_error)?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// An agent from the bytes of [`PyAgent::to_bytes`]; a damaged snapshot, one of another
    /// kind or of another layout version raises `ValueError`.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        let (meta, learner): (AgentMeta, Learner) =
            makrl_snapshot::read(data, AGENT_KIND, AGENT_SCHEMA).map_err(value_error)?;
        if meta.family != learner.family() {
            return Err(PyValueError::new_err(format!(
                "the snapshot's header says {:?}, its state holds {:?}",
                meta.family,
                learner.family()
            )));
        }
        learner
            .validate_for(meta.obs_dim, meta.n_actions)
            .map_err(|e| PyValueError::new_err(format!("invalid agent state: {e}")))?;
        Ok(Self {
            learner: std::sync::Mutex::new(learner),
            preset: meta.preset,
            seed: meta.seed,
            obs_dim: meta.obs_dim,
            n_actions: meta.n_actions,
            episode_start: meta.episode_start,
            diagnostics: StepDiagnostics::default(),
        })
    }

    /// (family, preset, obs_dim, n_actions, seed) of the agent.
    fn describe(&self) -> (String, String, usize, usize, u64) {
        let learner = self.learner.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        (learner.family().to_string(), self.preset.clone(), self.obs_dim, self.n_actions, self.seed)
    }
}

/// A runner error as the Python exception that fits it: `ValueError` for a bad scenario file,
/// argument, agents file or results folder (damaged or missing results), `OSError` for a file
/// that cannot be read or written, `RuntimeError` otherwise.
fn runner_error(e: makrl_runner::RunnerError) -> PyErr {
    use makrl_runner::RunnerError as E;
    match e {
        E::Config { .. } | E::Argument { .. } | E::Agents { .. } | E::Incomplete { .. } => {
            PyValueError::new_err(e.to_string())
        }
        E::Io { .. } => pyo3::exceptions::PyOSError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

fn load_scenario(path: &std::path::Path, quick: bool) -> PyResult<makrl_runner::Scenario> {
    let s = makrl_runner::Scenario::load(path).map_err(runner_error)?;
    Ok(if quick { s.quick() } else { s })
}

/// Run every algorithm and repeat of a scenario file (finished repeats are resumed), with the
/// GIL released; returns (the results as JSON, how many repeats were computed, the summary
/// table in markdown, the note for resumed repeats whose agents were not saved, if any).
#[pyfunction]
#[pyo3(signature = (scenario, out, jobs, quick=false, save_agents=false, save_every=None, tensorboard=None))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    scenario: std::path::PathBuf,
    out: std::path::PathBuf,
    jobs: usize,
    quick: bool,
    save_agents: bool,
    save_every: Option<usize>,
    tensorboard: Option<std::path::PathBuf>,
) -> PyResult<(String, usize, String, Option<String>)> {
    let mut opts = makrl_runner::RunOptions::new(out, jobs);
    opts.save_agents = save_agents;
    opts.save_every = save_every;
    opts.tensorboard = tensorboard;
    opts.check().map_err(runner_error)?;
    let s = load_scenario(&scenario, quick)?;
    let (results, computed) = py.detach(|| makrl_runner::run_experiment(&s, &opts)).map_err(runner_error)?;
    let json = serde_json::to_string(&results).map_err(value_error)?;
    let note = opts.unsaved_agents_note(results.len() - computed);
    Ok((json, computed, makrl_runner::summary_markdown(&s.name, &results), note))
}

/// Greedy episodes of saved runner agents on a scenario file's environment (`makrl evaluate`),
/// with the GIL released; returns the evaluation as JSON.
#[pyfunction]
#[pyo3(signature = (scenario, agents, episodes, seed, quick=false))]
fn evaluate(
    py: Python<'_>,
    scenario: std::path::PathBuf,
    agents: std::path::PathBuf,
    episodes: usize,
    seed: u64,
    quick: bool,
) -> PyResult<String> {
    let s = load_scenario(&scenario, quick)?;
    let evaluation = py.detach(|| makrl_runner::evaluate_agents(&s, &agents, episodes, seed)).map_err(runner_error)?;
    serde_json::to_string(&evaluation).map_err(value_error)
}

/// The `makrl._native` module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyAgent>()?;
    Ok(())
}
