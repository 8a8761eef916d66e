//! Deep recurrent Q-network (DRQN; Hausknecht & Stone 2015, <https://arxiv.org/abs/1507.06527>)
//! on observation-action histories, with double-Q targets (van Hasselt et al. 2016,
//! <https://arxiv.org/abs/1509.06461>), a target network and a Huber loss.
//!
//! The file reads in the order the algorithm runs: config, the episode replay buffer, acting
//! (ε-greedy on `Q(h, ·)`), sampling, targets, the update, the trainer. It never reads a state
//! or a belief: its environments need only [`rl_core::Env`], and its network is fed
//! [`History`]s (observation features and previous actions).
//!
//! Updates are H&S's "bootstrapped random updates": the replay buffer keeps whole episodes; an
//! update samples `batch_size` sequences of `sequence_len` transitions, each starting at a
//! random point of a stored episode, unrolls the online network once over the sequence's
//! `sequence_len + 1` step inputs from a zero state, and puts the TD loss on every transition
//! of the sequence. The online and target networks' Q-values at the step after each
//! transition (the same unroll, one step later) give its double-Q target. Transitions past an
//! episode's end are masked out; a terminal transition does not bootstrap, a truncated one
//! does, from the history that ends at the final observation.
//!
//! What a training step sees: the `k`-th transition of a sequence (`k = 0, 1, …`) is valued
//! from the `k + 1` step inputs of the sequence up to it, while the acting policy read
//! `min(t + 1, n)` of an `n`-step window at episode step `t`. With `sequence_len ≤ n` (the
//! paper's window: 16 and 16) a trained `Q(h_t, ·)` never reads more than the acting window;
//! it reads less wherever the sequence starts after the episode's first step. (The bootstrap
//! value after the last transition reads one step more, `sequence_len + 1`.) Under
//! [`HistoryLen::Window`]`(n)` sequences are at most `n` long. With [`HistoryLen::Full`] the
//! acting state is carried from the episode's start; the sequences are the same zero-state
//! unrolls, optionally after a `burn_in` prefix that only warms the state (R2D2, Kapturowski
//! et al. 2019): it gets no loss, and (unlike R2D2, which stops the gradient there) the
//! backward pass runs through it.
//!
//! Sequences are drawn so that every stored transition is covered equally often: a sequence's
//! first transition is `s`, drawn uniformly from `-(L-1) ..= len-1` of an episode picked in
//! proportion to `len + L - 1`, and the sequence is clipped to the episode (a start before
//! the episode begins at its first step, with the episode's true zero state). Each transition
//! of each episode thus lies in exactly `L` of the possible draws.

use std::collections::VecDeque;
use std::time::Instant;

use rand_pcg::Pcg64;
use rl_core::{Env, Observation, seed};
use serde::{Deserialize, Serialize};

use crate::checkpoint::Checkpoint;
use crate::episodes::{EpisodeEnvs, SlotSnapshot};
use crate::error::{AgentsError, Result, invalid};
use crate::history::{History, HistoryLen, step_width};
use crate::history_reader::{self, HistoryReader};
use crate::kernels::Backend;
use crate::loss::{TdStats, double_q_targets, huber_td};
use crate::models::{LstmQNet, RecurrentShape};
use crate::nn::{HeadRows, LstmInit};
use crate::optim::{Adam, AdamConfig, Optimizer, clip_coefficient};
use crate::policy;
use crate::profile::{Phase, PhaseClock, PhaseTimes};
use crate::schedule::Linear;
use crate::trainer::{EnvFactory, EvalStats, Kept, Trainer};

// ---------------------------------------------------------------------------------------
// Config
// ---------------------------------------------------------------------------------------

/// Hyperparameters of DRQN. Sources are Hausknecht & Stone 2015 (H&S), the DQN paper (Mnih et
/// al. 2015, "DQN") where H&S follow it, R2D2 (Kapturowski et al. 2019) for the burn-in, the
/// paper's agent shape, and measurements on this project ("measured here": the speed and
/// learning figures of `docs/results/baselines.md`); a field whose value is scaled to this
/// project's step budget says so.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DrqnConfig {
    /// How much of the history the Q-network reads while acting. Source: the paper (16 steps).
    pub history: HistoryLen,
    /// Environments stepped in lock-step while acting (one batched forward pass per step).
    // Deviation from paper: H&S act in one emulator; several environments make one acting
    // forward pass a 16-row batch, and decorrelate the episodes entering the buffer.
    // Measured here: 32 or 64 environments cost no less per step than 16.
    pub envs: usize,
    /// LSTM width. Measured here: 128 makes acting (16 LSTM steps per decision) 3.4 times
    /// and a whole iteration 2.3 times cheaper than 256, and still learns the memory test
    /// tasks (CueRecall(4, 4) by 60 k steps at these defaults; 256 gets there in fewer
    /// updates). The paper's agents have 256; H&S used 512 on Atari.
    pub lstm_hidden: usize,
    /// Hidden widths of the Q head. Source: the reference benchmark's agent (256-256).
    pub q_hidden: Vec<usize>,
    /// Discount γ. Source: H&S, DQN (0.99).
    pub gamma: f32,
    /// Adam learning rate.
    // Deviation from paper: H&S used Adadelta (lr 0.1, ρ 0.95); Adam at 1e-4 is the common
    // replacement for DQN-family agents (Rainbow used 6.25e-5, R2D2 1e-4).
    pub lr: f32,
    /// Environment steps over which the learning rate decays linearly from `lr` to
    /// `lr · lr_final_frac` (0: constant, as in H&S and DQN). Ours, off by default: tried against
    /// the swings of the greedy policy late in long runs, and measured not to stop them on the
    /// two seeds run (`docs/results/baselines.md`, "DRQN's collapse").
    pub lr_decay_steps: u64,
    /// The learning rate's fraction of `lr` from `lr_decay_steps` on.
    pub lr_final_frac: f32,
    /// Adam ε. Source: PyTorch's default (1e-8).
    pub adam_eps: f32,
    /// Sequences per update. Source: DQN's minibatch (32), counted in sequences as H&S do.
    pub batch_size: usize,
    /// Transitions per sequence, each with its own TD loss (`L`). Source: the paper's 16-step
    /// window, so that a trained step reads at most what the acting policy reads (H&S unrolled
    /// 10 steps on Atari). Under a window of `n < sequence_len` steps the sequences are `n`
    /// long.
    pub sequence_len: usize,
    /// Steps before each sequence that only warm up the LSTM state and get no loss. Source:
    /// R2D2 (40 before 80-step sequences); 0 for windows, where a sequence is already as long
    /// as what the policy reads. Useful with `history: "full"`.
    pub burn_in: usize,
    /// Replay capacity in transitions (whole episodes are evicted, oldest first).
    /// Source: H&S kept 400,000 frames; scaled to the budget (the buffer holds a few hundred
    /// thousand transitions at most in a run of this project).
    pub replay_capacity: usize,
    /// Transitions collected with the initial ε before the first update. Source: DQN's 50,000
    /// replay start size, scaled to the budget.
    pub learning_starts: u64,
    /// Environment steps between two updates. Source: DQN's replay ratio, 8 TD targets per
    /// environment step (32 every 4 steps): an update here trains up to 32 × 16 = 512 targets,
    /// so one update per 64 steps keeps that ratio.
    pub train_every: u64,
    /// Updates between two copies of the online parameters to the target network (a hard
    /// sync). Source: DQN syncs every 10,000 updates of 32 targets; counted in targets trained
    /// (320,000) that is 625 updates of 512, scaled to the budget: 100 updates, 6,400
    /// environment steps at `train_every` 64 (the old one-target DRQN synced every 8,000).
    pub target_update_every: u64,
    /// A soft (Polyak) target instead of the hard sync: after every update the target moves
    /// the fraction `τ` of the way to the online parameters, `θ' ← θ' + τ (θ − θ')`
    /// (Lillicrap et al. 2016, DDPG, <https://arxiv.org/abs/1509.02971>, used τ = 0.001),
    /// and `target_update_every` is not used. 0 (the default) keeps Hausknecht & Stone's hard
    /// sync; `1 / τ` updates is the averaging horizon.
    pub target_tau: f32,
    /// Whether the target's action is chosen by the online network (double Q-learning,
    /// van Hasselt et al. 2016) rather than by the target network.
    pub double_q: bool,
    /// Huber threshold δ. Source: DQN's error clipping (1).
    pub huber_delta: f32,
    /// Gradient-norm clip. Source: SB3's DQN (10).
    pub max_grad_norm: f32,
    /// ε at the start. Source: DQN (1.0).
    pub epsilon_start: f32,
    /// ε after the decay. Source: DQN, H&S (0.1).
    pub epsilon_end: f32,
    /// Environment steps over which ε decays linearly. Source: DQN's 1,000,000 frames,
    /// scaled to the budget.
    pub epsilon_decay_steps: u64,
    /// ε of a non-greedy evaluation (`eval --greedy` uses 0). Source: DQN's evaluation (0.05).
    pub eval_epsilon: f32,
    /// Environment steps between two validations of the online network (0: none, the run
    /// returns its last iterate). A validation plays `validation_episodes` greedy episodes on
    /// the run's validation stream ([`crate::trainer::validation_seed`]), disjoint from every
    /// evaluation's start states, and keeps the online parameters if they are the best so far;
    /// the run then returns (evaluates, checkpoints as its policy) that best iterate. Source:
    /// the model selection of Ross et al.'s DAgger (Algorithm 3.1), which this project's
    /// DAgger also does; H&S report the last network. Ours, against the swings of the greedy
    /// policy between neighbouring evaluations of long runs (`docs/results/baselines.md`,
    /// "DRQN's collapse"). Validation episodes are not training data and not counted in the
    /// environment steps, as evaluations are not.
    pub validation_every: u64,
    /// Greedy episodes per validation.
    pub validation_episodes: u64,
    /// The range `[lo, hi]` every episode's return lies in, if the domain knows it: each TD
    /// target is clipped into it, so bootstrapped values cannot run away beyond what any
    /// policy can score (`None`: no clip, as in H&S and DQN). Ours; Finger's returns are 0 or
    /// 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub value_range: Option<[f32; 2]>,
}

impl Default for DrqnConfig {
    fn default() -> Self {
        Self {
            history: HistoryLen::default(),
            envs: 16,
            lstm_hidden: 128,
            q_hidden: vec![256, 256],
            gamma: 0.99,
            lr: 1e-4,
            lr_decay_steps: 0,
            lr_final_frac: 0.1,
            adam_eps: 1e-8,
            batch_size: 32,
            sequence_len: 16,
            burn_in: 0,
            replay_capacity: 200_000,
            learning_starts: 10_000,
            train_every: 64,
            target_update_every: 100,
            target_tau: 0.0,
            double_q: true,
            huber_delta: 1.0,
            max_grad_norm: 10.0,
            epsilon_start: 1.0,
            epsilon_end: 0.1,
            epsilon_decay_steps: 200_000,
            eval_epsilon: 0.05,
            validation_every: 0,
            validation_episodes: 500,
            value_range: None,
        }
    }
}

impl DrqnConfig {
    /// The shape of the Q-network (online and target) for an environment with `obs_dim`
    /// observation features and `n_actions` actions. A policy loaded from a checkpoint (the
    /// robot runner, the figures) builds exactly this network.
    pub fn q_shape(&self, obs_dim: usize, n_actions: usize) -> RecurrentShape {
        RecurrentShape {
            d_in: step_width(obs_dim, n_actions),
            n_actions,
            hidden: self.lstm_hidden,
            head_hidden: self.q_hidden.clone(),
            lstm_init: LstmInit::Orthogonal,
        }
    }

    /// Checks every field, naming the first impossible one.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("envs", self.envs),
            ("lstm_hidden", self.lstm_hidden),
            ("batch_size", self.batch_size),
            ("sequence_len", self.sequence_len),
            ("replay_capacity", self.replay_capacity),
        ] {
            if v == 0 {
                return Err(invalid(format!("drqn.{name} must be at least 1 (got 0)")));
            }
        }
        for (name, v) in
            [("train_every", self.train_every), ("target_update_every", self.target_update_every)]
        {
            if v == 0 {
                return Err(invalid(format!("drqn.{name} must be at least 1 (got 0)")));
            }
        }
        if self.validation_every > 0 && self.validation_episodes == 0 {
            return Err(invalid(
                "drqn.validation_episodes must be at least 1 when drqn.validation_every is set",
            ));
        }
        if self.history == HistoryLen::Window(0) {
            return Err(invalid("drqn.history must be a window of at least 1 step or \"full\""));
        }
        if !(self.target_tau.is_finite() && (0.0..=1.0).contains(&self.target_tau)) {
            return Err(invalid(format!("drqn.target_tau must be in [0, 1] (got {})", self.target_tau)));
        }
        if let Some(i) = self.q_hidden.iter().position(|&w| w == 0) {
            return Err(invalid(format!("drqn.q_hidden[{i}] must be at least 1 (got 0)")));
        }
        if let Some([lo, hi]) = self.value_range
            && !(lo.is_finite() && hi.is_finite() && lo <= hi)
        {
            return Err(invalid(format!("drqn.value_range must be finite with lo <= hi (got [{lo}, {hi}])")));
        }
        if !(self.gamma.is_finite() && (0.0..=1.0).contains(&self.gamma)) {
            return Err(invalid(format!("drqn.gamma must be in [0, 1] (got {})", self.gamma)));
        }
        for (name, v) in [
            ("lr", self.lr),
            ("adam_eps", self.adam_eps),
            ("huber_delta", self.huber_delta),
            ("max_grad_norm", self.max_grad_norm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(format!("drqn.{name} must be positive and finite (got {v})")));
            }
        }
        for (name, v) in [
            ("lr_final_frac", self.lr_final_frac),
            ("epsilon_start", self.epsilon_start),
            ("epsilon_end", self.epsilon_end),
            ("eval_epsilon", self.eval_epsilon),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(invalid(format!("drqn.{name} must be in [0, 1] (got {v})")));
            }
        }
        Ok(())
    }

    /// ε over the run: linear from `epsilon_start` to `epsilon_end` over
    /// `epsilon_decay_steps`, constant after.
    pub fn epsilon_schedule(&self) -> Linear {
        Linear { start: self.epsilon_start, end: self.epsilon_end, steps: self.epsilon_decay_steps }
    }

    /// The learning rate over the run: `lr` decaying linearly to `lr · lr_final_frac` over
    /// `lr_decay_steps`, or the constant `lr`.
    pub fn lr_schedule(&self) -> Linear {
        Linear::to_fraction(self.lr, self.lr_final_frac, self.lr_decay_steps)
    }

    /// The learning rate of an update made once `env_steps` steps were collected.
    pub fn lr_at(&self, env_steps: u64) -> f32 {
        self.lr_schedule().at(env_steps)
    }

    /// ε of an acting step taken after `env_steps` steps.
    pub fn epsilon(&self, env_steps: u64) -> f32 {
        self.epsilon_schedule().at(env_steps)
    }

    /// Transitions per sampled sequence: `sequence_len`, at most the acting window.
    pub fn effective_sequence_len(&self) -> usize {
        self.history.window().map_or(self.sequence_len, |n| self.sequence_len.min(n))
    }

    /// Updates due once `env_steps` steps were collected.
    pub fn updates_due(&self, env_steps: u64) -> u64 {
        env_steps.saturating_sub(self.learning_starts) / self.train_every
    }
}

/// The prefix of [`Drqn`]'s tensors and counters in a checkpoint.
pub const PREFIX: &str = "drqn";

/// The metric names of [`Drqn`], in [`Trainer::take_metrics`] order.
pub const METRICS: [&str; 12] = [
    "losses/td",
    "losses/q_values",
    "losses/abs_td",
    "losses/grad_norm",
    "charts/epsilon",
    "charts/train_success",
    "charts/train_episode_length",
    "charts/train_episodes",
    "charts/updates",
    "charts/learning_rate",
    "charts/validation_success",
    "charts/best_step",
];

// ---------------------------------------------------------------------------------------
// Episode replay
// ---------------------------------------------------------------------------------------

/// One finished episode: its step inputs (`[len + 1, width]`: the first observation, then
/// each action's one-hot with the observation after it, the final one included), actions and
/// rewards (`len` each), and whether it ended in a terminal state (rather than a truncation).
#[derive(Clone, Debug, PartialEq)]
pub struct StoredEpisode {
    /// Step inputs, `[len + 1, width]`.
    pub steps: Vec<f32>,
    /// Actions, `len`.
    pub actions: Vec<usize>,
    /// Rewards, `len`.
    pub rewards: Vec<f32>,
    /// The last transition reached a terminal state.
    pub terminated: bool,
}

impl StoredEpisode {
    /// Transitions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether it holds no transition.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// The replay buffer of whole episodes, sampled by sequence (see the module docs: every
/// stored transition is covered by sampled sequences equally often).
#[derive(Clone, Debug)]
pub struct EpisodeReplay {
    capacity: usize,
    episodes: VecDeque<StoredEpisode>,
    transitions: usize,
    /// `ends[i]`: transitions in episodes `0..=i`.
    ends: Vec<usize>,
}

impl EpisodeReplay {
    /// An empty buffer holding at most about `capacity` transitions.
    pub fn new(capacity: usize) -> Self {
        Self { capacity, episodes: VecDeque::new(), transitions: 0, ends: Vec::new() }
    }

    /// Transitions held.
    pub fn transitions(&self) -> usize {
        self.transitions
    }

    /// Episodes held, oldest first.
    pub fn episodes(&self) -> impl Iterator<Item = &StoredEpisode> {
        self.episodes.iter()
    }

    /// Adds an episode, evicting the oldest ones while the buffer holds more than its
    /// capacity (the newest episode always stays).
    pub fn push(&mut self, episode: StoredEpisode) {
        if episode.is_empty() {
            return;
        }
        self.transitions += episode.len();
        self.episodes.push_back(episode);
        while self.transitions > self.capacity && self.episodes.len() > 1 {
            if let Some(old) = self.episodes.pop_front() {
                self.transitions -= old.len();
            }
        }
        self.ends.clear();
        let mut total = 0;
        for e in &self.episodes {
            total += e.len();
            self.ends.push(total);
        }
    }

    /// A sequence of at most `len` transitions: `(episode, first, end)`, the transitions
    /// `first..end` of the episode. Its nominal start `s` is uniform over `-(len-1) ..= n-1`
    /// of an episode of `n` transitions drawn in proportion to `n + len - 1`, and the sequence
    /// `s..s+len` is clipped to `0..n`, so each transition lies in `len` of the equally likely
    /// draws.
    ///
    /// # Panics
    /// If the buffer is empty or `len` is 0.
    pub fn sample_sequence(&self, rng: &mut Pcg64, len: usize) -> (&StoredEpisode, usize, usize) {
        assert!(self.transitions > 0 && len > 0, "sampling an empty replay buffer or sequence");
        let pad = len - 1;
        // Episode i owns the draws `ends[i-1] + i·pad .. ends[i] + (i+1)·pad`.
        let total = self.transitions + self.episodes.len() * pad;
        let k = seed::below(rng, total as u64) as usize;
        let (mut lo, mut hi) = (0, self.episodes.len() - 1);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.ends[mid] + (mid + 1) * pad <= k {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        let e = lo;
        let begin = if e == 0 { 0 } else { self.ends[e - 1] + e * pad };
        let episode = &self.episodes[e];
        // s + pad = k - begin, in 0 .. n + pad.
        let shifted = k - begin;
        let first = shifted.saturating_sub(pad);
        let end = (shifted + 1).min(episode.len());
        (episode, first, end)
    }
}

// ---------------------------------------------------------------------------------------
// The trainer
// ---------------------------------------------------------------------------------------

#[derive(Clone, Copy, Debug, Default)]
struct Sums {
    updates: u64,
    td: f64,
    q: f64,
    abs_td: f64,
    grad_norm: f64,
    episodes: u64,
    successes: u64,
    lengths: u64,
}

/// One sampled batch of sequences, time-major: row `k · batch + b` is step `k` of sequence
/// `b`. Each sequence is left-aligned from a zero state (burn-in first, then its transitions,
/// then the step input after its last transition); the rows after that are zero padding,
/// which cannot reach the real rows of an LSTM run forwards. Per row: the action taken there,
/// the reward, whether the transition ended in a terminal state, the loss weight (1 on a
/// transition of the sequence, 0 on burn-in, the final input and padding) and the TD target.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SequenceBatch {
    /// Time steps `T` (the longest sequence's burn-in + transitions + 1).
    pub steps: usize,
    /// Sequences `B`.
    pub batch: usize,
    /// Step-input width.
    pub width: usize,
    /// Real rows of each sequence (burn-in + transitions + 1), `B`.
    pub lens: Vec<usize>,
    /// Step inputs, `[T, B, width]`.
    pub x: Vec<f32>,
    /// Actions, `T · B` (0 where the weight is 0).
    pub actions: Vec<usize>,
    /// Rewards, `T · B`.
    pub rewards: Vec<f32>,
    /// Whether the row's transition reached a terminal state (no bootstrap), `T · B`.
    pub terminal: Vec<bool>,
    /// Loss weights, `T · B`.
    pub weights: Vec<f32>,
    /// TD targets, `T · B` (meaningful where the weight is 1).
    pub targets: Vec<f32>,
}

impl SequenceBatch {
    /// The rows of sequence `b` (its burn-in, transitions and final input), oldest first,
    /// `[lens[b], width]`: the input of a zero-state forward pass over that sequence alone.
    pub fn sequence(&self, b: usize) -> Vec<f32> {
        let w = self.width;
        (0..self.lens[b])
            .flat_map(|k| &self.x[(k * self.batch + b) * w..(k * self.batch + b + 1) * w])
            .copied()
            .collect()
    }
}

/// DRQN over environments `E`.
pub struct Drqn<E: Env> {
    config: DrqnConfig,
    root: u64,
    make_env: EnvFactory<E>,
    n_actions: usize,
    width: usize,
    envs: EpisodeEnvs<E>,
    env_base: u64,
    histories: Vec<History>,
    /// The current episode of each environment: actions and rewards so far.
    current: Vec<(Vec<usize>, Vec<f32>)>,
    online: LstmQNet,
    target: LstmQNet,
    reader: HistoryReader,
    optimizer: Adam,
    replay: EpisodeReplay,
    explore: Pcg64,
    sampler: Pcg64,
    env_steps: u64,
    updates: u64,
    sums: Sums,
    batch: SequenceBatch,
    /// `d loss / d Q` of the batch's rows.
    dq: Vec<f32>,
    actions_buf: Vec<usize>,
    obs_buf: Vec<f32>,
    /// Validation success of the newest validated iterate (NaN before the first validation,
    /// with validation off, and after a restore).
    last_validation: f64,
    /// The best online parameters on validation so far, kept at the environment steps
    /// collected then.
    best: Option<Kept<LstmQNet>>,
    clock: PhaseClock,
}

impl<E: Env> std::fmt::Debug for Drqn<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Drqn")
            .field("config", &self.config)
            .field("root", &self.root)
            .field("env_steps", &self.env_steps)
            .field("updates", &self.updates)
            .finish_non_exhaustive()
    }
}

impl<E> Drqn<E>
where
    E: Env + Send,
    E::Obs: Send,
{
    /// A fresh run: the online network initialised from `seed::rng(root, &[INIT])` and copied
    /// to the target network, environments seeded below `derive(root, &[ENV, 0])`, ε-greedy
    /// draws from `rng(root, &[EXPLORE])`, replay samples from `rng(root, &[BATCH])`.
    pub fn new(config: DrqnConfig, root: u64, make_env: EnvFactory<E>) -> Result<Self> {
        config.validate()?;
        let probe = make_env();
        let spec = probe.spec();
        drop(probe);
        if spec.obs_dim == 0 || spec.n_actions == 0 {
            return Err(invalid(format!(
                "the environment has {} observation features and {} actions",
                spec.obs_dim, spec.n_actions
            )));
        }
        let width = step_width(spec.obs_dim, spec.n_actions);
        let shape = config.q_shape(spec.obs_dim, spec.n_actions);
        let online = LstmQNet::new(&shape, &mut seed::rng(root, &[seed::streams::INIT]), Backend::Auto)?;
        let target = online.clone();
        let optimizer = Adam::new(
            AdamConfig { lr: config.lr, eps: config.adam_eps, ..AdamConfig::default() },
            online.net().params().as_slice().len(),
        )?;
        let env_base = seed::derive(root, &[seed::streams::ENV, 0]);
        let config_envs = config.envs;
        let envs = EpisodeEnvs::new(config.envs, env_base, &*make_env)?;
        let mut t = Self {
            reader: HistoryReader::new(config.history, config.envs, width, config.lstm_hidden),
            histories: (0..config.envs)
                .map(|_| History::new(spec.obs_dim, spec.n_actions, spec.max_steps + 1))
                .collect(),
            current: vec![(Vec::new(), Vec::new()); config.envs],
            replay: EpisodeReplay::new(config.replay_capacity),
            config,
            root,
            make_env,
            n_actions: spec.n_actions,
            width,
            envs,
            env_base,
            online,
            target,
            optimizer,
            explore: seed::rng(root, &[seed::streams::EXPLORE]),
            sampler: seed::rng(root, &[seed::streams::BATCH]),
            env_steps: 0,
            updates: 0,
            sums: Sums::default(),
            batch: SequenceBatch { width, ..SequenceBatch::default() },
            dq: Vec::new(),
            actions_buf: Vec::with_capacity(config_envs),
            obs_buf: vec![0.0; spec.obs_dim],
            last_validation: f64::NAN,
            best: None,
            clock: PhaseClock::default(),
        };
        for e in 0..t.config.envs {
            t.envs.obs(e).write_features(&mut t.obs_buf);
            t.histories[e].reset(&t.obs_buf);
        }
        Ok(t)
    }

    /// The configuration.
    pub fn config(&self) -> &DrqnConfig {
        &self.config
    }

    /// The online Q-network.
    pub fn online(&self) -> &LstmQNet {
        &self.online
    }

    /// The target Q-network.
    pub fn target(&self) -> &LstmQNet {
        &self.target
    }

    /// The replay buffer.
    pub fn replay(&self) -> &EpisodeReplay {
        &self.replay
    }

    /// Updates done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The Q-network the run returns: the best online parameters on validation so far, or the
    /// online network with validation off or before the first validation.
    pub fn policy(&self) -> &LstmQNet {
        self.best.as_ref().map_or(&self.online, |b| &b.net)
    }

    /// The environment steps at which [`Drqn::policy`] was validated (`None` if it is the
    /// online network because nothing was validated).
    pub fn best_step(&self) -> Option<u64> {
        self.best.as_ref().map(|b| b.at)
    }

    /// The first step count at which a validation is due after `env_steps` steps (validation
    /// `k` runs as soon as `k · validation_every` steps were collected).
    fn next_validation(&self, env_steps: u64) -> u64 {
        let every = self.config.validation_every;
        (env_steps / every + 1) * every
    }

    /// Plays the validation episodes greedily with the online network and keeps it if it is the
    /// best so far (ties go to the newer parameters, trained on more data).
    fn validate(&mut self) -> Result<()> {
        let seed = crate::trainer::validation_seed(self.root);
        let episodes = self.config.validation_episodes;
        let stats = evaluate_q(&mut self.online, self.config.history, &*self.make_env, episodes, seed, 0.0)?;
        self.last_validation = stats.success_rate;
        Kept::offer(
            &mut self.best,
            &self.online,
            self.env_steps,
            stats.successes,
            LstmQNet::copy_params_from,
        );
        Ok(())
    }

    // -----------------------------------------------------------------------------------
    // Acting
    // -----------------------------------------------------------------------------------

    /// One ε-greedy step of every environment; finished episodes go to the replay buffer.
    fn act(&mut self) -> Result<()> {
        let epsilon = self.config.epsilon(self.env_steps);
        let refs: Vec<&History> = self.histories.iter().collect();
        let q = self.reader.step(self.online.net_mut(), &refs, false, true);
        let mut actions = std::mem::take(&mut self.actions_buf);
        actions.clear();
        for row in q.chunks_exact(self.n_actions) {
            // Two draws per decision whatever their outcome, so that the stream's position
            // depends on the number of decisions only.
            let explore = seed::unit_f32(&mut self.explore) < epsilon;
            let random = seed::below(&mut self.explore, self.n_actions as u64) as usize;
            let greedy = policy::argmax(row).ok_or_else(|| AgentsError::Diverged {
                what: "drqn: a Q-value is not finite while acting".into(),
            })?;
            actions.push(if explore { random } else { greedy });
        }
        self.clock.lap(Phase::Act);
        for (e, &a) in actions.iter().enumerate() {
            let obs_buf = &mut self.obs_buf;
            let step = self.envs.step(e, a, |_, step| step.obs.write_features(obs_buf))?;
            self.histories[e].push(a, &self.obs_buf);
            let (acts, rews) = &mut self.current[e];
            acts.push(a);
            rews.push(step.reward);
            if let Some((ret, len)) = step.finished {
                self.sums.episodes += 1;
                self.sums.successes += u64::from(step.terminated && ret > 0.0);
                self.sums.lengths += u64::from(len);
                let (actions, rewards) = std::mem::take(&mut self.current[e]);
                self.replay.push(StoredEpisode {
                    steps: self.histories[e].steps().to_vec(),
                    actions,
                    rewards,
                    terminated: step.terminated,
                });
                self.envs.obs(e).write_features(&mut self.obs_buf);
                self.histories[e].reset(&self.obs_buf);
            }
        }
        self.actions_buf = actions;
        self.env_steps += self.config.envs as u64;
        self.clock.lap(Phase::Env);
        Ok(())
    }

    // -----------------------------------------------------------------------------------
    // Sampling and targets
    // -----------------------------------------------------------------------------------

    /// Draws `batch_size` sequences into the batch (rewards, flags and weights; targets
    /// are left for [`Drqn::compute_targets`]).
    fn sample(&mut self) {
        let len = self.config.effective_sequence_len();
        let burn_in = self.config.burn_in;
        let (w, rows) = (self.width, self.config.batch_size);
        let b = &mut self.batch;
        b.batch = rows;
        b.lens.clear();
        // (episode, first row, first transition, end) per sequence; the widest sets `T`.
        let mut picks = Vec::with_capacity(rows);
        for _ in 0..rows {
            let (ep, first, end) = self.replay.sample_sequence(&mut self.sampler, len);
            let start = first - burn_in.min(first);
            b.lens.push(end + 1 - start);
            picks.push((ep, start, first, end));
        }
        let steps = b.lens.iter().copied().max().unwrap_or(0);
        b.steps = steps;
        let n = steps * rows;
        b.x.clear();
        b.x.resize(n * w, 0.0);
        b.actions.clear();
        b.actions.resize(n, 0);
        b.rewards.clear();
        b.rewards.resize(n, 0.0);
        b.terminal.clear();
        b.terminal.resize(n, false);
        b.weights.clear();
        b.weights.resize(n, 0.0);
        for (j, &(ep, start, first, end)) in picks.iter().enumerate() {
            for t in start..=end {
                let r = (t - start) * rows + j;
                b.x[r * w..(r + 1) * w].copy_from_slice(&ep.steps[t * w..(t + 1) * w]);
                if (first..end).contains(&t) {
                    b.actions[r] = ep.actions[t];
                    b.rewards[r] = ep.rewards[t];
                    b.terminal[r] = ep.terminated && t + 1 == ep.len();
                    b.weights[r] = 1.0;
                }
            }
        }
    }

    /// The TD targets of the sampled batch, from one forward pass of each network over the
    /// whole batch: at row `(k, b)`, `r + γ · Q_target(h', argmax_a Q_online(h', a))` (double
    /// Q) or `r + γ · max_a Q_target(h', a)`, where `h'` is row `(k + 1, b)` of the same
    /// unroll; no bootstrap at a terminal transition, a truncated one bootstraps from the
    /// history that ends at the final observation. The online network's forward pass stays
    /// cached for the loss.
    fn compute_targets(&mut self) {
        let b = &mut self.batch;
        let (steps, rows, a) = (b.steps, b.batch, self.n_actions);
        self.target.net_mut().forward_seq(&b.x, steps, rows, None, None, HeadRows::All);
        self.online.net_mut().forward_seq(&b.x, steps, rows, None, None, HeadRows::All);
        let q_target = self.target.net().seq_output(0);
        let q_online = if self.config.double_q { self.online.net().seq_output(0) } else { q_target };
        let n = (steps - 1) * rows;
        b.targets.clear();
        b.targets.resize(steps * rows, 0.0);
        double_q_targets(
            &b.rewards[..n],
            &b.terminal[..n],
            &q_online[rows * a..],
            &q_target[rows * a..],
            a,
            self.config.gamma,
            &mut b.targets[..n],
        );
        if let Some([lo, hi]) = self.config.value_range {
            for y in &mut b.targets[..n] {
                *y = y.clamp(lo, hi);
            }
        }
    }

    /// The weighted Huber loss of the online network's last forward pass against the batch's
    /// targets, with `d loss / d Q` in `self.dq` and the backward pass into fresh gradients.
    fn loss_and_backward(&mut self) -> TdStats {
        let b = &self.batch;
        self.dq.resize(b.steps * b.batch * self.n_actions, 0.0);
        let stats = huber_td(
            self.online.net().seq_output(0),
            self.n_actions,
            &b.actions,
            &b.targets,
            self.config.huber_delta,
            Some(&b.weights),
            &mut self.dq,
        );
        self.online.net_mut().backward_seq_fresh(&[Some(&self.dq)]);
        stats
    }

    // -----------------------------------------------------------------------------------
    // Update
    // -----------------------------------------------------------------------------------

    /// One gradient step on a fresh batch, and the target copy when due.
    fn update(&mut self) -> Result<()> {
        self.sample();
        self.compute_targets();
        let stats = self.loss_and_backward();
        if !stats.loss.is_finite() {
            return Err(AgentsError::Diverged { what: format!("drqn: the TD loss is {}", stats.loss) });
        }
        let b = &self.batch;
        let q = self.online.net().seq_output(0);
        let (mut q_taken, mut counted) = (0.0f64, 0.0f64);
        for (i, (&act, &wt)) in b.actions.iter().zip(&b.weights).enumerate() {
            q_taken += f64::from(wt) * f64::from(q[i * self.n_actions + act]);
            counted += f64::from(wt);
        }
        self.clock.lap(Phase::Update);
        let (norm, coef) = clip_coefficient(&[self.online.net().grads()], self.config.max_grad_norm);
        self.optimizer.set_learning_rate(self.config.lr_at(self.env_steps));
        let (params, grads) = self.online.net_mut().params_and_grads();
        self.optimizer.step_scaled(params, grads, coef);
        self.updates += 1;
        if self.config.target_tau > 0.0 {
            self.target.move_params_towards(&self.online, self.config.target_tau);
        } else if self.updates.is_multiple_of(self.config.target_update_every) {
            self.target.copy_params_from(&self.online);
        }
        self.clock.lap(Phase::Optim);
        let s = &mut self.sums;
        s.updates += 1;
        s.td += f64::from(stats.loss);
        s.abs_td += f64::from(stats.mean_abs_td);
        s.q += q_taken / counted.max(1.0);
        s.grad_norm += f64::from(norm);
        Ok(())
    }

    /// The batch [`Drqn`] would train its next update on, targets included, drawn from a
    /// clone of the sampling stream (nothing of the run changes but the networks' caches).
    pub fn peek_batch(&mut self) -> SequenceBatch {
        let saved = self.sampler.clone();
        self.sample();
        self.compute_targets();
        self.sampler = saved;
        self.batch.clone()
    }

    /// The TD loss the online network has on `batch` (its own targets, weights and actions),
    /// with its gradients left in `online().net().grads()`; no parameter changes. For tests.
    ///
    /// # Panics
    /// If the batch's shapes do not match this trainer's.
    pub fn loss_on(&mut self, batch: &SequenceBatch) -> TdStats {
        let saved = std::mem::replace(&mut self.batch, batch.clone());
        self.online.net_mut().forward_seq(&batch.x, batch.steps, batch.batch, None, None, HeadRows::All);
        let stats = self.loss_and_backward();
        self.batch = saved;
        stats
    }

    /// Sets the target network's parameters (tests: make it differ from the online one).
    pub fn target_mut(&mut self) -> &mut LstmQNet {
        &mut self.target
    }

    fn rebuild_current(&mut self, snapshot: &[SlotSnapshot]) -> Result<()> {
        let mut obs = vec![0.0f32; self.obs_buf.len()];
        let (histories, current) = (&mut self.histories, &mut self.current);
        history_reader::replay_episodes(&*self.make_env, self.env_base, snapshot, |i, _, o, act| {
            o.write_features(&mut obs);
            match act {
                None => {
                    histories[i].reset(&obs);
                    current[i] = (Vec::new(), Vec::new());
                }
                Some((a, r)) => {
                    histories[i].push(a, &obs);
                    current[i].0.push(a);
                    current[i].1.push(r);
                }
            }
        })
    }
}

impl<E> Trainer for Drqn<E>
where
    E: Env + Send,
    E::Obs: Send,
{
    fn threads(&self) -> usize {
        1
    }

    fn env_steps(&self) -> u64 {
        self.env_steps
    }

    fn train_until(&mut self, target: u64, progress: &mut dyn FnMut(u64)) -> Result<()> {
        let mut last = Instant::now();
        self.clock.start();
        let validating = self.config.validation_every > 0;
        let mut next_validation = if validating { self.next_validation(self.env_steps) } else { u64::MAX };
        while self.env_steps < target {
            self.act()?;
            while self.updates < self.config.updates_due(self.env_steps) && self.replay.transitions() > 0 {
                self.update()?;
            }
            if self.env_steps >= next_validation {
                self.validate()?;
                self.clock.lap(Phase::Eval);
                next_validation = self.next_validation(self.env_steps);
            }
            if last.elapsed().as_millis() >= 200 {
                progress(self.env_steps);
                last = Instant::now();
            }
        }
        progress(self.env_steps);
        Ok(())
    }

    fn phase_times(&self) -> PhaseTimes {
        self.clock.times()
    }

    /// Evaluates the Q-network the run returns ([`Drqn::policy`]).
    fn evaluate(&mut self, episodes: u64, seed: u64, greedy: bool) -> Result<EvalStats> {
        let epsilon = if greedy { 0.0 } else { self.config.eval_epsilon };
        let net = self.best.as_mut().map_or(&mut self.online, |b| &mut b.net);
        evaluate_q(net, self.config.history, &*self.make_env, episodes, seed, epsilon)
    }

    fn metric_names(&self) -> Vec<String> {
        METRICS.iter().map(|s| s.to_string()).collect()
    }

    fn take_metrics(&mut self) -> Vec<f64> {
        let s = std::mem::take(&mut self.sums);
        let per_update = |v: f64| if s.updates > 0 { v / s.updates as f64 } else { f64::NAN };
        let per_episode = |v: f64| if s.episodes > 0 { v / s.episodes as f64 } else { f64::NAN };
        vec![
            per_update(s.td),
            per_update(s.q),
            per_update(s.abs_td),
            per_update(s.grad_norm),
            f64::from(self.config.epsilon(self.env_steps)),
            per_episode(s.successes as f64),
            per_episode(s.lengths as f64),
            s.episodes as f64,
            s.updates as f64,
            f64::from(self.optimizer.learning_rate()),
            self.last_validation,
            self.best.as_ref().map_or(f64::NAN, |b| b.at as f64),
        ]
    }

    fn checkpoint(&self) -> Result<Checkpoint> {
        let p = PREFIX;
        let mut ck = Checkpoint::new();
        ck.manifest.config = serde_json::to_value(&self.config)?;
        ck.put_params(&format!("{p}/online"), self.online.net().params());
        ck.put_params(&format!("{p}/target"), self.target.net().params());
        // `policy` is what a policy loader reads: the best iterate on validation, or the online
        // network; training continues from `online`.
        ck.put_params(&format!("{p}/policy"), self.policy().net().params());
        if let Some(b) = &self.best {
            ck.manifest.counters.insert(format!("{p}/best/step"), b.at);
            ck.manifest.counters.insert(format!("{p}/best/successes"), b.successes);
        }
        ck.put_optimizer(&format!("{p}/adam"), &self.optimizer, self.online.net().params());
        ck.put_rng(&format!("{p}/explore"), &self.explore);
        ck.put_rng(&format!("{p}/sampler"), &self.sampler);
        history_reader::put_envs(&mut ck, p, &self.envs);
        if self.config.history == HistoryLen::Full {
            history_reader::put_state(&mut ck, &format!("{p}/state"), self.reader.state());
        }
        // The replay buffer, as flat tensors (an action or length is exact in f32).
        let (mut steps, mut actions, mut rewards, mut lengths, mut terminated) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for e in self.replay.episodes() {
            steps.extend_from_slice(&e.steps);
            actions.extend(e.actions.iter().map(|&a| a as f32));
            rewards.extend_from_slice(&e.rewards);
            lengths.push(e.len() as f32);
            terminated.push(f32::from(u8::from(e.terminated)));
        }
        ck.put_tensor(&format!("{p}/replay/steps"), &[steps.len()], &steps);
        ck.put_tensor(&format!("{p}/replay/actions"), &[actions.len()], &actions);
        ck.put_tensor(&format!("{p}/replay/rewards"), &[rewards.len()], &rewards);
        ck.put_tensor(&format!("{p}/replay/lengths"), &[lengths.len()], &lengths);
        ck.put_tensor(&format!("{p}/replay/terminated"), &[terminated.len()], &terminated);
        let counters = &mut ck.manifest.counters;
        counters.insert("env_steps".into(), self.env_steps);
        counters.insert(format!("{p}/updates"), self.updates);
        counters.insert(format!("{p}/root_seed"), self.root);
        Ok(ck)
    }

    fn restore(&mut self, ck: &Checkpoint) -> Result<()> {
        let p = PREFIX;
        let root = history_reader::counter(ck, &format!("{p}/root_seed"))?;
        if root != self.root {
            return Err(AgentsError::IncompatibleCheckpoint {
                what: format!("saved by a run with seed {root}, this run has seed {}", self.root),
            });
        }
        let mut online = self.online.net().params().clone();
        ck.load_params(&format!("{p}/online"), &mut online)?;
        let mut target = self.target.net().params().clone();
        ck.load_params(&format!("{p}/target"), &mut target)?;
        let best = match (
            ck.manifest.counters.get(&format!("{p}/best/step")),
            ck.manifest.counters.get(&format!("{p}/best/successes")),
        ) {
            (Some(&step), Some(&successes)) => {
                let mut net = self.online.clone();
                ck.load_params(&format!("{p}/policy"), net.net_mut().params_mut())?;
                Some(Kept { net, at: step, successes })
            }
            (None, None) => None,
            _ => {
                return Err(AgentsError::IncompatibleCheckpoint {
                    what: "drqn: a best iterate needs both its step and its successes".into(),
                });
            }
        };
        let mut optimizer = self.optimizer.clone();
        ck.load_optimizer(&format!("{p}/adam"), &mut optimizer, &online)?;
        let explore = ck.rng(&format!("{p}/explore"))?;
        let sampler = ck.rng(&format!("{p}/sampler"))?;
        let snapshot = history_reader::load_envs(ck, p, self.config.envs)?;
        let state = if self.config.history == HistoryLen::Full {
            Some(history_reader::load_state(
                ck,
                &format!("{p}/state"),
                self.config.envs,
                self.config.lstm_hidden,
            )?)
        } else {
            None
        };
        let replay = self.read_replay(ck)?;
        let env_steps = history_reader::counter(ck, "env_steps")?;
        let updates = history_reader::counter(ck, &format!("{p}/updates"))?;
        self.envs.restore(&snapshot)?;
        self.rebuild_current(&snapshot)?;
        self.online.net_mut().params_mut().copy_from(&online);
        self.target.net_mut().params_mut().copy_from(&target);
        self.optimizer = optimizer;
        self.explore = explore;
        self.sampler = sampler;
        if let Some(s) = state {
            self.reader.set_state(s);
        }
        self.replay = replay;
        self.env_steps = env_steps;
        self.updates = updates;
        self.best = best;
        self.last_validation = f64::NAN;
        self.sums = Sums::default();
        Ok(())
    }
}

/// Plays evaluation episodes ε-greedily on `net`'s Q-values, under [`Trainer::evaluate`]'s
/// seeding rule.
fn evaluate_q<E: Env>(
    net: &mut LstmQNet,
    history: HistoryLen,
    make_env: &dyn Fn() -> E,
    episodes: u64,
    seed: u64,
    epsilon: f32,
) -> Result<EvalStats> {
    let n_actions = net.net().config().heads[0].d_out;
    history_reader::evaluate_histories(net.net_mut(), history, make_env, episodes, seed, |row, rng| {
        let explore = seed::unit_f32(rng) < epsilon;
        let random = seed::below(rng, n_actions as u64) as usize;
        policy::argmax(row).map(|a| if explore { random } else { a })
    })
}

impl<E: Env> Drqn<E> {
    /// The replay buffer of a checkpoint, every length and action checked.
    fn read_replay(&self, ck: &Checkpoint) -> Result<EpisodeReplay> {
        let p = PREFIX;
        let bad = |what: String| AgentsError::IncompatibleCheckpoint { what };
        let (_, steps) = ck.tensor(&format!("{p}/replay/steps"))?;
        let (_, actions) = ck.tensor(&format!("{p}/replay/actions"))?;
        let (_, rewards) = ck.tensor(&format!("{p}/replay/rewards"))?;
        let (_, lengths) = ck.tensor(&format!("{p}/replay/lengths"))?;
        let (_, terminated) = ck.tensor(&format!("{p}/replay/terminated"))?;
        if terminated.len() != lengths.len() {
            return Err(bad("replay: one terminal flag per episode".into()));
        }
        let mut replay = EpisodeReplay::new(self.config.replay_capacity);
        let (mut s0, mut a0) = (0usize, 0usize);
        for (&len, &term) in lengths.iter().zip(&terminated) {
            if !(len.is_finite() && len >= 1.0 && len.fract() == 0.0 && len < 16_777_216.0) {
                return Err(bad(format!("replay: episode length {len} is not a positive integer")));
            }
            let len = len as usize;
            let n_steps = (len + 1) * self.width;
            let steps =
                steps.get(s0..s0 + n_steps).ok_or_else(|| bad("replay: step inputs are truncated".into()))?;
            let acts =
                actions.get(a0..a0 + len).ok_or_else(|| bad("replay: actions are truncated".into()))?;
            let rews =
                rewards.get(a0..a0 + len).ok_or_else(|| bad("replay: rewards are truncated".into()))?;
            let acts = acts
                .iter()
                .map(|&a| {
                    if a.is_finite() && a >= 0.0 && a.fract() == 0.0 && (a as usize) < self.n_actions {
                        Ok(a as usize)
                    } else {
                        Err(bad(format!("replay: {a} is not an action")))
                    }
                })
                .collect::<Result<Vec<_>>>()?;
            replay.push(StoredEpisode {
                steps: steps.to_vec(),
                actions: acts,
                rewards: rews.to_vec(),
                terminated: term != 0.0,
            });
            s0 += n_steps;
            a0 += len;
        }
        if s0 != steps.len() || a0 != actions.len() || a0 != rewards.len() {
            return Err(bad("replay: tensors hold more than the episodes they describe".into()));
        }
        Ok(replay)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(len: usize, tag: f32) -> StoredEpisode {
        StoredEpisode {
            steps: vec![tag; (len + 1) * 2],
            actions: vec![0; len],
            rewards: vec![tag; len],
            terminated: true,
        }
    }

    #[test]
    fn replay_evicts_whole_old_episodes_and_covers_every_transition_equally() {
        let mut r = EpisodeReplay::new(10);
        r.push(episode(4, 1.0));
        r.push(episode(3, 2.0));
        r.push(episode(5, 3.0));
        // 12 > 10: the first episode went.
        assert_eq!(r.transitions(), 8);
        assert_eq!(r.episodes().map(|e| e.rewards[0]).collect::<Vec<_>>(), vec![2.0, 3.0]);
        // Sequences of up to 4 transitions, clipped to their episode: each of the 8
        // transitions lies in 4 of the 3 + 3 + 5 + 3 = 14 equally likely draws.
        let mut rng = seed::rng(1, &[]);
        let mut counts = [0usize; 8];
        let draws = 14_000;
        for _ in 0..draws {
            let (e, first, end) = r.sample_sequence(&mut rng, 4);
            assert!(first < end && end <= e.len() && end - first <= 4);
            let base = if e.rewards[0] == 2.0 { 0 } else { 3 };
            for t in first..end {
                counts[base + t] += 1;
            }
        }
        for c in counts {
            assert!((c as f64 / 4000.0 - 1.0).abs() < 0.06, "{counts:?}");
        }
        // Length 1 is uniform over transitions.
        let mut counts = [0usize; 8];
        for _ in 0..16_000 {
            let (e, first, end) = r.sample_sequence(&mut rng, 1);
            assert_eq!(end, first + 1);
            counts[if e.rewards[0] == 2.0 { first } else { 3 + first }] += 1;
        }
        for c in counts {
            assert!((c as f64 / 2000.0 - 1.0).abs() < 0.1, "{counts:?}");
        }
    }

    #[test]
    fn the_learning_rate_is_constant_by_default_and_its_final_fraction_is_checked() {
        assert_eq!(DrqnConfig::default().lr_at(10_000), DrqnConfig::default().lr);
        for bad in [-0.1, 1.5, f32::NAN] {
            assert!(DrqnConfig { lr_final_frac: bad, ..DrqnConfig::default() }.validate().is_err(), "{bad}");
        }
    }

    #[test]
    fn epsilon_decays_linearly_then_stays() {
        let c = DrqnConfig {
            epsilon_start: 1.0,
            epsilon_end: 0.1,
            epsilon_decay_steps: 100,
            ..DrqnConfig::default()
        };
        assert_eq!(c.epsilon(0), 1.0);
        assert!((c.epsilon(50) - 0.55).abs() < 1e-6);
        assert!((c.epsilon(100) - 0.1).abs() < 1e-6);
        assert!((c.epsilon(10_000) - 0.1).abs() < 1e-6);
        let c = DrqnConfig { learning_starts: 100, train_every: 16, ..DrqnConfig::default() };
        assert_eq!(
            (c.updates_due(99), c.updates_due(116), c.updates_due(131), c.updates_due(132)),
            (0, 1, 1, 2)
        );
    }
}
