//! The PyO3 bindings: the module `finger_pomdp._native` that the Python package wraps.
//!
//! Every Rust error becomes an instance of one of the exception classes of
//! `finger_pomdp.errors` (defined in Python, so that they can inherit from both the package's
//! base class and `ValueError` or `RuntimeError`), with the error's fields as attributes. No
//! function here panics on input from Python; outputs are written straight into the NumPy
//! arrays the caller passes, without an intermediate buffer.

use std::sync::Arc;

use belief::{
    BeliefError, Csr, FingerBelief, N_CELLS, ParseError, PomdpFile, PriorError, TabularError, TabularFilter,
    TabularPomdp,
};
use finger_sim::{Action, FingerObs, GRID, State, Theta};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
    PyReadwriteArray1, PyReadwriteArray2, PyReadwriteArrayDyn, PyUntypedArrayMethods,
};
use pyo3::IntoPyObjectExt;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::batch::{Batch, BatchError, BeliefLayout, MAX_ENVS, Outputs};
use crate::file_batch::{FileBatch, FileBatchError, FileOutputs};

/// Raises `finger_pomdp.errors.<class>(message, **attrs)`.
fn raise(py: Python<'_>, class: &str, message: String, attrs: &[(&str, Py<PyAny>)]) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let cls = PyModule::import(py, "finger_pomdp.errors")?.getattr(class)?;
        let kwargs = PyDict::new(py);
        for (k, v) in attrs {
            kwargs.set_item(k, v)?;
        }
        Ok(PyErr::from_value(cls.call((message.clone(),), Some(&kwargs))?))
    };
    // If the Python side of the package is missing, the message still reaches the user.
    build().unwrap_or_else(|e| PyRuntimeError::new_err(format!("{message} (and raising it failed: {e})")))
}

fn obj<'py, T: IntoPyObject<'py>>(py: Python<'py>, v: T) -> Py<PyAny> {
    v.into_py_any(py).unwrap_or_else(|_| py.None())
}

fn obs_tuple(obs: FingerObs) -> (usize, u8) {
    (obs.theta.index(), obs.cart)
}

fn belief_err(py: Python<'_>, e: &BeliefError, index: Option<usize>) -> PyErr {
    let msg = e.to_string();
    let mut attrs = vec![];
    if let Some(i) = index {
        attrs.push(("index", obj(py, i)));
    }
    match e {
        BeliefError::ImpossibleObservation { step, prev, action, next, terminated } => {
            attrs.extend([
                ("step", obj(py, *step)),
                ("prev", obj(py, obs_tuple(*prev))),
                ("action", obj(py, action.index())),
                ("obs", obj(py, obs_tuple(*next))),
                ("terminated", obj(py, *terminated)),
            ]);
            raise(py, "ImpossibleObservationError", msg, &attrs)
        }
        BeliefError::EpisodeEnded { step, ended_at } => {
            attrs.extend([("step", obj(py, *step)), ("ended_at", obj(py, *ended_at))]);
            raise(py, "BeliefEpisodeEndedError", msg, &attrs)
        }
        BeliefError::ObservationMismatch { step, .. } => {
            attrs.push(("step", obj(py, *step)));
            raise(py, "BeliefError", msg, &attrs)
        }
        BeliefError::InvalidPrior(_) => raise(py, "InvalidPriorError", msg, &attrs),
        _ => raise(py, "BeliefError", msg, &attrs),
    }
}

fn batch_err(py: Python<'_>, e: BatchError) -> PyErr {
    let msg = e.to_string();
    match e {
        BatchError::InvalidAction { index, action } => {
            raise(py, "InvalidActionError", msg, &[("index", obj(py, index)), ("action", obj(py, action))])
        }
        BatchError::EpisodeOver { index, steps } => {
            raise(py, "EpisodeOverError", msg, &[("index", obj(py, index)), ("steps", obj(py, steps))])
        }
        BatchError::Sim { index, .. } => raise(py, "InvalidStartError", msg, &[("index", obj(py, index))]),
        BatchError::Belief { index, source } => belief_err(py, &source, Some(index)),
        BatchError::Length { .. } | BatchError::Index { .. } => raise(py, "ShapeError", msg, &[]),
    }
}

fn tabular_err(py: Python<'_>, e: &TabularError, step: Option<u32>) -> PyErr {
    match e {
        TabularError::ImpossibleObservation { action, observation, .. } => {
            let step = step.unwrap_or(1);
            let msg = format!(
                "step {step}: observation {observation} after action {action} has probability 0 under the belief"
            );
            raise(
                py,
                "TabularImpossibleObservationError",
                msg,
                &[
                    ("step", obj(py, step)),
                    ("action", obj(py, *action)),
                    ("observation", obj(py, *observation)),
                ],
            )
        }
        _ => raise(py, "TabularError", e.to_string(), &[]),
    }
}

fn shape_err(py: Python<'_>, msg: String) -> PyErr {
    raise(py, "ShapeError", msg, &[])
}

fn parse_obs(py: Python<'_>, theta: i64, cart: i64) -> PyResult<FingerObs> {
    let theta_ok = usize::try_from(theta).ok().and_then(Theta::from_index);
    let cart_ok = u8::try_from(cart).ok().filter(|&c| c <= finger_sim::CART_MAX);
    match (theta_ok, cart_ok) {
        (Some(theta), Some(cart)) => Ok(FingerObs { theta, cart }),
        _ => Err(raise(
            py,
            "InvalidObservationError",
            format!("observation ({theta}, {cart}) is not (θ in 0..3, x_c in 0..=40)"),
            &[("obs", obj(py, (theta, cart)))],
        )),
    }
}

fn parse_action(py: Python<'_>, action: i64) -> PyResult<Action> {
    usize::try_from(action).ok().and_then(Action::from_index).ok_or_else(|| {
        raise(
            py,
            "InvalidActionError",
            format!("action {action} is out of range: the Finger domain has actions 0..4"),
            &[("action", obj(py, action))],
        )
    })
}

/// The output arrays of one call, borrowed mutably from NumPy.
struct OutArrays<'py> {
    obs: PyReadwriteArray2<'py, i64>,
    belief: Option<PyReadwriteArrayDyn<'py, f32>>,
    reward: PyReadwriteArray1<'py, f64>,
    terminated: PyReadwriteArray1<'py, bool>,
    truncated: PyReadwriteArray1<'py, bool>,
    bumps: PyReadwriteArray2<'py, i64>,
}

/// A mutable slice over a C-contiguous array; anything else (a Fortran-ordered or strided view,
/// whose flat order is not the row-major one `Batch` writes) is refused.
fn c_slice<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    py: Python<'_>,
    what: &str,
    a: &'a mut numpy::PyReadwriteArray<'_, T, D>,
) -> PyResult<&'a mut [T]> {
    let err = || shape_err(py, format!("{what}: the output array must be C-contiguous"));
    if !a.is_c_contiguous() {
        return Err(err());
    }
    a.as_slice_mut().map_err(|_| err())
}

fn slices<'a, 'py>(
    py: Python<'py>,
    a: &'a mut OutArrays<'py>,
    empty: &'a mut [f32],
) -> PyResult<Outputs<'a>> {
    Ok(Outputs {
        obs: c_slice(py, "obs", &mut a.obs)?,
        belief: match &mut a.belief {
            Some(b) => c_slice(py, "belief", b)?,
            None => empty,
        },
        reward: c_slice(py, "reward", &mut a.reward)?,
        terminated: c_slice(py, "terminated", &mut a.terminated)?,
        truncated: c_slice(py, "truncated", &mut a.truncated)?,
        bumps: c_slice(py, "bumps", &mut a.bumps)?,
    })
}

/// N Finger episodes (with their exact beliefs) stepped in one call; the engine behind
/// `FingerPOMDPEnv` (N = 1, no autoreset) and `FingerPOMDPVectorEnv`.
#[pyclass(module = "finger_pomdp._native", name = "FingerBatch")]
struct PyBatch {
    inner: Batch,
}

#[pymethods]
impl PyBatch {
    /// `FingerBatch(n, belief="none" | "grid" | "compact", autoreset=False)`.
    #[new]
    #[pyo3(signature = (n, belief = "none", autoreset = false))]
    fn new(py: Python<'_>, n: usize, belief: &str, autoreset: bool) -> PyResult<Self> {
        let layout = BeliefLayout::from_name(belief).ok_or_else(|| {
            raise(
                py,
                "FingerPomdpError",
                format!("belief must be None, \"grid\" or \"compact\", not {belief:?}"),
                &[],
            )
        })?;
        if n == 0 || n > MAX_ENVS {
            return Err(shape_err(py, format!("a batch holds 1 to {MAX_ENVS} environments, not {n}")));
        }
        Ok(PyBatch { inner: Batch::new(n, layout, autoreset) })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Values per environment in the belief buffer (0, 1681 or 494).
    #[getter]
    fn belief_dim(&self) -> usize {
        self.inner.layout().dim()
    }

    /// Steps every environment; writes the rows of every output array in place. With
    /// `reuse=True` the caller promises that `belief` is the buffer of the previous call,
    /// unchanged since, and rows whose belief did not change are not rewritten.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (actions, obs, belief, reward, terminated, truncated, bumps, reuse = false))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
        obs: PyReadwriteArray2<'py, i64>,
        belief: Option<PyReadwriteArrayDyn<'py, f32>>,
        reward: PyReadwriteArray1<'py, f64>,
        terminated: PyReadwriteArray1<'py, bool>,
        truncated: PyReadwriteArray1<'py, bool>,
        bumps: PyReadwriteArray2<'py, i64>,
        reuse: bool,
    ) -> PyResult<()> {
        if !actions.is_c_contiguous() {
            return Err(shape_err(py, "actions must be a contiguous array".into()));
        }
        let actions =
            actions.as_slice().map_err(|_| shape_err(py, "actions must be a contiguous array".into()))?;
        let mut arrays = OutArrays { obs, belief, reward, terminated, truncated, bumps };
        let mut empty = [];
        let mut out = slices(py, &mut arrays, &mut empty)?;
        let inner = &mut self.inner;
        // The GIL is released while Rust steps the batch: nothing here touches Python.
        let result = py.detach(|| {
            if reuse { inner.step_reusing(actions, &mut out) } else { inner.step(actions, &mut out) }
        });
        result.map_err(|e| batch_err(py, e))
    }

    /// The single env's step (a batch of one): writes `(θ, x_c)` into `obs` (2 values) and the
    /// belief into `belief`, and returns `(reward, terminated, truncated, x_l, x_r)`, which
    /// saves the four small output arrays of [`PyBatch::step`] on every call.
    #[pyo3(signature = (action, obs, belief))]
    fn step_one<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
        mut obs: PyReadwriteArray1<'py, i64>,
        mut belief: Option<PyReadwriteArrayDyn<'py, f32>>,
    ) -> PyResult<(f64, bool, bool, i64, i64)> {
        if self.inner.len() != 1 {
            return Err(shape_err(py, format!("step_one needs a batch of one, not {}", self.inner.len())));
        }
        let (mut reward, mut terminated, mut truncated, mut bumps) = ([0.0], [false], [false], [0i64; 2]);
        let mut empty = [];
        let mut out = Outputs {
            obs: c_slice(py, "obs", &mut obs)?,
            belief: match &mut belief {
                Some(b) => c_slice(py, "belief", b)?,
                None => &mut empty,
            },
            reward: &mut reward,
            terminated: &mut terminated,
            truncated: &mut truncated,
            bumps: &mut bumps,
        };
        self.inner.step(&[action], &mut out).map_err(|e| batch_err(py, e))?;
        Ok((reward[0], terminated[0], truncated[0], bumps[0], bumps[1]))
    }

    /// Resets environment `index` (reseeding it when `seed` is given), or starts it from
    /// `state = (θ, x_c, x_l, x_r)`, and writes its row of every output array.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (index, seed, state, obs, belief, reward, terminated, truncated, bumps))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        index: usize,
        seed: Option<u64>,
        state: Option<(i64, i64, i64, i64)>,
        obs: PyReadwriteArray2<'py, i64>,
        belief: Option<PyReadwriteArrayDyn<'py, f32>>,
        reward: PyReadwriteArray1<'py, f64>,
        terminated: PyReadwriteArray1<'py, bool>,
        truncated: PyReadwriteArray1<'py, bool>,
        bumps: PyReadwriteArray2<'py, i64>,
    ) -> PyResult<()> {
        let mut arrays = OutArrays { obs, belief, reward, terminated, truncated, bumps };
        let mut empty = [];
        let mut out = slices(py, &mut arrays, &mut empty)?;
        let result = match state {
            None => self.inner.reset(index, seed, &mut out),
            Some((theta, cart, left, right)) => {
                let state = parse_state(py, theta, cart, left, right)?;
                self.inner.reset_to(index, state, &mut out)
            }
        };
        result.map_err(|e| batch_err(py, e))
    }

    /// The true state `(θ, x_c, x_l, x_r)` of environment `index`.
    fn state(&self, py: Python<'_>, index: usize) -> PyResult<(usize, u8, u8, u8)> {
        let s = self.inner.sim(index).map_err(|e| batch_err(py, e))?.state();
        Ok((s.theta.index(), s.cart, s.bumps.left, s.bumps.right))
    }

    /// Steps taken in the current episode of environment `index`.
    fn steps(&self, py: Python<'_>, index: usize) -> PyResult<u32> {
        Ok(self.inner.sim(index).map_err(|e| batch_err(py, e))?.steps())
    }

    /// Whether the episode of environment `index` has ended (or was never started).
    fn is_ended(&self, py: Python<'_>, index: usize) -> PyResult<bool> {
        self.inner.is_ended(index).map_err(|e| batch_err(py, e))
    }

    /// The exact belief of environment `index` as a new 41 × 41 `float64` array indexed
    /// `[x_l, x_r]`; `None` without a belief.
    fn belief_grid<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let Some(b) = self.inner.belief(index).map_err(|e| batch_err(py, e))? else { return Ok(None) };
        Ok(Some(grid_array(py, b)))
    }
}

fn parse_state(py: Python<'_>, theta: i64, cart: i64, left: i64, right: i64) -> PyResult<State> {
    let obs = parse_obs(py, theta, cart)?;
    let bump = |v: i64| u8::try_from(v).ok().filter(|&v| usize::from(v) < GRID);
    match (bump(left), bump(right)) {
        (Some(l), Some(r)) => Ok(State::new(obs.theta, obs.cart, l, r)),
        _ => Err(raise(
            py,
            "InvalidStartError",
            format!("bump positions ({left}, {right}) are off the line 0..=40"),
            &[],
        )),
    }
}

fn grid_array<'py>(py: Python<'py>, b: &FingerBelief) -> Bound<'py, PyArray2<f64>> {
    let arr = PyArray2::<f64>::zeros(py, [GRID, GRID], false);
    // SAFETY: `arr` was just created here and no other reference to it exists yet.
    let mut view = unsafe { arr.as_array_mut() };
    b.write_grid(view.view_mut());
    arr
}

/// The exact Finger belief on its own: for observations that come from anywhere (a robot, a
/// recorded episode, another simulator).
#[pyclass(module = "finger_pomdp._native", name = "BeliefFilter")]
struct PyBeliefFilter {
    /// Boxed: `FingerBelief`'s support is 64-byte aligned for the SIMD kernels, and a Python
    /// object's storage is only 16-byte aligned, so inline it would be misaligned (a crash
    /// in an aligned load). The Rust allocator honours the alignment.
    inner: Box<FingerBelief>,
}

#[pymethods]
impl PyBeliefFilter {
    /// `BeliefFilter((θ, x_c))`: the uniform belief of an episode that starts with this
    /// observation (θ is 1, zero, at every start of the simulator).
    #[new]
    fn new(py: Python<'_>, obs: (i64, i64)) -> PyResult<Self> {
        let obs = parse_obs(py, obs.0, obs.1)?;
        let inner = Box::new(FingerBelief::new(obs).map_err(|e| belief_err(py, &e, None))?);
        Ok(PyBeliefFilter { inner })
    }

    /// Starts again from the uniform belief for `obs`.
    fn reset(&mut self, py: Python<'_>, obs: (i64, i64)) -> PyResult<()> {
        let obs = parse_obs(py, obs.0, obs.1)?;
        self.inner.reset(obs).map_err(|e| belief_err(py, &e, None))
    }

    /// Bayes update: `action` was taken and `obs = (θ, x_c)` observed; `terminated` says that
    /// a bump moved on this step (not a time limit). An impossible observation raises
    /// `ImpossibleObservationError` (with `.step`) and leaves the belief unchanged.
    #[pyo3(signature = (action, obs, terminated = false))]
    fn update(&mut self, py: Python<'_>, action: i64, obs: (i64, i64), terminated: bool) -> PyResult<()> {
        let action = parse_action(py, action)?;
        let next = parse_obs(py, obs.0, obs.1)?;
        self.inner.observe(action, next, terminated).map_err(|e| belief_err(py, &e, None))
    }

    /// Replaces the belief with `prior` (41 × 41, indexed `[x_l, x_r]`, normalised here), for
    /// an episode currently observing `obs`.
    fn set_prior(
        &mut self,
        py: Python<'_>,
        obs: (i64, i64),
        prior: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<()> {
        let obs = parse_obs(py, obs.0, obs.1)?;
        let view = prior.as_array();
        if view.dim() != (GRID, GRID) {
            let e = BeliefError::InvalidPrior(PriorError::WrongLength { len: view.len() });
            return Err(belief_err(py, &e, None));
        }
        let flat: Vec<f64> = view.iter().copied().collect();
        self.inner.set_prior(obs, &flat).map_err(|e| belief_err(py, &e, None))
    }

    /// The belief as a new 41 × 41 `float64` array indexed `[x_l, x_r]`.
    fn grid<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        grid_array(py, &self.inner)
    }

    /// The belief over `legal_pairs()` (494 values, `float64`); lossless before the terminal step.
    fn compact<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let arr = PyArray1::<f64>::zeros(py, finger_sim::N_LEGAL_PAIRS, false);
        // SAFETY: `arr` was just created here and no other reference to it exists yet.
        let mut view = unsafe { arr.as_array_mut() };
        for (pair, p) in self.inner.support() {
            if let Some(k) = belief::legal_index(pair.cell()) {
                view[k] = p;
            }
        }
        arr
    }

    /// The support as a list of `(x_l, x_r, p)`, sorted by `x_l`, then `x_r`.
    fn support(&self) -> Vec<(u8, u8, f64)> {
        self.inner.support().map(|(pair, p)| (pair.left, pair.right, p)).collect()
    }

    /// The probability of the bump pair `(x_l, x_r)`.
    fn prob(&self, left: i64, right: i64) -> f64 {
        match (u8::try_from(left), u8::try_from(right)) {
            (Ok(l), Ok(r)) => self.inner.prob(finger_sim::BumpPair { left: l, right: r }),
            _ => 0.0,
        }
    }

    /// The number of bump pairs with non-zero probability.
    #[getter]
    fn support_len(&self) -> usize {
        self.inner.support_len()
    }

    /// Updates since the last reset.
    #[getter]
    fn steps(&self) -> u32 {
        self.inner.steps()
    }

    /// Whether the last update was terminal.
    #[getter]
    fn is_ended(&self) -> bool {
        self.inner.is_ended()
    }

    /// The observation `(θ, x_c)` the belief is conditioned on.
    #[getter]
    fn obs(&self) -> (usize, u8) {
        obs_tuple(self.inner.obs())
    }
}

/// A discrete POMDP given as tables: from a Cassandra `.pomdp` file or from dense arrays.
#[pyclass(module = "finger_pomdp._native", name = "TabularPomdp", frozen)]
struct PyTabularPomdp {
    model: Arc<TabularPomdp>,
    file: Option<PomdpFile>,
}

fn names(n: usize, given: Option<&[String]>) -> Vec<String> {
    given.map_or_else(|| (0..n).map(|i| i.to_string()).collect(), <[String]>::to_vec)
}

#[pymethods]
impl PyTabularPomdp {
    /// Parses the text of a `.pomdp` file (Cassandra's format). A malformed file raises
    /// `PomdpParseError` with `.line`.
    #[staticmethod]
    fn from_pomdp(py: Python<'_>, text: &str) -> PyResult<Self> {
        let file = belief::parse_pomdp(text).map_err(|e: ParseError| {
            raise(py, "PomdpParseError", e.to_string(), &[("line", obj(py, e.line))])
        })?;
        Ok(PyTabularPomdp { model: Arc::new(file.model.clone()), file: Some(file) })
    }

    /// From dense arrays: `transitions[a, s, s']`, `observations[a, s', o]`, `start[s]`.
    #[staticmethod]
    fn from_arrays(
        py: Python<'_>,
        transitions: PyReadonlyArray3<'_, f64>,
        observations: PyReadonlyArray3<'_, f64>,
        start: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Self> {
        let t = transitions.as_array();
        let o = observations.as_array();
        let (n_actions, n_states, n_states2) = t.dim();
        let (n_actions2, n_states3, n_obs) = o.dim();
        if n_states != n_states2 || n_actions != n_actions2 || n_states != n_states3 {
            return Err(shape_err(
                py,
                format!("transitions {:?} and observations {:?} do not agree", t.dim(), o.dim()),
            ));
        }
        let csr = |m: numpy::ndarray::ArrayView2<'_, f64>, n_cols: usize| {
            Csr::from_rows(
                n_cols,
                m.outer_iter().map(|row| {
                    row.into_iter().copied().enumerate().filter(|(_, v)| *v != 0.0).collect::<Vec<_>>()
                }),
            )
        };
        let mut ts = Vec::with_capacity(n_actions);
        let mut os = Vec::with_capacity(n_actions);
        for a in 0..n_actions {
            ts.push(
                csr(t.index_axis(numpy::ndarray::Axis(0), a), n_states)
                    .map_err(|e| tabular_err(py, &e, None))?,
            );
            os.push(
                csr(o.index_axis(numpy::ndarray::Axis(0), a), n_obs)
                    .map_err(|e| tabular_err(py, &e, None))?,
            );
        }
        let start = start.as_array().to_vec();
        let model =
            TabularPomdp::new(n_states, n_obs, ts, os, start).map_err(|e| tabular_err(py, &e, None))?;
        Ok(PyTabularPomdp { model: Arc::new(model), file: None })
    }

    #[getter]
    fn n_states(&self) -> usize {
        self.model.n_states()
    }

    #[getter]
    fn n_actions(&self) -> usize {
        self.model.n_actions()
    }

    #[getter]
    fn n_observations(&self) -> usize {
        self.model.n_observations()
    }

    /// State names (indices as text when the model has none).
    #[getter]
    fn states(&self) -> Vec<String> {
        names(self.model.n_states(), self.file.as_ref().map(|f| &f.states[..]))
    }

    /// Action names.
    #[getter]
    fn actions(&self) -> Vec<String> {
        names(self.model.n_actions(), self.file.as_ref().map(|f| &f.actions[..]))
    }

    /// Observation names.
    #[getter]
    fn observations(&self) -> Vec<String> {
        names(self.model.n_observations(), self.file.as_ref().map(|f| &f.observations[..]))
    }

    /// The discount factor of the file (`None` for a model built from arrays).
    #[getter]
    fn discount(&self) -> Option<f64> {
        self.file.as_ref().map(|f| f.discount)
    }

    /// `R(a, s, s', o)` of the file (0 for a model built from arrays).
    fn reward(&self, action: usize, start: usize, end: usize, observation: usize) -> f64 {
        self.file.as_ref().map_or(0.0, |f| f.reward(action, start, end, observation))
    }

    /// The start distribution.
    fn start<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.model.start())
    }
}

/// The exact belief of a [`PyTabularPomdp`], updated by `update(action, observation)`: a
/// `belief::TabularFilter` that shares the model (`Arc`), so an update allocates nothing.
#[pyclass(module = "finger_pomdp._native", name = "TabularFilter")]
struct PyTabularFilter {
    filter: TabularFilter<Arc<TabularPomdp>>,
    action_names: Vec<String>,
    observation_names: Vec<String>,
}

fn index_of(
    py: Python<'_>,
    value: &Bound<'_, PyAny>,
    names: &[String],
    what: &'static str,
) -> PyResult<usize> {
    if let Ok(i) = value.extract::<i64>() {
        return usize::try_from(i).ok().filter(|&i| i < names.len()).ok_or_else(|| {
            tabular_err(
                py,
                &TabularError::OutOfRange { what, index: i.max(0) as usize, count: names.len() },
                None,
            )
        });
    }
    let name: String = value.extract()?;
    names
        .iter()
        .position(|n| *n == name)
        .ok_or_else(|| raise(py, "TabularError", format!("no {what} is named {name:?}"), &[]))
}

#[pymethods]
impl PyTabularFilter {
    /// `TabularFilter(model)`: the model's start distribution.
    #[new]
    fn new(model: &Bound<'_, PyTabularPomdp>) -> Self {
        let m = model.get();
        PyTabularFilter {
            filter: TabularFilter::new(Arc::clone(&m.model)),
            action_names: m.actions(),
            observation_names: m.observations(),
        }
    }

    /// Back to the model's start distribution.
    fn reset(&mut self) {
        self.filter.reset();
    }

    /// Replaces the belief (normalised here).
    fn set_belief(&mut self, py: Python<'_>, belief: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        let values = belief.as_array().to_vec();
        self.filter.set_belief(&values).map_err(|e| tabular_err(py, &e, None))
    }

    /// Bayes update with an action and an observation, each an index or a name. An
    /// impossible observation raises `TabularImpossibleObservationError` (with `.step`) and
    /// leaves the belief unchanged.
    fn update(
        &mut self,
        py: Python<'_>,
        action: &Bound<'_, PyAny>,
        observation: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let a = index_of(py, action, &self.action_names, "action")?;
        let o = index_of(py, observation, &self.observation_names, "observation")?;
        let step = self.filter.steps() + 1;
        self.filter.update(a, o).map_err(|e| tabular_err(py, &e, Some(step)))
    }

    /// The belief as a new `float64` array over the states.
    #[getter]
    fn belief<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.filter.probs())
    }

    /// Updates since the last reset.
    #[getter]
    fn steps(&self) -> u32 {
        self.filter.steps()
    }
}

fn pomdp_env_err(py: Python<'_>, e: &pomdp_env::PomdpEnvError) -> PyErr {
    use pomdp_env::PomdpEnvError as E;
    let msg = e.to_string();
    match e {
        E::Parse(p) => raise(py, "PomdpParseError", msg, &[("line", obj(py, p.line))]),
        E::TooLarge { .. } | E::Discount(_) | E::Horizon => raise(py, "PomdpModelError", msg, &[]),
        E::BadAction { action, .. } => raise(py, "InvalidActionError", msg, &[("action", obj(py, *action))]),
        E::NotRunning => raise(py, "EpisodeOverError", msg, &[]),
        _ => raise(py, "TabularError", msg, &[]),
    }
}

fn file_batch_err(py: Python<'_>, e: FileBatchError) -> PyErr {
    let msg = e.to_string();
    match e {
        FileBatchError::InvalidAction { index, action, .. } => {
            raise(py, "InvalidActionError", msg, &[("index", obj(py, index)), ("action", obj(py, action))])
        }
        FileBatchError::EpisodeOver { index, steps } => {
            raise(py, "EpisodeOverError", msg, &[("index", obj(py, index)), ("steps", obj(py, steps))])
        }
        FileBatchError::Env(inner) => pomdp_env_err(py, &inner),
        _ => raise(py, "ShapeError", msg, &[]),
    }
}

/// N episodes of a `.pomdp` model with their exact beliefs, stepped in one call; the engine
/// behind `PomdpFileEnv` (N = 1, no autoreset) and `PomdpFileVectorEnv`.
#[pyclass(module = "finger_pomdp._native", name = "PomdpFileBatch")]
struct PyFileBatch {
    inner: FileBatch,
}

#[pymethods]
impl PyFileBatch {
    /// `PomdpFileBatch(text, n, horizon, belief, autoreset)`: `text` is the file's contents.
    /// A malformed file raises `PomdpParseError` with `.line`; a model too large or a bad
    /// horizon, `PomdpModelError`.
    #[new]
    fn new(
        py: Python<'_>,
        text: &str,
        n: usize,
        horizon: u32,
        belief: bool,
        autoreset: bool,
    ) -> PyResult<Self> {
        let model = pomdp_env::PomdpModel::parse(text).map_err(|e| pomdp_env_err(py, &e))?;
        let inner = FileBatch::new(Arc::new(model), n, horizon, belief, autoreset)
            .map_err(|e| file_batch_err(py, e))?;
        Ok(PyFileBatch { inner })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    #[getter]
    fn n_states(&self) -> usize {
        self.inner.model().n_states()
    }

    #[getter]
    fn n_actions(&self) -> usize {
        self.inner.model().n_actions()
    }

    #[getter]
    fn n_observations(&self) -> usize {
        self.inner.model().n_observations()
    }

    #[getter]
    fn discount(&self) -> f64 {
        self.inner.model().discount()
    }

    /// The names of the states, actions and observations.
    #[getter]
    fn names(&self) -> (Vec<String>, Vec<String>, Vec<String>) {
        let (s, a, o) = self.inner.model().names();
        (s.to_vec(), a.to_vec(), o.to_vec())
    }

    /// The expected reward `R(s, a)`.
    fn reward(&self, py: Python<'_>, state: usize, action: usize) -> PyResult<f64> {
        let m = self.inner.model();
        if state >= m.n_states() || action >= m.n_actions() {
            return Err(shape_err(py, format!("(state {state}, action {action}) is outside the model")));
        }
        Ok(m.reward(state, action))
    }

    /// Resets environment `index` (reseeding it when `seed` is given) and writes its row of
    /// every output array.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (index, seed, obs, belief, reward, terminated, truncated, state))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        index: usize,
        seed: Option<u64>,
        mut obs: PyReadwriteArray1<'py, i64>,
        mut belief: Option<PyReadwriteArray2<'py, f32>>,
        mut reward: PyReadwriteArray1<'py, f64>,
        mut terminated: PyReadwriteArray1<'py, bool>,
        mut truncated: PyReadwriteArray1<'py, bool>,
        mut state: PyReadwriteArray1<'py, i64>,
    ) -> PyResult<()> {
        let mut empty = [];
        let mut out = FileOutputs {
            obs: c_slice(py, "obs", &mut obs)?,
            belief: match &mut belief {
                Some(b) => c_slice(py, "belief", b)?,
                None => &mut empty,
            },
            reward: c_slice(py, "reward", &mut reward)?,
            terminated: c_slice(py, "terminated", &mut terminated)?,
            truncated: c_slice(py, "truncated", &mut truncated)?,
            state: c_slice(py, "state", &mut state)?,
        };
        self.inner.reset(index, seed, &mut out).map_err(|e| file_batch_err(py, e))
    }

    /// Steps every environment; writes the rows of every output array in place.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (actions, obs, belief, reward, terminated, truncated, state))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
        mut obs: PyReadwriteArray1<'py, i64>,
        mut belief: Option<PyReadwriteArray2<'py, f32>>,
        mut reward: PyReadwriteArray1<'py, f64>,
        mut terminated: PyReadwriteArray1<'py, bool>,
        mut truncated: PyReadwriteArray1<'py, bool>,
        mut state: PyReadwriteArray1<'py, i64>,
    ) -> PyResult<()> {
        let actions =
            actions.as_slice().map_err(|_| shape_err(py, "actions must be a contiguous array".into()))?;
        let mut empty = [];
        let mut out = FileOutputs {
            obs: c_slice(py, "obs", &mut obs)?,
            belief: match &mut belief {
                Some(b) => c_slice(py, "belief", b)?,
                None => &mut empty,
            },
            reward: c_slice(py, "reward", &mut reward)?,
            terminated: c_slice(py, "terminated", &mut terminated)?,
            truncated: c_slice(py, "truncated", &mut truncated)?,
            state: c_slice(py, "state", &mut state)?,
        };
        let inner = &mut self.inner;
        let result = py.detach(|| inner.step(actions, &mut out));
        result.map_err(|e| file_batch_err(py, e))
    }

    /// The exact belief of environment `index` as a new `float64` array over the states.
    fn belief<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let env = self.inner.env(index).map_err(|e| file_batch_err(py, e))?;
        Ok(PyArray1::from_slice(py, env.belief()))
    }

    /// `Σ γ^t r_t` of environment `index`'s episode so far.
    fn discounted_return(&self, py: Python<'_>, index: usize) -> PyResult<f64> {
        Ok(self.inner.env(index).map_err(|e| file_batch_err(py, e))?.discounted_return())
    }

    /// Steps taken in environment `index`'s episode.
    fn steps(&self, py: Python<'_>, index: usize) -> PyResult<u32> {
        Ok(self.inner.env(index).map_err(|e| file_batch_err(py, e))?.steps())
    }
}

/// The constants of the domain, for the Python side.
fn add_constants(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GRID", GRID)?;
    m.add("N_CELLS", N_CELLS)?;
    m.add("N_LEGAL_PAIRS", finger_sim::N_LEGAL_PAIRS)?;
    m.add("HORIZON", finger_sim::HORIZON)?;
    m.add("N_ACTIONS", finger_sim::N_ACTIONS)?;
    let pairs = PyList::empty(m.py());
    for p in finger_sim::legal_pairs() {
        pairs.append((p.left, p.right))?;
    }
    m.add("LEGAL_PAIRS", pairs)?;
    Ok(())
}

/// The native module `finger_pomdp._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyBatch>()?;
    m.add_class::<PyBeliefFilter>()?;
    m.add_class::<PyTabularPomdp>()?;
    m.add_class::<PyTabularFilter>()?;
    m.add_class::<PyFileBatch>()?;
    add_constants(m)?;
    Ok(())
}
