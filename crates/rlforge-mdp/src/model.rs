//! The validated tabular MDP: states, per-state action sets, P(s'|s,a), r(s,a,s'), discount,
//! terminal states and a start distribution, in dense or sparse (CSR) storage.
//!
//! # Layout
//! Every available (state, action) pair is a *row*. Rows are numbered state by state, actions
//! in increasing order inside a state: the rows of state `s` are `state_ptr[s]..state_ptr[s+1]`
//! and `row_action[row]` is the action of a row. Terminal states have no rows: entering one
//! ends the episode and its value is 0. A row's successors live either in a dense `rows x S`
//! matrix or in CSR arrays (`row_ptr`, `next`, `prob`, `reward`); solvers are written once,
//! generic over [`Kernel`], and monomorphised for each storage.
//!
//! # Rewards
//! The reward of a transition is r(s, a, s'); the solvers use its expectation
//! R(s, a) = Σ_s' P(s'|s,a) r(s,a,s'), computed once at construction.

use crate::error::{MdpError, Result};
use rlforge_core::Rng;

/// Tolerance on |Σ_s' P(s'|s,a) − 1| accepted at construction.
pub const PROB_TOLERANCE: f64 = 1e-9;

/// The largest S·A a builder accepts (it keeps two index tables of that size while building).
pub const MAX_STATE_ACTION_PAIRS: usize = 1 << 28;

/// Above this many bytes a dense matrix is never chosen automatically.
pub const DENSE_AUTO_LIMIT_BYTES: usize = 64 << 20;

/// How a model stores its transitions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Storage {
    /// Dense when at least a quarter of the `rows x S` entries are non-zero and the matrix fits
    /// in [`DENSE_AUTO_LIMIT_BYTES`], sparse otherwise.
    #[default]
    Auto,
    /// A dense `rows x S` probability matrix (and reward matrix).
    Dense,
    /// Compressed sparse rows: successor lists.
    Sparse,
}

/// Dense transitions: `prob[row * S + s']` and `reward[row * S + s']`.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseTransitions {
    n_states: usize,
    prob: Vec<f64>,
    reward: Vec<f64>,
}

/// Sparse transitions in CSR form: the successors of `row` are entries
/// `row_ptr[row]..row_ptr[row+1]` of `next`, `prob` and (per entry or per row) `reward`.
/// Two values are equal when they have the same entries and every entry the same reward,
/// however the rewards are stored.
#[derive(Clone, Debug)]
pub struct SparseTransitions {
    row_ptr: Vec<usize>,
    next: Vec<u32>,
    prob: Vec<f64>,
    reward: EntryRewards,
}

/// The rewards r(s, a, s') of a sparse model's entries.
#[derive(Clone, Debug, PartialEq)]
pub enum EntryRewards {
    /// One reward per entry, aligned with [`SparseTransitions::next`].
    PerEntry(Vec<f64>),
    /// One reward per row, the reward of each of the row's entries: models whose rewards are
    /// r(s, a) (pymdptoolbox's (S, A) `R`, [`CsrRewards::PerRow`]) store S·A values instead
    /// of one per entry (for 10^5 x 4 x 8, 3.2 MB instead of 25.6 MB to write at build).
    PerRow(Vec<f64>),
}

impl PartialEq for SparseTransitions {
    fn eq(&self, other: &Self) -> bool {
        self.row_ptr == other.row_ptr
            && self.next == other.next
            && self.prob == other.prob
            && match (&self.reward, &other.reward) {
                (EntryRewards::PerEntry(a), EntryRewards::PerEntry(b)) => a == b,
                _ => (0..self.row_ptr.len() - 1).all(|row| {
                    (self.row_ptr[row]..self.row_ptr[row + 1])
                        .all(|k| self.entry_reward(row, k) == other.entry_reward(row, k))
                }),
            }
    }
}

/// Read access to one row's successors, the inner loop of every solver.
pub trait Kernel: Sync {
    /// Σ_s' P(s'|row) v[s'].
    fn expect(&self, row: usize, v: &[f64]) -> f64;
    /// Calls `f(s', p, r)` for every successor with non-zero probability.
    fn for_each<F: FnMut(usize, f64, f64)>(&self, row: usize, f: F);
    /// Bytes of transition data one full sweep over all rows reads (for bandwidth reports).
    fn sweep_bytes(&self) -> usize;
}

impl Kernel for DenseTransitions {
    #[inline]
    fn expect(&self, row: usize, v: &[f64]) -> f64 {
        let p = &self.prob[row * self.n_states..(row + 1) * self.n_states];
        // Four independent accumulators let the compiler vectorise the dot product; the
        // summation order is fixed, so results do not depend on threads.
        let mut acc = [0.0f64; 4];
        let chunks = p.len() / 4;
        for c in 0..chunks {
            for k in 0..4 {
                acc[k] += p[4 * c + k] * v[4 * c + k];
            }
        }
        let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
        for i in 4 * chunks..p.len() {
            s += p[i] * v[i];
        }
        s
    }

    #[inline]
    fn for_each<F: FnMut(usize, f64, f64)>(&self, row: usize, mut f: F) {
        let base = row * self.n_states;
        for s in 0..self.n_states {
            let p = self.prob[base + s];
            if p != 0.0 {
                f(s, p, self.reward[base + s]);
            }
        }
    }

    fn sweep_bytes(&self) -> usize {
        self.prob.len() * 8
    }
}

impl Kernel for SparseTransitions {
    #[inline]
    fn expect(&self, row: usize, v: &[f64]) -> f64 {
        let (lo, hi) = (self.row_ptr[row], self.row_ptr[row + 1]);
        let mut s = 0.0;
        for k in lo..hi {
            s += self.prob[k] * v[self.next[k] as usize];
        }
        s
    }

    #[inline]
    fn for_each<F: FnMut(usize, f64, f64)>(&self, row: usize, mut f: F) {
        let entries = self.row_ptr[row]..self.row_ptr[row + 1];
        match &self.reward {
            EntryRewards::PerEntry(r) => {
                for k in entries {
                    if self.prob[k] != 0.0 {
                        f(self.next[k] as usize, self.prob[k], r[k]);
                    }
                }
            }
            EntryRewards::PerRow(r) => {
                for k in entries {
                    if self.prob[k] != 0.0 {
                        f(self.next[k] as usize, self.prob[k], r[row]);
                    }
                }
            }
        }
    }

    fn sweep_bytes(&self) -> usize {
        self.next.len() * 12 + self.row_ptr.len() * 8
    }
}

impl SparseTransitions {
    /// CSR row pointers (length rows + 1).
    pub fn row_ptr(&self) -> &[usize] {
        &self.row_ptr
    }
    /// Successor state of each entry.
    pub fn next(&self) -> &[u32] {
        &self.next
    }
    /// Probability of each entry.
    pub fn prob(&self) -> &[f64] {
        &self.prob
    }
    /// The rewards r(s,a,s'), per entry or per row.
    pub fn reward(&self) -> &EntryRewards {
        &self.reward
    }
    /// The reward r(s,a,s') of entry `k` of `row` (`k` in `row_ptr[row]..row_ptr[row + 1]`).
    #[inline]
    pub fn entry_reward(&self, row: usize, k: usize) -> f64 {
        match &self.reward {
            EntryRewards::PerEntry(r) => r[k],
            EntryRewards::PerRow(r) => r[row],
        }
    }
}

impl DenseTransitions {
    /// The `rows x S` probability matrix, row-major.
    pub fn prob(&self) -> &[f64] {
        &self.prob
    }
    /// The `rows x S` reward matrix r(s,a,s'), row-major.
    pub fn reward(&self) -> &[f64] {
        &self.reward
    }
}

/// The transitions of a model in one of the two storages.
#[derive(Clone, Debug, PartialEq)]
pub enum Transitions {
    /// Dense storage.
    Dense(DenseTransitions),
    /// Sparse storage.
    Sparse(SparseTransitions),
}

/// Calls `$body` with `$k` bound to the concrete kernel of `$mdp`, so generic solver code is
/// monomorphised once per storage instead of branching on every row.
#[macro_export]
macro_rules! with_kernel {
    ($mdp:expr, |$k:ident| $body:expr) => {
        match $mdp.transitions() {
            $crate::model::Transitions::Dense($k) => $body,
            $crate::model::Transitions::Sparse($k) => $body,
        }
    };
}

/// A validated finite MDP. Build one with [`MdpBuilder`].
#[derive(Clone, Debug, PartialEq)]
pub struct Mdp {
    n_states: usize,
    n_actions: usize,
    state_ptr: Vec<usize>,
    row_action: Vec<u32>,
    row_reward: Vec<f64>,
    trans: Transitions,
    gamma: f64,
    terminal: Vec<bool>,
    start: Vec<f64>,
    state_labels: Option<Vec<String>>,
    action_labels: Vec<String>,
}

impl Mdp {
    /// Number of states S.
    pub fn n_states(&self) -> usize {
        self.n_states
    }
    /// Number of actions A (the size of the global action set; a state may offer fewer).
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }
    /// Number of available (state, action) pairs.
    pub fn n_rows(&self) -> usize {
        self.row_action.len()
    }
    /// Number of stored transition entries (non-zeros for sparse, rows x S for dense).
    pub fn n_entries(&self) -> usize {
        match &self.trans {
            Transitions::Dense(d) => d.prob.len(),
            Transitions::Sparse(s) => s.next.len(),
        }
    }
    /// The discount γ.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }
    /// The same model with another discount.
    pub fn with_gamma(mut self, gamma: f64) -> Result<Self> {
        check_gamma(gamma)?;
        self.gamma = gamma;
        Ok(self)
    }
    /// The rows of state `s` (empty for a terminal state).
    #[inline]
    pub fn rows(&self, s: usize) -> std::ops::Range<usize> {
        self.state_ptr[s]..self.state_ptr[s + 1]
    }
    /// Row pointer array (length S + 1).
    pub fn state_ptr(&self) -> &[usize] {
        &self.state_ptr
    }
    /// The action of a row.
    #[inline]
    pub fn row_action(&self, row: usize) -> usize {
        self.row_action[row] as usize
    }
    /// The state a row belongs to (binary search).
    pub fn row_state(&self, row: usize) -> usize {
        self.state_ptr.partition_point(|&p| p <= row) - 1
    }
    /// The actions available in state `s`, increasing.
    pub fn actions(&self, s: usize) -> impl Iterator<Item = usize> + '_ {
        self.rows(s).map(move |r| self.row_action[r] as usize)
    }
    /// The row of (s, a), if `a` is available in `s`.
    pub fn row(&self, s: usize, a: usize) -> Option<usize> {
        let r = self.rows(s);
        let slice = &self.row_action[r.clone()];
        slice.binary_search(&(a as u32)).ok().map(|i| r.start + i)
    }
    /// The row of (s, a), or an error naming what the state offers.
    pub fn row_checked(&self, s: usize, a: usize) -> Result<usize> {
        if s >= self.n_states {
            return Err(MdpError::StateOutOfRange {
                what: "state",
                state: s,
                n_states: self.n_states,
            });
        }
        self.row(s, a).ok_or_else(|| MdpError::ActionNotAvailable {
            state: s,
            action: a,
            available: self.actions(s).collect(),
        })
    }
    /// Whether `s` is terminal.
    #[inline]
    pub fn is_terminal(&self, s: usize) -> bool {
        self.terminal[s]
    }
    /// Terminal flags of all states.
    pub fn terminal(&self) -> &[bool] {
        &self.terminal
    }
    /// The start distribution.
    pub fn start(&self) -> &[f64] {
        &self.start
    }
    /// Expected immediate reward R(s,a) of a row.
    #[inline]
    pub fn expected_reward(&self, row: usize) -> f64 {
        self.row_reward[row]
    }
    /// Expected immediate rewards of all rows.
    pub fn row_rewards(&self) -> &[f64] {
        &self.row_reward
    }
    /// The transition storage.
    pub fn transitions(&self) -> &Transitions {
        &self.trans
    }
    /// Whether the storage is dense.
    pub fn is_dense(&self) -> bool {
        matches!(self.trans, Transitions::Dense(_))
    }
    /// Optional state names.
    pub fn state_labels(&self) -> Option<&[String]> {
        self.state_labels.as_deref()
    }
    /// Action names (defaults to "0", "1", ...).
    pub fn action_labels(&self) -> &[String] {
        &self.action_labels
    }
    /// The same model with state names.
    pub fn with_state_labels(mut self, labels: Vec<String>) -> Result<Self> {
        if labels.len() != self.n_states {
            return Err(shape("state_labels", self.n_states, labels.len()));
        }
        self.state_labels = Some(labels);
        Ok(self)
    }
    /// The same model with action names.
    pub fn with_action_labels(mut self, labels: Vec<String>) -> Result<Self> {
        if labels.len() != self.n_actions {
            return Err(shape("action_labels", self.n_actions, labels.len()));
        }
        self.action_labels = labels;
        Ok(self)
    }
    /// Σ_s' P(s'|row) v[s'].
    #[inline]
    pub fn expect(&self, row: usize, v: &[f64]) -> f64 {
        with_kernel!(self, |k| k.expect(row, v))
    }
    /// Q(row) = R(row) + γ Σ_s' P(s'|row) v[s'].
    #[inline]
    pub fn q(&self, row: usize, v: &[f64]) -> f64 {
        self.row_reward[row] + self.gamma * self.expect(row, v)
    }
    /// The successors of a row as `(s', P, r)` triples with non-zero probability.
    pub fn successors(&self, row: usize) -> Vec<(usize, f64, f64)> {
        let mut out = Vec::new();
        with_kernel!(self, |k| k.for_each(row, |s, p, r| out.push((s, p, r))));
        out
    }
    /// Samples a successor of `row` by inversion (as Gymnasium's `categorical_sample`):
    /// returns `(s', r(s,a,s'))`. Cost: one uniform draw and a scan of the row's successors.
    #[inline]
    pub fn sample(&self, row: usize, rng: &mut Rng) -> (usize, f64) {
        let u = rng.uniform();
        let mut acc = 0.0;
        let mut last = (0usize, 0.0f64);
        let mut hit = None;
        with_kernel!(self, |k| k.for_each(row, |s, p, r| {
            if hit.is_none() {
                acc += p;
                last = (s, r);
                if u < acc {
                    hit = Some((s, r));
                }
            }
        }));
        // Round-off (Σp slightly below 1) falls to the last successor with mass.
        hit.unwrap_or(last)
    }
    /// Samples a start state.
    pub fn sample_start(&self, rng: &mut Rng) -> usize {
        rng.categorical(&self.start)
    }
    /// A copy in the given storage.
    pub fn to_storage(&self, storage: Storage) -> Result<Mdp> {
        let mut b = MdpBuilder::new(self.n_states, self.n_actions);
        b.gamma(self.gamma)
            .storage(storage)
            .start(self.start.clone());
        for s in 0..self.n_states {
            if self.terminal[s] {
                b.terminal(s);
            }
            for row in self.rows(s) {
                let a = self.row_action(row);
                b.action(s, a);
                with_kernel!(self, |k| k.for_each(row, |s2, p, r| {
                    b.transition(s, a, s2, p, r);
                }));
            }
        }
        let mut m = b.build()?;
        m.state_labels = self.state_labels.clone();
        m.action_labels = self.action_labels.clone();
        Ok(m)
    }
}

/// The rewards of a [`CsrModel`].
#[derive(Clone, Debug, PartialEq)]
pub enum CsrRewards {
    /// r(s, a, s') of each entry, aligned with [`CsrModel::next`].
    PerTransition(Vec<f64>),
    /// r(s, a) of each row (`row = s * A + a`), the reward of every transition of the row —
    /// the same model as [`MdpBuilder::reward_sa`] on zero-reward transitions, so R(s, a) is
    /// exactly the value given.
    PerRow(Vec<f64>),
}

/// A model already in compressed sparse row form, the input of [`Mdp::from_csr`]: every state
/// offers every action and no state is terminal (the models of pymdptoolbox). Row `s * A + a`
/// is (s, a); its successors are entries `row_ptr[row]..row_ptr[row + 1]` of `next` and
/// `prob`.
#[derive(Clone, Debug, PartialEq)]
pub struct CsrModel {
    /// Number of states S.
    pub n_states: usize,
    /// Number of actions A.
    pub n_actions: usize,
    /// Row pointers, length S·A + 1, from 0, non-decreasing, ending at the number of entries.
    pub row_ptr: Vec<usize>,
    /// Successor state of each entry.
    pub next: Vec<u32>,
    /// P(s' | s, a) of each entry. An entry may repeat a successor; the probabilities add.
    pub prob: Vec<f64>,
    /// The rewards.
    pub reward: CsrRewards,
    /// The discount γ.
    pub gamma: f64,
    /// Tolerance on |Σ_s' P(s'|s,a) − 1| ([`PROB_TOLERANCE`] is the builder's default).
    pub tolerance: f64,
    /// The storage to build.
    pub storage: Storage,
}

impl Mdp {
    /// Builds a model from CSR arrays in one linear pass, without [`MdpBuilder`]'s index
    /// tables: the direct path for large array inputs (pymdptoolbox's sparse matrices).
    ///
    /// Checks the same things the builder checks, and reports the first problem with the
    /// builder's error for it: the sizes and γ, the shapes of the arrays (each problem names
    /// the array), then row by row every successor in range, every probability finite and
    /// non-negative, every reward finite, and the row summing to 1 within `tolerance`.
    /// Successors of a row are sorted by next state (stably) as the builder sorts them, and
    /// R(s, a) is summed in that order, so on the same input the result equals the builder's
    /// model (`tests` check this). Every episode starts uniformly over the states.
    ///
    /// ```
    /// use rlforge_mdp::model::{CsrModel, CsrRewards, PROB_TOLERANCE};
    /// use rlforge_mdp::{Mdp, Storage};
    /// // Two states, one action: 0 -> 1 -> 0, reward 1 per step.
    /// let m = Mdp::from_csr(CsrModel {
    ///     n_states: 2,
    ///     n_actions: 1,
    ///     row_ptr: vec![0, 1, 2],
    ///     next: vec![1, 0],
    ///     prob: vec![1.0, 1.0],
    ///     reward: CsrRewards::PerRow(vec![1.0, 1.0]),
    ///     gamma: 0.9,
    ///     tolerance: PROB_TOLERANCE,
    ///     storage: Storage::Sparse,
    /// })
    /// .unwrap();
    /// assert_eq!(m.successors(0), vec![(1, 1.0, 1.0)]);
    /// ```
    pub fn from_csr(model: CsrModel) -> Result<Mdp> {
        let CsrModel {
            n_states: ns,
            n_actions: na,
            row_ptr,
            mut next,
            mut prob,
            reward,
            gamma,
            tolerance,
            storage,
        } = model;
        let nrows = check_csr_parameters(ns, na, gamma, tolerance)?;
        let nnz = next.len();
        if row_ptr.len() != nrows + 1 {
            return Err(MdpError::ShapeMismatch {
                what: "CSR row_ptr".into(),
                expected: format!("S * A + 1 = {} row pointers", nrows + 1),
                found: row_ptr.len().to_string(),
            });
        }
        if prob.len() != nnz {
            return Err(shape("CSR prob (one per entry of next)", nnz, prob.len()));
        }
        let reward = match reward {
            CsrRewards::PerTransition(r) if r.len() != nnz => {
                return Err(shape("CSR reward (one per entry of next)", nnz, r.len()));
            }
            CsrRewards::PerRow(r) if r.len() != nrows => {
                return Err(shape("CSR reward (one per row, S * A)", nrows, r.len()));
            }
            r => r,
        };
        if row_ptr[0] != 0 || row_ptr[nrows] != nnz {
            return Err(MdpError::BadParameter {
                name: "CSR row_ptr",
                value: format!("[{}, ..., {}]", row_ptr[0], row_ptr[nrows]),
                expected: format!("row pointers from 0 to the number of entries, {nnz}"),
            });
        }
        // The structure first, so no row is read out of bounds.
        if let Some(row) = row_ptr.windows(2).position(|w| w[1] < w[0]) {
            return Err(MdpError::BadParameter {
                name: "CSR row_ptr",
                value: format!(
                    "{} then {} at rows {row} and {}",
                    row_ptr[row],
                    row_ptr[row + 1],
                    row + 1
                ),
                expected: format!("non-decreasing row pointers from 0 to {nnz}"),
            });
        }
        let mut scratch = Vec::new();
        let (row_reward, entry_reward) = match reward {
            CsrRewards::PerTransition(mut r) => {
                let mut row_reward = Vec::with_capacity(nrows);
                for row in 0..nrows {
                    let (lo, hi) = (row_ptr[row], row_ptr[row + 1]);
                    row_reward.push(csr_row(
                        ns,
                        (row / na, row % na),
                        &mut next[lo..hi],
                        &mut prob[lo..hi],
                        RowReward::PerEntry(&mut r[lo..hi]),
                        tolerance,
                        &mut scratch,
                    )?);
                }
                (row_reward, EntryRewards::PerEntry(r))
            }
            CsrRewards::PerRow(mut r) => {
                let mut entry = Vec::with_capacity(nrows);
                for row in 0..nrows {
                    let (lo, hi) = (row_ptr[row], row_ptr[row + 1]);
                    let x = r[row];
                    // Each entry's reward r(s, a, s') = r(s, a), as the builder's reward_sa on
                    // zero-reward transitions makes it.
                    entry.push(0.0 + x);
                    r[row] = csr_row(
                        ns,
                        (row / na, row % na),
                        &mut next[lo..hi],
                        &mut prob[lo..hi],
                        RowReward::PerRow(x),
                        tolerance,
                        &mut scratch,
                    )?;
                }
                (r, EntryRewards::PerRow(entry))
            }
        };
        Ok(Mdp::from_checked_csr(
            ns,
            na,
            row_ptr,
            next,
            prob,
            row_reward,
            entry_reward,
            gamma,
            storage,
        ))
    }

    /// The model of CSR arrays whose rows [`csr_row`] has sorted and checked (every state
    /// offers every action, none is terminal, episodes start uniformly).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_checked_csr(
        ns: usize,
        na: usize,
        row_ptr: Vec<usize>,
        next: Vec<u32>,
        prob: Vec<f64>,
        row_reward: Vec<f64>,
        entry_reward: EntryRewards,
        gamma: f64,
        storage: Storage,
    ) -> Mdp {
        let nrows = row_reward.len();
        let trans = choose_storage(storage, ns, row_ptr, next, prob, entry_reward);
        Mdp {
            n_states: ns,
            n_actions: na,
            state_ptr: (0..=ns).map(|s| s * na).collect(),
            row_action: (0..nrows).map(|row| (row % na) as u32).collect(),
            row_reward,
            trans,
            gamma,
            terminal: vec![false; ns],
            start: vec![1.0 / ns as f64; ns],
            state_labels: None,
            action_labels: (0..na).map(|a| a.to_string()).collect(),
        }
    }
}

/// The checks of [`Mdp::from_csr`] that need no array: S, A, S·A, γ and the tolerance;
/// returns S·A.
pub(crate) fn check_csr_parameters(
    ns: usize,
    na: usize,
    gamma: f64,
    tolerance: f64,
) -> Result<usize> {
    if ns == 0 {
        return Err(MdpError::NoStates);
    }
    if na == 0 {
        return Err(MdpError::NoActions);
    }
    if ns > u32::MAX as usize || na > u32::MAX as usize {
        return Err(MdpError::BadParameter {
            name: "n_states/n_actions",
            value: format!("{ns}/{na}"),
            expected: format!("at most {}", u32::MAX),
        });
    }
    let nrows = ns
        .checked_mul(na)
        .filter(|&n| n <= MAX_STATE_ACTION_PAIRS)
        .ok_or_else(|| MdpError::BadParameter {
            name: "n_states * n_actions",
            value: format!("{ns} * {na}"),
            expected: format!("at most {MAX_STATE_ACTION_PAIRS} (state, action) pairs"),
        })?;
    check_gamma(gamma)?;
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        return Err(MdpError::BadParameter {
            name: "tolerance",
            value: tolerance.to_string(),
            expected: "a finite number >= 0".into(),
        });
    }
    Ok(nrows)
}

/// The rewards of one row for [`csr_row`].
pub(crate) enum RowReward<'a> {
    /// r(s, a, s') of each entry (sorted along with the entries).
    PerEntry(&'a mut [f64]),
    /// r(s, a).
    PerRow(f64),
}

/// One row (s, a) of a CSR model as [`Mdp::from_csr`] reads it: sorts its entries by next
/// state (stably, rewards along) as the builder sorts them, checks every successor in
/// range, every probability finite and non-negative, every reward finite and the row
/// summing to 1 within `tolerance`, and returns R(s, a) summed in that order as the
/// builder sums it (its r(s, a) term added last). The first problem is the error.
#[inline]
pub(crate) fn csr_row(
    ns: usize,
    (s, a): (usize, usize),
    next: &mut [u32],
    prob: &mut [f64],
    mut reward: RowReward<'_>,
    tolerance: f64,
    scratch: &mut Vec<(u32, f64, f64)>,
) -> Result<f64> {
    if !next.is_sorted() {
        let r = match &mut reward {
            RowReward::PerEntry(r) => Some(&mut **r),
            RowReward::PerRow(_) => None,
        };
        sort_row(next, prob, r, scratch);
    }
    // One branch-free pass says whether the row is fine; the loop below, which names the
    // first problem, runs only when it is not.
    let mut bad = false;
    for (&s2, &p) in next.iter().zip(prob.iter()) {
        bad |= (s2 as usize >= ns) | !(0.0..f64::INFINITY).contains(&p);
    }
    if let RowReward::PerEntry(r) = &reward {
        bad |= r.iter().fold(false, |b, r| b | !r.is_finite());
    }
    if bad {
        row_problem(ns, (s, a), next, prob, &reward)?;
    }
    let sum: f64 = prob.iter().fold(0.0, |acc, p| acc + p);
    if (sum - 1.0).abs() > tolerance {
        return Err(MdpError::RowSum {
            state: s,
            action: a,
            sum,
            tolerance,
        });
    }
    Ok(match reward {
        RowReward::PerEntry(r) => prob.iter().zip(r.iter()).map(|(p, r)| p * r).sum::<f64>() + 0.0,
        RowReward::PerRow(r) => {
            if !r.is_finite() {
                return Err(non_finite("reward r(s,a)", format!("s={s}, a={a}"), r));
            }
            zero_sum(prob) + r
        }
    })
}

/// `Σ_k prob[k] · 0` as `prob.iter().map(|p| p * 0.0).sum::<f64>()` computes it, for
/// probabilities already checked finite and not negative, without its chain of adds: every
/// term is +0 (−0 for p = −0), so the sum is +0 unless every term is −0, when it is the
/// empty sum (whose sign `Sum` fixes).
#[inline]
fn zero_sum(prob: &[f64]) -> f64 {
    if prob.iter().fold(true, |all, p| all & p.is_sign_negative()) {
        std::iter::empty::<f64>().sum()
    } else {
        0.0
    }
}

/// The first problem of a row that [`csr_row`]'s quick pass found wrong, in the order the
/// builder reports them: per entry the successor's range, the probability (finite, then not
/// negative), the reward.
#[cold]
fn row_problem(
    ns: usize,
    (s, a): (usize, usize),
    next: &[u32],
    prob: &[f64],
    reward: &RowReward<'_>,
) -> Result<()> {
    for (k, (&s2, &p)) in next.iter().zip(prob.iter()).enumerate() {
        let s2 = s2 as usize;
        if s2 >= ns {
            return Err(state_out_of_range("transition next state", s2, ns));
        }
        let loc = || format!("s={s}, a={a}, s'={s2}");
        if !p.is_finite() {
            return Err(non_finite("probability", loc(), p));
        }
        if p < 0.0 {
            return Err(MdpError::NegativeProbability {
                state: s,
                action: a,
                next: s2,
                value: p,
            });
        }
        if let RowReward::PerEntry(r) = reward {
            if !r[k].is_finite() {
                return Err(non_finite("reward", loc(), r[k]));
            }
        }
    }
    Ok(())
}

/// Sorts one row's entries by successor, stably, moving probabilities and rewards along:
/// in place by insertion for short rows (the common case, no copies), through `scratch`
/// (a stable sort of triples) for long ones.
fn sort_row(
    next: &mut [u32],
    prob: &mut [f64],
    mut reward: Option<&mut [f64]>,
    scratch: &mut Vec<(u32, f64, f64)>,
) {
    const NETWORK: usize = 8;
    const INSERTION_MAX: usize = 32;
    let n = next.len();
    if n <= NETWORK {
        // A sorting network on keys (successor, position): unique, so sorting them is the
        // stable sort, and each compare-exchange is a branch-free min/max. With random
        // successors insertion sort's branches mispredict about half the time: on the
        // 10^5 x 4 x 8 import of examples/from_arrays_phases, perf put ~41 ms of each import
        // in insertion sort and ~8 ms in this network (a branch-free rank count took ~47 ms).
        // Padding keys u64::MAX sort last.
        let mut key = [u64::MAX; NETWORK];
        for (i, &j) in next.iter().enumerate() {
            key[i] = (u64::from(j) << 32) | i as u64;
        }
        // Knuth's 19-comparator network for 8 inputs (TAOCP vol. 3, §5.3.4), written out
        // so that the keys stay in registers (a loop over a table of pairs went through
        // memory and took twice as long).
        macro_rules! network {
            ($($a:literal $b:literal),*) => {$(
                let (x, y) = (key[$a], key[$b]);
                key[$a] = x.min(y);
                key[$b] = x.max(y);
            )*};
        }
        network!(0 2, 1 3, 4 6, 5 7, 0 4, 1 5, 2 6, 3 7, 0 1, 2 3, 4 5, 6 7, 2 4, 3 5, 1 4, 3 6,
            1 2, 3 4, 5 6);
        let mut p = [0.0f64; NETWORK];
        for (d, &x) in p.iter_mut().zip(prob.iter()) {
            *d = x;
        }
        let mut r = [0.0f64; NETWORK];
        if let Some(rw) = reward.as_deref() {
            for (d, &x) in r.iter_mut().zip(rw) {
                *d = x;
            }
        }
        for (k, &key) in key[..n].iter().enumerate() {
            let i = (key & 0xff) as usize & (NETWORK - 1);
            next[k] = (key >> 32) as u32;
            prob[k] = p[i];
            if let Some(rw) = reward.as_deref_mut() {
                rw[k] = r[i];
            }
        }
        return;
    }
    if n <= INSERTION_MAX {
        for i in 1..next.len() {
            let mut j = i;
            while j > 0 && next[j - 1] > next[j] {
                next.swap(j - 1, j);
                prob.swap(j - 1, j);
                if let Some(r) = reward.as_deref_mut() {
                    r.swap(j - 1, j);
                }
                j -= 1;
            }
        }
        return;
    }
    scratch.clear();
    scratch.extend((0..next.len()).map(|k| {
        let r = reward.as_deref().map_or(0.0, |r| r[k]);
        (next[k], prob[k], r)
    }));
    scratch.sort_by_key(|t| t.0);
    for (j, &(n2, p2, r2)) in scratch.iter().enumerate() {
        next[j] = n2;
        prob[j] = p2;
        if let Some(r) = reward.as_deref_mut() {
            r[j] = r2;
        }
    }
}

fn shape(what: &str, expected: usize, found: usize) -> MdpError {
    MdpError::ShapeMismatch {
        what: what.to_string(),
        expected: expected.to_string(),
        found: found.to_string(),
    }
}

pub(crate) fn check_gamma(gamma: f64) -> Result<()> {
    if !gamma.is_finite() {
        return Err(MdpError::NonFinite {
            what: "discount gamma",
            location: "gamma".into(),
            value: gamma,
        });
    }
    if !(0.0..=1.0).contains(&gamma) {
        return Err(MdpError::Gamma { value: gamma });
    }
    Ok(())
}

#[derive(Clone, Debug)]
enum StartSpec {
    Dist(Vec<f64>),
    State(usize),
}

/// One declared transition entry.
#[derive(Clone, Copy, Debug)]
struct Entry {
    state: usize,
    action: usize,
    next: usize,
    prob: f64,
    reward: f64,
}

/// Collects a model piece by piece and validates it in [`MdpBuilder::build`].
///
/// ```
/// use rlforge_mdp::MdpBuilder;
/// // Two states; action 0 stays, action 1 moves; reward 1 for arriving in state 1.
/// let mut b = MdpBuilder::new(2, 2);
/// b.gamma(0.9);
/// for s in 0..2 {
///     b.transition(s, 0, s, 1.0, if s == 1 { 1.0 } else { 0.0 });
///     b.transition(s, 1, 1 - s, 1.0, if s == 0 { 1.0 } else { 0.0 });
/// }
/// let mdp = b.build().unwrap();
/// assert_eq!(mdp.n_rows(), 4);
/// ```
#[derive(Clone, Debug)]
pub struct MdpBuilder {
    n_states: usize,
    n_actions: usize,
    gamma: f64,
    entries: Vec<Entry>,
    declared: Vec<(usize, usize)>,
    sa_reward: Vec<(usize, usize, f64)>,
    terminal: Vec<usize>,
    start: Option<StartSpec>,
    storage: Storage,
    tolerance: f64,
}

impl MdpBuilder {
    /// A builder for `n_states` states and `n_actions` actions, γ = 1 until set.
    pub fn new(n_states: usize, n_actions: usize) -> Self {
        Self {
            n_states,
            n_actions,
            gamma: 1.0,
            entries: Vec::new(),
            declared: Vec::new(),
            sa_reward: Vec::new(),
            terminal: Vec::new(),
            start: None,
            storage: Storage::Auto,
            tolerance: PROB_TOLERANCE,
        }
    }
    /// Reserves room for `n` transition entries.
    pub fn reserve(&mut self, n: usize) -> &mut Self {
        self.entries.reserve(n);
        self
    }
    /// Sets the discount.
    pub fn gamma(&mut self, gamma: f64) -> &mut Self {
        self.gamma = gamma;
        self
    }
    /// Chooses the storage.
    pub fn storage(&mut self, storage: Storage) -> &mut Self {
        self.storage = storage;
        self
    }
    /// Sets the row-sum tolerance (default [`PROB_TOLERANCE`]).
    pub fn tolerance(&mut self, tolerance: f64) -> &mut Self {
        self.tolerance = tolerance;
        self
    }
    /// Adds P(next | state, action) = prob with reward r(state, action, next) = reward.
    /// Entries for the same (s, a, s') are kept separately and add up.
    pub fn transition(
        &mut self,
        state: usize,
        action: usize,
        next: usize,
        prob: f64,
        reward: f64,
    ) -> &mut Self {
        self.entries.push(Entry {
            state,
            action,
            next,
            prob,
            reward,
        });
        self
    }
    /// Declares that `action` is available in `state` (implied by any transition from it).
    pub fn action(&mut self, state: usize, action: usize) -> &mut Self {
        self.declared.push((state, action));
        self
    }
    /// Adds a reward r(s, a) to every transition of (s, a) (on top of per-transition rewards).
    pub fn reward_sa(&mut self, state: usize, action: usize, reward: f64) -> &mut Self {
        self.sa_reward.push((state, action, reward));
        self
    }
    /// Marks `state` terminal: entering it ends the episode; it must have no transitions.
    pub fn terminal(&mut self, state: usize) -> &mut Self {
        self.terminal.push(state);
        self
    }
    /// Sets the start distribution (default: uniform over non-terminal states).
    pub fn start(&mut self, dist: Vec<f64>) -> &mut Self {
        self.start = Some(StartSpec::Dist(dist));
        self
    }
    /// Starts every episode in `state`.
    pub fn start_state(&mut self, state: usize) -> &mut Self {
        self.start = Some(StartSpec::State(state));
        self
    }

    /// Validates everything and builds the model; the error is the first problem
    /// [`MdpBuilder::problems`] lists.
    pub fn build(&self) -> Result<Mdp> {
        let mut report = Report {
            all: false,
            list: Vec::new(),
        };
        match self.assemble(&mut report) {
            Some(mdp) => Ok(mdp),
            // `assemble` returns `None` only after recording a problem.
            None => Err(report.list.swap_remove(0).error),
        }
    }

    /// Every problem of the model, each with the input it is about, in the order
    /// [`MdpBuilder::build`] checks them; empty when the model is valid.
    ///
    /// A problem that makes others meaningless hides them: with no states nothing else is
    /// checked, an entry indexing out of range is left out of its row, a row with a negative
    /// or non-finite probability is not summed, and a row out of a terminal state is reported
    /// once, not once per entry.
    ///
    /// ```
    /// use rlforge_mdp::model::{MdpBuilder, Site};
    /// let mut b = MdpBuilder::new(2, 1);
    /// b.gamma(1.5).terminal(1);
    /// b.transition(0, 0, 1, 0.5, 0.0); // sums to 0.5
    /// b.transition(1, 0, 0, 1.0, 0.0); // out of a terminal state
    /// let sites: Vec<Site> = b.problems().into_iter().map(|p| p.site).collect();
    /// assert_eq!(
    ///     sites,
    ///     [
    ///         Site::Gamma,
    ///         Site::RowState { state: 1, action: 0 },
    ///         Site::RowSuccessors { state: 0, action: 0 },
    ///     ]
    /// );
    /// ```
    pub fn problems(&self) -> Vec<Problem> {
        self.build_or_problems().err().unwrap_or_default()
    }

    /// The model, or every problem of it (as [`MdpBuilder::problems`]) when it is invalid:
    /// one validation pass for readers that report all problems and then need the model.
    pub fn build_or_problems(&self) -> std::result::Result<Mdp, Vec<Problem>> {
        let mut report = Report {
            all: true,
            list: Vec::new(),
        };
        match self.assemble(&mut report) {
            Some(mdp) => Ok(mdp),
            None => Err(report.list),
        }
    }

    /// Checks the input and builds the model. Every problem goes to `report`; `None` when
    /// there was one (or `report` asked to stop at the first).
    fn assemble(&self, report: &mut Report) -> Option<Mdp> {
        let (ns, na) = (self.n_states, self.n_actions);
        // Without both sizes nothing else can be checked.
        if ns == 0 {
            report.push(Site::NStates, MdpError::NoStates)?;
        }
        if na == 0 {
            report.push(Site::NActions, MdpError::NoActions)?;
        }
        if ns == 0 || na == 0 {
            return None;
        }
        if ns > u32::MAX as usize || na > u32::MAX as usize {
            report.push(
                Site::NStates,
                MdpError::BadParameter {
                    name: "n_states/n_actions",
                    value: format!("{ns}/{na}"),
                    expected: format!("at most {}", u32::MAX),
                },
            );
            return None;
        }
        if ns.saturating_mul(na) > MAX_STATE_ACTION_PAIRS {
            report.push(
                Site::NStates,
                MdpError::BadParameter {
                    name: "n_states * n_actions",
                    value: format!("{ns} * {na}"),
                    expected: format!("at most {MAX_STATE_ACTION_PAIRS} (state, action) pairs"),
                },
            );
            return None;
        }
        if let Err(e) = check_gamma(self.gamma) {
            report.push(Site::Gamma, e)?;
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            // Without a tolerance no row can be judged.
            report.push(
                Site::Tolerance,
                MdpError::BadParameter {
                    name: "tolerance",
                    value: self.tolerance.to_string(),
                    expected: "a finite number >= 0".into(),
                },
            );
            return None;
        }
        let mut terminal = vec![false; ns];
        for (i, &t) in self.terminal.iter().enumerate() {
            if t < ns {
                terminal[t] = true;
            } else {
                report.push(Site::Terminal(i), state_out_of_range("terminal", t, ns))?;
            }
        }

        // Each (state, action) pair: absent, a row, or a row out of a terminal state. An input
        // indexing out of range still marks its state `claimed`, so one bad action does not
        // also read "state s has no actions".
        let key = |s: usize, a: usize| s * na + a;
        let nkeys = ns * na; // at most MAX_STATE_ACTION_PAIRS, checked above
        let mut pair = vec![Pair::Absent; nkeys];
        let mut claimed = vec![false; ns];
        let mut in_range = vec![true; self.entries.len()];
        let loc = |e: &Entry| format!("s={}, a={}, s'={}", e.state, e.action, e.next);
        for (i, e) in self.entries.iter().enumerate() {
            let site = Site::Transition(i);
            if e.state >= ns {
                in_range[i] = false;
                report.push(site, state_out_of_range("transition state", e.state, ns))?;
            }
            if e.next >= ns {
                in_range[i] = false;
                report.push(
                    site,
                    state_out_of_range("transition next state", e.next, ns),
                )?;
            }
            if e.action >= na {
                in_range[i] = false;
                report.push(site, action_out_of_range("transition action", e.action, na))?;
            }
            if !e.prob.is_finite() {
                report.push(site, non_finite("probability", loc(e), e.prob))?;
            }
            if !e.reward.is_finite() {
                report.push(site, non_finite("reward", loc(e), e.reward))?;
            }
            if e.prob.is_finite() && e.prob < 0.0 {
                report.push(
                    site,
                    MdpError::NegativeProbability {
                        state: e.state,
                        action: e.action,
                        next: e.next,
                        value: e.prob,
                    },
                )?;
            }
            if e.state < ns {
                claimed[e.state] = true;
            }
            if !in_range[i] {
                continue;
            }
            let summable = e.prob >= 0.0 && e.prob.is_finite();
            if pair[key(e.state, e.action)].add(terminal[e.state], summable) {
                report.push(
                    Site::RowState {
                        state: e.state,
                        action: e.action,
                    },
                    MdpError::BadParameter {
                        name: "transition",
                        value: format!("from terminal state {} (action {})", e.state, e.action),
                        expected: "no transitions out of a terminal state".into(),
                    },
                )?;
            }
        }
        let pair_in_range = |report: &mut Report, site: Site, what, s: usize, a: usize| {
            if s >= ns {
                report.push(site, state_out_of_range(what, s, ns))?;
            }
            if a >= na {
                report.push(site, action_out_of_range(what, a, na))?;
            }
            Some(s < ns && a < na)
        };
        for (i, &(s, a)) in self.declared.iter().enumerate() {
            if s < ns {
                claimed[s] = true;
            }
            let ok = pair_in_range(report, Site::Action(i), "action declaration", s, a)?;
            if ok && pair[key(s, a)].add(terminal[s], true) {
                report.push(
                    Site::RowState {
                        state: s,
                        action: a,
                    },
                    MdpError::BadParameter {
                        name: "action declaration",
                        value: format!("action {a} in terminal state {s}"),
                        expected: "no actions in a terminal state".into(),
                    },
                )?;
            }
        }
        for (i, &(s, a, r)) in self.sa_reward.iter().enumerate() {
            let site = Site::RewardSa(i);
            pair_in_range(report, site, "reward r(s,a)", s, a)?;
            if !r.is_finite() {
                report.push(
                    site,
                    non_finite("reward r(s,a)", format!("s={s}, a={a}"), r),
                )?;
            }
        }

        // Row numbering.
        let mut row_of_key = vec![u32::MAX; nkeys];
        let mut state_ptr = Vec::with_capacity(ns + 1);
        let mut row_action = Vec::new();
        state_ptr.push(0);
        for s in 0..ns {
            for a in 0..na {
                if matches!(pair[key(s, a)], Pair::Row | Pair::Unsummable) {
                    row_of_key[key(s, a)] = row_action.len() as u32;
                    row_action.push(a as u32);
                }
            }
            if !terminal[s] && row_action.len() == state_ptr[s] && !claimed[s] {
                report.push(Site::State(s), MdpError::EmptyActionSet { state: s })?;
            }
            state_ptr.push(row_action.len());
        }
        drop(claimed);
        // Group the entries by row with a counting sort on the row key.
        let kept = |i: usize, e: &Entry| in_range[i] && !terminal[e.state];
        let nrows = row_action.len();
        let mut count = vec![0usize; nrows + 1];
        for (i, e) in self.entries.iter().enumerate() {
            if kept(i, e) {
                count[row_of_key[key(e.state, e.action)] as usize + 1] += 1;
            }
        }
        for r in 0..nrows {
            count[r + 1] += count[r];
        }
        let row_ptr = count.clone();
        let mut fill = count;
        let nnz = row_ptr[nrows];
        let mut next = vec![0u32; nnz];
        let mut prob = vec![0.0f64; nnz];
        let mut reward = vec![0.0f64; nnz];
        for (i, e) in self.entries.iter().enumerate() {
            if !kept(i, e) {
                continue;
            }
            let r = row_of_key[key(e.state, e.action)] as usize;
            let k = fill[r];
            fill[r] += 1;
            next[k] = e.next as u32;
            prob[k] = e.prob;
            reward[k] = e.reward;
        }
        drop(in_range);
        let mut extra = vec![0.0f64; nrows];
        for (i, &(s, a, r)) in self.sa_reward.iter().enumerate() {
            if s >= ns || a >= na {
                continue;
            }
            match row_of_key[key(s, a)] {
                // A row out of a terminal state is reported already.
                u32::MAX if pair[key(s, a)] == Pair::FromTerminal => {}
                u32::MAX => {
                    report.push(
                        Site::RewardSa(i),
                        MdpError::BadParameter {
                            name: "reward r(s,a)",
                            value: format!("for s={s}, a={a}"),
                            expected: "a reward only for an available (state, action)".into(),
                        },
                    )?;
                }
                row => extra[row as usize] += r,
            }
        }
        drop(row_of_key);
        // Row sums and expected rewards; successors sorted by next state for cache order.
        let mut row_reward = vec![0.0f64; nrows];
        let mut scratch: Vec<(u32, f64, f64)> = Vec::new();
        for s in 0..ns {
            for row in state_ptr[s]..state_ptr[s + 1] {
                let (lo, hi) = (row_ptr[row], row_ptr[row + 1]);
                if !next[lo..hi].is_sorted() {
                    scratch.clear();
                    scratch.extend((lo..hi).map(|k| (next[k], prob[k], reward[k])));
                    scratch.sort_by_key(|t| t.0);
                    for (j, &(n2, p2, r2)) in scratch.iter().enumerate() {
                        next[lo + j] = n2;
                        prob[lo + j] = p2;
                        reward[lo + j] = r2;
                    }
                }
                let action = row_action[row] as usize;
                // fold from +0: `Sum` for f64 starts at -0.0, so a row with no entries read "sum to -0".
                let sum: f64 = prob[lo..hi].iter().fold(0.0, |acc, p| acc + p);
                if (sum - 1.0).abs() > self.tolerance && pair[key(s, action)] != Pair::Unsummable {
                    report.push(
                        Site::RowSuccessors { state: s, action },
                        MdpError::RowSum {
                            state: s,
                            action,
                            sum,
                            tolerance: self.tolerance,
                        },
                    )?;
                }
                let er: f64 = (lo..hi).map(|k| prob[k] * reward[k]).sum();
                row_reward[row] = er + extra[row];
                if extra[row] != 0.0 {
                    for r in &mut reward[lo..hi] {
                        *r += extra[row];
                    }
                }
            }
        }
        drop(pair);
        let start = self.start_distribution(&terminal, report)?;
        if !report.list.is_empty() {
            return None;
        }
        let trans = choose_storage(
            self.storage,
            ns,
            row_ptr,
            next,
            prob,
            EntryRewards::PerEntry(reward),
        );
        Some(Mdp {
            n_states: ns,
            n_actions: na,
            state_ptr,
            row_action,
            row_reward,
            trans,
            gamma: self.gamma,
            terminal,
            start,
            state_labels: None,
            action_labels: (0..na).map(|a| a.to_string()).collect(),
        })
    }

    /// The start distribution, checked against the terminal states; `None` to stop.
    fn start_distribution(&self, terminal: &[bool], report: &mut Report) -> Option<Vec<f64>> {
        let ns = terminal.len();
        // (A model whose states are all terminal has nowhere else to start.)
        let any_live = terminal.iter().any(|t| !t);
        match &self.start {
            Some(StartSpec::State(s0)) => {
                let s0 = *s0;
                if s0 >= ns {
                    report.push(Site::Start, state_out_of_range("start state", s0, ns))?;
                } else if terminal[s0] && any_live {
                    report.push(
                        Site::Start,
                        MdpError::BadDistribution {
                            what: "start state",
                            location: format!("state {s0}"),
                            problem: "the start state is terminal".into(),
                        },
                    )?;
                }
                let mut d = vec![0.0; ns];
                if let Some(p) = d.get_mut(s0) {
                    *p = 1.0;
                }
                Some(d)
            }
            Some(StartSpec::Dist(d)) => {
                if d.len() != ns {
                    report.push(Site::Start, shape("start distribution", ns, d.len()))?;
                    return Some(Vec::new());
                }
                let tol = self.tolerance.max(PROB_TOLERANCE);
                for e in distribution_problems("start distribution", d, tol) {
                    report.push(Site::Start, e)?;
                }
                for t in (0..ns).filter(|&s| any_live && terminal[s] && d[s] > 0.0) {
                    report.push(
                        Site::Start,
                        MdpError::BadDistribution {
                            what: "start distribution",
                            location: format!("state {t}"),
                            problem: format!(
                                "probability {} on a terminal state (expected 0)",
                                d[t]
                            ),
                        },
                    )?;
                }
                Some(d.clone())
            }
            None => {
                let live = terminal.iter().filter(|t| !**t).count();
                Some(if live == 0 {
                    vec![1.0 / ns as f64; ns]
                } else {
                    terminal
                        .iter()
                        .map(|&t| if t { 0.0 } else { 1.0 / live as f64 })
                        .collect()
                })
            }
        }
    }
}

/// Which input of an [`MdpBuilder`] a [`Problem`] is about. `i` counts the calls of one
/// builder method from 0, so whoever made the calls can map a problem back to its source
/// (`io` maps them to field paths and lines of a file).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Site {
    /// The number of states given to [`MdpBuilder::new`] (or the size of the model).
    NStates,
    /// The number of actions given to [`MdpBuilder::new`].
    NActions,
    /// The discount, [`MdpBuilder::gamma`].
    Gamma,
    /// The row-sum tolerance, [`MdpBuilder::tolerance`].
    Tolerance,
    /// The `i`-th [`MdpBuilder::terminal`] call.
    Terminal(usize),
    /// The `i`-th [`MdpBuilder::transition`] call: one successor entry.
    Transition(usize),
    /// The `i`-th [`MdpBuilder::action`] call.
    Action(usize),
    /// The `i`-th [`MdpBuilder::reward_sa`] call.
    RewardSa(usize),
    /// The state of the row (state, action): the row is out of a terminal state.
    RowState {
        /// The state.
        state: usize,
        /// The action.
        action: usize,
    },
    /// The successors of the row (state, action) together: their probabilities' sum.
    RowSuccessors {
        /// The state.
        state: usize,
        /// The action.
        action: usize,
    },
    /// The action set of a state.
    State(usize),
    /// The start distribution or start state.
    Start,
}

/// One problem of an [`MdpBuilder`]'s input: where it is, and the error [`MdpBuilder::build`]
/// returns for it (which says what was found and what was expected).
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// The input the problem is about.
    pub site: Site,
    /// What is wrong.
    pub error: MdpError,
}

/// Where [`MdpBuilder`]'s checks put their problems: the first only, or all of them.
struct Report {
    all: bool,
    list: Vec<Problem>,
}

impl Report {
    /// Records a problem; `None` tells the check to stop (only the first was asked for).
    fn push(&mut self, site: Site, error: MdpError) -> Option<()> {
        self.list.push(Problem { site, error });
        self.all.then_some(())
    }
}

/// What a (state, action) pair is while a builder checks its input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pair {
    /// Neither declared nor given a transition.
    Absent,
    /// An available row.
    Row,
    /// A row with a negative or non-finite probability (reported): its sum is not checked.
    Unsummable,
    /// A row out of a terminal state (reported once): left out of the model.
    FromTerminal,
}

impl Pair {
    /// An input names this pair (its state `terminal` or not, its probability fine or not).
    /// `true` when the pair has just become a row out of a terminal state, to report once.
    fn add(&mut self, terminal: bool, summable: bool) -> bool {
        let was = *self;
        *self = match was {
            _ if terminal => Pair::FromTerminal,
            _ if !summable => Pair::Unsummable,
            Pair::Absent => Pair::Row,
            other => other,
        };
        terminal && was != Pair::FromTerminal
    }
}

pub(crate) fn state_out_of_range(what: &'static str, state: usize, n_states: usize) -> MdpError {
    MdpError::StateOutOfRange {
        what,
        state,
        n_states,
    }
}

pub(crate) fn action_out_of_range(what: &'static str, action: usize, n_actions: usize) -> MdpError {
    MdpError::ActionOutOfRange {
        what,
        action,
        n_actions,
    }
}

fn non_finite(what: &'static str, location: String, value: f64) -> MdpError {
    MdpError::NonFinite {
        what,
        location,
        value,
    }
}

/// The transitions of a validated CSR model (successors of each row sorted by next state) in
/// the storage `storage` asks for; [`Storage::Auto`] as documented there, and never dense when
/// a row lists a successor twice with different rewards, so sampling still returns each
/// transition's own reward (e.g. CliffWalking's "stay" and "fall" entries). Dense storage
/// merges duplicates of (s, a, s'): probabilities add, the reward becomes the
/// probability-weighted mean so R(s, a) is unchanged.
fn choose_storage(
    storage: Storage,
    ns: usize,
    row_ptr: Vec<usize>,
    next: Vec<u32>,
    prob: Vec<f64>,
    reward: EntryRewards,
) -> Transitions {
    let nrows = row_ptr.len() - 1;
    let nnz = next.len();
    let dense_bytes = nrows.saturating_mul(ns).saturating_mul(16);
    let dense = match storage {
        Storage::Dense => true,
        Storage::Sparse => false,
        Storage::Auto => {
            dense_bytes <= DENSE_AUTO_LIMIT_BYTES
                && nnz * 4 >= nrows * ns
                && match &reward {
                    EntryRewards::PerEntry(r) => !has_conflicting_duplicates(&row_ptr, &next, r),
                    // A row's entries share its reward.
                    EntryRewards::PerRow(_) => true,
                }
        }
    };
    let sparse = SparseTransitions {
        row_ptr,
        next,
        prob,
        reward,
    };
    if !dense {
        return Transitions::Sparse(sparse);
    }
    let SparseTransitions {
        row_ptr,
        next,
        prob,
        ..
    } = &sparse;
    let mut dp = vec![0.0f64; nrows * ns];
    let mut dr = vec![0.0f64; nrows * ns];
    for row in 0..nrows {
        for k in row_ptr[row]..row_ptr[row + 1] {
            let i = row * ns + next[k] as usize;
            let p0 = dp[i];
            let p1 = p0 + prob[k];
            let r = sparse.entry_reward(row, k);
            // p0 == 0: the first entry keeps its reward exactly ((r p) / p may be off by an ulp).
            if p1 > 0.0 && p0 != 0.0 {
                dr[i] = (dr[i] * p0 + r * prob[k]) / p1;
            } else {
                dr[i] = r;
            }
            dp[i] = p1;
        }
    }
    Transitions::Dense(DenseTransitions {
        n_states: ns,
        prob: dp,
        reward: dr,
    })
}

/// Whether some row lists the same successor twice with different rewards (entries of a row
/// are sorted by successor at this point).
fn has_conflicting_duplicates(row_ptr: &[usize], next: &[u32], reward: &[f64]) -> bool {
    row_ptr
        .windows(2)
        .any(|w| (w[0] + 1..w[1]).any(|k| next[k] == next[k - 1] && reward[k] != reward[k - 1]))
}

/// Checks that `d` is a probability vector: finite, non-negative, summing to 1 within `tol`.
/// The error is the first of [`distribution_problems`].
pub fn check_distribution(what: &'static str, d: &[f64], tol: f64) -> Result<()> {
    match distribution_problems(what, d, tol).into_iter().next() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Every problem of `d` as a probability vector: each non-finite or negative entry, or, when
/// the entries are fine, a sum off 1 by more than `tol`.
pub fn distribution_problems(what: &'static str, d: &[f64], tol: f64) -> Vec<MdpError> {
    let mut out = Vec::new();
    for (i, &p) in d.iter().enumerate() {
        if !p.is_finite() {
            out.push(non_finite(what, format!("index {i}"), p));
        } else if p < 0.0 {
            out.push(MdpError::BadDistribution {
                what,
                location: format!("index {i}"),
                problem: format!("probability {p} is negative"),
            });
        }
    }
    let sum: f64 = d.iter().sum();
    if out.is_empty() && (sum - 1.0).abs() > tol {
        out.push(MdpError::BadDistribution {
            what,
            location: "all entries".into(),
            problem: format!("sums to {sum} (expected 1 within {tol:e})"),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random full-action-set CSR model (rows of `k` entries, some successors repeated and
    /// rows unsorted), with per-entry rewards.
    fn random_csr(ns: usize, na: usize, k: usize, seed: u64) -> CsrModel {
        let mut rng = Rng::seed_from_u64(seed);
        let nrows = ns * na;
        let mut row_ptr = vec![0];
        let (mut next, mut prob, mut reward) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..nrows {
            let w: Vec<f64> = (0..k).map(|_| rng.uniform() + 0.01).collect();
            let total: f64 = w.iter().sum();
            for x in w {
                next.push(rng.index(ns) as u32);
                prob.push(x / total);
                reward.push(rng.uniform_range(-1.0, 1.0));
            }
            row_ptr.push(next.len());
        }
        CsrModel {
            n_states: ns,
            n_actions: na,
            row_ptr,
            next,
            prob,
            reward: CsrRewards::PerTransition(reward),
            gamma: 0.9,
            // Random weights normalised in f64 sum to 1 only within round-off.
            tolerance: 1e-12,
            storage: Storage::Sparse,
        }
    }

    /// The builder's model of the same CSR input, entries in the same order.
    fn via_builder(m: &CsrModel) -> Result<Mdp> {
        let mut b = MdpBuilder::new(m.n_states, m.n_actions);
        b.gamma(m.gamma).tolerance(m.tolerance).storage(m.storage);
        for row in 0..m.n_states * m.n_actions {
            let (s, a) = (row / m.n_actions, row % m.n_actions);
            b.action(s, a);
            for k in m.row_ptr[row]..m.row_ptr[row + 1] {
                let r = match &m.reward {
                    CsrRewards::PerTransition(r) => r[k],
                    CsrRewards::PerRow(_) => 0.0,
                };
                b.transition(s, a, m.next[k] as usize, m.prob[k], r);
            }
            if let CsrRewards::PerRow(r) = &m.reward {
                b.reward_sa(s, a, r[row]);
            }
        }
        b.build()
    }

    #[test]
    fn from_csr_builds_the_builders_model_in_every_storage() {
        for (seed, (ns, na, k)) in [
            (1, (7, 3, 4)),
            (2, (30, 2, 9)),
            (3, (5, 1, 12)),
            (4, (50, 2, 45)),
        ] {
            for storage in [Storage::Sparse, Storage::Dense, Storage::Auto] {
                let mut input = random_csr(ns, na, k, seed);
                input.storage = storage;
                let expected = via_builder(&input).unwrap();
                let got = Mdp::from_csr(input).unwrap();
                assert_eq!(got, expected, "seed {seed}, {storage:?}");
            }
        }
    }

    #[test]
    fn from_csr_per_row_rewards_are_the_builders_reward_sa() {
        for storage in [Storage::Sparse, Storage::Dense, Storage::Auto] {
            let mut input = random_csr(9, 3, 5, 4);
            input.storage = storage;
            let r: Vec<f64> = (0..27).map(|i| i as f64 * 0.37 - 4.0).collect();
            input.reward = CsrRewards::PerRow(r.clone());
            let expected = via_builder(&input).unwrap();
            let got = Mdp::from_csr(input).unwrap();
            assert_eq!(got, expected, "{storage:?}");
            // R(s, a) is the value given, exactly, and so is every sparse transition's
            // reward (dense storage merges repeated successors into a weighted mean).
            assert_eq!(got.expected_reward(5), 5.0 * 0.37 - 4.0);
            for row in (0..27).filter(|_| !got.is_dense()) {
                for (_, _, rt) in got.successors(row) {
                    assert_eq!(rt, r[row], "row {row}");
                }
            }
        }
    }

    #[test]
    fn zero_sum_is_the_sum_of_zero_products() {
        let naive = |p: &[f64]| p.iter().map(|p| p * 0.0).sum::<f64>();
        for p in [
            &[][..],
            &[0.5, 0.5],
            &[-0.0],
            &[-0.0, -0.0],
            &[-0.0, 1.0],
            &[1.0, -0.0],
            &[0.0, -0.0],
            &[0.0],
        ] {
            assert_eq!(zero_sum(p).to_bits(), naive(p).to_bits(), "{p:?}");
        }
    }

    #[test]
    fn sparse_equality_compares_each_entrys_reward_however_stored() {
        let per_row = SparseTransitions {
            row_ptr: vec![0, 2, 3],
            next: vec![0, 1, 1],
            prob: vec![0.5, 0.5, 1.0],
            reward: EntryRewards::PerRow(vec![2.0, -1.0]),
        };
        let mut per_entry = per_row.clone();
        per_entry.reward = EntryRewards::PerEntry(vec![2.0, 2.0, -1.0]);
        assert_eq!(per_row, per_entry);
        assert_eq!(per_entry, per_row);
        per_entry.reward = EntryRewards::PerEntry(vec![2.0, 2.5, -1.0]);
        assert_ne!(per_row, per_entry);
    }

    #[test]
    fn sort_row_is_a_stable_sort_by_successor_at_every_length() {
        let mut rng = Rng::seed_from_u64(9);
        let mut scratch = Vec::new();
        for n in 0..=40 {
            for trial in 0..20 {
                // Few distinct successors, so rows repeat some; u32::MAX is a valid key too.
                let distinct = 1 + trial % 6;
                let next: Vec<u32> = (0..n)
                    .map(|_| match rng.index(distinct + 1) {
                        0 => u32::MAX,
                        i => i as u32 * 1000,
                    })
                    .collect();
                let prob: Vec<f64> = (0..n).map(|_| rng.uniform()).collect();
                let reward: Vec<f64> = (0..n).map(|_| rng.uniform()).collect();
                let mut expected: Vec<(u32, f64, f64)> =
                    (0..n).map(|k| (next[k], prob[k], reward[k])).collect();
                expected.sort_by_key(|t| t.0); // stable
                let (mut n2, mut p2, mut r2) = (next.clone(), prob.clone(), reward.clone());
                sort_row(&mut n2, &mut p2, Some(&mut r2), &mut scratch);
                let got: Vec<(u32, f64, f64)> = (0..n).map(|k| (n2[k], p2[k], r2[k])).collect();
                assert_eq!(got, expected, "n = {n}, trial {trial}");
                let (mut n3, mut p3) = (next.clone(), prob.clone());
                sort_row(&mut n3, &mut p3, None, &mut scratch);
                assert_eq!((n3, p3), (n2, p2), "n = {n}, no rewards");
            }
        }
    }

    /// A 2-state, 2-action model whose entry `k` (of 4) has probability `p`, to break.
    fn small() -> CsrModel {
        CsrModel {
            n_states: 2,
            n_actions: 2,
            row_ptr: vec![0, 1, 3, 4, 5],
            next: vec![0, 0, 1, 1, 0],
            prob: vec![1.0, 0.5, 0.5, 1.0, 1.0],
            reward: CsrRewards::PerTransition(vec![0.0, 1.0, 2.0, 3.0, 4.0]),
            gamma: 0.9,
            tolerance: PROB_TOLERANCE,
            storage: Storage::Sparse,
        }
    }

    #[test]
    fn from_csr_rejects_bad_rows_naming_the_row() {
        assert!(Mdp::from_csr(small()).is_ok());
        let mut m = small();
        m.prob[2] = 0.4;
        match Mdp::from_csr(m) {
            Err(MdpError::RowSum {
                state: 0,
                action: 1,
                sum,
                ..
            }) => assert!((sum - 0.9).abs() < 1e-15),
            other => panic!("{other:?}"),
        }
        let mut m = small();
        (m.prob[1], m.prob[2]) = (-0.5, 1.5);
        assert_eq!(
            Mdp::from_csr(m).unwrap_err(),
            MdpError::NegativeProbability {
                state: 0,
                action: 1,
                next: 0,
                value: -0.5
            }
        );
        let mut m = small();
        m.prob[3] = f64::NAN;
        let e = Mdp::from_csr(m).unwrap_err().to_string();
        assert!(e.contains("probability is NaN at s=1, a=0, s'=1"), "{e}");
        let mut m = small();
        m.reward = CsrRewards::PerTransition(vec![0.0, 1.0, 2.0, 3.0, f64::INFINITY]);
        let e = Mdp::from_csr(m).unwrap_err().to_string();
        assert!(e.contains("reward is inf at s=1, a=1, s'=0"), "{e}");
        let mut m = small();
        m.reward = CsrRewards::PerRow(vec![0.0, f64::NAN, 0.0, 0.0]);
        let e = Mdp::from_csr(m).unwrap_err().to_string();
        assert!(e.contains("reward r(s,a) is NaN at s=0, a=1"), "{e}");
        let mut m = small();
        m.next[4] = 2;
        assert_eq!(
            Mdp::from_csr(m).unwrap_err(),
            state_out_of_range("transition next state", 2, 2)
        );
    }

    #[test]
    fn from_csr_rejects_bad_shapes_and_parameters() {
        let mut m = small();
        m.row_ptr.pop();
        assert!(matches!(
            Mdp::from_csr(m),
            Err(MdpError::ShapeMismatch { what, .. }) if what == "CSR row_ptr"
        ));
        let mut m = small();
        m.row_ptr = vec![0, 3, 1, 4, 5];
        let e = Mdp::from_csr(m).unwrap_err().to_string();
        assert!(e.contains("non-decreasing"), "{e}");
        // A pointer past the end is caught before any row is read.
        let mut m = small();
        m.row_ptr = vec![0, 9, 1, 4, 5];
        assert!(Mdp::from_csr(m).is_err());
        let mut m = small();
        m.row_ptr[4] = 4;
        let e = Mdp::from_csr(m).unwrap_err().to_string();
        assert!(e.contains("the number of entries, 5"), "{e}");
        let mut m = small();
        m.prob.pop();
        assert!(matches!(
            Mdp::from_csr(m),
            Err(MdpError::ShapeMismatch { .. })
        ));
        let mut m = small();
        m.reward = CsrRewards::PerRow(vec![0.0; 3]);
        assert!(matches!(
            Mdp::from_csr(m),
            Err(MdpError::ShapeMismatch { .. })
        ));
        let mut m = small();
        m.gamma = 1.5;
        assert_eq!(
            Mdp::from_csr(m).unwrap_err(),
            MdpError::Gamma { value: 1.5 }
        );
        let mut m = small();
        m.n_states = 0;
        assert_eq!(Mdp::from_csr(m).unwrap_err(), MdpError::NoStates);
        let mut m = small();
        m.tolerance = f64::NAN;
        assert!(matches!(
            Mdp::from_csr(m),
            Err(MdpError::BadParameter {
                name: "tolerance",
                ..
            })
        ));
    }
}
