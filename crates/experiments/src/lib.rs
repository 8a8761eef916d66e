//! The implementation of the `experiments` command line: run directories, learning curves,
//! statistics, figures (the paper's, and an RTDE soak's), observation-only policies and the
//! robot runner.
//!
//! This library exists so that the binary's pieces can be tested and reused by `xtask`; it is
//! application code, not a library for other crates, and therefore uses `anyhow` and does
//! file IO, which the library crates below it never do.
//!
//! The agents sit in layers that import one way: [`contract`] (what an agent and its runs are)
//! at the bottom, the imitation agents of every domain ([`imitation`]), the agent modules
//! ([`experts`], [`dagger`], [`baselines`], [`rocksample`], [`pomdp_file`]) that define their
//! entries on them, the list of those entries ([`registry`]), and above it
//! everything that reads the list (training, policies, results, figures). Adding an agent is
//! described in `docs/extending.md`.

pub mod baselines;
pub mod contract;
pub mod curve;
pub mod dagger;
pub mod durable;
pub mod experts;
pub mod features;
pub mod fig4;
pub mod figures;
pub mod finger;
pub mod imitation;
pub mod policy;
pub mod pomdp_file;
pub mod provenance;
pub mod registry;
pub mod results;
pub mod robot;
pub mod rocksample;
pub mod run;
pub mod scripted;
pub mod soak_figure;
pub mod stats;
pub mod train;
