//! A generic sparse Bayes filter for any discrete POMDP given as tables.
//!
//! The model is [`TabularPomdp`]: per action, the transition matrix `T(s' | s, a)` in CSR form
//! (row `s`, columns `s'`) and the observation likelihoods `O(o | s', a)` in CSR form (row `s'`,
//! columns `o`). [`TabularFilter`] runs `b'(s') ∝ O(o | s', a) Σ_s T(s' | s, a) b(s)` over the
//! support of `b` only, into buffers sized once, so an update allocates nothing.

use std::ops::Deref;

/// Errors of the tabular model and filter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TabularError {
    /// A matrix has the wrong shape for the model.
    #[error("{what}: expected {expected_rows} x {expected_cols}, got {rows} x {cols}")]
    Shape {
        /// Which matrix.
        what: String,
        /// Expected rows.
        expected_rows: usize,
        /// Expected columns.
        expected_cols: usize,
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
    },
    /// A CSR row is malformed (columns out of range, not increasing, or a bad value).
    #[error("{what}, row {row}: {problem}")]
    BadRow {
        /// Which matrix.
        what: String,
        /// The row.
        row: usize,
        /// What is wrong.
        problem: String,
    },
    /// A row of probabilities does not sum to 1.
    #[error("{what}, row {row}: the probabilities sum to {sum}, not 1")]
    RowSum {
        /// Which matrix.
        what: String,
        /// The row.
        row: usize,
        /// The sum.
        sum: f64,
    },
    /// The start distribution is malformed.
    #[error("start distribution: {problem}")]
    BadStart {
        /// What is wrong.
        problem: String,
    },
    /// An action, observation or state index out of range.
    #[error("{what} {index} is out of range (there are {count})")]
    OutOfRange {
        /// "action", "observation" or "state".
        what: &'static str,
        /// The index given.
        index: usize,
        /// How many there are.
        count: usize,
    },
    /// No state of the support explains the observation.
    #[error(
        "step {step}: observation {observation} after action {action} has probability 0 under the belief"
    )]
    ImpossibleObservation {
        /// The index of the update that failed (1 for the first update after a reset).
        step: u32,
        /// The action.
        action: usize,
        /// The observation.
        observation: usize,
    },
}

/// Tolerance on the sum of a row of probabilities (that of Cassandra's `pomdp-solve`).
pub const ROW_SUM_TOLERANCE: f64 = 1e-5;

/// A sparse matrix in compressed sparse row form.
#[derive(Clone, Debug, PartialEq)]
pub struct Csr {
    n_cols: usize,
    row_ptr: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
}

impl Csr {
    /// Builds a matrix from its rows, each a list of `(column, value)` with strictly increasing
    /// columns and finite, non-negative values; zero values are dropped.
    pub fn from_rows<I, R>(n_cols: usize, rows: I) -> Result<Csr, TabularError>
    where
        I: IntoIterator<Item = R>,
        R: IntoIterator<Item = (usize, f64)>,
    {
        let mut row_ptr = vec![0];
        let mut cols = Vec::new();
        let mut vals = Vec::new();
        for (row, entries) in rows.into_iter().enumerate() {
            let mut last: Option<usize> = None;
            for (col, val) in entries {
                let bad = |problem: String| TabularError::BadRow { what: "matrix".into(), row, problem };
                if col >= n_cols {
                    return Err(bad(format!("column {col} is out of range (there are {n_cols})")));
                }
                if last.is_some_and(|l| col <= l) {
                    return Err(bad(format!("column {col} is not after column {}", last.unwrap_or(0))));
                }
                if !(val.is_finite() && val >= 0.0) {
                    return Err(bad(format!(
                        "value {val} at column {col} is not a finite non-negative number"
                    )));
                }
                last = Some(col);
                if val > 0.0 {
                    cols.push(col as u32);
                    vals.push(val);
                }
            }
            row_ptr.push(cols.len());
        }
        Ok(Csr { n_cols, row_ptr, cols, vals })
    }

    /// The identity matrix of size `n`.
    pub fn identity(n: usize) -> Csr {
        Csr { n_cols: n, row_ptr: (0..=n).collect(), cols: (0..n as u32).collect(), vals: vec![1.0; n] }
    }

    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.row_ptr.len() - 1
    }

    /// Number of columns.
    pub fn n_cols(&self) -> usize {
        self.n_cols
    }

    /// Number of stored (non-zero) entries.
    pub fn nnz(&self) -> usize {
        self.vals.len()
    }

    /// The columns and values of row `i`.
    ///
    /// # Panics
    /// If `i >= n_rows()`.
    pub fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let (a, b) = (self.row_ptr[i], self.row_ptr[i + 1]);
        (&self.cols[a..b], &self.vals[a..b])
    }

    /// The entry at `(i, j)`, 0 when not stored.
    ///
    /// # Panics
    /// If `i >= n_rows()`.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (cols, vals) = self.row(i);
        match cols.binary_search(&(j as u32)) {
            Ok(k) => vals[k],
            Err(_) => 0.0,
        }
    }

    fn check_stochastic(&self, what: &str) -> Result<(), TabularError> {
        for row in 0..self.n_rows() {
            let sum: f64 = self.row(row).1.iter().sum();
            if (sum - 1.0).abs() > ROW_SUM_TOLERANCE {
                return Err(TabularError::RowSum { what: what.into(), row, sum });
            }
        }
        Ok(())
    }
}

/// A discrete POMDP as tables (rewards and discount are not needed to filter and live in
/// [`crate::pomdp_format::PomdpFile`]).
#[derive(Clone, Debug, PartialEq)]
pub struct TabularPomdp {
    n_states: usize,
    n_observations: usize,
    transitions: Vec<Csr>,
    observations: Vec<Csr>,
    start: Vec<f64>,
}

impl TabularPomdp {
    /// Checks and assembles a model: one `n_states × n_states` transition matrix and one
    /// `n_states × n_observations` observation matrix per action, every row summing to 1
    /// (within [`ROW_SUM_TOLERANCE`]), and a start distribution over the states.
    pub fn new(
        n_states: usize,
        n_observations: usize,
        transitions: Vec<Csr>,
        observations: Vec<Csr>,
        start: Vec<f64>,
    ) -> Result<TabularPomdp, TabularError> {
        if transitions.len() != observations.len() || transitions.is_empty() {
            return Err(TabularError::Shape {
                what: "number of actions (transition vs observation matrices)".into(),
                expected_rows: transitions.len(),
                expected_cols: 0,
                rows: observations.len(),
                cols: 0,
            });
        }
        for (a, (t, o)) in transitions.iter().zip(&observations).enumerate() {
            for (what, m, cols) in [("T", t, n_states), ("O", o, n_observations)] {
                if m.n_rows() != n_states || m.n_cols() != cols {
                    return Err(TabularError::Shape {
                        what: format!("{what} of action {a}"),
                        expected_rows: n_states,
                        expected_cols: cols,
                        rows: m.n_rows(),
                        cols: m.n_cols(),
                    });
                }
                m.check_stochastic(&format!("{what} of action {a}"))?;
            }
        }
        if start.len() != n_states {
            return Err(TabularError::BadStart {
                problem: format!("{} values for {n_states} states", start.len()),
            });
        }
        if let Some(s) = start.iter().position(|p| !(p.is_finite() && *p >= 0.0)) {
            return Err(TabularError::BadStart { problem: format!("value {} of state {s}", start[s]) });
        }
        let sum: f64 = start.iter().sum();
        if (sum - 1.0).abs() > ROW_SUM_TOLERANCE {
            return Err(TabularError::BadStart { problem: format!("sums to {sum}, not 1") });
        }
        Ok(TabularPomdp { n_states, n_observations, transitions, observations, start })
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        self.transitions.len()
    }

    /// Number of observations.
    pub fn n_observations(&self) -> usize {
        self.n_observations
    }

    /// `T(· | ·, a)`, rows are start states.
    ///
    /// # Panics
    /// If `a >= n_actions()`.
    pub fn transition(&self, a: usize) -> &Csr {
        &self.transitions[a]
    }

    /// `O(· | ·, a)`, rows are end states.
    ///
    /// # Panics
    /// If `a >= n_actions()`.
    pub fn observation(&self, a: usize) -> &Csr {
        &self.observations[a]
    }

    /// The start distribution.
    pub fn start(&self) -> &[f64] {
        &self.start
    }
}

/// The sparse Bayes filter over a [`TabularPomdp`].
///
/// The belief is a dense probability vector plus the list of its non-zero states; an update
/// visits only those states and the transitions out of them.
///
/// `M` is how the filter holds its model: a borrow (`TabularFilter::new(&model)`) or a shared
/// owner such as `Arc<TabularPomdp>`, for a filter that lives inside an environment.
#[derive(Clone, Debug)]
pub struct TabularFilter<M: Deref<Target = TabularPomdp>> {
    model: M,
    prob: Vec<f64>,
    support: Vec<u32>,
    scratch: Vec<f64>,
    touched: Vec<u32>,
    seen: Vec<bool>,
    steps: u32,
}

impl<M: Deref<Target = TabularPomdp>> TabularFilter<M> {
    /// A filter at the model's start distribution.
    pub fn new(model: M) -> TabularFilter<M> {
        let n = model.n_states();
        let mut f = TabularFilter {
            prob: vec![0.0; n],
            support: Vec::with_capacity(n),
            scratch: vec![0.0; n],
            touched: Vec::with_capacity(n),
            seen: vec![false; n],
            steps: 0,
            model,
        };
        f.reset();
        f
    }

    /// The model.
    pub fn model(&self) -> &TabularPomdp {
        &self.model
    }

    /// Back to the model's start distribution, as a fresh filter. Allocates nothing.
    pub fn reset(&mut self) {
        for &s in &self.support {
            self.prob[s as usize] = 0.0;
        }
        self.support.clear();
        for (s, &p) in self.model.start().iter().enumerate() {
            if p > 0.0 {
                self.prob[s] = p;
                self.support.push(s as u32);
            }
        }
        self.steps = 0;
    }

    /// Replaces the belief with `belief` (one value per state, normalised here).
    pub fn set_belief(&mut self, belief: &[f64]) -> Result<(), TabularError> {
        if belief.len() != self.model.n_states() {
            return Err(TabularError::BadStart {
                problem: format!("{} values for {} states", belief.len(), self.model.n_states()),
            });
        }
        if let Some(s) = belief.iter().position(|p| !(p.is_finite() && *p >= 0.0)) {
            return Err(TabularError::BadStart { problem: format!("value {} of state {s}", belief[s]) });
        }
        let total: f64 = belief.iter().sum();
        if total.is_nan() || total <= 0.0 {
            return Err(TabularError::BadStart { problem: "no mass".into() });
        }
        self.install(belief.iter().map(|p| p / total).enumerate());
        Ok(())
    }

    fn install(&mut self, values: impl Iterator<Item = (usize, f64)>) {
        for &s in &self.support {
            self.prob[s as usize] = 0.0;
        }
        self.support.clear();
        for (s, p) in values {
            if p > 0.0 {
                self.prob[s] = p;
                self.support.push(s as u32);
            }
        }
        self.steps = 0;
    }

    /// `b'(s') ∝ O(o | s', a) Σ_s T(s' | s, a) b(s)`. On an impossible observation (every
    /// term zero) the belief is left unchanged and a typed error is returned.
    pub fn update(&mut self, action: usize, observation: usize) -> Result<(), TabularError> {
        let model: &TabularPomdp = &self.model;
        if action >= model.n_actions() {
            return Err(TabularError::OutOfRange { what: "action", index: action, count: model.n_actions() });
        }
        if observation >= model.n_observations() {
            return Err(TabularError::OutOfRange {
                what: "observation",
                index: observation,
                count: model.n_observations(),
            });
        }
        let t = model.transition(action);
        let o = model.observation(action);
        self.touched.clear();
        for &s in &self.support {
            let p = self.prob[s as usize];
            let (cols, vals) = t.row(s as usize);
            for (&s2, &tp) in cols.iter().zip(vals) {
                let k = s2 as usize;
                if !self.seen[k] {
                    self.seen[k] = true;
                    self.touched.push(s2);
                }
                self.scratch[k] += p * tp;
            }
        }
        let mut total = 0.0;
        for &s2 in &self.touched {
            let k = s2 as usize;
            self.scratch[k] *= o.get(k, observation);
            total += self.scratch[k];
        }
        if total.is_nan() || total <= 0.0 {
            for &s2 in &self.touched {
                self.scratch[s2 as usize] = 0.0;
                self.seen[s2 as usize] = false;
            }
            return Err(TabularError::ImpossibleObservation { step: self.steps + 1, action, observation });
        }
        for &s in &self.support {
            self.prob[s as usize] = 0.0;
        }
        self.support.clear();
        // Keep the support sorted so that its order, and every sum over it, is deterministic.
        self.touched.sort_unstable();
        for &s2 in &self.touched {
            let k = s2 as usize;
            let v = self.scratch[k] / total;
            self.scratch[k] = 0.0;
            self.seen[k] = false;
            if v > 0.0 {
                self.prob[k] = v;
                self.support.push(s2);
            }
        }
        self.steps += 1;
        Ok(())
    }

    /// The probability of state `s` (0 outside the model).
    pub fn prob(&self, s: usize) -> f64 {
        self.prob.get(s).copied().unwrap_or(0.0)
    }

    /// The dense belief, one value per state.
    pub fn probs(&self) -> &[f64] {
        &self.prob
    }

    /// The states with non-zero probability, in increasing order after an update.
    pub fn support(&self) -> &[u32] {
        &self.support
    }

    /// Updates since the start (or the last `set_belief`).
    pub fn steps(&self) -> u32 {
        self.steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csr_refuses_malformed_rows() {
        assert!(Csr::from_rows(2, [vec![(0, 0.5), (1, 0.5)]]).is_ok());
        assert!(matches!(Csr::from_rows(2, [vec![(2, 1.0)]]), Err(TabularError::BadRow { row: 0, .. })));
        assert!(matches!(
            Csr::from_rows(2, [vec![], vec![(1, 0.5), (0, 0.5)]]),
            Err(TabularError::BadRow { row: 1, .. })
        ));
        assert!(matches!(Csr::from_rows(2, [vec![(0, f64::NAN)]]), Err(TabularError::BadRow { .. })));
        assert!(matches!(Csr::from_rows(2, [vec![(0, -0.1)]]), Err(TabularError::BadRow { .. })));
    }

    #[test]
    fn the_model_refuses_rows_that_do_not_sum_to_one() {
        let t = Csr::from_rows(2, [vec![(0, 1.0)], vec![(0, 0.5)]]).unwrap();
        let o = Csr::identity(2);
        let err = TabularPomdp::new(2, 2, vec![t], vec![o], vec![0.5, 0.5]).unwrap_err();
        assert!(matches!(err, TabularError::RowSum { row: 1, .. }), "{err}");
    }
}
