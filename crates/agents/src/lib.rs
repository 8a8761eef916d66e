//! The training core of the workspace: networks with hand-written forward and backward
//! passes on flat parameter buffers, PyTorch-semantics optimisers, losses, returns and
//! checkpoints, on candle.
//!
//! Not a domain crate: it never names `finger-sim`, `belief` or `robot-ur5e`. Its algorithms
//! ([`a3c`] and the others) are generic over `rl_core::Env` and read their
//! inputs through a [`trainer::Features`] source the caller picks; they see observations only
//! as `f32` rows.
//!
//! Entry points:
//! - [`models`]: [`ActorCritic`] (LSTM → actor/critic), [`MlpActorCritic`] (the experts),
//!   [`LstmPolicy`] (BC/DAgger), [`LstmQNet`] (DRQN), each with its loss wired in; built on
//!   [`nn::RecurrentNet`] and [`nn::MlpNet`];
//! - [`optim`]: [`RmsProp`], [`Adam`], [`clip_grad_norm`], and [`Shared`] parameters for A3C;
//! - [`loss`], [`policy`] (categorical sampling from a caller's `rl_core::seed` stream),
//!   [`returns`] (n-step returns and GAE, bootstrapping at truncation and not at termination);
//! - [`checkpoint`]: weights, optimiser statistics and RNG positions in one safetensors file;
//! - [`trainer`]: the [`Trainer`] interface the command line drives (train to a step count,
//!   evaluate, checkpoint, restore), feature sources and the batched evaluator;
//! - [`a3c`]: asynchronous advantage actor-critic, the two experts' algorithm;
//! - [`asym_a2c`]: asymmetric A2C (a history actor, a critic on privileged features);
//! - [`actor_critic`]: the config, validation and schedules A3C and asymmetric A2C share;
//! - [`schedule`]: the linear schedules (learning rates, entropy bonus, ε) of every trainer;
//! - [`drqn`]: DRQN on observation-action histories;
//! - [`dagger`]: DAgger with a recurrent learner on histories and an expert on privileged
//!   information;
//! - [`history_policy`]: a history network acting on observation-action histories (a window
//!   from a zero state, or the carried state), one decision at a time for one or many envs;
//! - [`episodes`]: environments with per-episode seeds, whose positions checkpoint exactly;
//! - [`profile`]: the phases of a training run and the clock that times them;
//! - [`stock`]: the same networks from stock candle layers with autograd, the reference the
//!   hand-written passes are tested and benchmarked against.
//!
//! Why hand-written passes: on these shapes (16–80 rows, LSTM of 256) candle's per-op tensors
//! and autograd cost 3–5× PyTorch's time per update. Here an update is a fixed sequence of
//! single-threaded GEMMs (AVX2 and AVX-512 micro-kernels, the `gemm` crate on NEON, a scalar reference; [`kernels`]) and fused
//! element-wise loops over reusable buffers. See `docs/design/0002-training-core.md`.
//!
//! Invariants:
//! - parameters live in one flat buffer in a fixed, named order ([`params::Layout`]);
//!   every reduction over them (norms, checkpoints) walks that order, and every kernel reduces
//!   in a fixed order, so the same seed gives the same weights bit for bit;
//! - nothing here uses a thread RNG or candle's (unseedable) RNG: initialisation and sampling
//!   draw from `rand_pcg` streams the caller derives with `rl_core::seed`;
//! - no thread pool: every kernel runs on the calling thread (one thread per worker);
//! - outside input (checkpoint bytes, configs) gives an [`AgentsError`], never a panic.
//!
//! ```
//! use agents::{ActorCritic, RecurrentShape, kernels::Backend, nn::LstmState};
//! use rl_core::seed;
//!
//! let mut rng = seed::rng(42, &[seed::streams::INIT]);
//! let shape = RecurrentShape { hidden: 32, head_hidden: vec![32], ..RecurrentShape::default() };
//! let mut ac = ActorCritic::new(&shape, &mut rng, Backend::Auto)?;
//! let mut state = LstmState::zeros(2, 32);
//! let obs = [0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.5, 0.25, 0.0, 1.0, 0.0, 0.0];
//! let (logits, values) = ac.act(&obs, &mut state, None);
//! assert_eq!((logits.len(), values.len()), (8, 2));
//! # Ok::<(), agents::AgentsError>(())
//! ```

#![warn(clippy::unwrap_used, clippy::expect_used)]

pub mod a3c;
pub mod actor_critic;
pub mod asym_a2c;
pub mod checkpoint;
pub mod dagger;
pub mod drqn;
pub mod episodes;
mod error;
pub mod history;
pub mod history_policy;
pub mod history_reader;
pub mod init;
pub mod kernels;
pub mod loss;
pub mod models;
pub mod nn;
pub mod optim;
pub mod params;
pub mod policy;
pub mod profile;
pub mod returns;
pub mod schedule;
pub mod stock;
pub mod trainer;

pub use checkpoint::{Checkpoint, Manifest};
pub use error::{AgentsError, Result};
pub use models::{
    ActorCritic, BcTargets, LstmPolicy, LstmQNet, MlpActorCritic, MlpShape, RecurrentShape, SeqInput,
};
pub use optim::{Adam, AdamConfig, Optimizer, RmsProp, RmsPropConfig, Shared, clip_grad_norm};
pub use params::{Grads, Params};
pub use trainer::{EvalStats, Features, Trainer};
