//! Helpers every scenario shares: agent naming, body and landmark constructors, the palette,
//! the observation [`Writer`], relative positions and the uniform reset of positions.

use super::argsort::numpy_argsort;
use super::{ObsPart, ObsSegment, SortScratch};
use crate::rng::ResetRng;
use crate::world::{AgentBody, LandmarkBody, World};

/// simple_spread's agents.
pub(super) const SPREAD_COLOR: [f64; 3] = [0.35, 0.35, 0.85];
/// simple_spread's landmarks and simple_tag's obstacles.
pub(super) const LANDMARK_COLOR: [f64; 3] = [0.25, 0.25, 0.25];
/// simple_tag's prey.
pub(super) const GOOD_COLOR: [f64; 3] = [0.35, 0.85, 0.35];
/// The adversaries of simple_adversary and simple_tag.
pub(super) const ADV_COLOR: [f64; 3] = [0.85, 0.35, 0.35];

/// Names in the modern (`adversary_0`, `agent_0`) or legacy (`agent 0`) convention.
pub(super) fn agent_name(legacy: bool, adversary: bool, team_index: usize, world_index: usize) -> String {
    if legacy {
        format!("agent {world_index}")
    } else if adversary {
        format!("adversary_{team_index}")
    } else {
        format!("agent_{team_index}")
    }
}

/// A movable, silent agent of mass 1 with the default force gain and no speed clamp.
pub(super) fn body(name: String, adversary: bool, size: f64, collide: bool, color: [f64; 3]) -> AgentBody {
    AgentBody {
        name,
        adversary,
        size,
        accel: None,
        max_speed: None,
        collide,
        movable: true,
        silent: true,
        mass: 1.0,
        color,
    }
}

/// Landmark `j`, named `landmark {j}` in both conventions.
pub(super) fn landmark(j: usize, size: f64, collide: bool, color: [f64; 3]) -> LandmarkBody {
    LandmarkBody { name: format!("landmark {j}"), size, collide, color }
}

/// Every agent at rest at a uniform position in [−1, 1]² (x before y) with a zero utterance.
pub(super) fn reset_agents(world: &mut World, rng: &mut ResetRng) {
    for st in &mut world.state.agents {
        let x = rng.uniform(-1.0, 1.0);
        let y = rng.uniform(-1.0, 1.0);
        st.p_pos = [x, y];
        st.p_vel = [0.0, 0.0];
    }
    world.state.comm.fill(0.0);
}

/// Landmarks `range` at rest at uniform positions in [−`lim`, `lim`]² (x before y).
pub(super) fn reset_landmarks(world: &mut World, rng: &mut ResetRng, range: std::ops::Range<usize>, lim: f64) {
    for st in &mut world.state.landmarks[range] {
        let x = rng.uniform(-lim, lim);
        let y = rng.uniform(-lim, lim);
        st.p_pos = [x, y];
        st.p_vel = [0.0, 0.0];
    }
}

/// Every agent, then every landmark, at rest at uniform positions: agents in [−1, 1]²,
/// landmarks in [−`landmark_lim`, `landmark_lim`]² (x before y for each entity; mpe.md §5
/// reset orders). A scenario that draws a goal does so before calling this.
pub(super) fn reset_positions(world: &mut World, rng: &mut ResetRng, landmark_lim: f64) {
    reset_agents(world, rng);
    let nl = world.landmarks.len();
    reset_landmarks(world, rng, 0..nl, landmark_lim);
}

/// Writes values into a fixed-length buffer (an agent's observation, no allocation), and,
/// when asked for the layout, what each stretch of it holds.
pub(super) struct Writer<'a> {
    /// The buffer, of the agent's observation length.
    pub(super) out: &'a mut [f64],
    /// How many values have been written.
    pub(super) at: usize,
    /// The layout being recorded ([`crate::Scenario::observation_layout`]), if any.
    pub(super) layout: Option<&'a mut Vec<ObsSegment>>,
}

impl Writer<'_> {
    /// Note that the next `len` values hold `part` (consecutive [`ObsPart::Other`] values
    /// merge into one segment).
    #[inline(always)]
    fn note(&mut self, part: ObsPart, len: usize) {
        if let Some(layout) = self.layout.as_deref_mut() {
            record(layout, ObsSegment { part, start: self.at, len });
        }
    }

    /// Append a 2-vector that holds `part`.
    #[inline]
    pub(super) fn put2_as(&mut self, part: ObsPart, v: [f64; 2]) {
        self.note(part, 2);
        self.out[self.at] = v[0];
        self.out[self.at + 1] = v[1];
        self.at += 2;
    }

    /// Append `n` zeros of no kind the layout names (silent agents' communication).
    #[inline]
    pub(super) fn put_zeros(&mut self, n: usize) {
        self.note(ObsPart::Other, n);
        self.out[self.at..self.at + n].fill(0.0);
        self.at += n;
    }

    /// Append a slice of no kind the layout names (colours, communication, flags).
    #[inline]
    pub(super) fn put(&mut self, vals: &[f64]) {
        self.note(ObsPart::Other, vals.len());
        self.out[self.at..self.at + vals.len()].copy_from_slice(vals);
        self.at += vals.len();
    }
}

/// Append `segment` to a layout being recorded (off the observation's hot path).
#[cold]
#[inline(never)]
fn record(layout: &mut Vec<ObsSegment>, segment: ObsSegment) {
    match layout.last_mut() {
        Some(last) if segment.part == ObsPart::Other && last.part == ObsPart::Other => last.len += segment.len,
        _ => layout.push(segment),
    }
}

/// The opening of most observations: agent `i`'s velocity and position, then every landmark
/// relative to it (`[vel, pos, landmarks − pos]`).
pub(super) fn put_self_and_landmarks(world: &World, i: usize, w: &mut Writer<'_>) {
    let me = world.state.agents[i];
    w.put2_as(ObsPart::OwnVelocity, me.p_vel);
    w.put2_as(ObsPart::OwnPosition, me.p_pos);
    for l in &world.state.landmarks {
        w.put2_as(ObsPart::RelativePosition, rel(l.p_pos, me.p_pos));
    }
}

/// Agent `i`'s velocity and position (the opening of most observations).
pub(super) fn put_self(world: &World, i: usize, w: &mut Writer<'_>) {
    let me = world.state.agents[i];
    w.put2_as(ObsPart::OwnVelocity, me.p_vel);
    w.put2_as(ObsPart::OwnPosition, me.p_pos);
}

/// Leave in `scratch` ([`SortScratch::seen`]) the `limit` entities of `positions` (index,
/// position) nearest to `me`, nearest first: mpe2's `nearest_entities`, which takes numpy's
/// `argsort` of the distances `np.linalg.norm(e − me)` ([`blas_norm`]) and keeps its first
/// `limit`. `positions` comes in the order of mpe2's list (world order, the agent itself left
/// out): numpy's sort is not stable, and [`numpy_argsort`] breaks ties as it does.
pub(super) fn nearest(
    me: [f64; 2],
    positions: impl Iterator<Item = (usize, [f64; 2])>,
    limit: usize,
    scratch: &mut SortScratch,
) {
    scratch.keys.clear();
    scratch.ids.clear();
    for (k, p) in positions {
        scratch.keys.push(blas_norm(rel(p, me)));
        scratch.ids.push(k);
    }
    numpy_argsort(&scratch.keys, &mut scratch.order);
    scratch.order.truncate(limit);
}

/// The landmarks relative to agent `i`: all of them in world order, or with `limit` the
/// nearest `limit`, nearest first, then zeros for the slots no landmark fills (mpe2's
/// `padded_relative_positions`).
pub(super) fn put_landmarks_seen(
    world: &World,
    i: usize,
    limit: Option<usize>,
    w: &mut Writer<'_>,
    scratch: &mut SortScratch,
) {
    let me = world.state.agents[i].p_pos;
    let Some(limit) = limit else {
        for l in &world.state.landmarks {
            w.put2_as(ObsPart::RelativePosition, rel(l.p_pos, me));
        }
        return;
    };
    nearest(me, world.state.landmarks.iter().map(|l| l.p_pos).enumerate(), limit, scratch);
    for j in scratch.seen() {
        w.put2_as(ObsPart::RelativePosition, rel(world.state.landmarks[j].p_pos, me));
    }
    w.put_zeros(2 * (limit - scratch.order.len()));
}

/// The other agents relative to agent `i`: all of them in world order, or with `limit` the
/// nearest `limit`, nearest first, then zeros for the slots no agent fills. With a limit, the
/// agents seen are left in `scratch` (for the observations that add their velocities).
pub(super) fn put_others_seen(
    world: &World,
    i: usize,
    limit: Option<usize>,
    w: &mut Writer<'_>,
    scratch: &mut SortScratch,
) {
    let Some(limit) = limit else {
        put_others(world, i, w);
        return;
    };
    let me = world.state.agents[i].p_pos;
    let others = world.state.agents.iter().enumerate().filter(|(k, _)| *k != i).map(|(k, a)| (k, a.p_pos));
    nearest(me, others, limit, scratch);
    for k in scratch.seen() {
        w.put2_as(ObsPart::RelativePosition, rel(world.state.agents[k].p_pos, me));
    }
    w.put_zeros(2 * (limit - scratch.order.len()));
}

/// Every other agent's position relative to agent `i`, in world order.
pub(super) fn put_others(world: &World, i: usize, w: &mut Writer<'_>) {
    let me = world.state.agents[i].p_pos;
    for (k, a) in world.state.agents.iter().enumerate() {
        if k != i {
            w.put2_as(ObsPart::RelativePosition, rel(a.p_pos, me));
        }
    }
}

/// The boundary penalty of the tag-like scenarios' prey for one coordinate's magnitude `x`:
/// 0 inside 0.9, linear up to 1, then exponential capped at 10.
#[inline]
pub(super) fn boundary_penalty(x: f64) -> f64 {
    if x < 0.9 {
        0.0
    } else if x < 1.0 {
        (x - 0.9) * 10.0
    } else {
        (2.0 * x - 2.0).exp().min(10.0)
    }
}

/// `a − b`, componentwise (the position of `a` relative to `b`).
#[inline]
pub(super) fn rel(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// `np.linalg.norm` of a 2-vector: numpy takes `sqrt(x·x)` through BLAS `ddot`, whose
/// AVX-512 OpenBLAS kernel fuses the second product into the sum (`sqrt(fma(y, y, x·x))`;
/// checked against numpy 2.4 on 20 000 random vectors, where the unfused form differs in 8 %
/// of them). OpenBLAS picks its kernel per CPU, and its AVX2 kernel does not fuse, so mpe2's
/// own norm-based rewards differ in the last bit between machines; this form is fixed here, so
/// makrl's do not.
#[inline]
pub(super) fn blas_norm(v: [f64; 2]) -> f64 {
    v[1].mul_add(v[1], v[0] * v[0]).sqrt()
}

/// numpy's `add.reduce` of a contiguous f64 array: sequential below 8 values, eight running
/// sums combined pairwise up to 128, and halves (at a multiple of 8) beyond.
pub(super) fn numpy_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n == 0 {
        return 0.0;
    }
    if n < 8 {
        return a[1..].iter().fold(a[0], |s, x| s + x);
    }
    if n <= 128 {
        let mut r = [0.0; 8];
        r.copy_from_slice(&a[..8]);
        let full = n - n % 8;
        let mut i = 8;
        while i < full {
            for (j, rj) in r.iter_mut().enumerate() {
                *rj += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for x in &a[full..] {
            res += x;
        }
        return res;
    }
    let mut half = n / 2;
    half -= half % 8;
    numpy_sum(&a[..half]) + numpy_sum(&a[half..])
}

/// Whether two circles overlap: distance < sum of radii (strict), as every scenario's
/// `is_collision`.
#[inline]
pub(super) fn overlap(a: [f64; 2], b: [f64; 2], size_a: f64, size_b: f64) -> bool {
    crate::world::dist(a, b) < size_a + size_b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numpy_sum_orders() {
        // values whose sum depends on the order: 1e16 absorbs the 1.0s added one at a time
        let mut a = vec![1.0; 16];
        a[0] = 1e16;
        // eight running sums: r0 = 1e16 + 1 (rounds to 1e16), r1..r7 = 2; pairwise: 1e16 + 14
        assert_eq!(numpy_sum(&a), 1e16 + 14.0);
        assert_eq!(numpy_sum(&a[..7]), 1e16);
        assert_eq!(numpy_sum(&[0.5, 0.25, 0.125]), 0.875);
        let long: Vec<f64> = (0..300).map(|k| f64::from(k) * 0.1).collect();
        let exact = (0..300).map(f64::from).sum::<f64>() * 0.1;
        assert!((numpy_sum(&long) - exact).abs() < 1e-9);
    }

    #[test]
    fn blas_norm_is_fused() {
        // x = 1 + 2^-30: x·x rounds away 2^-60, which the fused form keeps
        let x = 1.0 + 2f64.powi(-30);
        let fused = x.mul_add(x, x * x).sqrt();
        assert_eq!(blas_norm([x, x]), fused);
        assert_eq!(blas_norm([3.0, 4.0]), 5.0);
    }
}
