//! A fixed-capacity replay memory with seeded uniform sampling.

use makrl_core::{LearnerError, ParamCheck, ParamError};
use rand::{Rng, RngExt};

/// The replay settings every replay learner checks alike: an update every ≥ 1 steps, a
/// minibatch of at least 1 and at most the capacity and [`MAX_BATCH`], a capacity of at most
/// [`MAX_REPLAY`]. The error names the field, from `c`.
pub fn check_replay(
    c: &ParamCheck,
    update_every: usize,
    batch_size: usize,
    replay_capacity: usize,
) -> Result<(), ParamError> {
    if update_every == 0 {
        return Err(c.error("update_every", "must be at least 1"));
    }
    if batch_size == 0 || replay_capacity < batch_size {
        return Err(c.error("batch_size", "must be ≥ 1 and at most replay_capacity"));
    }
    if batch_size > MAX_BATCH {
        return Err(c.error("batch_size", format!("{batch_size} is more than {MAX_BATCH}")));
    }
    if replay_capacity > MAX_REPLAY {
        return Err(c.error("replay_capacity", format!("{replay_capacity} transitions are more than {MAX_REPLAY}")));
    }
    Ok(())
}

/// Hidden widths: at most [`MAX_LAYERS`] layers, each of 1 to [`MAX_WIDTH`] units. The error
/// names `field`, from `c`.
pub fn check_hidden(c: &ParamCheck, field: &'static str, widths: &[usize]) -> Result<(), ParamError> {
    if widths.len() > MAX_LAYERS {
        return Err(c.error(field, format!("{} hidden layers are more than {MAX_LAYERS}", widths.len())));
    }
    if widths.contains(&0) {
        return Err(c.error(field, "a layer has width 0"));
    }
    match widths.iter().find(|w| **w > MAX_WIDTH) {
        Some(w) => Err(c.error(field, format!("a layer of {w} units is wider than {MAX_WIDTH}"))),
        None => Ok(()),
    }
}

/// Largest minibatch.
pub const MAX_BATCH: usize = 65_536;
/// Largest replay memory, in transitions.
pub const MAX_REPLAY: usize = 10_000_000;
/// Most hidden layers of a network.
pub const MAX_LAYERS: usize = 16;
/// Widest hidden layer.
pub const MAX_WIDTH: usize = 4096;
/// Most values a replay memory holds (4 GiB of f32).
pub const MAX_REPLAY_VALUES: usize = 1 << 30;

/// A ring buffer of (s, a, r, s', terminal).
///
/// Each transition is one row of f32 values, `[s | s' | a | r]`, so that a sampled transition
/// is read from one place (two or three cache lines at the paper's sizes rather than five
/// arrays' worth). The networks train in f32, so the values are rounded once, when pushed,
/// rather than at every gather: every learner used them only rounded, and its results are
/// unchanged.
///
/// A snapshot stores the filled transitions only (the ring fills `0..len` before it wraps, so
/// they are the prefix), as f64 arrays, and a loaded memory is padded back to its capacity.
#[derive(Clone, Debug, serde::Deserialize)]
#[serde(try_from = "StoredReplay<'static>")]
pub struct Replay {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    /// `capacity` rows of [`Replay::row_len`] values.
    rows: Vec<f32>,
    terminals: Vec<bool>,
}

/// [`Replay`] as a snapshot stores it: the filled prefix of each array (read by this, written
/// by [`StoredReplayOut`]).
#[derive(serde::Deserialize)]
struct StoredReplay<'a> {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    next: usize,
    obs: std::borrow::Cow<'a, [f64]>,
    next_obs: std::borrow::Cow<'a, [f64]>,
    actions: std::borrow::Cow<'a, [f64]>,
    rewards: std::borrow::Cow<'a, [f64]>,
    terminals: std::borrow::Cow<'a, [bool]>,
}

/// One array of [`StoredReplay`] written straight from the rows, each value widened to f64
/// (no copy of the memory is made to save it).
struct Widened<'a> {
    replay: &'a Replay,
    part: fn(&Replay, usize) -> &[f32],
}

impl serde::Serialize for Widened<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let r = self.replay;
        // the length up front, so the encoding is the definite-length array a slice gives
        let per = if r.len == 0 { 0 } else { (self.part)(r, 0).len() };
        let mut seq = s.serialize_seq(Some(r.len * per))?;
        for i in 0..r.len {
            for &v in (self.part)(r, i) {
                seq.serialize_element(&f64::from(v))?;
            }
        }
        seq.end()
    }
}

/// [`StoredReplay`]'s fields, in its order, as a save writes them.
#[derive(serde::Serialize)]
struct StoredReplayOut<'a> {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    next: usize,
    obs: Widened<'a>,
    next_obs: Widened<'a>,
    actions: Widened<'a>,
    rewards: Widened<'a>,
    terminals: &'a [bool],
}

impl serde::Serialize for Replay {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let widened = |part: fn(&Replay, usize) -> &[f32]| Widened { replay: self, part };
        StoredReplayOut {
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            capacity: self.capacity,
            next: self.next,
            obs: widened(Replay::obs),
            next_obs: widened(Replay::next_obs),
            actions: widened(Replay::action),
            rewards: widened(|r, i| {
                let row = r.row(i);
                &row[row.len() - 1..]
            }),
            terminals: &self.terminals[..self.len],
        }
        .serialize(s)
    }
}

impl TryFrom<StoredReplay<'static>> for Replay {
    type Error = String;

    fn try_from(s: StoredReplay<'static>) -> Result<Self, String> {
        let len = s.rewards.len();
        // bounds that keep the padded arrays' sizes from overflowing (a damaged or hand-made file)
        const MAX_DIM: usize = 1 << 24;
        let sized = |dim: usize| s.capacity.checked_mul(dim).is_some_and(|v| v <= 1 << 34);
        let consistent = (1..=MAX_REPLAY).contains(&s.capacity)
            && (1..=MAX_DIM).contains(&s.obs_dim)
            && (1..=MAX_DIM).contains(&s.act_dim)
            && sized(2 * s.obs_dim + s.act_dim + 1)
            && len <= s.capacity
            && (s.next == len % s.capacity.max(1) || (len == s.capacity && s.next < s.capacity))
            && s.terminals.len() == len
            && Some(s.obs.len()) == len.checked_mul(s.obs_dim)
            && s.next_obs.len() == s.obs.len()
            && Some(s.actions.len()) == len.checked_mul(s.act_dim);
        if !consistent {
            return Err(format!(
                "inconsistent replay memory: capacity {}, next {}, {len} rewards, {} terminals, {} observation values of dimension {}, {} action values of dimension {}",
                s.capacity,
                s.next,
                s.terminals.len(),
                s.obs.len(),
                s.obs_dim,
                s.actions.len(),
                s.act_dim
            ));
        }
        let (d, k) = (s.obs_dim, s.act_dim);
        let mut r = Replay::try_new(s.capacity, d, k).map_err(|e| e.to_string())?;
        for i in 0..len {
            r.write_row(
                i,
                &s.obs[i * d..(i + 1) * d],
                &s.actions[i * k..(i + 1) * k],
                s.rewards[i],
                &s.next_obs[i * d..(i + 1) * d],
                s.terminals[i],
            );
        }
        r.len = len;
        r.next = s.next;
        Ok(r)
    }
}

impl Replay {
    /// A memory of `capacity` transitions with observations of `obs_dim` and actions stored as
    /// `act_dim` reals (a discrete action is stored as one value).
    ///
    /// A memory of more than [`MAX_REPLAY_VALUES`] values (the capacity times the values of a
    /// transition) is refused: a large observation times a large capacity would otherwise ask
    /// the allocator for more than the machine has and abort the process.
    pub fn try_new(capacity: usize, obs_dim: usize, act_dim: usize) -> Result<Self, LearnerError> {
        let too_large = || {
            LearnerError::Unsupported(format!(
                "a replay memory of {capacity} transitions of 2 × {obs_dim} + {act_dim} + 1 values each is more than \
                 {MAX_REPLAY_VALUES} values ({} GiB of f32)",
                (MAX_REPLAY_VALUES * 4) >> 30
            ))
        };
        let row = obs_dim.checked_mul(2).and_then(|v| v.checked_add(act_dim)).and_then(|v| v.checked_add(1));
        let values =
            row.and_then(|row| capacity.checked_mul(row)).filter(|v| *v <= MAX_REPLAY_VALUES).ok_or_else(too_large)?;
        Ok(Self {
            obs_dim,
            act_dim,
            capacity,
            len: 0,
            next: 0,
            rows: vec![0.0; values],
            terminals: vec![false; capacity],
        })
    }

    /// Values per stored transition: s, s', a and r.
    fn row_len(&self) -> usize {
        2 * self.obs_dim + self.act_dim + 1
    }

    fn row(&self, i: usize) -> &[f32] {
        let n = self.row_len();
        &self.rows[i * n..(i + 1) * n]
    }

    fn write_row(&mut self, i: usize, obs: &[f64], action: &[f64], reward: f64, next_obs: &[f64], terminal: bool) {
        let (d, n) = (self.obs_dim, self.row_len());
        let row = &mut self.rows[i * n..(i + 1) * n];
        let (o, rest) = row.split_at_mut(d);
        let (no, rest) = rest.split_at_mut(d);
        let (a, r) = rest.split_at_mut(self.act_dim);
        for (dst, src) in [(o, obs), (no, next_obs), (a, action)] {
            for (v, &x) in dst.iter_mut().zip(src) {
                *v = x as f32;
            }
        }
        r[0] = reward as f32;
        self.terminals[i] = terminal;
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True before the first push.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// The ring's cursor: where the next transition is written.
    pub fn next_index(&self) -> usize {
        self.next
    }

    /// The indices of the stored transitions, oldest first: `next..capacity` then `0..next`
    /// once the ring is full (the oldest is the one the next push overwrites), `0..len` before.
    pub fn chronological(&self) -> impl DoubleEndedIterator<Item = usize> + Clone + use<> {
        // before the ring is full the cursor is the fill count
        let wrapped = if self.len == self.capacity { self.next..self.capacity } else { 0..0 };
        wrapped.chain(0..self.next)
    }

    /// Add a transition, overwriting the oldest when full. The values are kept rounded to f32.
    pub fn push(&mut self, obs: &[f64], action: &[f64], reward: f64, next_obs: &[f64], terminal: bool) {
        assert!(
            obs.len() == self.obs_dim && next_obs.len() == self.obs_dim && action.len() == self.act_dim,
            "a transition of the replay memory's shape"
        );
        self.write_row(self.next, obs, action, reward, next_obs, terminal);
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// `batch` indices drawn uniformly with replacement.
    pub fn sample<R: Rng>(&self, batch: usize, rng: &mut R) -> Vec<usize> {
        (0..batch).map(|_| rng.random_range(0..self.len)).collect()
    }

    /// Observation of entry `i`.
    pub fn obs(&self, i: usize) -> &[f32] {
        &self.row(i)[..self.obs_dim]
    }

    /// Next observation of entry `i`.
    pub fn next_obs(&self, i: usize) -> &[f32] {
        &self.row(i)[self.obs_dim..2 * self.obs_dim]
    }

    /// Action of entry `i`.
    pub fn action(&self, i: usize) -> &[f32] {
        let d = 2 * self.obs_dim;
        &self.row(i)[d..d + self.act_dim]
    }

    /// Reward of entry `i`.
    pub fn reward(&self, i: usize) -> f32 {
        self.row(i)[self.row_len() - 1]
    }

    /// Terminal flag of entry `i`.
    pub fn terminal(&self, i: usize) -> bool {
        self.terminals[i]
    }

    /// Bytes held (allocated capacity).
    pub fn memory_bytes(&self) -> usize {
        self.rows.len() * size_of::<f32>() + self.terminals.len()
    }
}

/// Whether every value survives the rounding to f32 that the replay memory and the networks
/// apply: finite, and no larger in magnitude than `f32::MAX` (1e39 is a finite f64 but an
/// infinite f32, which would turn the first batch that samples it into NaN weights).
pub fn fits_f32<'a>(values: impl IntoIterator<Item = &'a f64>) -> bool {
    values.into_iter().all(|v| v.abs() <= f64::from(f32::MAX))
}

/// Copy `src` (an observation or action, f64 as the environment gives it) into `dst`, a column
/// of an f32 network batch, rounding each entry.
pub fn copy_rounded(dst: &mut [f32], src: &[f64]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = s as f32;
    }
}

impl Replay {
    /// Check a decoded memory at `path` (its ring was checked when it was decoded: the fill
    /// count within the capacity, the cursor at the fill count or inside a full ring): of
    /// `obs_dim`-dimensional observations and `act_dim`-dimensional actions, of `capacity`
    /// transitions, every stored value finite.
    pub fn validate_for(
        &self,
        path: &makrl_core::FieldPath,
        obs_dim: usize,
        act_dim: usize,
        capacity: usize,
    ) -> Result<(), makrl_core::InvalidState> {
        path.check_eq("obs_dim", self.obs_dim, obs_dim)?;
        path.check_eq("act_dim", self.act_dim, act_dim)?;
        path.check_eq("capacity", self.capacity, capacity)?;
        path.check_len_at_most("rewards", self.len, self.capacity)?;
        path.check_index("next", self.next, self.capacity)?;
        for i in 0..self.len {
            let row = self.row(i);
            if let Some(k) = row.iter().position(|v| !v.is_finite()) {
                return Err(
                    path.invalid("", format!("transition {i}: value {k} of its row, {}, is not finite", row[k]))
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod snapshot_tests {
    use super::*;

    /// The stored form with every field free, to write what a damaged or hand-made file holds.
    #[derive(serde::Serialize)]
    struct Raw {
        obs_dim: usize,
        act_dim: usize,
        capacity: usize,
        next: usize,
        obs: Vec<f64>,
        next_obs: Vec<f64>,
        actions: Vec<f64>,
        rewards: Vec<f64>,
        terminals: Vec<bool>,
    }

    fn load(raw: &Raw) -> Result<Replay, makrl_snapshot::SnapshotError> {
        let bytes = makrl_snapshot::write("t", 1, &(), raw).unwrap();
        makrl_snapshot::read::<(), Replay>(&bytes, "t", 1).map(|(_, r)| r)
    }

    fn raw(capacity: usize, obs_dim: usize, len: usize, next: usize) -> Raw {
        Raw {
            obs_dim,
            act_dim: 1,
            capacity,
            next,
            obs: vec![0.5; len * obs_dim],
            next_obs: vec![0.5; len * obs_dim],
            actions: vec![1.0; len],
            rewards: vec![-1.0; len],
            terminals: vec![false; len],
        }
    }

    #[test]
    fn a_transition_is_kept_as_the_f32_values_the_networks_read() {
        let mut r = Replay::try_new(3, 2, 1).unwrap();
        r.push(&[0.1, -1.0 / 3.0], &[2.0], -0.7, &[1e-3, 5.0], true);
        assert_eq!(r.obs(0), &[0.1f32, -1.0f32 / 3.0]);
        assert_eq!(r.next_obs(0), &[1e-3f32, 5.0]);
        assert_eq!((r.action(0), r.reward(0), r.terminal(0)), (&[2.0f32][..], -0.7f32, true));
        // a memory saved with f64 values (as stored before the f32 rows) loads to the same
        // rounded values, so a resumed learner trains on what it would have gathered
        let old = Raw {
            obs: vec![0.1, -1.0 / 3.0],
            next_obs: vec![1e-3, 5.0],
            actions: vec![2.0],
            rewards: vec![-0.7],
            terminals: vec![true],
            ..raw(3, 2, 1, 1)
        };
        let loaded = load(&old).unwrap();
        assert_eq!((loaded.obs(0), loaded.next_obs(0), loaded.reward(0)), (r.obs(0), r.next_obs(0), r.reward(0)));
        assert_eq!(r.memory_bytes(), 3 * (2 * 2 + 1 + 1) * 4 + 3);
    }

    #[test]
    fn chronological_order_is_push_order() {
        let mut r = Replay::try_new(4, 1, 1).unwrap();
        let order = |r: &Replay| r.chronological().collect::<Vec<_>>();
        let pushed = |r: &Replay| r.chronological().map(|i| r.obs(i)[0]).collect::<Vec<_>>();
        assert_eq!(order(&r), Vec::<usize>::new());
        for k in 0..3 {
            r.push(&[k as f64], &[0.0], 0.0, &[0.0], false);
        }
        assert_eq!(order(&r), [0, 1, 2]);
        r.push(&[3.0], &[0.0], 0.0, &[0.0], false);
        // full, the cursor back at 0
        assert_eq!(order(&r), [0, 1, 2, 3]);
        for k in 4..7 {
            r.push(&[k as f64], &[0.0], 0.0, &[0.0], false);
        }
        assert_eq!(order(&r), [3, 0, 1, 2]);
        assert_eq!(pushed(&r), [3.0, 4.0, 5.0, 6.0]);
        assert_eq!(r.chronological().rev().collect::<Vec<_>>(), [2, 1, 0, 3]);
        // a loaded memory keeps the order
        let bytes = makrl_snapshot::write("t", 1, &(), &r).unwrap();
        let (_, back): ((), Replay) = makrl_snapshot::read(&bytes, "t", 1).unwrap();
        assert_eq!(pushed(&back), [3.0, 4.0, 5.0, 6.0]);
    }

    #[test]
    fn a_stored_memory_round_trips_and_a_bad_one_is_refused() {
        let mut r = Replay::try_new(4, 2, 1).unwrap();
        for k in 0..6 {
            r.push(&[k as f64, 1.0], &[1.0], -(k as f64), &[0.0, 0.0], k == 5);
        }
        let bytes = makrl_snapshot::write("t", 1, &(), &r).unwrap();
        let (_, back): ((), Replay) = makrl_snapshot::read(&bytes, "t", 1).unwrap();
        assert_eq!(makrl_snapshot::write("t", 1, &(), &back).unwrap(), bytes);
        // the bytes of the f64 arrays a save has always written (the ring wrapped: entries 4, 5
        // overwrote 0, 1)
        let arrays = Raw {
            obs_dim: 2,
            act_dim: 1,
            capacity: 4,
            next: 2,
            obs: vec![4.0, 1.0, 5.0, 1.0, 2.0, 1.0, 3.0, 1.0],
            next_obs: vec![0.0; 8],
            actions: vec![1.0; 4],
            rewards: vec![-4.0, -5.0, -2.0, -3.0],
            terminals: vec![false, true, false, false],
        };
        assert_eq!(makrl_snapshot::write("t", 1, &(), &arrays).unwrap(), bytes);
        assert!(load(&raw(4, 2, 3, 3)).is_ok());
        for (what, bad) in [
            ("capacity 0", raw(0, 2, 0, 0)),
            ("observations of 2^40 values each", raw(4, 1 << 40, 0, 0)),
            ("more transitions than room", raw(2, 2, 3, 1)),
            ("next past the filled part", raw(4, 2, 2, 3)),
        ] {
            assert!(matches!(load(&bad), Err(makrl_snapshot::SnapshotError::Body(_))), "{what}");
        }
    }
}
