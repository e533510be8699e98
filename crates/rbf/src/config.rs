//! Building a feature map from a few settings.

use rand::Rng;

use crate::{CovarianceKind, Features, RbfBank, RbfError, Sharing};

/// How RBF widths are initialised (ambiguities.md item 16).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum WidthInit {
    /// Σ_n = σ₀² I (the paper: σ₀² = 1).
    Fixed(f64),
    /// Σ_n = (factor · d) I: widths that grow with the observation dimension so that φ_n is
    /// not vanishingly small in 10–12 dimensions.
    PerDimension(f64),
}

/// Where the RBFs sit and how wide they start (ambiguities.md item 16).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Layout {
    /// `n_rbf` centres ~ N(0, I) clipped to `centre_range`, Σ from `width` (the paper's layout,
    /// item 16 F).
    Random,
    /// An additive grid, an extension beyond the paper: the observation is cut into
    /// consecutive groups of `group` components (MPE observations are stacks of 2-D vectors:
    /// velocity, position, relative positions), and each group gets a `per_axis`^`group` grid of
    /// centres over [−range, range]^group (after the input scale) with standard deviation
    /// `width` × the grid spacing on the group's components and a flat variance
    /// ([`FLAT_VARIANCE_FACTOR`] · range²) on every other component, so each RBF depends on its
    /// group only (to within 10⁻⁵ inside the range). The value becomes a sum of 2-D terms per
    /// action, which can resolve the arena boundary and contact, where a few wide Gaussians in
    /// 10–12 dimensions cannot. `n_rbf`, `centre_range` and `width` are not used.
    AdditiveGrid {
        /// Components per group (2 for MPE).
        group: usize,
        /// Centres per axis, at least 2.
        per_axis: usize,
        /// Half-width of the grid in (scaled) observation units.
        range: f64,
        /// Standard deviation in units of the grid spacing.
        width: f64,
    },
}

/// The flat variance of an additive-grid RBF off its group, in units of range².
pub const FLAT_VARIANCE_FACTOR: f64 = 1e6;

/// Most RBFs an additive grid may have per bank (the dense filters are O(L²)).
pub const MAX_GRID_RBFS: usize = 1024;

/// Most features L = D·(N_b + 1) a feature map may have: the learners keep L × L matrices,
/// 512 MiB each in f64 at this size, and beyond it the allocator would abort the process.
pub const MAX_FEATURES: usize = 8192;

impl Layout {
    /// The number of RBFs this layout puts on a `obs_dim`-dimensional observation (`n_rbf` for
    /// the random layout).
    pub fn count(&self, n_rbf: usize, obs_dim: usize) -> usize {
        match *self {
            Layout::Random => n_rbf,
            Layout::AdditiveGrid { group, per_axis, .. } => (0..obs_dim)
                .step_by(group.max(1))
                .map(|start| per_axis.saturating_pow((obs_dim - start).min(group.max(1)) as u32))
                .fold(0usize, usize::saturating_add),
        }
    }
}

/// Settings of a state-action RBF feature map.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RbfConfig {
    /// RBFs per bank N_b (paper: 9, plus a bias per block).
    pub n_rbf: usize,
    /// Full or diagonal Σ.
    pub kind: CovarianceKind,
    /// Shared across actions or per action (item 14).
    pub sharing: Sharing,
    /// Centres ~ N(0, I) clipped to this range per dimension (item 16 F).
    pub centre_range: (f64, f64),
    /// Width initialisation.
    pub width: WidthInit,
    /// Multiply every observation component by this before the RBFs (item 19); 1 = raw.
    pub input_scale: f64,
    /// Random centres (the paper) or an additive grid.
    pub layout: Layout,
    /// The coasting coefficient c of stopping-point inputs (an extension beyond the paper,
    /// [`RbfBank::with_stopping_points`]): the layout is built on the observation augmented with
    /// x_k − c·x₀ for each 2-D vector x_k after the first (placed before the observation).
    /// `None`: the observation alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopping_points: Option<f64>,
    /// With `stopping_points`, the observation offsets of the 2-D vectors that get a stop
    /// ([`RbfBank::with_stopping_points_at`]: for an MPE agent, its relative positions);
    /// `None`: every 2-D vector after the first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopping_point_offsets: Option<OffsetSet>,
    /// With `stopping_point_offsets`, the one among them where the agent's own absolute
    /// position starts: its stop is x + c·x₀, where the agent itself comes to rest
    /// ([`RbfBank::with_own_position_stop`]); every other stop is x − c·x₀. `None`: no such
    /// stop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub own_position_stop: Option<usize>,
}

impl Default for RbfConfig {
    /// The paper's features: 9 shared full-covariance RBFs, Σ = I, raw inputs.
    fn default() -> Self {
        Self {
            n_rbf: 9,
            kind: CovarianceKind::Full,
            sharing: Sharing::Shared,
            centre_range: (-1.0, 1.0),
            width: WidthInit::Fixed(1.0),
            input_scale: 1.0,
            layout: Layout::Random,
            stopping_points: None,
            stopping_point_offsets: None,
            own_position_stop: None,
        }
    }
}

impl RbfConfig {
    /// An additive grid of `per_axis` × `per_axis` 2-D Gaussians (σ = one grid spacing) on each
    /// consecutive pair of observation components over [−range, range]², with diagonal
    /// covariances (the grid is axis-aligned) on raw inputs: the principled presets' features.
    pub fn additive_grid(per_axis: usize, range: f64) -> Self {
        Self {
            layout: Layout::AdditiveGrid { group: 2, per_axis, range, width: 1.0 },
            kind: CovarianceKind::Diagonal,
            ..Self::default()
        }
    }

    /// Check the settings.
    pub fn validate(&self) -> Result<(), RbfError> {
        if self.n_rbf == 0 {
            return Err(RbfError::Shape { what: "n_rbf", message: "at least one RBF is needed".into() });
        }
        if self.n_rbf > MAX_GRID_RBFS {
            return Err(RbfError::Shape {
                what: "n_rbf",
                message: format!("{} RBFs are more than {MAX_GRID_RBFS} per bank", self.n_rbf),
            });
        }
        let (lo, hi) = self.centre_range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(RbfError::Shape { what: "centre_range", message: format!("({lo}, {hi}) is not an interval") });
        }
        let w = match self.width {
            WidthInit::Fixed(v) | WidthInit::PerDimension(v) => v,
        };
        if !(w.is_finite() && w > 0.0) {
            return Err(RbfError::Shape { what: "width", message: format!("{w} must be positive") });
        }
        if !(self.input_scale.is_finite() && self.input_scale > 0.0) {
            return Err(RbfError::Shape {
                what: "input_scale",
                message: format!("{} must be positive", self.input_scale),
            });
        }
        if let Layout::AdditiveGrid { group, per_axis, range, width } = self.layout {
            let bad = |message: String| Err(RbfError::Shape { what: "layout", message });
            if group == 0 {
                return bad("an additive grid needs at least one component per group".into());
            }
            if per_axis < 2 {
                return bad(format!("an additive grid needs at least 2 centres per axis, got {per_axis}"));
            }
            if !(range.is_finite() && range > 0.0) {
                return bad(format!("grid range {range} must be positive"));
            }
            if !(width.is_finite() && width > 0.0) {
                return bad(format!("grid width {width} must be positive"));
            }
        }
        if let Some(c) = self.stopping_points {
            let bad = |message: String| Err(RbfError::Shape { what: "stopping_points", message });
            if !c.is_finite() {
                return bad(format!("stopping-point coefficient {c} must be finite"));
            }
            if !matches!(self.layout, Layout::AdditiveGrid { group: 2, .. }) {
                return bad("stopping points need an additive grid of 2-D groups".into());
            }
        } else if self.stopping_point_offsets.is_some() {
            return Err(RbfError::Shape {
                what: "stopping_point_offsets",
                message: "offsets need a coasting coefficient (`stopping_points`)".into(),
            });
        }
        if let Some(o) = self.own_position_stop
            && !self.stopping_point_offsets.is_some_and(|offsets| offsets.iter().any(|x| x == o))
        {
            return Err(RbfError::Shape {
                what: "own_position_stop",
                message: format!("offset {o} is not among the stopping-point offsets (`stopping_point_offsets`)"),
            });
        }
        Ok(())
    }

    /// The dimension of the RBFs' input space on a `obs_dim`-dimensional observation: the
    /// observation's n, or with stopping points n + 2(⌊n/2⌋ − 1) (every vector) or n + 2s
    /// (s offsets).
    pub fn rbf_input_dim(&self, obs_dim: usize) -> usize {
        match (self.stopping_points, &self.stopping_point_offsets) {
            (None, _) => obs_dim,
            (Some(_), Some(offsets)) => obs_dim + 2 * offsets.len(),
            (Some(_), None) => crate::bank::stopping_point_dim(obs_dim),
        }
    }

    /// The number of RBFs per bank on a `obs_dim`-dimensional observation.
    pub fn rbf_count(&self, obs_dim: usize) -> usize {
        self.layout.count(self.n_rbf, self.rbf_input_dim(obs_dim))
    }

    /// The feature map for `n_actions` actions over `obs_dim`-dimensional observations.
    pub fn build<R: Rng>(&self, n_actions: usize, obs_dim: usize, rng: &mut R) -> Result<Features, RbfError> {
        self.validate()?;
        let sigma0_sq = match self.width {
            WidthInit::Fixed(v) => v,
            WidthInit::PerDimension(f) => f * obs_dim as f64,
        };
        let banks = match self.sharing {
            Sharing::Shared => 1,
            Sharing::PerAction => n_actions,
        };
        if self.stopping_points.is_some() && obs_dim < 4 {
            return Err(RbfError::Shape {
                what: "stopping_points",
                message: format!(
                    "stopping points need an observation of at least two 2-D vectors, not {obs_dim} components"
                ),
            });
        }
        let rbf_dim = self.rbf_input_dim(obs_dim);
        let count = self.rbf_count(obs_dim);
        if count > MAX_GRID_RBFS {
            return Err(RbfError::Shape {
                what: "layout",
                message: format!("the grid has {count} RBFs on {obs_dim} components, more than {MAX_GRID_RBFS}"),
            });
        }
        if n_actions.checked_mul(count + 1).is_none_or(|l| l > MAX_FEATURES) {
            return Err(RbfError::Shape {
                what: "features",
                message: format!(
                    "{n_actions} actions × ({count} RBFs + 1) features is more than {MAX_FEATURES} (the learners keep L × L matrices)"
                ),
            });
        }
        let banks = (0..banks)
            .map(|_| {
                let b = match self.layout {
                    Layout::Random => {
                        RbfBank::random(self.n_rbf, obs_dim, self.centre_range, sigma0_sq, self.kind, rng)?
                    }
                    Layout::AdditiveGrid { group, per_axis, range, width } => {
                        additive_grid(rbf_dim, group, per_axis, range, width, self.kind)?
                    }
                };
                let b = match (self.stopping_points, &self.stopping_point_offsets) {
                    (Some(c), Some(offsets)) => b.with_stopping_points_at(c, offsets.iter().collect())?,
                    (Some(c), None) => b.with_stopping_points(c)?,
                    (None, _) => b,
                };
                let b = match self.own_position_stop {
                    Some(o) => b.with_own_position_stop(o)?,
                    None => b,
                };
                if self.input_scale == 1.0 { Ok(b) } else { b.with_input_scale(vec![self.input_scale; obs_dim]) }
            })
            .collect::<Result<Vec<_>, _>>()?;
        Features::new(n_actions, self.sharing, banks)
    }
}

/// The bank of [`Layout::AdditiveGrid`] (deterministic: no random draws).
fn additive_grid(
    d: usize,
    group: usize,
    per_axis: usize,
    range: f64,
    width: f64,
    kind: CovarianceKind,
) -> Result<RbfBank, RbfError> {
    let spacing = 2.0 * range / (per_axis - 1) as f64;
    let (on, flat) = ((width * spacing).powi(2), FLAT_VARIANCE_FACTOR * range * range);
    let mut centres = Vec::new();
    let mut covariances = Vec::new();
    for start in (0..d).step_by(group) {
        let dims = start..(start + group).min(d);
        let cells = per_axis.pow(dims.len() as u32);
        for cell in 0..cells {
            let mut centre = vec![0.0; d];
            let mut variance = vec![flat; d];
            let mut rest = cell;
            for i in dims.clone() {
                centre[i] = -range + spacing * (rest % per_axis) as f64;
                variance[i] = on;
                rest /= per_axis;
            }
            centres.push(centre);
            covariances.push(match kind {
                CovarianceKind::Diagonal => variance,
                CovarianceKind::Full => {
                    let mut full = vec![0.0; d * d];
                    for (i, v) in variance.iter().enumerate() {
                        full[i * d + i] = *v;
                    }
                    full
                }
            });
        }
    }
    RbfBank::new(centres, covariances, kind)
}

/// A set of observation offsets below [`crate::MAX_DIM`] (the stopping points' vectors,
/// [`RbfConfig::stopping_point_offsets`]), kept as a bit mask so that a config stays `Copy`;
/// it reads and writes as the increasing list, e.g. `[2, 7, 9]`.
#[derive(Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct OffsetSet(u64);

impl OffsetSet {
    /// The set of `offsets`, each below [`crate::MAX_DIM`].
    pub fn new(offsets: &[usize]) -> Result<Self, RbfError> {
        let mut mask = 0u64;
        for &o in offsets {
            if o >= crate::MAX_DIM {
                return Err(RbfError::Shape {
                    what: "stopping_point_offsets",
                    message: format!("offset {o} is not below {}", crate::MAX_DIM),
                });
            }
            mask |= 1 << o;
        }
        Ok(Self(mask))
    }

    /// The offsets, increasing.
    pub fn iter(self) -> impl Iterator<Item = usize> {
        (0..crate::MAX_DIM).filter(move |o| self.0 >> o & 1 == 1)
    }

    /// How many offsets.
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// True for the empty set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

impl std::fmt::Debug for OffsetSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl serde::Serialize for OffsetSet {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

impl<'de> serde::Deserialize<'de> for OffsetSet {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let offsets = Vec::<usize>::deserialize(d)?;
        Self::new(&offsets).map_err(serde::de::Error::custom)
    }
}
