//! Any discrete POMDP in Cassandra's `.pomdp` format as an [`rl_core::Env`]: episodes sampled
//! from the model, with the exact belief tracked at every step.
//!
//! - [`PomdpModel`]: a parsed file ([`belief::parse_pomdp`], whose errors name their line) with
//!   what a simulator needs beside the tables: the expected reward `R(s, a)` and the states that
//!   end an episode.
//! - [`PomdpEnv`]: one episode at a time. The start state is drawn from the file's `start:`,
//!   each step draws `s' ~ T(· | s, a)` and `o ~ O(· | s', a)`, and the exact belief
//!   ([`belief::TabularFilter`]) follows the actions and observations the agent saw.
//! - [`Qmdp`] and [`qmdp_returns`]: the QMDP baseline on the model, played in [`PomdpEnv`].
//!
//! What an episode is, since the format has no terminal states and no horizon:
//! - the reward of a step is the expected `R(s, a) = Σ_{s', o} T(s' | s, a) O(o | s', a)
//!   R(a, s, s', o)` of the true state and the action, with the sign flipped for
//!   `values: cost`. The solvers' simulators score a policy by this reward, so the discounted
//!   return measured here is the quantity SARSOP's and HSVI2's bounds are about;
//! - an episode ends (`terminated`) on reaching a state that no action leaves and whose every
//!   reward is 0 (Tag's "tagged"): nothing after it can change the return;
//! - otherwise it is truncated after `horizon` steps. A model that resets itself (Hallway2's
//!   goal, Tiger's doors) keeps counting through the reset, as SARSOP's simulator does.
//!
//! The agent observes the last observation one-hot, with one more slot for "no observation
//! yet" at the first step (the format emits an observation only after an action). The
//! privileged features ([`Privileged`]) are the true state one-hot, the MDP expert's input;
//! [`PomdpEnv::write_belief`] writes the belief, the POMDP expert's.
//!
//! ```
//! use pomdp_env::{PomdpEnv, PomdpModel};
//! use rl_core::Env;
//! use std::sync::Arc;
//!
//! let text = "discount: 0.95\nvalues: reward\nstates: 2\nactions: 1\nobservations: 2\n\
//!             T: 0 identity\nO: 0 : 0 : 0 0.85\nO: 0 : 0 : 1 0.15\nO: 0 : 1 : 0 0.15\n\
//!             O: 0 : 1 : 1 0.85\nR: 0 : * : * : * -1\n";
//! let model = Arc::new(PomdpModel::parse(text)?);
//! let mut env = PomdpEnv::new(model, 10)?;
//! env.reset(Some(0))?;
//! let step = env.step(0)?;
//! assert_eq!(step.reward, -1.0);
//! assert!((env.belief().iter().sum::<f64>() - 1.0).abs() < 1e-12);
//! # Ok::<(), pomdp_env::PomdpEnvError>(())
//! ```

use std::sync::Arc;

mod qmdp;

pub use qmdp::{Qmdp, qmdp_returns};

use belief::{ParseError, PomdpFile, TabularError, TabularFilter, TabularPomdp, Values, parse_pomdp};
use rand_pcg::Pcg64;
use rl_core::{Env, EnvSpec, Observation, Privileged, Step, seed};

/// The most states a model may have here. The experts read the belief and the state as dense
/// vectors, one value per state, at every step; beyond this the input layer alone outgrows
/// what the agents are built for (RockSample(7, 8), 12 545 states, fits).
pub const MAX_STATES: usize = 16_384;

/// What can go wrong with a model or an episode.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PomdpEnvError {
    /// The file does not parse, or its tables are not a model (rows that do not sum to 1
    /// included); the error names the line.
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// The model has more states than an agent here can read.
    #[error(
        "the model has {states} states; the agents read the exact belief as one value per state, at most {max}",
        max = MAX_STATES
    )]
    TooLarge {
        /// Its number of states.
        states: usize,
    },
    /// A discount outside `(0, 1]`.
    #[error("discount {0} must be in (0, 1]")]
    Discount(f64),
    /// A horizon of 0 steps.
    #[error("the horizon must be at least 1 step")]
    Horizon,
    /// An action outside the model.
    #[error("action {action} is out of range (the model has {count})")]
    BadAction {
        /// The action given.
        action: usize,
        /// How many the model has.
        count: usize,
    },
    /// `step` before the first `reset` or after the episode ended.
    #[error("no episode is running: call reset first")]
    NotRunning,
    /// The filter found the sampled observation impossible (only if probabilities underflow).
    #[error("the belief: {0}")]
    Belief(#[from] TabularError),
}

/// A `.pomdp` model ready to simulate: the tables, the expected rewards and the terminal
/// states. Shared (`Arc`) by every environment built from it.
#[derive(Debug)]
pub struct PomdpModel {
    tables: Arc<TabularPomdp>,
    discount: f64,
    state_names: Vec<String>,
    action_names: Vec<String>,
    observation_names: Vec<String>,
    /// `R(s, a)` at `s * n_actions + a`.
    rewards: Vec<f64>,
    terminal: Vec<bool>,
    /// The start distribution's states and their probabilities.
    start_states: Vec<u32>,
    start_probs: Vec<f64>,
}

impl PomdpModel {
    /// Parses `.pomdp` text (read by the caller) into a model.
    pub fn parse(text: &str) -> Result<PomdpModel, PomdpEnvError> {
        PomdpModel::from_file(parse_pomdp(text)?)
    }

    /// A model from a parsed file.
    pub fn from_file(file: PomdpFile) -> Result<PomdpModel, PomdpEnvError> {
        let n_states = file.model.n_states();
        if n_states > MAX_STATES {
            return Err(PomdpEnvError::TooLarge { states: n_states });
        }
        if !(file.discount > 0.0 && file.discount <= 1.0) {
            return Err(PomdpEnvError::Discount(file.discount));
        }
        let rewards = expected_rewards(&file);
        let PomdpFile { discount, states, actions, observations, model, .. } = file;
        let n_actions = model.n_actions();
        let terminal = (0..n_states)
            .map(|s| {
                (0..n_actions).all(|a| {
                    let (cols, _) = model.transition(a).row(s);
                    cols.len() == 1 && cols[0] as usize == s && rewards[s * n_actions + a] == 0.0
                })
            })
            .collect();
        let (start_states, start_probs): (Vec<u32>, Vec<f64>) =
            model.start().iter().enumerate().filter(|&(_, &p)| p > 0.0).map(|(s, &p)| (s as u32, p)).unzip();
        Ok(PomdpModel {
            tables: Arc::new(model),
            discount,
            state_names: states,
            action_names: actions,
            observation_names: observations,
            rewards,
            terminal,
            start_states,
            start_probs,
        })
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.tables.n_states()
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        self.tables.n_actions()
    }

    /// Number of observations.
    pub fn n_observations(&self) -> usize {
        self.tables.n_observations()
    }

    /// The discount factor of the file.
    pub fn discount(&self) -> f64 {
        self.discount
    }

    /// The transition and observation tables and the start distribution.
    pub fn tables(&self) -> &TabularPomdp {
        &self.tables
    }

    /// The expected reward `R(s, a)` (negated costs for `values: cost`).
    ///
    /// # Panics
    /// If `s` or `a` is out of range.
    pub fn reward(&self, s: usize, a: usize) -> f64 {
        assert!(a < self.n_actions(), "action {a} of {}", self.n_actions());
        self.rewards[s * self.n_actions() + a]
    }

    /// Whether `s` ends an episode: no action leaves it and none is rewarded there.
    ///
    /// # Panics
    /// If `s` is out of range.
    pub fn is_terminal(&self, s: usize) -> bool {
        self.terminal[s]
    }

    /// The names of the states, actions and observations (their indices as text where the
    /// file gives a count).
    pub fn names(&self) -> (&[String], &[String], &[String]) {
        (&self.state_names, &self.action_names, &self.observation_names)
    }
}

/// `R(s, a)` for every state and action, summed over the next states and observations.
fn expected_rewards(file: &PomdpFile) -> Vec<f64> {
    let m = &file.model;
    let (n_s, n_a) = (m.n_states(), m.n_actions());
    let sign = if file.values == Values::Cost { -1.0 } else { 1.0 };
    // When no entry names an observation, `R(a, s, s', ·)` is one value and the observation
    // probabilities sum to 1: skip the inner sum.
    let by_observation = file.rewards.iter().any(|r| r.observation.is_some());
    let mut out = vec![0.0; n_s * n_a];
    for a in 0..n_a {
        let (t, o) = (m.transition(a), m.observation(a));
        for s in 0..n_s {
            let (cols, vals) = t.row(s);
            let mut r = 0.0;
            for (&next, &p) in cols.iter().zip(vals) {
                let next = next as usize;
                if by_observation {
                    let (ocols, ovals) = o.row(next);
                    for (&ob, &q) in ocols.iter().zip(ovals) {
                        r += p * q * file.reward(a, s, next, ob as usize);
                    }
                } else {
                    r += p * file.reward(a, s, next, 0);
                }
            }
            out[s * n_a + a] = sign * r;
        }
    }
    out
}

/// What the agent sees: the last observation, or none before the first action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PomdpObs(pub Option<u32>);

impl Observation for PomdpObs {
    /// One-hot: the observation's index, or the last slot before the first action.
    fn write_features(&self, out: &mut [f32]) {
        out.fill(0.0);
        let slot = match self.0 {
            Some(o) => o as usize,
            None => out.len() - 1,
        };
        out[slot] = 1.0;
    }
}

/// One environment over a [`PomdpModel`]: the hidden state, the episode's counters and the
/// exact belief. See the crate's documentation for what an episode is.
#[derive(Clone, Debug)]
pub struct PomdpEnv {
    model: Arc<PomdpModel>,
    horizon: u32,
    rng: Pcg64,
    state: usize,
    steps: u32,
    running: bool,
    filter: TabularFilter<Arc<TabularPomdp>>,
    discounted: f64,
    weight: f64,
}

impl PomdpEnv {
    /// An environment that must be reset before its first step; episodes are truncated after
    /// `horizon` steps.
    pub fn new(model: Arc<PomdpModel>, horizon: u32) -> Result<PomdpEnv, PomdpEnvError> {
        if horizon == 0 {
            return Err(PomdpEnvError::Horizon);
        }
        let filter = TabularFilter::new(Arc::clone(&model.tables));
        Ok(PomdpEnv {
            model,
            horizon,
            rng: seed::rng_from_seed(0),
            state: 0,
            steps: 0,
            running: false,
            filter,
            discounted: 0.0,
            weight: 1.0,
        })
    }

    /// The model.
    pub fn model(&self) -> &PomdpModel {
        &self.model
    }

    /// The truncation horizon in steps.
    pub fn horizon(&self) -> u32 {
        self.horizon
    }

    /// The hidden state.
    pub fn state(&self) -> usize {
        self.state
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// The exact belief, one probability per state.
    pub fn belief(&self) -> &[f64] {
        self.filter.probs()
    }

    /// The states the belief gives a non-zero probability, in increasing order.
    pub fn belief_support(&self) -> &[u32] {
        self.filter.support()
    }

    /// Writes the belief into `out`, one value per state.
    ///
    /// # Panics
    /// If `out.len()` is not the number of states.
    pub fn write_belief(&self, out: &mut [f32]) {
        assert_eq!(out.len(), self.model.n_states(), "belief features");
        out.fill(0.0);
        for &s in self.filter.support() {
            out[s as usize] = self.filter.prob(s as usize) as f32;
        }
    }

    /// `Σ_t γ^t r_t` of this episode so far.
    pub fn discounted_return(&self) -> f64 {
        self.discounted
    }
}

/// Draws an index of a sparse probability row by inversion (its last entry if rounding runs
/// past the end; rows of a checked model are never empty).
fn draw(rng: &mut Pcg64, cols: &[u32], probs: &[f64]) -> usize {
    let u = seed::unit_f64(rng);
    let mut acc = 0.0;
    for (&c, &p) in cols.iter().zip(probs) {
        acc += p;
        if u < acc {
            return c as usize;
        }
    }
    cols.last().map_or(0, |&c| c as usize)
}

impl Env for PomdpEnv {
    type Obs = PomdpObs;
    type Error = PomdpEnvError;

    fn spec(&self) -> EnvSpec {
        EnvSpec {
            obs_dim: self.model.n_observations() + 1,
            n_actions: self.model.n_actions(),
            max_steps: self.horizon as usize,
        }
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<PomdpObs, PomdpEnvError> {
        if let Some(s) = seed {
            self.rng = seed::rng_from_seed(s);
        }
        self.state = draw(&mut self.rng, &self.model.start_states, &self.model.start_probs);
        self.filter.reset();
        self.steps = 0;
        self.running = true;
        self.discounted = 0.0;
        self.weight = 1.0;
        Ok(PomdpObs(None))
    }

    fn step(&mut self, action: usize) -> Result<Step<PomdpObs>, PomdpEnvError> {
        if !self.running {
            return Err(PomdpEnvError::NotRunning);
        }
        let n_actions = self.model.n_actions();
        if action >= n_actions {
            return Err(PomdpEnvError::BadAction { action, count: n_actions });
        }
        let tables = &self.model.tables;
        let reward = self.model.rewards[self.state * n_actions + action];
        let (cols, probs) = tables.transition(action).row(self.state);
        let next = draw(&mut self.rng, cols, probs);
        let (cols, probs) = tables.observation(action).row(next);
        let obs = draw(&mut self.rng, cols, probs);
        self.filter.update(action, obs)?;
        self.discounted += self.weight * reward;
        self.weight *= self.model.discount;
        self.state = next;
        self.steps += 1;
        let terminated = self.model.terminal[next];
        let truncated = !terminated && self.steps >= self.horizon;
        self.running = !(terminated || truncated);
        Ok(Step { obs: PomdpObs(Some(obs as u32)), reward: reward as f32, terminated, truncated })
    }

    fn discount(&self) -> Option<f64> {
        Some(self.model.discount)
    }
}

impl Privileged for PomdpEnv {
    fn privileged_dim(&self) -> usize {
        self.model.n_states()
    }

    /// The true state, one-hot.
    fn write_privileged(&self, out: &mut [f32]) {
        out.fill(0.0);
        out[self.state] = 1.0;
    }
}
