//! The [`Env`] trait and the small types around it.

/// What one call of [`Env::step`] returns.
///
/// `terminated` means the task itself ended (a terminal state of the MDP): learning code must
/// not bootstrap from `obs`. `truncated` means something outside the task stopped the episode
/// (a time limit): learning code bootstraps from the value of `obs`. At most one of the two is
/// set by the environments of this workspace; when a terminal state is reached on the last
/// allowed step, `terminated` wins.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step<O> {
    /// The observation after the step.
    pub obs: O,
    /// The reward of the transition.
    pub reward: f32,
    /// The episode reached a terminal state.
    pub terminated: bool,
    /// The episode was cut off by a time limit in a non-terminal state.
    pub truncated: bool,
}

impl<O> Step<O> {
    /// Whether the episode is over, for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Sizes an agent needs to build its networks, fixed for the lifetime of an environment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EnvSpec {
    /// Length of the feature vector written by [`Observation::write_features`].
    pub obs_dim: usize,
    /// Number of discrete actions; actions are `0..n_actions`.
    pub n_actions: usize,
    /// The time limit after which an episode is truncated.
    pub max_steps: usize,
}

/// An observation that learning code can read as numbers.
pub trait Observation: Clone + std::fmt::Debug {
    /// Writes the features into `out`, whose length is the environment's `obs_dim`.
    ///
    /// # Panics
    /// May panic if `out` has the wrong length (a caller bug, not outside input).
    fn write_features(&self, out: &mut [f32]);
}

/// An episodic environment with discrete actions, in Gymnasium's terms.
///
/// The contract, checked by [`check_env`](crate::check_env):
/// - `reset(Some(seed))` reseeds the episode RNG; the same seed gives the same episode;
/// - `reset(None)` draws the next episode from the current stream;
/// - `step` after the episode ended, or with an action outside `0..n_actions`, is an error,
///   never a panic and never a silent corruption of the state.
pub trait Env {
    /// What the agent observes.
    type Obs: Observation;
    /// Errors of this environment (bad actions, stepping a finished episode, IO on a robot).
    type Error: std::error::Error + Send + Sync + 'static;

    /// Sizes of the observation and action spaces.
    fn spec(&self) -> EnvSpec;

    /// Starts a new episode and returns its first observation.
    fn reset(&mut self, seed: Option<u64>) -> Result<Self::Obs, Self::Error>;

    /// Applies one action.
    fn step(&mut self, action: usize) -> Result<Step<Self::Obs>, Self::Error>;

    /// The discount of the problem's own measure, where it is a discounted return (a POMDP
    /// from a `.pomdp` file, whose solvers report `Σ γ^t r_t`); `None` where the domain is
    /// measured otherwise (Finger: the success rate). Evaluation reports the mean discounted
    /// return with it.
    fn discount(&self) -> Option<f64> {
        None
    }

    /// The discounted return of the episode so far in the problem's own rewards, for an
    /// environment whose step rewards are not those (shaped for training, as RockSample's
    /// experts' are); evaluation reports it at each episode's end. `None`, the default: the
    /// step rewards are the problem's, and evaluation sums them with [`Env::discount`].
    fn discounted_return(&self) -> Option<f64> {
        None
    }
}

/// Ground truth only a simulator has: the input of a full-state expert or asymmetric critic.
///
/// The real robot does not implement this trait, so the compiler refuses to hand it to an
/// algorithm that needs privileged information.
pub trait Privileged: Env {
    /// Length of the privileged feature vector.
    fn privileged_dim(&self) -> usize;

    /// Writes the privileged features of the current state into `out`.
    ///
    /// # Panics
    /// May panic if `out.len() != self.privileged_dim()`.
    fn write_privileged(&self, out: &mut [f32]);
}
