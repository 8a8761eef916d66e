//! [`AgentsError`]: what can go wrong with outside input (configs, checkpoints).

/// Errors of this crate. Shape mismatches between our own buffers are caller bugs and panic
/// (documented under `# Panics`); everything read from outside is one of these.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AgentsError {
    /// A network or optimiser configuration is impossible.
    #[error("invalid configuration: {what}")]
    InvalidConfig {
        /// What is wrong, naming the field and its value.
        what: String,
    },
    /// The bytes are not a safetensors file (truncated, foreign or corrupted).
    #[error("not a readable checkpoint: {reason}")]
    NotACheckpoint {
        /// What the safetensors reader or our header check reported.
        reason: String,
    },
    /// A tensor's bytes do not match the digest written with them: the file was damaged.
    #[error("tensor {name} is damaged: its bytes have digest {found}, the checkpoint recorded {expected}")]
    DamagedTensor {
        /// The tensor's name.
        name: String,
        /// The digest in the header.
        expected: String,
        /// The digest of the bytes in the file.
        found: String,
    },
    /// The checkpoint was written by something else (its format tag is not ours).
    #[error("checkpoint format {found:?} is not {expected:?}")]
    ForeignCheckpoint {
        /// The format tag found in the file, if any.
        found: Option<String>,
        /// The format tag this version writes.
        expected: &'static str,
    },
    /// A tensor the model needs is absent from the checkpoint.
    #[error("checkpoint has no tensor {name:?}")]
    MissingTensor {
        /// The tensor's name.
        name: String,
    },
    /// A tensor has a different shape or dtype than the model's parameter of that name.
    #[error("checkpoint tensor {name:?} is {found}, the model expects {expected}")]
    TensorMismatch {
        /// The tensor's name.
        name: String,
        /// What the model expects (dtype and shape).
        expected: String,
        /// What the file holds.
        found: String,
    },
    /// The JSON manifest or an RNG state inside the checkpoint does not parse.
    #[error("checkpoint manifest: {0}")]
    Manifest(#[from] serde_json::Error),
    /// A candle operation failed (only in the stock reference paths).
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// The environment refused a call (an IO error on a robot, a bug in a simulator).
    #[error("environment: {0}")]
    Env(Box<dyn std::error::Error + Send + Sync + 'static>),
    /// A DAgger trainer built without its expert ([`crate::dagger::NoExpert`]) was asked
    /// for a label: it can evaluate and restore its learner, not train it.
    #[error("no expert to label with: this trainer was built to evaluate its learner, not to train it")]
    NoExpert,
    /// Training produced a value that is not finite (logits, a loss): the run diverged.
    #[error("training diverged: {what}")]
    Diverged {
        /// What was not finite, and where.
        what: String,
    },
    /// A checkpoint does not fit the trainer it is restored into (another agent, another
    /// number of workers or environments).
    #[error("checkpoint does not fit this trainer: {what}")]
    IncompatibleCheckpoint {
        /// What differs.
        what: String,
    },
    /// A worker thread panicked (a bug, reported instead of taking the process down).
    #[error("worker {worker} panicked: {message}")]
    WorkerPanicked {
        /// The worker's index.
        worker: usize,
        /// The panic message, if it was a string.
        message: String,
    },
}

impl AgentsError {
    /// Wraps an environment's error.
    pub fn env(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        AgentsError::Env(Box::new(e))
    }
}

/// `Result` with [`AgentsError`].
pub type Result<T, E = AgentsError> = std::result::Result<T, E>;

pub(crate) fn invalid(what: impl Into<String>) -> AgentsError {
    AgentsError::InvalidConfig { what: what.into() }
}
