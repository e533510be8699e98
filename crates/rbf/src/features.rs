//! State-action features with one bias per action block (paper Eq. 30n) and their gradients.

use crate::bank::{MAX_DIM, RbfBank, RbfError};
use crate::map::{BlockFeatures, check_action, check_obs, with_block};

/// Whether all actions share one RBF bank (default) or each has its own (ambiguities.md
/// item 14).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Sharing {
    /// One bank φ(s), placed in the block of the action (Eq. 30n, AKF-SR, R1).
    #[default]
    Shared,
    /// One bank per action (Alg. 1's μ_{n,i_d}, Σ_{n,i_d}).
    PerAction,
}

/// The non-zero block of φ(s, a): `[1, φ_1(s), …, φ_{N_b}(s)]` at block `action`.
#[derive(Clone, Debug, PartialEq)]
pub struct SparseFeature {
    /// The action whose block is non-zero.
    pub action: usize,
    /// The block values, length N_b + 1 (bias first).
    pub block: Vec<f64>,
}

impl SparseFeature {
    /// φ(s,a)ᵀθ in O(N_b).
    pub fn dot(&self, theta: &[f64]) -> f64 {
        let off = self.action * self.block.len();
        self.block.iter().zip(&theta[off..off + self.block.len()]).map(|(a, b)| a * b).sum()
    }

    /// out += scale · φ(s,a) (out has length L).
    pub fn add_to(&self, scale: f64, out: &mut [f64]) {
        let off = self.action * self.block.len();
        for (o, v) in out[off..off + self.block.len()].iter_mut().zip(&self.block) {
            *o += scale * v;
        }
    }
}

/// ‖φ(s,a) − γ φ(s′,a′)‖² from the two non-zero blocks (`block_s` of action `a` and `block_n` of
/// action `a_next`) in O(N_b): the score of the paper's action rule (Eq. 40 with h, Alg. 2 l.9
/// with g; algorithms.md §6 — for a ≠ a′ the cross term vanishes).
pub fn td_feature_sq_norm(block_s: &[f64], a: usize, block_n: &[f64], a_next: usize, gamma: f64) -> f64 {
    if a == a_next {
        block_s.iter().zip(block_n).map(|(x, y)| (x - gamma * y).powi(2)).sum()
    } else {
        block_s.iter().map(|v| v * v).sum::<f64>() + gamma * gamma * block_n.iter().map(|v| v * v).sum::<f64>()
    }
}

/// One term of a loss gradient: the RBFs of the bank of `action`, evaluated at `x`, with
/// weight `coef · θ_{action,n}` for RBF n, contribute 2·w·φ_n(x)·Σ_n⁻¹(x − μ_n) to ∂ℒ/∂μ_n and
/// w·φ_n(x)·Σ_n⁻¹ddᵀΣ_n⁻¹ to ∂ℒ/∂Σ_n (algorithms.md §7).
#[derive(Clone, Copy, Debug)]
pub struct GradTerm<'a> {
    /// The (unscaled) observation.
    pub x: &'a [f64],
    /// Whose block's weights multiply the RBFs.
    pub action: usize,
    /// The scalar factor (e for the reward loss, e_TD or −γ e_TD for the TD loss).
    pub coef: f64,
}

/// ∂ℒ/∂μ_n and ∂ℒ/∂Σ_n of one RBF.
#[derive(Clone, Debug, PartialEq)]
pub struct RbfGradient {
    /// Bank index (0 when shared).
    pub bank: usize,
    /// RBF index in the bank.
    pub rbf: usize,
    /// ∂ℒ/∂μ_n (length d).
    pub mu: Vec<f64>,
    /// ∂ℒ/∂Σ_n (row-major d×d, symmetric).
    pub sigma: Vec<f64>,
}

/// The state-action feature map φ(s, a) ∈ ℝ^L, L = D·(N_b + 1).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Features {
    n_actions: usize,
    sharing: Sharing,
    banks: Vec<RbfBank>,
    /// scratch for restricted-gradient steps, so a step never allocates after the first
    pub(crate) scratch: RgdScratch,
}

/// The per-term pieces of one RBF's gradient: the vectors v_k = Σ_n⁻¹(x̃_k − μ_n) (d each)
/// and the weights c_k = coef_k θ_n φ_n(x̃_k); the covariance gradient is Σ_k c_k v_k v_kᵀ.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub(crate) struct RgdScratch {
    pub(crate) vs: Vec<f64>,
    pub(crate) cs: Vec<f64>,
}

/// Scratch never distinguishes two feature maps.
impl PartialEq for RgdScratch {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Features {
    /// Features for `n_actions` actions; `banks` has one bank (shared) or `n_actions` banks.
    pub fn new(n_actions: usize, sharing: Sharing, banks: Vec<RbfBank>) -> Result<Self, RbfError> {
        if n_actions == 0 {
            return Err(RbfError::Shape { what: "actions", message: "at least one action is needed".into() });
        }
        let want = match sharing {
            Sharing::Shared => 1,
            Sharing::PerAction => n_actions,
        };
        if banks.len() != want {
            return Err(RbfError::Shape {
                what: "banks",
                message: format!("expected {want} for {sharing:?}, got {}", banks.len()),
            });
        }
        let (nb, d) = (banks[0].len(), banks[0].dim());
        let input = banks[0].input_dim();
        if banks.iter().any(|b| b.len() != nb || b.dim() != d || b.input_dim() != input) {
            return Err(RbfError::Shape {
                what: "banks",
                message: "every bank needs the same N_b, d and observation dimension".into(),
            });
        }
        Ok(Self { n_actions, sharing, banks, scratch: RgdScratch::default() })
    }

    /// Rebuild a map from its saved parts (decoding; [`makrl_core::Validate`] checks them).
    pub(crate) fn from_parts(n_actions: usize, sharing: Sharing, banks: Vec<RbfBank>, scratch: RgdScratch) -> Self {
        Self { n_actions, sharing, banks, scratch }
    }

    /// RBFs per bank N_b.
    pub fn n_rbf(&self) -> usize {
        self.banks[0].len()
    }

    /// Dimension of the RBFs' input space, that of their centres and gradients: the
    /// observation's, or larger with stopping points ([`crate::RbfBank::with_stopping_points`]).
    pub fn rbf_dim(&self) -> usize {
        self.banks[0].dim()
    }

    /// Sharing mode.
    pub fn sharing(&self) -> Sharing {
        self.sharing
    }

    /// The banks (one if shared).
    pub fn banks(&self) -> &[RbfBank] {
        &self.banks
    }

    /// The banks, mutably.
    pub fn banks_mut(&mut self) -> &mut [RbfBank] {
        &mut self.banks
    }

    /// The terms of ∂/∂(μ,Σ) of the reward loss ℒ = (φ(s,a)ᵀθ − r)² (paper Eq. 30): one term
    /// with coefficient e = φᵀθ − r. Returns (e, terms).
    pub fn reward_loss_terms<'a>(
        &self,
        s: &'a [f64],
        a: usize,
        theta: &[f64],
        r: f64,
    ) -> Result<(f64, [GradTerm<'a>; 1]), RbfError> {
        let e = self.sparse(s, a)?.dot(theta) - r;
        Ok((e, [GradTerm { x: s, action: a, coef: e }]))
    }

    /// The terms of the TD loss ℒ = (r − hᵀθ)², h = φ(s,a) − γφ(s',a'): the current-state term
    /// with e_TD = hᵀθ − r and, for the full gradient, the next-state term with −γ e_TD
    /// (semi-gradient practice drops it). Returns (e_TD, terms).
    #[allow(clippy::too_many_arguments)]
    pub fn td_loss_terms<'a>(
        &self,
        s: &'a [f64],
        a: usize,
        s_next: &'a [f64],
        a_next: usize,
        gamma: f64,
        theta: &[f64],
        r: f64,
        full: bool,
    ) -> Result<(f64, Vec<GradTerm<'a>>), RbfError> {
        let e = self.sparse(s, a)?.dot(theta) - gamma * self.sparse(s_next, a_next)?.dot(theta) - r;
        let mut terms = vec![GradTerm { x: s, action: a, coef: e }];
        if full {
            terms.push(GradTerm { x: s_next, action: a_next, coef: -gamma * e });
        }
        Ok((e, terms))
    }

    /// The gradient of RBF `n` of bank `bank` over `terms`: the centre part into `g_mu`, and
    /// the covariance part Σ_k c_k v_k v_kᵀ as its factors (`scratch.vs`, `scratch.cs`), where
    /// c_k = coef_k θ_n φ_n(x̃_k) are the per-term shrink coefficients.
    pub(crate) fn rbf_gradient_terms(
        &self,
        bank: usize,
        n: usize,
        terms: &[GradTerm<'_>],
        theta: &[f64],
        g_mu: &mut [f64],
        scratch: &mut RgdScratch,
    ) {
        let b = &self.banks[bank];
        let d = b.dim();
        let bl = self.block_len();
        g_mu[..d].fill(0.0);
        scratch.vs.clear();
        scratch.cs.clear();
        for t in terms {
            if self.bank_of(t.action) != bank {
                continue;
            }
            let w = t.coef * theta[t.action * bl + 1 + n];
            let mut x = [0.0; MAX_DIM];
            b.scaled_input(t.x, &mut x);
            let mut v = [0.0; MAX_DIM];
            let phi = b.eval_one(n, &x[..d], Some(&mut v[..d]));
            let c = w * phi;
            for i in 0..d {
                g_mu[i] += 2.0 * c * v[i];
            }
            scratch.cs.push(c);
            scratch.vs.extend_from_slice(&v[..d]);
        }
    }

    /// The dense form of [`Self::rbf_gradient_terms`]: g_Σ = Σ_k c_k v_k v_kᵀ (row-major d×d).
    fn rbf_gradient(
        &self,
        bank: usize,
        n: usize,
        terms: &[GradTerm<'_>],
        theta: &[f64],
        g_mu: &mut [f64],
        g_sigma: &mut [f64],
    ) {
        let d = self.banks[bank].dim();
        let mut scratch = RgdScratch::default();
        self.rbf_gradient_terms(bank, n, terms, theta, g_mu, &mut scratch);
        g_sigma[..d * d].fill(0.0);
        for (v, c) in scratch.vs.chunks_exact(d).zip(&scratch.cs) {
            for i in 0..d {
                for j in 0..d {
                    g_sigma[i * d + j] += c * v[i] * v[j];
                }
            }
        }
    }

    /// Every RBF's gradient of the loss given by `terms` (allocates; for inspection and tests).
    pub fn gradient(&self, terms: &[GradTerm<'_>], theta: &[f64]) -> Vec<RbfGradient> {
        let d = self.rbf_dim();
        let mut out = Vec::new();
        for bank in 0..self.banks.len() {
            for n in 0..self.n_rbf() {
                let mut mu = vec![0.0; d];
                let mut sigma = vec![0.0; d * d];
                self.rbf_gradient(bank, n, terms, theta, &mut mu, &mut sigma);
                out.push(RbfGradient { bank, rbf: n, mu, sigma });
            }
        }
        out
    }

    /// The reward-loss gradient (paper Eq. 30) of every RBF.
    pub fn reward_loss_gradient(
        &self,
        s: &[f64],
        a: usize,
        theta: &[f64],
        r: f64,
    ) -> Result<Vec<RbfGradient>, RbfError> {
        let (_, terms) = self.reward_loss_terms(s, a, theta, r)?;
        Ok(self.gradient(&terms, theta))
    }

    /// The TD-loss gradient of every RBF (semi-gradient unless `full`).
    #[allow(clippy::too_many_arguments)]
    pub fn td_loss_gradient(
        &self,
        s: &[f64],
        a: usize,
        s_next: &[f64],
        a_next: usize,
        gamma: f64,
        theta: &[f64],
        r: f64,
        full: bool,
    ) -> Result<Vec<RbfGradient>, RbfError> {
        let (_, terms) = self.td_loss_terms(s, a, s_next, a_next, gamma, theta, r, full)?;
        Ok(self.gradient(&terms, theta))
    }
}

impl BlockFeatures for Features {
    fn n_actions(&self) -> usize {
        self.n_actions
    }

    fn block_len(&self) -> usize {
        self.n_rbf() + 1
    }

    fn obs_dim(&self) -> usize {
        self.banks[0].input_dim()
    }

    fn n_banks(&self) -> usize {
        self.banks.len()
    }

    fn bank_of(&self, action: usize) -> usize {
        match self.sharing {
            Sharing::Shared => 0,
            Sharing::PerAction => action,
        }
    }

    fn block_into(&self, s: &[f64], a: usize, block: &mut [f64]) -> Result<(), RbfError> {
        check_obs(s, self.obs_dim())?;
        check_action(a, self.n_actions)?;
        block[0] = 1.0;
        self.banks[self.bank_of(a)].eval(s, &mut block[1..]);
        Ok(())
    }

    /// A shared bank is evaluated once; allocation-free for N_b < 256.
    fn for_each_block(&self, s: &[f64], mut f: impl FnMut(usize, &[f64])) -> Result<(), RbfError> {
        with_block(self.block_len(), |block| {
            for a in 0..self.n_actions {
                if a == 0 || self.sharing == Sharing::PerAction {
                    self.block_into(s, a, block)?;
                }
                f(a, block);
            }
            Ok(())
        })
    }

    fn memory_bytes(&self) -> usize {
        self.banks.iter().map(RbfBank::memory_bytes).sum()
    }
}

/// A decoded feature map: at least one action, one bank per action or one shared, every
/// bank valid and of one shape, at most [`crate::MAX_FEATURES`] features. The gradient
/// scratch is not checked: RGD clears it before every use, and it may keep the non-finite
/// coefficients of a step that RGD refused (a huge TD error), which no computation reads.
impl makrl_core::Validate for Features {
    fn validate_state(&self, path: &mut makrl_core::FieldPath) -> Result<(), makrl_core::InvalidState> {
        path.check_at_least("n_actions", self.n_actions, 1)?;
        let want = match self.sharing {
            Sharing::Shared => 1,
            Sharing::PerAction => self.n_actions,
        };
        path.check_len("banks", self.banks.len(), want)?;
        path.children("banks", &self.banks)?;
        let first = &self.banks[0];
        if let Some(i) = self
            .banks
            .iter()
            .position(|b| (b.len(), b.dim(), b.input_dim()) != (first.len(), first.dim(), first.input_dim()))
        {
            return Err(path.invalid(&format!("banks[{i}]"), "a bank of another shape than the first"));
        }
        if self.n_actions.checked_mul(first.len() + 1).is_none_or(|l| l > crate::MAX_FEATURES) {
            return Err(path.invalid(
                "n_actions",
                format!(
                    "{} actions × ({} RBFs + 1) are more than {} features",
                    self.n_actions,
                    first.len(),
                    crate::MAX_FEATURES
                ),
            ));
        }
        Ok(())
    }
}
