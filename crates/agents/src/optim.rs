//! Optimisers with PyTorch semantics on flat buffers, gradient-norm clipping, and the shared
//! parameters of A3C.
//!
//! - [`RmsProp`]: `torch.optim.RMSprop` (α 0.99, ε 1e-5 in the authors' code; no momentum, not
//!   centred); [`Adam`]: `torch.optim.Adam`. Both keep their statistics as flat buffers over
//!   the parameter [`Layout`](crate::params::Layout), expose them for checkpoints
//!   ([`Optimizer::buffers`]) and restore them ([`Optimizer::buffers_mut`]).
//! - [`clip_grad_norm`]: `torch.nn.utils.clip_grad_norm_` with the norm accumulated in `f64`
//!   in layout order (deterministic).
//! - [`Shared`]: parameters and optimiser behind one `Mutex`, for A3C workers that pull the
//!   parameters, compute gradients locally and push them. The lock makes each push one atomic
//!   optimiser step on the shared statistics — ikostrikov's `SharedRMSprop` applies the same
//!   update without a lock (Hogwild); with 2 workers and a step that takes a fraction of a
//!   millisecond against several milliseconds of gradient computation, the lock is rarely
//!   contended, and it keeps every update whole.

use std::sync::{Mutex, MutexGuard};

use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};
use crate::kernels::{self, Backend};
use crate::params::{Grads, Params};

/// An optimiser over one parameter buffer.
pub trait Optimizer: Send + std::fmt::Debug {
    /// Applies one update with `grads`.
    ///
    /// # Panics
    /// If the buffers do not have the length the optimiser was built for.
    fn step(&mut self, params: &mut Params, grads: &Grads) {
        self.step_scaled(params, grads, 1.0);
    }
    /// Applies one update with `scale · grads`, the scaling fused into the update's single
    /// pass (the bits are those of scaling first, then stepping; see [`clip_coefficient`]).
    ///
    /// # Panics
    /// If the buffers do not have the length the optimiser was built for.
    fn step_scaled(&mut self, params: &mut Params, grads: &Grads, scale: f32);
    /// Updates applied so far.
    fn steps(&self) -> u64;
    /// Sets the update counter (restoring a checkpoint).
    fn set_steps(&mut self, steps: u64);
    /// The current learning rate.
    fn learning_rate(&self) -> f32;
    /// Changes the learning rate (a schedule).
    fn set_learning_rate(&mut self, lr: f32);
    /// A short tag (`"rmsprop"`, `"adam"`), stored in checkpoints.
    fn kind(&self) -> &'static str;
    /// The named statistics buffers, each as long as the parameters.
    fn buffers(&self) -> Vec<(&'static str, &[f32])>;
    /// The same buffers, mutably.
    fn buffers_mut(&mut self) -> Vec<(&'static str, &mut [f32])>;
}

/// Hyperparameters of [`RmsProp`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RmsPropConfig {
    /// Learning rate (7e-4 in the authors' code).
    pub lr: f32,
    /// Smoothing constant α (0.99).
    pub alpha: f32,
    /// ε added to the root (1e-5; PyTorch's default is 1e-8, the authors' code sets 1e-5).
    pub eps: f32,
}

impl Default for RmsPropConfig {
    fn default() -> Self {
        Self { lr: 7e-4, alpha: 0.99, eps: 1e-5 }
    }
}

impl RmsPropConfig {
    fn validate(&self) -> Result<()> {
        if !(self.lr.is_finite() && self.lr >= 0.0) {
            return Err(invalid(format!("RMSprop lr {} must be finite and non-negative", self.lr)));
        }
        if !(0.0..1.0).contains(&self.alpha) {
            return Err(invalid(format!("RMSprop alpha {} must be in [0, 1)", self.alpha)));
        }
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return Err(invalid(format!("RMSprop eps {} must be positive", self.eps)));
        }
        Ok(())
    }
}

/// `torch.optim.RMSprop(lr, alpha, eps)`.
#[derive(Clone, Debug)]
pub struct RmsProp {
    config: RmsPropConfig,
    square_avg: Vec<f32>,
    steps: u64,
    backend: Backend,
}

impl RmsProp {
    /// An optimiser for `n_params` values, statistics at zero (as PyTorch starts them).
    pub fn new(config: RmsPropConfig, n_params: usize) -> Result<Self> {
        config.validate()?;
        Ok(Self { config, square_avg: vec![0.0; n_params], steps: 0, backend: Backend::Auto })
    }

    /// The same, running on `backend`.
    pub fn with_backend(mut self, backend: Backend) -> Self {
        self.backend = backend;
        self
    }

    /// The hyperparameters.
    pub fn config(&self) -> &RmsPropConfig {
        &self.config
    }
}

impl Optimizer for RmsProp {
    fn step_scaled(&mut self, params: &mut Params, grads: &Grads, scale: f32) {
        let c = self.config;
        kernels::rmsprop_update(
            self.backend,
            params.as_mut_slice(),
            grads.as_slice(),
            &mut self.square_avg,
            scale,
            c.lr,
            c.alpha,
            c.eps,
        );
        self.steps += 1;
    }
    fn steps(&self) -> u64 {
        self.steps
    }
    fn set_steps(&mut self, steps: u64) {
        self.steps = steps;
    }
    fn learning_rate(&self) -> f32 {
        self.config.lr
    }
    fn set_learning_rate(&mut self, lr: f32) {
        self.config.lr = lr;
    }
    fn kind(&self) -> &'static str {
        "rmsprop"
    }
    fn buffers(&self) -> Vec<(&'static str, &[f32])> {
        vec![("square_avg", &self.square_avg)]
    }
    fn buffers_mut(&mut self) -> Vec<(&'static str, &mut [f32])> {
        vec![("square_avg", &mut self.square_avg)]
    }
}

/// Hyperparameters of [`Adam`] (PyTorch's defaults except where a caller says otherwise).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdamConfig {
    /// Learning rate (1e-3).
    pub lr: f32,
    /// β₁ (0.9).
    pub beta1: f32,
    /// β₂ (0.999).
    pub beta2: f32,
    /// ε (1e-8).
    pub eps: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self { lr: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// `torch.optim.Adam(lr, betas, eps)`.
#[derive(Clone, Debug)]
pub struct Adam {
    config: AdamConfig,
    exp_avg: Vec<f32>,
    exp_avg_sq: Vec<f32>,
    steps: u64,
    backend: Backend,
}

impl Adam {
    /// An optimiser for `n_params` values.
    pub fn new(config: AdamConfig, n_params: usize) -> Result<Self> {
        let ok_beta = |b: f32| (0.0..1.0).contains(&b);
        if !(config.lr.is_finite() && config.lr >= 0.0 && ok_beta(config.beta1) && ok_beta(config.beta2)) {
            return Err(invalid(format!(
                "Adam lr {} must be finite and non-negative, betas ({}, {}) in [0, 1)",
                config.lr, config.beta1, config.beta2
            )));
        }
        if !(config.eps.is_finite() && config.eps > 0.0) {
            return Err(invalid(format!("Adam eps {} must be positive", config.eps)));
        }
        Ok(Self {
            config,
            exp_avg: vec![0.0; n_params],
            exp_avg_sq: vec![0.0; n_params],
            steps: 0,
            backend: Backend::Auto,
        })
    }

    /// The same, running on `backend`.
    pub fn with_backend(mut self, backend: Backend) -> Self {
        self.backend = backend;
        self
    }
}

impl Optimizer for Adam {
    fn step_scaled(&mut self, params: &mut Params, grads: &Grads, scale: f32) {
        self.steps += 1;
        let c = self.config;
        let t = self.steps as f64;
        // Bias corrections in f64, then rounded once, as PyTorch computes them in Python floats.
        let bc1 = 1.0 - f64::from(c.beta1).powf(t);
        let bc2 = 1.0 - f64::from(c.beta2).powf(t);
        let step_size = (f64::from(c.lr) / bc1) as f32;
        let sqrt_bc2 = bc2.sqrt() as f32;
        kernels::adam_update(
            self.backend,
            params.as_mut_slice(),
            grads.as_slice(),
            &mut self.exp_avg,
            &mut self.exp_avg_sq,
            scale,
            step_size,
            c.beta1,
            c.beta2,
            sqrt_bc2,
            c.eps,
        );
    }
    fn steps(&self) -> u64 {
        self.steps
    }
    fn set_steps(&mut self, steps: u64) {
        self.steps = steps;
    }
    fn learning_rate(&self) -> f32 {
        self.config.lr
    }
    fn set_learning_rate(&mut self, lr: f32) {
        self.config.lr = lr;
    }
    fn kind(&self) -> &'static str {
        "adam"
    }
    fn buffers(&self) -> Vec<(&'static str, &[f32])> {
        vec![("exp_avg", &self.exp_avg), ("exp_avg_sq", &self.exp_avg_sq)]
    }
    fn buffers_mut(&mut self) -> Vec<(&'static str, &mut [f32])> {
        vec![("exp_avg", &mut self.exp_avg), ("exp_avg_sq", &mut self.exp_avg_sq)]
    }
}

/// The global 2-norm of `grads` (sum of squares in `f64`, in a fixed order).
pub fn grad_norm(grads: &Grads) -> f32 {
    kernels::sum_squares_f64(Backend::Auto, grads.as_slice()).sqrt() as f32
}

/// The norm of several gradient buffers together and the factor
/// `torch.nn.utils.clip_grad_norm_` would scale them by: `min(1, max_norm / (‖g‖ + 1e-6))`.
/// Pass the factor to [`Optimizer::step_scaled`] to clip and step in one pass.
pub fn clip_coefficient(grads: &[&Grads], max_norm: f32) -> (f32, f32) {
    let total: f64 = grads.iter().map(|g| kernels::sum_squares_f64(Backend::Auto, g.as_slice())).sum();
    let norm = total.sqrt();
    let coef = (f64::from(max_norm) / (norm + 1e-6)).min(1.0);
    (norm as f32, coef as f32)
}

/// `torch.nn.utils.clip_grad_norm_(params, max_norm)`: scales every gradient by
/// `max_norm / (‖g‖ + 1e-6)` when that is below 1. Returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut Grads, max_norm: f32) -> f32 {
    clip_grad_norm_multi(&mut [grads], max_norm)
}

/// [`clip_grad_norm`] over several gradient buffers together (an actor and a critic that
/// are clipped as one model), in the order given.
pub fn clip_grad_norm_multi(grads: &mut [&mut Grads], max_norm: f32) -> f32 {
    let views: Vec<&Grads> = grads.iter().map(|g| &**g).collect();
    let (norm, coef) = clip_coefficient(&views, max_norm);
    if coef < 1.0 {
        for g in grads.iter_mut() {
            kernels::scale(Backend::Auto, g.as_mut_slice(), coef);
        }
    }
    norm
}

/// The state behind a [`Shared`]'s lock.
#[derive(Debug)]
pub struct SharedState<O> {
    /// The shared parameters.
    pub params: Params,
    /// The shared optimiser (and its statistics).
    pub optimizer: O,
    /// Gradient pushes applied so far.
    pub updates: u64,
}

/// Parameters and an optimiser shared by worker threads (A3C).
///
/// A worker [`pull`](Shared::pull)s the parameters into its local network, computes its
/// gradients, optionally clips them, and [`push`](Shared::push)es them: the optimiser step runs
/// on the shared parameters and statistics under the lock. With more than one worker the
/// order of pushes depends on thread timing, so A3C with several workers is not bitwise
/// reproducible; with one worker it is.
#[derive(Debug)]
pub struct Shared<O> {
    inner: Mutex<SharedState<O>>,
}

impl<O: Optimizer> Shared<O> {
    /// Shares `params` and `optimizer`.
    pub fn new(params: Params, optimizer: O) -> Self {
        Self { inner: Mutex::new(SharedState { params, optimizer, updates: 0 }) }
    }

    fn lock(&self) -> MutexGuard<'_, SharedState<O>> {
        // A worker that panicked while holding the lock left whole `f32`s behind (every write
        // is a plain store), so the state is still usable: take it rather than propagate.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Copies the shared parameters into `local`; returns the update count.
    pub fn pull(&self, local: &mut Params) -> u64 {
        let s = self.lock();
        local.copy_from(&s.params);
        s.updates
    }

    /// Applies one optimiser step with `grads`; returns the new update count.
    pub fn push(&self, grads: &Grads) -> u64 {
        self.push_scaled(grads, 1.0)
    }

    /// Applies one optimiser step with `scale · grads` (a clipping factor from
    /// [`clip_coefficient`], computed by the worker outside the lock).
    pub fn push_scaled(&self, grads: &Grads, scale: f32) -> u64 {
        let mut s = self.lock();
        let SharedState { params, optimizer, updates } = &mut *s;
        optimizer.step_scaled(params, grads, scale);
        *updates += 1;
        *updates
    }

    /// [`Shared::push_scaled`] then [`Shared::pull`] under one lock.
    pub fn push_pull(&self, grads: &Grads, scale: f32, local: &mut Params) -> u64 {
        let mut s = self.lock();
        let SharedState { params, optimizer, updates } = &mut *s;
        optimizer.step_scaled(params, grads, scale);
        *updates += 1;
        local.copy_from(params);
        *updates
    }

    /// Runs `f` on the locked state (checkpointing, evaluation copies).
    pub fn with<T>(&self, f: impl FnOnce(&mut SharedState<O>) -> T) -> T {
        f(&mut self.lock())
    }

    /// The state, consuming the sharing.
    pub fn into_inner(self) -> SharedState<O> {
        self.inner.into_inner().unwrap_or_else(|e| e.into_inner())
    }
}
