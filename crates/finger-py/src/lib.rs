//! The Finger domain and its exact belief for Python: the engine of the `finger_pomdp` wheel.
//!
//! Not a new simulator and not a new filter: [`batch::Batch`] steps `finger_sim::FingerEnv`
//! episodes and tracks each one's `belief::FingerBelief`, writing observations, rewards,
//! flags, the privileged bump positions and the belief (dense 41 × 41 or compact 494) into
//! flat caller-owned buffers. With the `python` feature (which maturin turns on), the PyO3
//! module `finger_pomdp._native` exposes it together with the standalone Finger filter and the
//! tabular `.pomdp` filter; the Gymnasium classes are written in Python on top of it
//! (`python/finger_pomdp/`). [`file_batch::FileBatch`] does the same for any `.pomdp` model
//! (`pomdp_env::PomdpEnv`), the engine of `PomdpFileEnv`.
//!
//! Invariants:
//! - the trajectories are those of `finger_sim::FingerEnv` for the same seed, bit for bit, and
//!   the beliefs those of `belief::FingerBelief` (the single environment is a batch of one);
//! - input from Python never panics: a bad action, a finished episode, a wrong buffer or an
//!   impossible observation is a typed error, which the bindings raise as a Python exception.

#![warn(clippy::unwrap_used, clippy::expect_used)]

pub mod batch;
pub mod file_batch;
#[cfg(feature = "python")]
mod python;

pub use batch::{Batch, BatchError, BeliefLayout, MAX_ENVS, Outputs};
pub use file_batch::{FileBatch, FileBatchError, FileOutputs};
