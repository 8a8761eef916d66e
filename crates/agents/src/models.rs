//! The networks the algorithms use, as typed wrappers over [`RecurrentNet`] and [`MlpNet`]
//! with their loss wired in:
//! - [`ActorCritic`]: LSTM → actor and critic MLPs (the recurrent A2C/A3C agent);
//! - [`MlpActorCritic`]: tanh trunk → actor and critic linear heads (the belief and state
//!   experts);
//! - [`LstmPolicy`]: LSTM → actor MLP trained by cross-entropy (BC, DAgger);
//! - [`LstmQNet`]: LSTM → Q MLP trained on Huber TD errors (DRQN; its target network is a
//!   second `LstmQNet` whose parameters are copied over).
//!
//! Each `*_and_grad` method runs the forward pass, evaluates the loss and runs the backward
//! pass into fresh gradients (what `zero_grad` then `backward` give, without the zeroing pass), leaving the gradients in `net().grads()` for clipping and an
//! optimiser step (local, or pushed to [`crate::optim::Shared`] parameters). The asymmetric
//! actor-critic is a [`LstmPolicy`]-shaped [`RecurrentNet`] plus an [`MlpNet`] critic on the
//! privileged input, with [`crate::loss::policy_gradient`] and [`crate::loss::value_mse`].

use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::kernels::Backend;
use crate::loss::{self, A2cCoefs, A2cStats, CeStats, TdStats};
use crate::nn::{
    HeadConfig, HeadRows, LstmInit, LstmState, MlpNet, MlpNetConfig, RecurrentNet, RecurrentNetConfig,
};

/// A window (or rollout) of recurrent inputs: `x` is `[steps, batch, d_in]`, time-major.
#[derive(Clone, Copy, Debug)]
pub struct SeqInput<'a> {
    /// The inputs, time-major.
    pub x: &'a [f32],
    /// Steps `T`.
    pub steps: usize,
    /// Rows per step `B`.
    pub batch: usize,
    /// State before the first step (`None`: zeros, the DAgger/DRQN windows).
    pub init: Option<&'a LstmState>,
    /// `[T, B]` masks multiplied into the state before each step (`None`: no episode starts
    /// inside the window).
    pub masks: Option<&'a [f32]>,
}

/// Shape of the recurrent agents: the paper's LSTM of 256 on `[obs, one-hot previous action]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecurrentShape {
    /// Input width (6 for Finger: `θ/2, x_c/40` and the previous action one-hot).
    pub d_in: usize,
    /// Number of actions (4).
    pub n_actions: usize,
    /// LSTM width (256).
    pub hidden: usize,
    /// Hidden widths of each head MLP (`[256, 256]`, the shape of the reference benchmark).
    pub head_hidden: Vec<usize>,
    /// LSTM initialisation.
    pub lstm_init: LstmInit,
}

impl Default for RecurrentShape {
    fn default() -> Self {
        Self {
            d_in: 6,
            n_actions: 4,
            hidden: 256,
            head_hidden: vec![256, 256],
            lstm_init: LstmInit::Orthogonal,
        }
    }
}

impl RecurrentShape {
    /// The network of an [`LstmPolicy`] of this shape (one head of logits).
    pub fn policy_net(&self) -> RecurrentNetConfig {
        self.net(vec![HeadConfig::policy(self.head_hidden.clone(), self.n_actions)])
    }

    /// The network of an [`LstmQNet`] of this shape (one head of Q-values).
    pub fn q_net(&self) -> RecurrentNetConfig {
        self.net(vec![HeadConfig::q(self.head_hidden.clone(), self.n_actions)])
    }

    fn net(&self, heads: Vec<HeadConfig>) -> RecurrentNetConfig {
        RecurrentNetConfig {
            d_in: self.d_in,
            hidden: self.hidden,
            lstm_init: self.lstm_init,
            hidden_gain: std::f32::consts::SQRT_2,
            heads,
        }
    }
}

fn targets_len(input: &SeqInput<'_>, rows: HeadRows) -> usize {
    match rows {
        HeadRows::All => input.steps * input.batch,
        HeadRows::Last => input.batch,
    }
}

/// LSTM → actor (logits) and critic (value) MLPs.
#[derive(Clone, Debug)]
pub struct ActorCritic {
    net: RecurrentNet,
    n_actions: usize,
    dlogits: Vec<f32>,
    dvalues: Vec<f32>,
}

impl ActorCritic {
    /// Head indices inside [`ActorCritic::net`].
    pub const ACTOR: usize = 0;
    /// The critic head's index.
    pub const CRITIC: usize = 1;

    /// Builds and initialises the network from `rng`.
    pub fn new(shape: &RecurrentShape, rng: &mut Pcg64, backend: Backend) -> Result<Self> {
        let heads = vec![
            HeadConfig::policy(shape.head_hidden.clone(), shape.n_actions),
            HeadConfig::value(shape.head_hidden.clone()),
        ];
        let net = RecurrentNet::new(shape.net(heads), rng, backend)?;
        Ok(Self { net, n_actions: shape.n_actions, dlogits: Vec::new(), dvalues: Vec::new() })
    }

    /// The underlying network (parameters, gradients, layout).
    pub fn net(&self) -> &RecurrentNet {
        &self.net
    }

    /// The underlying network, mutably.
    pub fn net_mut(&mut self) -> &mut RecurrentNet {
        &mut self.net
    }

    /// One acting step: masks and advances `state` with `obs` (`batch × d_in`); returns the
    /// logits (`batch × n_actions`) and values (`batch`).
    pub fn act(&mut self, obs: &[f32], state: &mut LstmState, masks: Option<&[f32]>) -> (&[f32], &[f32]) {
        self.net.step(obs, state, masks, &[Self::ACTOR, Self::CRITIC]);
        (self.net.step_output(Self::ACTOR), self.net.step_output(Self::CRITIC))
    }

    /// One acting step evaluating the actor only (greedy evaluation, the inference benchmark).
    pub fn act_policy(&mut self, obs: &[f32], state: &mut LstmState, masks: Option<&[f32]>) -> &[f32] {
        self.net.step(obs, state, masks, &[Self::ACTOR]);
        self.net.step_output(Self::ACTOR)
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// Re-evaluates a stored rollout (`T·B` rows) and leaves the A2C loss's gradients in
    /// `net().grads()`. `actions` and `returns` are `[T, B]`. The state after the rollout is
    /// [`RecurrentNet::seq_final_state`].
    pub fn a2c_loss_and_grad(
        &mut self,
        input: &SeqInput<'_>,
        actions: &[usize],
        returns: &[f32],
        coefs: A2cCoefs,
    ) -> A2cStats {
        let n = input.steps * input.batch;
        self.net.forward_seq(input.x, input.steps, input.batch, input.init, input.masks, HeadRows::All);
        self.dlogits.resize(n * self.n_actions, 0.0);
        self.dvalues.resize(n, 0.0);
        let stats = loss::a2c(
            self.net.seq_output(Self::ACTOR),
            self.net.seq_output(Self::CRITIC),
            self.n_actions,
            actions,
            returns,
            coefs,
            &mut self.dlogits,
            &mut self.dvalues,
        );
        self.net.backward_seq_fresh(&[Some(&self.dlogits), Some(&self.dvalues)]);
        stats
    }
}

/// Shape of the MLP experts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpShape {
    /// Input width (1,683 for the belief expert `[θ/2, x_c/40, belief 41×41]`, 4 for the
    /// state expert).
    pub d_in: usize,
    /// Number of actions.
    pub n_actions: usize,
    /// Shared trunk widths (`[256, 256]`).
    pub trunk: Vec<usize>,
}

impl Default for MlpShape {
    fn default() -> Self {
        Self { d_in: 2 + 41 * 41, n_actions: 4, trunk: vec![256, 256] }
    }
}

/// Tanh trunk → actor and critic linear heads (the reference benchmark's `BeliefAC`).
#[derive(Clone, Debug)]
pub struct MlpActorCritic {
    net: MlpNet,
    n_actions: usize,
    dlogits: Vec<f32>,
    dvalues: Vec<f32>,
}

impl MlpActorCritic {
    /// The actor head's index inside [`MlpActorCritic::net`].
    pub const ACTOR: usize = 0;
    /// The critic head's index.
    pub const CRITIC: usize = 1;

    /// Builds and initialises the network from `rng`.
    pub fn new(shape: &MlpShape, rng: &mut Pcg64, backend: Backend) -> Result<Self> {
        let config = MlpNetConfig {
            d_in: shape.d_in,
            trunk: shape.trunk.clone(),
            hidden_gain: std::f32::consts::SQRT_2,
            heads: vec![HeadConfig::policy(vec![], shape.n_actions), HeadConfig::value(vec![])],
        };
        let net = MlpNet::new(config, rng, backend)?;
        Ok(Self { net, n_actions: shape.n_actions, dlogits: Vec::new(), dvalues: Vec::new() })
    }

    /// The underlying network.
    pub fn net(&self) -> &MlpNet {
        &self.net
    }

    /// The underlying network, mutably.
    pub fn net_mut(&mut self) -> &mut MlpNet {
        &mut self.net
    }

    /// Logits (`rows × n_actions`) and values (`rows`) for `rows` observations.
    pub fn act(&mut self, obs: &[f32], rows: usize) -> (&[f32], &[f32]) {
        self.net.forward(obs, rows, None);
        (self.net.output(Self::ACTOR), self.net.output(Self::CRITIC))
    }

    /// The A2C loss on `rows` stored steps, gradients left in `net().grads()`.
    pub fn a2c_loss_and_grad(
        &mut self,
        obs: &[f32],
        rows: usize,
        actions: &[usize],
        returns: &[f32],
        coefs: A2cCoefs,
    ) -> A2cStats {
        self.net.forward(obs, rows, None);
        self.dlogits.resize(rows * self.n_actions, 0.0);
        self.dvalues.resize(rows, 0.0);
        let stats = loss::a2c(
            self.net.output(Self::ACTOR),
            self.net.output(Self::CRITIC),
            self.n_actions,
            actions,
            returns,
            coefs,
            &mut self.dlogits,
            &mut self.dvalues,
        );
        self.net.backward_fresh(&[Some(&self.dlogits), Some(&self.dvalues)]);
        stats
    }
}

/// LSTM → actor MLP, trained by cross-entropy on expert labels (BC, DAgger).
#[derive(Clone, Debug)]
pub struct LstmPolicy {
    net: RecurrentNet,
    n_actions: usize,
    dlogits: Vec<f32>,
    /// The state head's output gradient, kept between minibatches.
    dstate: Vec<f32>,
}

impl LstmPolicy {
    /// Builds and initialises the network from `rng`.
    pub fn new(shape: &RecurrentShape, rng: &mut Pcg64, backend: Backend) -> Result<Self> {
        let net = RecurrentNet::new(shape.policy_net(), rng, backend)?;
        Ok(Self { net, n_actions: shape.n_actions, dlogits: Vec::new(), dstate: Vec::new() })
    }

    /// The underlying network.
    pub fn net(&self) -> &RecurrentNet {
        &self.net
    }

    /// The underlying network, mutably.
    pub fn net_mut(&mut self) -> &mut RecurrentNet {
        &mut self.net
    }

    /// One acting step; returns the logits.
    pub fn act(&mut self, obs: &[f32], state: &mut LstmState, masks: Option<&[f32]>) -> &[f32] {
        self.net.step(obs, state, masks, &[0]);
        self.net.step_output(0)
    }

    /// The logits over a window (no gradient kept beyond the cache): `rows` picks every step
    /// or the last.
    pub fn logits(&mut self, input: &SeqInput<'_>, rows: HeadRows) -> &[f32] {
        self.net.forward_seq(input.x, input.steps, input.batch, input.init, input.masks, rows);
        self.net.seq_output(0)
    }

    /// A policy with a second head that predicts the `state_dim` privileged features of the
    /// state from the LSTM state (trained by [`LstmPolicy::bc_loss_and_grad_with`]); acting
    /// reads the policy head only, and a policy loaded without the second head
    /// ([`RecurrentShape::policy_net`]) reads the same parameters by name.
    pub fn with_state_head(
        shape: &RecurrentShape,
        state_dim: usize,
        rng: &mut Pcg64,
        backend: Backend,
    ) -> Result<Self> {
        let mut config = shape.policy_net();
        config.heads.push(HeadConfig {
            name: STATE_HEAD.into(),
            hidden: shape.head_hidden.clone(),
            d_out: state_dim,
            out_gain: 1.0,
        });
        let net = RecurrentNet::new(config, rng, backend)?;
        Ok(Self { net, n_actions: shape.n_actions, dlogits: Vec::new(), dstate: Vec::new() })
    }

    /// Cross-entropy against `targets` (`B` labels for [`HeadRows::Last`], `T·B` for
    /// [`HeadRows::All`]), optionally weighted; gradients left in `net().grads()`.
    ///
    /// # Panics
    /// If `targets` does not match `rows`.
    pub fn bc_loss_and_grad(
        &mut self,
        input: &SeqInput<'_>,
        rows: HeadRows,
        targets: &[usize],
        weights: Option<&[f32]>,
    ) -> CeStats {
        self.bc_loss_and_grad_with(
            input,
            rows,
            BcTargets { labels: targets, probs: None, weights, state: None },
        )
        .0
    }

    /// [`LstmPolicy::bc_loss_and_grad`] against target distributions `probs` (one row of
    /// `n_actions` per label; [`loss::soft_cross_entropy`]); `labels` score the accuracy.
    ///
    /// # Panics
    /// If `labels` or `probs` does not match `rows`.
    pub fn bc_soft_loss_and_grad(
        &mut self,
        input: &SeqInput<'_>,
        rows: HeadRows,
        labels: &[usize],
        probs: &[f32],
        weights: Option<&[f32]>,
    ) -> CeStats {
        self.bc_loss_and_grad_with(
            input,
            rows,
            BcTargets { labels, probs: Some(probs), weights, state: None },
        )
        .0
    }

    /// The behaviour-cloning loss of [`BcTargets`] and its gradient, left in `net().grads()`:
    /// the cross-entropy to the labels or distributions, plus, with `state`, its weight times
    /// the squared error of the state head ([`loss::squared_error`]). Returns the
    /// cross-entropy's statistics and the squared error (0 without `state`).
    ///
    /// # Panics
    /// If a target does not match `rows`, or `state` is given to a net without a state head.
    pub fn bc_loss_and_grad_with(
        &mut self,
        input: &SeqInput<'_>,
        rows: HeadRows,
        t: BcTargets<'_>,
    ) -> (CeStats, f32) {
        let n = targets_len(input, rows);
        assert_eq!(t.labels.len(), n, "BC: {} labels for {n} rows", t.labels.len());
        self.net.forward_seq(input.x, input.steps, input.batch, input.init, input.masks, rows);
        self.dlogits.resize(n * self.n_actions, 0.0);
        let out = self.net.seq_output(0);
        let stats = match t.probs {
            Some(q) => {
                loss::soft_cross_entropy(out, self.n_actions, q, t.labels, t.weights, &mut self.dlogits)
            }
            None => loss::cross_entropy(out, self.n_actions, t.labels, t.weights, &mut self.dlogits),
        };
        // The policy head and, with `with_state_head`, the state head.
        let mut d_heads: [Option<&[f32]>; 2] = [None; 2];
        let n_heads = self.net.heads().len();
        assert!(n_heads <= d_heads.len(), "a BC policy has at most a policy and a state head");
        d_heads[0] = Some(&self.dlogits);
        let mut state_loss = 0.0;
        if let Some((targets, coef)) = t.state {
            let Some(head) = self.net.head_index(STATE_HEAD) else {
                panic!("a state target for a policy without a state head");
            };
            let width = self.net.heads()[head].d_out();
            self.dstate.resize(n * width, 0.0);
            state_loss = loss::squared_error(
                self.net.seq_output(head),
                targets,
                width,
                t.weights,
                coef,
                &mut self.dstate,
            );
            d_heads[head] = Some(&self.dstate);
        }
        self.net.backward_seq_fresh(&d_heads[..n_heads]);
        (stats, state_loss)
    }
}

/// The name of [`LstmPolicy::with_state_head`]'s second head.
pub const STATE_HEAD: &str = "state";

/// What [`LstmPolicy::bc_loss_and_grad_with`] trains towards, one row per trained decision.
#[derive(Clone, Copy, Debug)]
pub struct BcTargets<'a> {
    /// The expert's actions (the hard targets, and what the accuracy is scored against).
    pub labels: &'a [usize],
    /// The expert's action distributions (`n_actions` per row), trained instead of the labels.
    pub probs: Option<&'a [f32]>,
    /// Per-row weights (`None`: all 1).
    pub weights: Option<&'a [f32]>,
    /// The privileged features of each decision's state and the weight of their prediction.
    pub state: Option<(&'a [f32], f32)>,
}

/// LSTM → Q MLP (DRQN).
#[derive(Clone, Debug)]
pub struct LstmQNet {
    net: RecurrentNet,
    n_actions: usize,
    dq: Vec<f32>,
}

impl LstmQNet {
    /// Builds and initialises the network from `rng`.
    pub fn new(shape: &RecurrentShape, rng: &mut Pcg64, backend: Backend) -> Result<Self> {
        let net = RecurrentNet::new(shape.q_net(), rng, backend)?;
        Ok(Self { net, n_actions: shape.n_actions, dq: Vec::new() })
    }

    /// The underlying network.
    pub fn net(&self) -> &RecurrentNet {
        &self.net
    }

    /// The underlying network, mutably.
    pub fn net_mut(&mut self) -> &mut RecurrentNet {
        &mut self.net
    }

    /// Makes this network's parameters a copy of `online`'s (the target-network update).
    pub fn copy_params_from(&mut self, online: &LstmQNet) {
        self.net.params_mut().copy_from(online.net.params());
    }

    /// A soft target update: every parameter moves the fraction `tau` of the way to the
    /// online network's, `θ' ← θ' + τ (θ − θ')`.
    ///
    /// # Panics
    /// If the two networks have different layouts.
    pub fn move_params_towards(&mut self, online: &LstmQNet, tau: f32) {
        let from = online.net.params().as_slice();
        let to = self.net.params_mut().as_mut_slice();
        assert_eq!(to.len(), from.len(), "a soft update between networks of different shapes");
        for (t, &o) in to.iter_mut().zip(from) {
            *t += tau * (o - *t);
        }
    }

    /// One acting step; returns `Q(s, ·)` per row.
    pub fn q_step(&mut self, obs: &[f32], state: &mut LstmState, masks: Option<&[f32]>) -> &[f32] {
        self.net.step(obs, state, masks, &[0]);
        self.net.step_output(0)
    }

    /// `Q` over a window (`rows × n_actions`).
    pub fn q_values(&mut self, input: &SeqInput<'_>, rows: HeadRows) -> &[f32] {
        self.net.forward_seq(input.x, input.steps, input.batch, input.init, input.masks, rows);
        self.net.seq_output(0)
    }

    /// Huber loss of `Q(s, a)` against constant `targets` on the selected rows; gradients
    /// left in `net().grads()`.
    ///
    /// # Panics
    /// If `actions` or `targets` does not match `rows`.
    #[allow(clippy::too_many_arguments)]
    pub fn td_loss_and_grad(
        &mut self,
        input: &SeqInput<'_>,
        rows: HeadRows,
        actions: &[usize],
        targets: &[f32],
        huber_delta: f32,
        weights: Option<&[f32]>,
    ) -> TdStats {
        let n = targets_len(input, rows);
        assert_eq!(actions.len(), n, "TD: {} actions for {n} rows", actions.len());
        self.net.forward_seq(input.x, input.steps, input.batch, input.init, input.masks, rows);
        self.dq.resize(n * self.n_actions, 0.0);
        let stats = loss::huber_td(
            self.net.seq_output(0),
            self.n_actions,
            actions,
            targets,
            huber_delta,
            weights,
            &mut self.dq,
        );
        self.net.backward_seq_fresh(&[Some(&self.dq)]);
        stats
    }
}
