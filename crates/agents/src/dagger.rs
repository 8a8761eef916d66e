//! DAgger (Ross, Gordon and Bagnell 2011, <https://arxiv.org/abs/1011.0686>) with a recurrent
//! learner on observation-action histories and an expert on privileged information: the
//! paper's `dagger-pomdp` (expert on the exact belief) and `dagger-mdp` (expert on the true
//! state). See `docs/algorithms/dagger.md`.
//!
//! The file reads in the order the algorithm runs: config (with the β schedule), the two
//! parties (the [`Expert`], which needs [`Privileged`], and the learner, which reads
//! [`History`] only), the aggregated [`Dataset`], one iteration (rollout of the mixture,
//! labelling, aggregation, training), the trainer, evaluation and checkpoints.
//!
//! One iteration `i`:
//! 1. play `episodes_per_iter` episodes in lock-step; at every step of every episode the
//!    expert labels the state the episode is in, a coin from the `EXPLORE` stream picks who
//!    acts (the expert with probability `β_i`, the learner otherwise), and the executed action
//!    and the next observation are pushed into the episode's [`History`] whoever acted;
//! 2. append every visited decision (its history row and the expert's label) to the dataset;
//! 3. train the LSTM on the whole dataset: cross-entropy on the expert's labels, Adam,
//!    `epochs_per_iter` passes (at most `max_updates_per_iter` minibatches);
//! 4. with `validation_episodes > 0`, the learner plays that many episodes alone on the
//!    validation stream, and the iterate is kept if it is the best so far;
//! 5. the caller evaluates the learner alone ([`Trainer::evaluate`]).
//!
//! The policy a run returns ([`Dagger::policy`], what [`Trainer::evaluate`] plays and what a
//! checkpoint stores as `dagger/learner`) is the best iterate on validation (Ross et al.'s
//! Algorithm 3.1), or the last iterate with validation off. Without it the run returns
//! whichever iterate the budget happens to end on, and with a 16-step window the greedy
//! learner's success moves by several points between neighbouring iterates
//! (`docs/results/dagger.md`). The validation episodes start from a seed stream of their own
//! ([`Dagger::validation_seed`]), not the one an evaluation with the run's seed uses, so the
//! final evaluation of the chosen iterate is not biased by the choice.
//!
//! Who sees what is a property of the types, not a convention: the expert is any
//! [`Expert<E>`], and `Expert` is declared only for `E: Privileged`, so an environment without
//! ground truth (the real robot) cannot host one; the learner's acting function takes
//! `&mut [&mut HistoryMemory]`, and a [`HistoryMemory`] is built from observation features and
//! actions only, so nothing the learner reads can carry the bumps, the belief or the state.
//! The dataset holds exactly those history rows and the labels. The compiler enforces the
//! first half:
//!
//! ```compile_fail
//! // An environment that is only an `Env` (the real robot) cannot host an expert: the bound
//! // `E: Privileged` is not satisfied.
//! fn host<E: rl_core::Env, X: agents::dagger::Expert<E>>() {}
//! ```
//!
//! whereas a simulator that implements [`Privileged`] can:
//!
//! ```
//! fn host<E: rl_core::Privileged, X: agents::dagger::Expert<E>>() {}
//! ```
//!
//! while the learner can be evaluated on any `Env`, privileged or not
//! ([`evaluate_learner`]).
//!
//! With [`HistoryLen::Window`] the learner reads the last `n` steps from a zero state at every
//! decision (the paper's n = 16); training cuts the same windows from the stored episodes and
//! puts the loss on their last step. With [`HistoryLen::Full`] the learner carries its LSTM
//! state over the whole episode (advanced on every step, expert-controlled steps included);
//! training runs whole episodes and puts the loss on every step. A minibatch holds about
//! `batch_size` labelled decisions either way.
//!
//! Reproducibility: one root seed. Episode `j` of iteration `i` starts from
//! `reset(Some(derive(root, [ENV, i, j])))`; the mixture coins, the learner's sampled actions
//! and the minibatch order come from `rng(root, [EXPLORE])`, `rng(root, [ACT])` and
//! `rng(root, [BATCH])`, the validation episodes from [`Dagger::validation_seed`]; everything
//! runs on the calling thread. The same seed gives the same
//! weights bit for bit, and a checkpoint (taken between iterations, so no episode is in
//! flight) continues the run exactly.

use std::collections::HashMap;

use rand_pcg::Pcg64;
use rl_core::{Env, Observation, Privileged, seed};
use serde::{Deserialize, Serialize};

use crate::checkpoint::Checkpoint;
use crate::error::{AgentsError, Result, invalid};
use crate::history::{HistoryLen, step_width, write_batch};
use crate::history_policy::{self, Choice, HistoryMemory, HistoryScratch};
use crate::kernels::Backend;
use crate::loss::CeStats;
use crate::models::{BcTargets, LstmPolicy, MlpActorCritic, RecurrentShape, SeqInput};
use crate::nn::HeadRows;
use crate::optim::{Adam, AdamConfig, Optimizer, clip_coefficient};
use crate::policy;
use crate::profile::{Phase, PhaseClock, PhaseTimes};
use crate::schedule::Linear;
use crate::trainer::{EnvFactory, EvalStats, Features, Kept, Trainer, evaluate_batched};

// ---------------------------------------------------------------------------------------------
// Config
// ---------------------------------------------------------------------------------------------

/// How β, the probability that the expert acts at a step, falls over the iterations
/// (iterations are numbered from 0, and β_0 = 1 in every schedule: the first data is the
/// expert's own, behaviour cloning).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum BetaSchedule {
    /// `β_i = p^i`: Ross et al.'s geometric decay (their `β_i = p^{i−1}` counts from 1).
    Exponential {
        /// The ratio `p`, in `[0, 1]`.
        p: f64,
    },
    /// `β_i = max(0, 1 − i / rounds)`: a linear ramp to 0 over `rounds` iterations
    /// (imitation's `LinearBetaSchedule`, 15 rounds by default there).
    Linear {
        /// Iterations until β reaches 0 (at least 1).
        rounds: u64,
    },
    /// `β_0 = 1`, then 0: the learner acts alone from the second iteration (the
    /// parameter-free choice Ross et al. report working best in practice).
    FirstOnly,
}

impl BetaSchedule {
    /// β at iteration `i` (from 0).
    pub fn beta(&self, i: u64) -> f64 {
        match *self {
            BetaSchedule::Exponential { p } => {
                if i == 0 {
                    1.0
                } else {
                    p.powf(i as f64)
                }
            }
            BetaSchedule::Linear { rounds } => (1.0 - i as f64 / rounds.max(1) as f64).max(0.0),
            BetaSchedule::FirstOnly => {
                if i == 0 {
                    1.0
                } else {
                    0.0
                }
            }
        }
    }

    fn validate(&self) -> Result<()> {
        match *self {
            BetaSchedule::Exponential { p } if !(p.is_finite() && (0.0..=1.0).contains(&p)) => {
                Err(invalid(format!("dagger.beta.p must be in [0, 1] (got {p})")))
            }
            BetaSchedule::Linear { rounds: 0 } => {
                Err(invalid("dagger.beta.rounds must be at least 1 (got 0)"))
            }
            _ => Ok(()),
        }
    }
}

/// Hyperparameters of DAgger. Each field says where its default comes from: the paper
/// (Nguyen et al. 2020), Ross et al. 2011, or ours (chosen on this domain, measured in
/// `docs/results/dagger.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaggerConfig {
    /// What the learner reads: the last 16 steps (the paper, §IV) or the whole episode
    /// (an extension: the carried state can remember what left the window).
    pub history: HistoryLen,
    /// LSTM width. Source: the paper's agents (256).
    pub hidden: usize,
    /// Hidden widths of the policy MLP on the LSTM state. Ours: the reference benchmark's
    /// actor head (256, 256).
    pub head_hidden: Vec<usize>,
    /// The β schedule. Ours: `β_i = 0.5^i` (Ross et al.'s exponential form; the paper does not
    /// give its schedule).
    pub beta: BetaSchedule,
    /// Episodes played per iteration (in lock-step, so the learner and the expert act on
    /// batches). Ours.
    pub episodes_per_iter: usize,
    /// Passes over the aggregated dataset after each iteration's rollouts. Ours; imitation's
    /// DAgger trains 4 epochs per round.
    pub epochs_per_iter: f64,
    /// The most minibatch updates one iteration may make, so that the cost of an iteration
    /// stops growing with the dataset. Ours.
    pub max_updates_per_iter: usize,
    /// Labelled decisions per minibatch (windows with `Window`; whole episodes adding up to
    /// at least this many decisions with `Full`). Ours: the reference benchmark's 64.
    pub batch_size: usize,
    /// Adam learning rate. Ours (PyTorch's default is 1e-3).
    pub lr: f32,
    /// Gradient-norm clip (0: none). Ours.
    pub max_grad_norm: f32,
    /// Whether the learner takes its most likely action in the rollouts (true) or samples its
    /// policy (false). Ours: sampling, the policy that is evaluated.
    pub rollout_greedy: bool,
    /// Decay the learning rate linearly over this many environment steps, to `lr_final_frac`
    /// of `lr` (0: constant). Ours: with a constant rate the greedy learner keeps flipping
    /// marginal decisions as the dataset grows (its success oscillates by ±5 points between
    /// evaluations, `docs/results/dagger.md`); a decaying one settles, as A3C's does.
    pub lr_decay_steps: u64,
    /// The fraction of `lr` reached at the end of the decay. Ours.
    pub lr_final_frac: f32,
    /// Episodes the learner plays alone after every iteration on the validation stream
    /// ([`Dagger::validation_seed`]), to return the best iterate instead of the last (0: the
    /// last). Source: Ross et al. 2011, Algorithm 3.1, which returns the best `π̂_i` on
    /// validation; the count is ours (see `docs/results/dagger.md`). These episodes are not
    /// training data and are not counted in the environment steps, as evaluations are not.
    pub validation_episodes: u64,
    /// Whether validation takes the learner's most likely action (true) or samples its policy.
    /// Ours: greedy, as every evaluation of this project is.
    pub validation_greedy: bool,
    /// The most steps a rollout plays before it is cut and added to the dataset (`None`: to
    /// the episode's end). Ours, for long discounted episodes: a mistake at step `t` costs
    /// at most `γ^t` of the return, so late steps that the discount all but erases would
    /// otherwise fill most of the dataset. Evaluation always plays whole episodes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rollout_steps: Option<usize>,
    /// What the learner is trained to match at each labelled decision. Source: the paper
    /// (the expert's action); the expert's whole distribution is ours (see [`Targets`]).
    #[serde(skip_serializing_if = "Targets::is_action")]
    pub targets: Targets,
    /// Weight of an auxiliary loss that trains a second head of the learner to predict the
    /// privileged features of the state at each decision from its LSTM state (squared error;
    /// 0: no second head). The minimiser is the features' posterior mean given the history:
    /// for a one-hot hidden state, the exact belief. So the loss teaches the LSTM to carry
    /// what the expert reads. Acting never reads the head. Ours.
    #[serde(skip_serializing_if = "is_zero")]
    pub state_prediction: f32,
}

fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

/// The training target of a labelled decision.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Targets {
    /// The expert's most likely action: cross-entropy on hard labels.
    #[default]
    Action,
    /// The expert's action probabilities: cross-entropy to the whole distribution, as policy
    /// distillation does (Rusu et al. 2016). It tells the learner how close the expert's
    /// second choice was, which a hard label throws away. The label (the most likely action)
    /// is still recorded, and the accuracy is still measured against it.
    Distribution,
}

impl Targets {
    /// Whether these are the hard labels (the default, left out of a serialised config so that
    /// configs written before the field existed keep their hash).
    pub fn is_action(&self) -> bool {
        *self == Targets::Action
    }
}

impl Default for DaggerConfig {
    fn default() -> Self {
        Self {
            history: HistoryLen::default(),
            hidden: 256,
            head_hidden: vec![256, 256],
            beta: BetaSchedule::Exponential { p: 0.5 },
            episodes_per_iter: 32,
            epochs_per_iter: 2.0,
            max_updates_per_iter: 100,
            batch_size: 64,
            lr: 1e-3,
            max_grad_norm: 1.0,
            rollout_greedy: false,
            lr_decay_steps: 0,
            lr_final_frac: 0.1,
            validation_episodes: 0,
            validation_greedy: true,
            rollout_steps: None,
            targets: Targets::Action,
            state_prediction: 0.0,
        }
    }
}

impl DaggerConfig {
    /// The learning rate over the run: `lr` decaying linearly to `lr · lr_final_frac` over
    /// `lr_decay_steps`, or the constant `lr`.
    pub fn lr_schedule(&self) -> Linear {
        Linear::to_fraction(self.lr, self.lr_final_frac, self.lr_decay_steps)
    }

    /// The learning rate of the updates made after `env_steps` environment steps.
    pub fn lr_at(&self, env_steps: u64) -> f32 {
        self.lr_schedule().at(env_steps)
    }

    /// Checks every field, naming the first impossible one.
    pub fn validate(&self) -> Result<()> {
        if self.history == HistoryLen::Window(0) {
            return Err(invalid("dagger.history window must be at least 1 step (got 0)"));
        }
        for (name, v) in [
            ("hidden", self.hidden),
            ("episodes_per_iter", self.episodes_per_iter),
            ("max_updates_per_iter", self.max_updates_per_iter),
            ("batch_size", self.batch_size),
        ] {
            if v == 0 {
                return Err(invalid(format!("dagger.{name} must be at least 1 (got 0)")));
            }
        }
        if !(self.state_prediction.is_finite() && self.state_prediction >= 0.0) {
            return Err(invalid(format!(
                "dagger.state_prediction must be finite and non-negative (got {})",
                self.state_prediction
            )));
        }
        if self.rollout_steps == Some(0) {
            return Err(invalid(
                "dagger.rollout_steps must be at least 1 (got 0; leave it out to play whole episodes)",
            ));
        }
        if let Some(i) = self.head_hidden.iter().position(|&w| w == 0) {
            return Err(invalid(format!("dagger.head_hidden[{i}] must be at least 1 (got 0)")));
        }
        self.beta.validate()?;
        if !(self.epochs_per_iter.is_finite() && self.epochs_per_iter > 0.0) {
            return Err(invalid(format!(
                "dagger.epochs_per_iter must be positive (got {})",
                self.epochs_per_iter
            )));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(invalid(format!("dagger.lr must be positive and finite (got {})", self.lr)));
        }
        if !(self.lr_final_frac.is_finite() && (0.0..=1.0).contains(&self.lr_final_frac)) {
            return Err(invalid(format!(
                "dagger.lr_final_frac must be in [0, 1] (got {})",
                self.lr_final_frac
            )));
        }
        if !(self.max_grad_norm.is_finite() && self.max_grad_norm >= 0.0) {
            return Err(invalid(format!(
                "dagger.max_grad_norm must be finite and non-negative (got {})",
                self.max_grad_norm
            )));
        }
        Ok(())
    }

    /// The learner's network shape for observations of `obs_dim` features and `n_actions`
    /// actions.
    pub fn shape(&self, obs_dim: usize, n_actions: usize) -> RecurrentShape {
        RecurrentShape {
            d_in: step_width(obs_dim, n_actions),
            n_actions,
            hidden: self.hidden,
            head_hidden: self.head_hidden.clone(),
            ..RecurrentShape::default()
        }
    }

    /// Minibatch updates after an iteration that left `decisions` labelled decisions in the
    /// dataset: `ceil(epochs_per_iter · decisions / batch_size)`, at most
    /// `max_updates_per_iter`, at least 1.
    pub fn updates_for(&self, decisions: usize) -> usize {
        let want = (self.epochs_per_iter * decisions as f64 / self.batch_size as f64).ceil();
        (want as usize).clamp(1, self.max_updates_per_iter)
    }
}

// ---------------------------------------------------------------------------------------------
// The expert: any policy on privileged information
// ---------------------------------------------------------------------------------------------

/// The policy DAgger imitates. It may read anything of the environment (the belief, the true
/// state), which is why it exists only for environments that have ground truth to give.
pub trait Expert<E: Privileged>: Send {
    /// Writes the expert's action in each state into `out` (`out.len() == states.len()`):
    /// `states[k]` is an environment and its current observation.
    fn label(&mut self, states: &[(&E, &E::Obs)], out: &mut [usize]) -> Result<()>;

    /// Writes the expert's action into `out` as [`Expert::label`] does, and its action
    /// distribution in each state into `probs` (`states.len()` rows of `n_actions`). An expert
    /// without a distribution gives all its probability to its action (the default).
    fn label_distribution(
        &mut self,
        states: &[(&E, &E::Obs)],
        out: &mut [usize],
        n_actions: usize,
        probs: &mut [f32],
    ) -> Result<()> {
        self.label(states, out)?;
        probs.fill(0.0);
        for (row, &a) in probs.chunks_exact_mut(n_actions).zip(out.iter()) {
            *row.get_mut(a)
                .ok_or_else(|| invalid(format!("the expert chose action {a} of {n_actions}")))? = 1.0;
        }
        Ok(())
    }
}

/// The expert of a DAgger trainer that only evaluates its learner: a run's checkpoint
/// evaluated again where the expert's run is not at hand. Evaluation and validation never ask
/// the expert; every label it is asked for is refused ([`AgentsError::NoExpert`]; a
/// distribution too, through [`Expert::label_distribution`]'s default), so such a trainer
/// cannot take a training step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NoExpert;

impl<E: Privileged> Expert<E> for NoExpert {
    fn label(&mut self, _states: &[(&E, &E::Obs)], _out: &mut [usize]) -> Result<()> {
        Err(AgentsError::NoExpert)
    }
}

/// An MLP actor-critic expert (an A3C expert) on features `X`, labelling with its most likely
/// action.
// Deviation from paper: the paper does not say whether its labels are the expert's sampled
// or most likely actions; we label with the argmax, the expert's best guess, which is also
// what a cross-entropy on hard targets can represent.
#[derive(Clone, Debug)]
pub struct MlpExpert<X> {
    net: MlpActorCritic,
    features: X,
    x: Vec<f32>,
}

impl<X> MlpExpert<X> {
    /// An expert acting with `net` on the features `features` writes.
    pub fn new(net: MlpActorCritic, features: X) -> Self {
        Self { net, features, x: Vec::new() }
    }

    /// The network.
    pub fn net(&self) -> &MlpActorCritic {
        &self.net
    }
}

impl<X> MlpExpert<X> {
    /// The expert's logits in each state (`states.len()` rows of its action count).
    fn logits<E: Privileged>(&mut self, states: &[(&E, &E::Obs)]) -> Result<(&[f32], usize)>
    where
        X: Features<E>,
    {
        let n_actions = self.net.net().config().heads[MlpActorCritic::ACTOR].d_out;
        let Some(&(first, _)) = states.first() else { return Ok((&[], n_actions)) };
        let dim = self.features.dim(first);
        let d_in = self.net.net().config().d_in;
        if dim != d_in {
            return Err(invalid(format!(
                "the expert reads {d_in} features, its feature source writes {dim}"
            )));
        }
        self.x.resize(states.len() * dim, 0.0);
        for (row, (env, obs)) in self.x.chunks_exact_mut(dim).zip(states) {
            self.features.write(env, obs, row);
        }
        let (logits, _) = self.net.act(&self.x, states.len());
        Ok((logits, n_actions))
    }
}

/// The expert's label from its logits: the most likely action.
fn expert_action(logits: &[f32]) -> Result<usize> {
    policy::argmax(logits)
        .ok_or_else(|| AgentsError::Diverged { what: "the expert's logits are not finite".into() })
}

impl<E: Privileged, X: Features<E>> Expert<E> for MlpExpert<X> {
    fn label(&mut self, states: &[(&E, &E::Obs)], out: &mut [usize]) -> Result<()> {
        let (logits, n_actions) = self.logits(states)?;
        for (o, row) in out.iter_mut().zip(logits.chunks_exact(n_actions)) {
            *o = expert_action(row)?;
        }
        Ok(())
    }

    fn label_distribution(
        &mut self,
        states: &[(&E, &E::Obs)],
        out: &mut [usize],
        n_actions: usize,
        probs: &mut [f32],
    ) -> Result<()> {
        let (logits, n) = self.logits(states)?;
        if n != n_actions {
            return Err(invalid(format!("the expert has {n} actions, the learner {n_actions}")));
        }
        for ((o, row), p) in out.iter_mut().zip(logits.chunks_exact(n)).zip(probs.chunks_exact_mut(n)) {
            *o = expert_action(row)?;
            policy::softmax(row, p);
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// The learner: an LSTM policy that reads histories only
// ---------------------------------------------------------------------------------------------

/// What the learner carries through one episode, and how it reads it, are the shared history
/// policy's ([`crate::history_policy`]): the same code acts for DAgger's rollouts, for DRQN
/// and asymmetric A2C's loaded policies, and on the robot.
fn choose(logits: &[f32], greedy: bool, rng: &mut Pcg64) -> Result<usize> {
    history_policy::choose(logits, Choice::Logits, greedy, rng)
        .ok_or_else(|| AgentsError::Diverged { what: "a learner logit is not finite".into() })
}

// ---------------------------------------------------------------------------------------------
// The aggregated dataset
// ---------------------------------------------------------------------------------------------

/// Every decision visited so far: per episode, the learner's history rows (`[len, width]`)
/// and the expert's label at each of them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dataset {
    width: usize,
    steps: Vec<f32>,
    labels: Vec<u32>,
    /// The expert's action distribution at each decision (`n_actions` per label), when the
    /// targets are distributions ([`Targets::Distribution`]); empty otherwise.
    probs: Vec<f32>,
    /// The privileged features of the state at each decision, when the learner predicts them
    /// ([`DaggerConfig::state_prediction`]); empty otherwise.
    privileged: Vec<f32>,
    /// First decision of each episode.
    starts: Vec<usize>,
    /// The episode each decision belongs to.
    owner: Vec<u32>,
}

impl Dataset {
    /// An empty dataset of history rows `width` wide.
    pub fn new(width: usize) -> Self {
        Self { width, ..Self::default() }
    }

    /// Labelled decisions held.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// Episodes held.
    pub fn episodes(&self) -> usize {
        self.starts.len()
    }

    /// Width of a history row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Episode `i`: its history rows `[len, width]` and labels.
    ///
    /// # Panics
    /// If `i >= self.episodes()`.
    pub fn episode(&self, i: usize) -> (&[f32], &[u32]) {
        let start = self.starts[i];
        let end = self.starts.get(i + 1).copied().unwrap_or(self.labels.len());
        (&self.steps[start * self.width..end * self.width], &self.labels[start..end])
    }

    /// Appends an episode: one history row and one label per decision.
    ///
    /// # Panics
    /// If the rows are not `labels.len()` rows of `width`, or the episode is empty.
    pub fn push(&mut self, rows: &[f32], labels: &[u32]) {
        assert!(!labels.is_empty(), "an episode has at least one decision");
        assert_eq!(rows.len(), labels.len() * self.width, "one history row per label");
        let episode = self.starts.len() as u32;
        self.starts.push(self.labels.len());
        self.steps.extend_from_slice(rows);
        self.labels.extend_from_slice(labels);
        self.owner.extend(std::iter::repeat_n(episode, labels.len()));
    }

    /// [`Dataset::push`] with, per decision, the expert's action distribution (`probs`) and
    /// the state's privileged features (`privileged`), each one row per label. A dataset holds
    /// each of them for every episode or for none.
    ///
    /// # Panics
    /// As [`Dataset::push`]; also if a row count is not the label count, or if the dataset
    /// holds episodes with a different set of them.
    pub fn push_with(
        &mut self,
        rows: &[f32],
        labels: &[u32],
        probs: Option<&[f32]>,
        privileged: Option<&[f32]>,
    ) {
        let n = labels.len().max(1);
        for (held, new) in [(&self.probs, probs), (&self.privileged, privileged)] {
            let w = new.map_or(0, |v| v.len() / n);
            assert_eq!(new.map_or(0, <[f32]>::len), w * labels.len(), "one row per label");
            assert_eq!(
                held.len(),
                self.labels.len() * w,
                "a dataset holds an extra for every episode or for none"
            );
        }
        self.push(rows, labels);
        self.probs.extend_from_slice(probs.unwrap_or(&[]));
        self.privileged.extend_from_slice(privileged.unwrap_or(&[]));
    }

    /// The width of a distribution (the action count) if the dataset holds them.
    pub fn distribution_width(&self) -> Option<usize> {
        (!self.probs.is_empty()).then(|| self.probs.len() / self.labels.len())
    }

    /// The width of the privileged features if the dataset holds them.
    pub fn privileged_width(&self) -> Option<usize> {
        (!self.privileged.is_empty()).then(|| self.privileged.len() / self.labels.len())
    }

    /// The distributions of the decisions of [`Dataset::window`]`(mode, u)`, if held.
    ///
    /// # Panics
    /// If the unit is not in the dataset.
    pub fn window_distributions(&self, mode: HistoryLen, u: Unit) -> Option<&[f32]> {
        Some(self.window_of(&self.probs, self.distribution_width()?, mode, u))
    }

    /// The privileged features of the decisions of [`Dataset::window`]`(mode, u)`, if held.
    ///
    /// # Panics
    /// If the unit is not in the dataset.
    pub fn window_privileged(&self, mode: HistoryLen, u: Unit) -> Option<&[f32]> {
        Some(self.window_of(&self.privileged, self.privileged_width()?, mode, u))
    }

    fn window_of<'a>(&self, per_decision: &'a [f32], n: usize, mode: HistoryLen, u: Unit) -> &'a [f32] {
        let first = self.starts[u.episode as usize];
        let end = u.end as usize;
        let start = mode.window().map_or(0, |w| (end + 1).saturating_sub(w));
        &per_decision[(first + start) * n..(first + end + 1) * n]
    }

    /// The minibatch units under `mode`, in order (see [`Unit`]).
    pub fn units(&self, mode: HistoryLen) -> Vec<Unit> {
        let mut out = Vec::new();
        for e in 0..self.episodes() {
            let len = self.episode(e).1.len();
            let first = mode.window().map_or(len, |n| n.min(len));
            out.push(Unit { episode: e as u32, end: (first - 1) as u32 });
            out.extend((first..len).map(|t| Unit { episode: e as u32, end: t as u32 }));
        }
        out
    }

    /// Whether unit `u` is an episode prefix (every decision in it labelled).
    pub fn is_prefix(&self, mode: HistoryLen, u: Unit) -> bool {
        mode.window().is_none_or(|n| (u.end as usize) < n)
    }

    /// Labelled decisions in unit `u`.
    pub fn unit_decisions(&self, mode: HistoryLen, u: Unit) -> usize {
        if self.is_prefix(mode, u) { u.end as usize + 1 } else { 1 }
    }

    /// Unit `u`'s history rows and the labels of the decisions in its window (every one is
    /// trained for a prefix, the last one otherwise).
    ///
    /// # Panics
    /// If the unit is not in the dataset.
    pub fn window(&self, mode: HistoryLen, u: Unit) -> (&[f32], &[u32]) {
        let (rows, labels) = self.episode(u.episode as usize);
        let end = u.end as usize;
        let start = mode.window().map_or(0, |n| (end + 1).saturating_sub(n));
        (&rows[start * self.width..(end + 1) * self.width], &labels[start..=end])
    }

    /// The aggregated dataset a [`Dagger`] checkpoint holds, for a learner with `n_actions`
    /// actions (to study what the learner was trained on; `docs/results/dagger.md`).
    pub fn from_checkpoint(ck: &Checkpoint, n_actions: usize) -> Result<Self> {
        let (shape, steps) = ck.tensor(&format!("{PREFIX}/dataset/steps"))?;
        let [_, width] = shape[..] else {
            return Err(AgentsError::IncompatibleCheckpoint {
                what: format!("dataset steps have shape {shape:?}"),
            });
        };
        let (_, labels) = ck.tensor(&format!("{PREFIX}/dataset/labels"))?;
        let (_, lengths) = ck.tensor(&format!("{PREFIX}/dataset/lengths"))?;
        let mut d = Dataset::from_parts(
            width,
            steps,
            &labels,
            &lengths,
            Self::checkpoint_extra(ck, "probs")?,
            n_actions,
        )?;
        d.set_privileged(Self::checkpoint_extra(ck, "privileged")?)?;
        Ok(d)
    }

    /// The per-decision extra `name` a checkpoint holds (`None` if it has none).
    fn checkpoint_extra(ck: &Checkpoint, name: &str) -> Result<Option<Vec<f32>>> {
        let name = format!("{PREFIX}/dataset/{name}");
        if !ck.tensor_names().any(|n| n == name) {
            return Ok(None);
        }
        Ok(Some(ck.tensor(&name)?.1))
    }

    /// Sets the privileged features of a dataset rebuilt from a checkpoint, refusing a count
    /// that is not a whole row per decision or a value that is not finite.
    fn set_privileged(&mut self, privileged: Option<Vec<f32>>) -> Result<()> {
        let Some(p) = privileged else { return Ok(()) };
        let bad = |what: String| AgentsError::IncompatibleCheckpoint { what };
        if self.labels.is_empty() || p.is_empty() || p.len() % self.labels.len() != 0 {
            return Err(bad(format!(
                "dataset: {} privileged values for {} decisions",
                p.len(),
                self.labels.len()
            )));
        }
        if let Some(v) = p.iter().find(|v| !v.is_finite()) {
            return Err(bad(format!("dataset privileged value {v} is not finite")));
        }
        self.privileged = p;
        Ok(())
    }

    /// Length of each episode, in order.
    fn lengths(&self) -> Vec<usize> {
        (0..self.episodes()).map(|i| self.episode(i).1.len()).collect()
    }

    /// Rebuilds a dataset from its checkpoint form, refusing anything inconsistent.
    fn from_parts(
        width: usize,
        steps: Vec<f32>,
        labels: &[f32],
        lengths: &[f32],
        probs: Option<Vec<f32>>,
        n_actions: usize,
    ) -> Result<Self> {
        let bad = |what: String| AgentsError::IncompatibleCheckpoint { what };
        let as_int = |v: f32, below: f32| -> Result<u32> {
            if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v < below {
                Ok(v as u32)
            } else {
                Err(bad(format!("dataset value {v} is not an integer below {below}")))
            }
        };
        if steps.len() != labels.len() * width {
            return Err(bad(format!(
                "dataset: {} history values for {} labels of width {width}",
                steps.len(),
                labels.len()
            )));
        }
        let mut d = Dataset::new(width);
        d.steps = steps;
        d.labels = labels.iter().map(|&v| as_int(v, n_actions as f32)).collect::<Result<_>>()?;
        if let Some(p) = probs {
            if p.len() != d.labels.len() * n_actions {
                return Err(bad(format!(
                    "dataset: {} probabilities for {} labels of {n_actions} actions",
                    p.len(),
                    d.labels.len()
                )));
            }
            if let Some(v) = p.iter().find(|v| !(v.is_finite() && (0.0..=1.0).contains(*v))) {
                return Err(bad(format!("dataset probability {v} is not in [0, 1]")));
            }
            d.probs = p;
        }
        let mut start = 0usize;
        for (i, &len) in lengths.iter().enumerate() {
            let len = as_int(len, 16_777_216.0)? as usize;
            if len == 0 {
                return Err(bad(format!("dataset episode {i} is empty")));
            }
            d.starts.push(start);
            d.owner.extend(std::iter::repeat_n(i as u32, len));
            start += len;
        }
        if start != d.labels.len() {
            return Err(bad(format!(
                "dataset episodes hold {start} decisions, the labels {}",
                d.labels.len()
            )));
        }
        Ok(d)
    }
}

// ---------------------------------------------------------------------------------------------
// Training: cross-entropy on the expert's labels
// ---------------------------------------------------------------------------------------------

/// One sequence of a minibatch: the history window that ends at decision `end` of episode
/// `episode`. A window that starts at the episode's first step is an episode prefix, and
/// every decision in it is trained (the learner's view at each of them is exactly that
/// prefix, cut where the decision is); a window that starts later trains its last decision
/// only (the earlier decisions in it were seen through other windows).
///
/// With [`HistoryLen::Window`]`(n)` an episode of `L` decisions gives one prefix unit (its
/// first `min(L, n)` decisions) and one unit per later decision; with [`HistoryLen::Full`] it
/// is one prefix unit. Either way every decision is trained by exactly one unit, and a prefix
/// costs one forward-backward pass for up to `n` labels instead of `n` windows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Unit {
    /// The episode.
    pub episode: u32,
    /// The last decision of the window.
    pub end: u32,
}

/// Reusable buffers of [`bc_update`].
#[derive(Debug, Default)]
pub struct BcScratch {
    x: Vec<f32>,
    masks: Vec<f32>,
    targets: Vec<usize>,
    weights: Vec<f32>,
    soft: Vec<f32>,
    state: Vec<f32>,
    grads: Vec<f32>,
}

/// What one [`bc_update`] measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BcStats {
    /// Mean cross-entropy over the minibatch's trained decisions.
    pub loss: f32,
    /// Fraction of them whose most likely action is the label.
    pub accuracy: f32,
    /// Gradient norm before clipping.
    pub grad_norm: f32,
    /// Trained decisions in the minibatch.
    pub decisions: usize,
}

/// Writes the per-decision rows `extra` (of `n` values each) of every unit's window into
/// `out`, laid out as the head rows of the pass: every step of the padded windows
/// (`prefixes`, padded rows zero) or the last step of each.
fn extra_rows(extra: &[&[f32]], n: usize, steps: usize, prefixes: bool, out: &mut Vec<f32>) {
    out.clear();
    if prefixes {
        let b = extra.len();
        out.resize(steps * b * n, 0.0);
        for (bi, q) in extra.iter().enumerate() {
            let len = q.len() / n;
            let first = steps - len;
            for t in 0..len {
                let row = (first + t) * b + bi;
                out[row * n..(row + 1) * n].copy_from_slice(&q[t * n..(t + 1) * n]);
            }
        }
    } else {
        out.extend(extra.iter().flat_map(|q| &q[q.len() - n..]));
    }
}

/// The loss of one group of units (all prefixes, or all later windows) with its gradient
/// left fresh in the learner's gradient buffer: the cross-entropy to the expert's labels or
/// distributions, plus `state_weight` times the state head's squared error when the dataset
/// holds privileged features. Returns the statistics and the number of trained decisions.
fn group_loss(
    learner: &mut LstmPolicy,
    mode: HistoryLen,
    dataset: &Dataset,
    units: &[Unit],
    prefixes: bool,
    state_weight: f32,
    s: &mut BcScratch,
) -> (CeStats, usize) {
    let width = dataset.width();
    let windows: Vec<(&[f32], &[u32])> = units.iter().map(|&u| dataset.window(mode, u)).collect();
    let steps = windows.iter().map(|(_, l)| l.len()).max().unwrap_or(1);
    let b = windows.len();
    let rows: Vec<&[f32]> = windows.iter().map(|(r, _)| *r).collect();
    s.x.resize(steps * b * width, 0.0);
    s.masks.resize(steps * b, 0.0);
    let padded = write_batch(&rows, width, steps, &mut s.x, &mut s.masks);
    let input = SeqInput { x: &s.x, steps, batch: b, init: None, masks: padded.then_some(&s.masks[..]) };
    s.targets.clear();
    let decisions = if prefixes {
        // Every real step is a trained decision; left-padded rows carry weight 0 (and any
        // valid target).
        s.targets.resize(steps * b, 0);
        s.weights.clear();
        s.weights.resize(steps * b, 0.0);
        let mut decisions = 0;
        for (bi, (_, labels)) in windows.iter().enumerate() {
            let first = steps - labels.len();
            for (t, &y) in labels.iter().enumerate() {
                s.targets[(first + t) * b + bi] = y as usize;
                s.weights[(first + t) * b + bi] = 1.0;
            }
            decisions += labels.len();
        }
        decisions
    } else {
        s.targets.extend(windows.iter().map(|(_, l)| l[l.len() - 1] as usize));
        b
    };
    if let Some(n) = dataset.distribution_width() {
        let q: Vec<&[f32]> =
            units.iter().map(|&u| dataset.window_distributions(mode, u).unwrap_or(&[])).collect();
        extra_rows(&q, n, steps, prefixes, &mut s.soft);
    }
    let predict = dataset.privileged_width().filter(|_| state_weight > 0.0);
    if let Some(n) = predict {
        let p: Vec<&[f32]> =
            units.iter().map(|&u| dataset.window_privileged(mode, u).unwrap_or(&[])).collect();
        extra_rows(&p, n, steps, prefixes, &mut s.state);
    }
    let targets = BcTargets {
        labels: &s.targets,
        probs: dataset.distribution_width().map(|_| &s.soft[..]),
        weights: prefixes.then_some(&s.weights[..]),
        state: predict.map(|_| (&s.state[..], state_weight)),
    };
    let rows = if prefixes { HeadRows::All } else { HeadRows::Last };
    let (stats, _) = learner.bc_loss_and_grad_with(&input, rows, targets);
    (stats, decisions)
}

/// One cross-entropy update of the learner on the minibatch `units` (see [`Unit`]): the
/// mean over every trained decision, clipped to `max_grad_norm` (0: no clip) and applied with
/// `adam`. (It trains no state head; [`Dagger`] adds that loss when its config asks.)
///
/// # Panics
/// If `units` is empty or holds a unit the dataset does not have.
pub fn bc_update(
    learner: &mut LstmPolicy,
    adam: &mut Adam,
    max_grad_norm: f32,
    mode: HistoryLen,
    dataset: &Dataset,
    units: &[Unit],
    scratch: &mut BcScratch,
) -> Result<BcStats> {
    bc_step(learner, adam, max_grad_norm, mode, dataset, units, 0.0, scratch, None)
}

/// [`bc_update`], lapping `clock` after the passes ([`Phase::Update`]) and after the
/// optimiser step ([`Phase::Optim`]).
#[allow(clippy::too_many_arguments)]
fn bc_step(
    learner: &mut LstmPolicy,
    adam: &mut Adam,
    max_grad_norm: f32,
    mode: HistoryLen,
    dataset: &Dataset,
    units: &[Unit],
    state_weight: f32,
    scratch: &mut BcScratch,
    mut clock: Option<&mut PhaseClock>,
) -> Result<BcStats> {
    assert!(!units.is_empty(), "a minibatch needs at least one unit");
    let (prefixes, later): (Vec<Unit>, Vec<Unit>) = units.iter().partition(|&&u| dataset.is_prefix(mode, u));
    // Prefixes put the head on every step, later windows on their last step only: two passes,
    // whose mean gradients are combined with the weights of their decision counts (the
    // gradient of the mean over all trained decisions).
    let mut parts = Vec::with_capacity(2);
    if !prefixes.is_empty() {
        parts.push(group_loss(learner, mode, dataset, &prefixes, true, state_weight, scratch));
        if !later.is_empty() {
            scratch.grads.clear();
            scratch.grads.extend_from_slice(learner.net().grads().as_slice());
        }
    }
    if !later.is_empty() {
        parts.push(group_loss(learner, mode, dataset, &later, false, state_weight, scratch));
    }
    let decisions: usize = parts.iter().map(|p| p.1).sum();
    let total = decisions as f64;
    if let [(_, n0), (_, n1)] = parts[..] {
        let (w0, w1) = ((n0 as f64 / total) as f32, (n1 as f64 / total) as f32);
        for (g, &g0) in learner.net_mut().grads_mut().as_mut_slice().iter_mut().zip(&scratch.grads) {
            *g = w0 * g0 + w1 * *g;
        }
    }
    let mean = |f: fn(&CeStats) -> f32| {
        (parts.iter().map(|(st, n)| f64::from(f(st)) * *n as f64).sum::<f64>() / total) as f32
    };
    let (loss, accuracy) = (mean(|st| st.loss), mean(|st| st.accuracy));
    if !loss.is_finite() {
        return Err(AgentsError::Diverged { what: format!("the DAgger loss is {loss}") });
    }
    if let Some(c) = clock.as_deref_mut() {
        c.lap(Phase::Update);
    }
    let net = learner.net_mut();
    let clip = if max_grad_norm > 0.0 { max_grad_norm } else { f32::INFINITY };
    let (grad_norm, coef) = clip_coefficient(&[net.grads()], clip);
    let (params, grads) = net.params_and_grads();
    adam.step_scaled(params, grads, coef);
    if let Some(c) = clock {
        c.lap(Phase::Optim);
    }
    Ok(BcStats { loss, accuracy, grad_norm, decisions })
}

/// The fraction of `dataset`'s decisions at which `learner`, reading each through its history
/// under `mode` (the unit that trains it, [`Unit`]), puts its largest logit on the label: the
/// label accuracy, for comparing what a window and a carried state can fit on the same data.
pub fn dataset_accuracy(learner: &mut LstmPolicy, mode: HistoryLen, dataset: &Dataset) -> f64 {
    let width = dataset.width();
    let n_actions = learner.net().config().heads[0].d_out;
    let units = dataset.units(mode);
    let (mut right, mut total) = (0u64, 0u64);
    let (mut x, mut masks) = (Vec::new(), Vec::new());
    for chunk in units.chunks(64) {
        for prefixes in [true, false] {
            let group: Vec<Unit> =
                chunk.iter().copied().filter(|&u| dataset.is_prefix(mode, u) == prefixes).collect();
            if group.is_empty() {
                continue;
            }
            let windows: Vec<(&[f32], &[u32])> = group.iter().map(|&u| dataset.window(mode, u)).collect();
            let steps = windows.iter().map(|(_, l)| l.len()).max().unwrap_or(1);
            let b = windows.len();
            let rows: Vec<&[f32]> = windows.iter().map(|(r, _)| *r).collect();
            x.resize(steps * b * width, 0.0);
            masks.resize(steps * b, 0.0);
            let padded = write_batch(&rows, width, steps, &mut x, &mut masks);
            let input = SeqInput { x: &x, steps, batch: b, init: None, masks: padded.then_some(&masks[..]) };
            let head = if prefixes { HeadRows::All } else { HeadRows::Last };
            let logits = learner.logits(&input, head);
            for (bi, (_, labels)) in windows.iter().enumerate() {
                let scored: Vec<(usize, u32)> = if prefixes {
                    let first = steps - labels.len();
                    labels.iter().enumerate().map(|(t, &y)| ((first + t) * b + bi, y)).collect()
                } else {
                    vec![(bi, labels[labels.len() - 1])]
                };
                for (row, y) in scored {
                    let z = &logits[row * n_actions..(row + 1) * n_actions];
                    right += u64::from(policy::argmax(z) == Some(y as usize));
                    total += 1;
                }
            }
        }
    }
    if total == 0 { f64::NAN } else { right as f64 / total as f64 }
}

// ---------------------------------------------------------------------------------------------
// One iteration's rollouts
// ---------------------------------------------------------------------------------------------

/// What one episode of an iteration's rollout did, for logs and tests.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRecord {
    /// The seed the episode was reset with.
    pub seed: u64,
    /// The executed actions.
    pub actions: Vec<usize>,
    /// The expert's label at each decision.
    pub labels: Vec<usize>,
    /// Whether the expert chose the executed action (else the learner did).
    pub expert_acted: Vec<bool>,
    /// The learner's logits at each decision where they were computed (every decision with
    /// [`HistoryLen::Full`], the learner-controlled ones with a window), `None` elsewhere.
    pub learner_logits: Vec<Option<Vec<f32>>>,
    /// The undiscounted return.
    pub ret: f32,
    /// Whether the episode reached a terminal state (else it was truncated).
    pub terminated: bool,
}

impl EpisodeRecord {
    /// Whether the episode counts as a success (terminated with a positive return, the rule
    /// of [`EvalStats`]).
    pub fn success(&self) -> bool {
        self.terminated && self.ret > 0.0
    }
}

// ---------------------------------------------------------------------------------------------
// The trainer
// ---------------------------------------------------------------------------------------------

/// The metric names of [`Dagger`], in [`Trainer::take_metrics`] order.
pub const METRICS: [&str; 14] = [
    "losses/bc",
    "losses/grad_norm",
    "charts/bc_accuracy",
    "charts/beta",
    "charts/expert_fraction",
    "charts/learner_agreement",
    "charts/train_success",
    "charts/train_episode_length",
    "charts/dataset_steps",
    "charts/iterations",
    "charts/updates",
    "charts/epochs",
    "charts/validation_success",
    "charts/best_iteration",
];

/// Sums over the updates and rollout steps since the last [`Trainer::take_metrics`].
#[derive(Clone, Copy, Debug, Default)]
struct Sums {
    updates: u64,
    loss: f64,
    accuracy: f64,
    grad_norm: f64,
    samples: u64,
    steps: u64,
    expert_steps: u64,
    learner_steps: u64,
    learner_agree: u64,
    episodes: u64,
    successes: u64,
    lengths: u64,
}

/// The prefix of DAgger's tensors and counters in a checkpoint.
pub const PREFIX: &str = "dagger";

/// DAgger over environments `E` with the expert `X`.
pub struct Dagger<E: Privileged, X: Expert<E>> {
    config: DaggerConfig,
    root: u64,
    make_env: EnvFactory<E>,
    expert: X,
    envs: Vec<E>,
    obs_dim: usize,
    n_actions: usize,
    max_steps: usize,
    learner: LstmPolicy,
    adam: Adam,
    dataset: Dataset,
    iteration: u64,
    env_steps: u64,
    updates: u64,
    explore_rng: Pcg64,
    act_rng: Pcg64,
    batch_rng: Pcg64,
    last_beta: f64,
    /// Validation success of the newest iterate (NaN before the first validation or with
    /// validation off).
    last_validation: f64,
    /// The best iterate on validation so far, kept at the iterations completed then.
    best: Option<Kept<LstmPolicy>>,
    sums: Sums,
    scratch: HistoryScratch,
    bc_scratch: BcScratch,
    clock: PhaseClock,
    perm: Vec<usize>,
}

impl<E: Privileged, X: Expert<E>> std::fmt::Debug for Dagger<E, X> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dagger")
            .field("config", &self.config)
            .field("root", &self.root)
            .field("iteration", &self.iteration)
            .field("env_steps", &self.env_steps)
            .field("dataset", &self.dataset.len())
            .finish_non_exhaustive()
    }
}

impl<E, X> Dagger<E, X>
where
    E: Privileged + Send,
    E::Obs: Send,
    X: Expert<E>,
{
    /// A fresh run: the learner initialised from `seed::rng(root, &[INIT])`, an empty dataset.
    pub fn new(config: DaggerConfig, root: u64, make_env: EnvFactory<E>, expert: X) -> Result<Self> {
        config.validate()?;
        let envs: Vec<E> = (0..config.episodes_per_iter).map(|_| make_env()).collect();
        let spec = envs[0].spec();
        if spec.obs_dim == 0 || spec.n_actions == 0 {
            return Err(invalid(format!(
                "the environment has {} features and {} actions",
                spec.obs_dim, spec.n_actions
            )));
        }
        let shape = config.shape(spec.obs_dim, spec.n_actions);
        let mut init = seed::rng(root, &[seed::streams::INIT]);
        let learner = if config.state_prediction > 0.0 {
            LstmPolicy::with_state_head(&shape, envs[0].privileged_dim(), &mut init, Backend::Auto)?
        } else {
            LstmPolicy::new(&shape, &mut init, Backend::Auto)?
        };
        let adam = Adam::new(
            AdamConfig { lr: config.lr, ..AdamConfig::default() },
            learner.net().params().as_slice().len(),
        )?;
        Ok(Self {
            dataset: Dataset::new(step_width(spec.obs_dim, spec.n_actions)),
            config,
            root,
            make_env,
            expert,
            envs,
            obs_dim: spec.obs_dim,
            n_actions: spec.n_actions,
            max_steps: spec.max_steps,
            learner,
            adam,
            iteration: 0,
            env_steps: 0,
            updates: 0,
            explore_rng: seed::rng(root, &[seed::streams::EXPLORE]),
            act_rng: seed::rng(root, &[seed::streams::ACT]),
            batch_rng: seed::rng(root, &[seed::streams::BATCH]),
            last_beta: f64::NAN,
            last_validation: f64::NAN,
            best: None,
            sums: Sums::default(),
            scratch: HistoryScratch::default(),
            bc_scratch: BcScratch::default(),
            clock: PhaseClock::default(),
            perm: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DaggerConfig {
        &self.config
    }

    /// The expert.
    pub fn expert(&self) -> &X {
        &self.expert
    }

    /// The learner: the newest iterate, the one training continues from.
    pub fn learner(&self) -> &LstmPolicy {
        &self.learner
    }

    /// The policy the run returns: the best iterate on validation so far, or the newest
    /// iterate with validation off or before the first validation.
    pub fn policy(&self) -> &LstmPolicy {
        self.best.as_ref().map_or(&self.learner, |b| &b.net)
    }

    /// The iterations that had completed when [`Dagger::policy`] was trained (`None` if it is
    /// the newest iterate because nothing was validated).
    pub fn best_iteration(&self) -> Option<u64> {
        self.best.as_ref().map(|b| b.at)
    }

    /// The seed validation episodes start from ([`crate::trainer::validation_seed`] of the
    /// run's root seed).
    pub fn validation_seed(&self) -> u64 {
        crate::trainer::validation_seed(self.root)
    }

    /// The aggregated dataset.
    pub fn dataset(&self) -> &Dataset {
        &self.dataset
    }

    /// Iterations completed.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// The seed of episode `j` of iteration `i`.
    pub fn episode_seed(&self, i: u64, j: usize) -> u64 {
        seed::derive(self.root, &[seed::streams::ENV, i, j as u64])
    }

    /// One DAgger iteration: the rollouts of the mixture with this iteration's β, aggregation
    /// into the dataset, then training on the whole dataset. Returns what each episode did.
    pub fn iterate(&mut self) -> Result<Vec<EpisodeRecord>> {
        let beta = self.config.beta.beta(self.iteration);
        let records = self.collect(beta)?;
        self.train_on_dataset()?;
        self.last_beta = beta;
        self.iteration += 1;
        self.validate()?;
        Ok(records)
    }

    /// Plays the validation episodes with the newest iterate and keeps it if it is the best so
    /// far (ties go to the newer iterate, trained on more of the learner's own states).
    fn validate(&mut self) -> Result<()> {
        let episodes = self.config.validation_episodes;
        if episodes == 0 {
            return Ok(());
        }
        let seed = self.validation_seed();
        let mode = self.config.history;
        let greedy = self.config.validation_greedy;
        let stats = evaluate_learner(&mut self.learner, mode, &*self.make_env, episodes, seed, greedy)?;
        self.clock.lap(Phase::Eval);
        self.last_validation = stats.success_rate;
        Kept::offer(&mut self.best, &self.learner, self.iteration, stats.successes, |kept, new| {
            kept.net_mut().params_mut().copy_from(new.net().params())
        });
        Ok(())
    }

    /// Plays this iteration's episodes with the mixture `β·expert + (1 − β)·learner`,
    /// labelling every visited state with the expert's action, and appends them to the
    /// dataset.
    fn collect(&mut self, beta: f64) -> Result<Vec<EpisodeRecord>> {
        let n = self.config.episodes_per_iter;
        let (obs_dim, n_actions, hidden) = (self.obs_dim, self.n_actions, self.config.hidden);
        let mode = self.config.history;
        let mut feats = vec![0.0f32; obs_dim];
        let mut obs: Vec<E::Obs> = Vec::with_capacity(n);
        let mut memories: Vec<HistoryMemory> = Vec::with_capacity(n);
        let mut records: Vec<EpisodeRecord> = Vec::with_capacity(n);
        for j in 0..n {
            let seed = self.episode_seed(self.iteration, j);
            let o = self.envs[j].reset(Some(seed)).map_err(AgentsError::env)?;
            o.write_features(&mut feats);
            memories.push(HistoryMemory::new(&feats, n_actions, hidden, self.max_steps + 1));
            obs.push(o);
            records.push(EpisodeRecord {
                seed,
                actions: Vec::new(),
                labels: Vec::new(),
                expert_acted: Vec::new(),
                learner_logits: Vec::new(),
                ret: 0.0,
                terminated: false,
            });
        }
        let mut active: Vec<usize> = (0..n).collect();
        let mut labels = Vec::with_capacity(n);
        let mut expert_acts = Vec::with_capacity(n);
        let mut learner_rows = Vec::with_capacity(n);
        let mut finished = vec![false; n];
        let soft = self.config.targets == Targets::Distribution;
        let mut probs: Vec<f32> = Vec::new();
        let mut episode_probs: Vec<Vec<f32>> = vec![Vec::new(); n];
        let predict_state = self.config.state_prediction > 0.0;
        let mut episode_privileged: Vec<Vec<f32>> = vec![Vec::new(); n];
        while !active.is_empty() {
            // The expert labels the state every running episode is in.
            let states: Vec<(&E, &E::Obs)> = active.iter().map(|&j| (&self.envs[j], &obs[j])).collect();
            labels.clear();
            labels.resize(active.len(), 0);
            self.clock.lap(Phase::Env);
            if soft {
                probs.clear();
                probs.resize(active.len() * n_actions, 0.0);
                self.expert.label_distribution(&states, &mut labels, n_actions, &mut probs)?;
                for (k, &j) in active.iter().enumerate() {
                    episode_probs[j].extend_from_slice(&probs[k * n_actions..(k + 1) * n_actions]);
                }
            } else {
                self.expert.label(&states, &mut labels)?;
            }
            if predict_state {
                for &j in &active {
                    let env = &self.envs[j];
                    let at = episode_privileged[j].len();
                    episode_privileged[j].resize(at + env.privileged_dim(), 0.0);
                    env.write_privileged(&mut episode_privileged[j][at..]);
                }
            }
            drop(states);
            // The mixture's coin, one per running episode and step.
            expert_acts.clear();
            expert_acts.extend(active.iter().map(|_| seed::unit_f64(&mut self.explore_rng) < beta));
            // The learner decides where it acts; with a carried state it must also read every
            // step the expert controls, so that its state is the one it would have alone.
            learner_rows.clear();
            learner_rows.extend((0..active.len()).filter(|&k| !expert_acts[k] || mode == HistoryLen::Full));
            let logits = {
                let mut selected = vec![false; n];
                for &k in &learner_rows {
                    selected[active[k]] = true;
                }
                let mut rows: Vec<&mut HistoryMemory> =
                    memories.iter_mut().enumerate().filter(|(j, _)| selected[*j]).map(|(_, m)| m).collect();
                // `rows` is in episode order, as is `learner_rows` (active is sorted).
                history_policy::head_outputs(self.learner.net_mut(), mode, &mut rows, &mut self.scratch)
                    .to_vec()
            };
            self.clock.lap(Phase::Act);
            let mut next_learner = 0usize;
            for (k, &j) in active.iter().enumerate() {
                let row_logits = if learner_rows.get(next_learner) == Some(&k) {
                    next_learner += 1;
                    Some(&logits[(next_learner - 1) * n_actions..next_learner * n_actions])
                } else {
                    None
                };
                let action = if expert_acts[k] {
                    labels[k]
                } else {
                    let z = row_logits
                        .ok_or_else(|| invalid("internal: no learner logits for a learner step"))?;
                    let a = choose(z, self.config.rollout_greedy, &mut self.act_rng)?;
                    self.sums.learner_steps += 1;
                    self.sums.learner_agree += u64::from(a == labels[k]);
                    a
                };
                self.sums.expert_steps += u64::from(expert_acts[k]);
                let rec = &mut records[j];
                rec.actions.push(action);
                rec.labels.push(labels[k]);
                rec.expert_acted.push(expert_acts[k]);
                rec.learner_logits.push(row_logits.map(<[f32]>::to_vec));
                let step = self.envs[j].step(action).map_err(AgentsError::env)?;
                rec.ret += step.reward;
                let cut = self.config.rollout_steps.is_some_and(|n| rec.labels.len() >= n);
                if !step.done() && !cut {
                    step.obs.write_features(&mut feats);
                    memories[j].push(action, &feats);
                    obs[j] = step.obs;
                } else {
                    rec.terminated = step.terminated;
                    finished[j] = true;
                    let len = rec.labels.len();
                    let rows = &memories[j].history().steps()[..len * self.dataset.width()];
                    let labels: Vec<u32> = rec.labels.iter().map(|&a| a as u32).collect();
                    let probs = soft.then_some(&episode_probs[j][..]);
                    let privileged = predict_state.then_some(&episode_privileged[j][..]);
                    self.dataset.push_with(rows, &labels, probs, privileged);
                    self.sums.episodes += 1;
                    self.sums.successes += u64::from(rec.success());
                    self.sums.lengths += len as u64;
                }
            }
            self.sums.steps += active.len() as u64;
            self.env_steps += active.len() as u64;
            active.retain(|&j| !finished[j]);
        }
        self.clock.lap(Phase::Env);
        Ok(records)
    }

    /// Trains the learner on the whole dataset for [`DaggerConfig::updates_for`] minibatches.
    fn train_on_dataset(&mut self) -> Result<()> {
        let updates = self.config.updates_for(self.dataset.len());
        // A function of the steps so far only, so a resumed run sets the same rate.
        self.adam.set_learning_rate(self.config.lr_at(self.env_steps));
        let mode = self.config.history;
        // A fresh permutation of the units each iteration, reshuffled when exhausted.
        let units = self.dataset.units(mode);
        self.perm.clear();
        self.perm.extend(0..units.len());
        shuffle(&mut self.perm, &mut self.batch_rng);
        let mut cursor = 0usize;
        let mut batch = Vec::new();
        for _ in 0..updates {
            batch.clear();
            let mut decisions = 0usize;
            while decisions < self.config.batch_size && batch.len() < units.len() {
                if cursor == units.len() {
                    shuffle(&mut self.perm, &mut self.batch_rng);
                    cursor = 0;
                }
                let u = units[self.perm[cursor]];
                cursor += 1;
                decisions += self.dataset.unit_decisions(mode, u);
                batch.push(u);
            }
            self.clock.lap(Phase::Update);
            let stats = bc_step(
                &mut self.learner,
                &mut self.adam,
                self.config.max_grad_norm,
                mode,
                &self.dataset,
                &batch,
                self.config.state_prediction,
                &mut self.bc_scratch,
                Some(&mut self.clock),
            )?;
            self.updates += 1;
            let s = &mut self.sums;
            s.updates += 1;
            s.loss += f64::from(stats.loss);
            s.accuracy += f64::from(stats.accuracy);
            s.grad_norm += f64::from(stats.grad_norm);
            s.samples += stats.decisions as u64;
        }
        Ok(())
    }
}

/// Fisher–Yates with [`seed::below`] (depends only on the stream's `next_u64`).
fn shuffle(v: &mut [usize], rng: &mut Pcg64) {
    for i in (1..v.len()).rev() {
        let j = seed::below(rng, (i + 1) as u64) as usize;
        v.swap(i, j);
    }
}

// ---------------------------------------------------------------------------------------------
// Evaluation: the learner alone
// ---------------------------------------------------------------------------------------------

/// Plays evaluation episodes with the learner alone, on any environment (it needs no
/// privileged information: the real robot would do), reading the same [`HistoryMemory`]
/// inputs as in training; the seeding rule is [`Trainer::evaluate`]'s.
pub fn evaluate_learner<E: Env>(
    learner: &mut LstmPolicy,
    mode: HistoryLen,
    make_env: &dyn Fn() -> E,
    episodes: u64,
    seed: u64,
    greedy: bool,
) -> Result<EvalStats> {
    let n_actions = learner.net().config().heads[0].d_out;
    let hidden = learner.net().config().hidden;
    // Keyed by episode, not by row: rows are reordered when the batch shrinks at the end.
    // The value is the memory and the action just chosen (pushed with the next observation).
    let mut memories: HashMap<u64, (HistoryMemory, usize)> = HashMap::new();
    let mut scratch = HistoryScratch::default();
    let mut feats = Vec::new();
    evaluate_batched(make_env, episodes, seed, 64, |batch, out| {
        let rows = batch.envs.len();
        let spec = batch.envs[0].spec();
        feats.resize(spec.obs_dim, 0.0);
        let mut current: Vec<(u64, HistoryMemory)> = Vec::with_capacity(rows);
        for j in 0..rows {
            batch.obs[j].write_features(&mut feats);
            let id = batch.episode[j];
            let memory = if batch.first_step[j] {
                HistoryMemory::new(&feats, n_actions, hidden, spec.max_steps + 1)
            } else {
                let (mut m, last) = memories
                    .remove(&id)
                    .ok_or_else(|| invalid(format!("internal: evaluation episode {id} lost its memory")))?;
                m.push(last, &feats);
                m
            };
            current.push((id, memory));
        }
        // Whatever is left belongs to episodes that ended.
        memories.clear();
        let mut refs: Vec<&mut HistoryMemory> = current.iter_mut().map(|(_, m)| m).collect();
        let logits = history_policy::head_outputs(learner.net_mut(), mode, &mut refs, &mut scratch);
        for (j, o) in out.iter_mut().enumerate() {
            *o = choose(&logits[j * n_actions..(j + 1) * n_actions], greedy, &mut batch.rngs[j])?;
        }
        for ((id, m), &a) in current.into_iter().zip(out.iter()) {
            memories.insert(id, (m, a));
        }
        Ok(())
    })
}

impl<E, X> Trainer for Dagger<E, X>
where
    E: Privileged + Send,
    E::Obs: Send,
    X: Expert<E>,
{
    fn threads(&self) -> usize {
        1
    }

    fn env_steps(&self) -> u64 {
        self.env_steps
    }

    fn train_until(&mut self, target: u64, progress: &mut dyn FnMut(u64)) -> Result<()> {
        self.clock.start();
        while self.env_steps < target {
            self.iterate()?;
            progress(self.env_steps);
        }
        Ok(())
    }

    fn phase_times(&self) -> PhaseTimes {
        self.clock.times()
    }

    /// Evaluates the policy the run returns ([`Dagger::policy`]).
    fn evaluate(&mut self, episodes: u64, seed: u64, greedy: bool) -> Result<EvalStats> {
        let policy = self.best.as_mut().map_or(&mut self.learner, |b| &mut b.net);
        evaluate_learner(policy, self.config.history, &*self.make_env, episodes, seed, greedy)
    }

    fn metric_names(&self) -> Vec<String> {
        METRICS.iter().map(|s| s.to_string()).collect()
    }

    fn take_metrics(&mut self) -> Vec<f64> {
        let s = std::mem::take(&mut self.sums);
        let ratio = |a: f64, b: u64| if b > 0 { a / b as f64 } else { f64::NAN };
        vec![
            ratio(s.loss, s.updates),
            ratio(s.grad_norm, s.updates),
            ratio(s.accuracy, s.updates),
            self.last_beta,
            ratio(s.expert_steps as f64, s.steps),
            ratio(s.learner_agree as f64, s.learner_steps),
            ratio(s.successes as f64, s.episodes),
            ratio(s.lengths as f64, s.episodes),
            self.dataset.len() as f64,
            self.iteration as f64,
            s.updates as f64,
            ratio(s.samples as f64, self.dataset.len() as u64),
            self.last_validation,
            self.best.as_ref().map_or(f64::NAN, |b| b.at as f64),
        ]
    }

    fn checkpoint(&self) -> Result<Checkpoint> {
        let mut ck = Checkpoint::new();
        ck.manifest.config = serde_json::to_value(&self.config)?;
        let params = self.learner.net().params();
        // `learner` is the policy the run returns, what a policy loader reads; with a best
        // iterate kept, the newest one (which training continues from) is `iterate`.
        ck.put_params(&format!("{PREFIX}/learner"), self.policy().net().params());
        if let Some(b) = &self.best {
            ck.put_params(&format!("{PREFIX}/iterate"), params);
            ck.manifest.counters.insert(format!("{PREFIX}/best/iteration"), b.at);
            ck.manifest.counters.insert(format!("{PREFIX}/best/successes"), b.successes);
        }
        ck.put_optimizer(&format!("{PREFIX}/adam"), &self.adam, params);
        // The dataset itself (a few MB at this domain's budgets, see docs/algorithms/dagger.md):
        // rebuilding it by replay would need the expert to relabel every state.
        let d = &self.dataset;
        ck.put_tensor(&format!("{PREFIX}/dataset/steps"), &[d.len(), d.width()], &d.steps);
        let labels: Vec<f32> = d.labels.iter().map(|&y| y as f32).collect();
        ck.put_tensor(&format!("{PREFIX}/dataset/labels"), &[labels.len()], &labels);
        let lengths: Vec<f32> = d.lengths().iter().map(|&l| l as f32).collect();
        ck.put_tensor(&format!("{PREFIX}/dataset/lengths"), &[lengths.len()], &lengths);
        if let Some(n) = d.distribution_width() {
            ck.put_tensor(&format!("{PREFIX}/dataset/probs"), &[d.len(), n], &d.probs);
        }
        if let Some(n) = d.privileged_width() {
            ck.put_tensor(&format!("{PREFIX}/dataset/privileged"), &[d.len(), n], &d.privileged);
        }
        let c = &mut ck.manifest.counters;
        c.insert("env_steps".into(), self.env_steps);
        c.insert(format!("{PREFIX}/iteration"), self.iteration);
        c.insert(format!("{PREFIX}/updates"), self.updates);
        c.insert(format!("{PREFIX}/root_seed"), self.root);
        c.insert(format!("{PREFIX}/width"), d.width() as u64);
        ck.put_rng(&format!("{PREFIX}/explore"), &self.explore_rng);
        ck.put_rng(&format!("{PREFIX}/act"), &self.act_rng);
        ck.put_rng(&format!("{PREFIX}/batch"), &self.batch_rng);
        Ok(ck)
    }

    fn restore(&mut self, ck: &Checkpoint) -> Result<()> {
        let counter = |name: String| -> Result<u64> {
            ck.manifest.counters.get(&name).copied().ok_or_else(|| AgentsError::IncompatibleCheckpoint {
                what: format!("counter {name} is missing"),
            })
        };
        let root = counter(format!("{PREFIX}/root_seed"))?;
        if root != self.root {
            return Err(AgentsError::IncompatibleCheckpoint {
                what: format!("saved by a run with seed {root}, this run has seed {}", self.root),
            });
        }
        let width = counter(format!("{PREFIX}/width"))?;
        if width != self.dataset.width() as u64 {
            return Err(AgentsError::IncompatibleCheckpoint {
                what: format!("history rows are {width} wide there, {} here", self.dataset.width()),
            });
        }
        // Read everything before changing anything, so that a refused checkpoint leaves the
        // trainer as it was.
        let mut params = self.learner.net().params().clone();
        let best_iteration = ck.manifest.counters.get(&format!("{PREFIX}/best/iteration")).copied();
        let best = match best_iteration {
            Some(iteration) => {
                let mut learner = self.learner.clone();
                ck.load_params(&format!("{PREFIX}/learner"), learner.net_mut().params_mut())?;
                ck.load_params(&format!("{PREFIX}/iterate"), &mut params)?;
                let successes = counter(format!("{PREFIX}/best/successes"))?;
                Some(Kept { net: learner, at: iteration, successes })
            }
            None => {
                ck.load_params(&format!("{PREFIX}/learner"), &mut params)?;
                None
            }
        };
        let mut adam = self.adam.clone();
        ck.load_optimizer(&format!("{PREFIX}/adam"), &mut adam, &params)?;
        let (shape, steps) = ck.tensor(&format!("{PREFIX}/dataset/steps"))?;
        if shape.len() != 2 || shape[1] != self.dataset.width() {
            return Err(AgentsError::IncompatibleCheckpoint {
                what: format!("dataset steps have shape {shape:?}"),
            });
        }
        let (_, labels) = ck.tensor(&format!("{PREFIX}/dataset/labels"))?;
        let (_, lengths) = ck.tensor(&format!("{PREFIX}/dataset/lengths"))?;
        let probs = Dataset::checkpoint_extra(ck, "probs")?;
        if probs.is_some() != (self.config.targets == Targets::Distribution) {
            return Err(AgentsError::IncompatibleCheckpoint {
                what: format!("the dataset's targets are not this config's ({:?})", self.config.targets),
            });
        }
        let privileged = Dataset::checkpoint_extra(ck, "privileged")?;
        if privileged.is_some() != (self.config.state_prediction > 0.0) {
            return Err(AgentsError::IncompatibleCheckpoint {
                what: "the dataset's privileged features do not match dagger.state_prediction".into(),
            });
        }
        let mut dataset =
            Dataset::from_parts(self.dataset.width(), steps, &labels, &lengths, probs, self.n_actions)?;
        dataset.set_privileged(privileged)?;
        let explore = ck.rng(&format!("{PREFIX}/explore"))?;
        let act = ck.rng(&format!("{PREFIX}/act"))?;
        let batch = ck.rng(&format!("{PREFIX}/batch"))?;
        let env_steps = counter("env_steps".into())?;
        let iteration = counter(format!("{PREFIX}/iteration"))?;
        let updates = counter(format!("{PREFIX}/updates"))?;
        self.learner.net_mut().params_mut().copy_from(&params);
        self.adam = adam;
        self.dataset = dataset;
        self.explore_rng = explore;
        self.act_rng = act;
        self.batch_rng = batch;
        self.env_steps = env_steps;
        self.iteration = iteration;
        self.updates = updates;
        self.last_beta = if iteration > 0 { self.config.beta.beta(iteration - 1) } else { f64::NAN };
        self.last_validation = f64::NAN;
        self.best = best;
        self.sums = Sums::default();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_schedules_start_at_one_and_fall_as_documented() {
        let e = BetaSchedule::Exponential { p: 0.5 };
        assert_eq!([e.beta(0), e.beta(1), e.beta(2), e.beta(3)], [1.0, 0.5, 0.25, 0.125]);
        assert_eq!(BetaSchedule::Exponential { p: 0.0 }.beta(0), 1.0);
        let l = BetaSchedule::Linear { rounds: 4 };
        assert_eq!([l.beta(0), l.beta(1), l.beta(2), l.beta(4), l.beta(9)], [1.0, 0.75, 0.5, 0.0, 0.0]);
        let f = BetaSchedule::FirstOnly;
        assert_eq!([f.beta(0), f.beta(1), f.beta(7)], [1.0, 0.0, 0.0]);
        let json = serde_json::to_string(&e).unwrap();
        assert_eq!(json, r#"{"kind":"exponential","p":0.5}"#);
        assert_eq!(serde_json::from_str::<BetaSchedule>(r#"{"kind":"first_only"}"#).unwrap(), f);
    }

    #[test]
    fn the_learning_rate_decays_linearly_then_stays() {
        let c = DaggerConfig { lr: 1e-3, lr_decay_steps: 100, lr_final_frac: 0.1, ..DaggerConfig::default() };
        assert_eq!(c.lr_at(0), 1e-3);
        assert!((c.lr_at(50) - 5.5e-4).abs() < 1e-9, "{}", c.lr_at(50));
        assert!((c.lr_at(100) - 1e-4).abs() < 1e-9 && (c.lr_at(10_000) - 1e-4).abs() < 1e-9);
        assert_eq!(DaggerConfig::default().lr_at(10_000), DaggerConfig::default().lr);
    }

    #[test]
    fn validation_names_the_field() {
        let check = |c: DaggerConfig, field: &str| {
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e:?} does not name {field}");
        };
        let d = DaggerConfig::default;
        d().validate().unwrap();
        check(DaggerConfig { history: HistoryLen::Window(0), ..d() }, "dagger.history");
        check(DaggerConfig { hidden: 0, ..d() }, "dagger.hidden");
        check(DaggerConfig { episodes_per_iter: 0, ..d() }, "dagger.episodes_per_iter");
        check(DaggerConfig { batch_size: 0, ..d() }, "dagger.batch_size");
        check(DaggerConfig { max_updates_per_iter: 0, ..d() }, "dagger.max_updates_per_iter");
        check(DaggerConfig { head_hidden: vec![8, 0], ..d() }, "dagger.head_hidden[1]");
        check(DaggerConfig { beta: BetaSchedule::Exponential { p: 1.5 }, ..d() }, "dagger.beta.p");
        check(DaggerConfig { beta: BetaSchedule::Linear { rounds: 0 }, ..d() }, "dagger.beta.rounds");
        check(DaggerConfig { epochs_per_iter: f64::NAN, ..d() }, "dagger.epochs_per_iter");
        check(DaggerConfig { lr: -1.0, ..d() }, "dagger.lr");
        check(DaggerConfig { max_grad_norm: f32::INFINITY, ..d() }, "dagger.max_grad_norm");
        check(DaggerConfig { lr_final_frac: 1.5, ..d() }, "dagger.lr_final_frac");
        check(DaggerConfig { rollout_steps: Some(0), ..d() }, "dagger.rollout_steps");
        let unknown = serde_json::from_str::<DaggerConfig>(r#"{"lr": 0.001, "bogus": 1}"#);
        assert!(unknown.is_err(), "unknown fields are refused");
    }

    #[test]
    fn updates_grow_with_the_dataset_up_to_the_cap() {
        let c = DaggerConfig {
            epochs_per_iter: 2.0,
            batch_size: 64,
            max_updates_per_iter: 100,
            ..DaggerConfig::default()
        };
        assert_eq!(c.updates_for(0), 1);
        assert_eq!(c.updates_for(32), 1);
        assert_eq!(c.updates_for(1000), 32);
        assert_eq!(c.updates_for(1_000_000), 100);
    }

    #[test]
    fn a_dataset_refuses_inconsistent_checkpoint_parts() {
        let ok = Dataset::from_parts(2, vec![0.0; 6], &[0.0, 1.0, 1.0], &[2.0, 1.0], None, 2).unwrap();
        assert_eq!(ok.episodes(), 2);
        assert_eq!(ok.episode(1), (&[0.0f32, 0.0][..], &[1u32][..]));
        assert!(Dataset::from_parts(2, vec![0.0; 5], &[0.0, 1.0, 1.0], &[3.0], None, 2).is_err());
        assert!(
            Dataset::from_parts(2, vec![0.0; 6], &[0.0, 2.0, 1.0], &[3.0], None, 2).is_err(),
            "label out of range"
        );
        assert!(
            Dataset::from_parts(2, vec![0.0; 6], &[0.0, 0.5, 1.0], &[3.0], None, 2).is_err(),
            "fractional label"
        );
        assert!(
            Dataset::from_parts(2, vec![0.0; 6], &[0.0, 1.0, 1.0], &[2.0], None, 2).is_err(),
            "lengths short"
        );
        assert!(
            Dataset::from_parts(2, vec![0.0; 6], &[0.0, 1.0, 1.0], &[3.0, 0.0], None, 2).is_err(),
            "empty episode"
        );
        assert!(Dataset::from_parts(2, vec![0.0; 6], &[0.0, 1.0, 1.0], &[f32::NAN], None, 2).is_err());
        let probs = |p: Vec<f32>| Dataset::from_parts(2, vec![0.0; 6], &[0.0, 1.0, 1.0], &[3.0], Some(p), 2);
        assert_eq!(probs(vec![1.0, 0.0, 0.2, 0.8, 0.5, 0.5]).unwrap().distribution_width(), Some(2));
        assert!(probs(vec![1.0, 0.0, 0.2, 0.8]).is_err(), "probabilities short");
        assert!(probs(vec![1.0, 0.0, 1.2, -0.2, 0.5, 0.5]).is_err(), "probability out of range");
    }
}
