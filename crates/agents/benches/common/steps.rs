//! The training steps of the workspace at the exact shapes of the PyTorch reference benchmark
//! (`torch_bench.py` in the project's benchmark notes), each as a closure that runs one
//! iteration: the hand-written passes, and the same networks built from stock candle layers
//! with autograd. `train.rs` times them with criterion, `gate.rs` in interleaved pairs.
//!
//! Every closure owns its network, optimiser and inputs, so two closures never share state and
//! a closure's time does not depend on what ran before it.

use agents::kernels::Backend;
use agents::loss::A2cCoefs;
use agents::nn::{HeadRows, LstmState};
use agents::stock::{self, StockMlpNet, StockRecurrentNet};
use agents::{
    ActorCritic, Adam, AdamConfig, LstmPolicy, MlpActorCritic, MlpShape, Optimizer, RecurrentShape, RmsProp,
    RmsPropConfig, SeqInput, optim::clip_coefficient, policy,
};
use candle_core::{DType, Device, Tensor};
use candle_nn::Optimizer as _;
use rl_core::seed;
use std::hint::black_box;

pub const N_ENV: usize = 16;
pub const N_STEP: usize = 5;
pub const H: usize = 256;
pub const NA: usize = 4;

/// One iteration of a step.
pub type Step = Box<dyn FnMut()>;

/// Synthetic Finger-shaped inputs `[steps, batch, 6]`: `θ/2 ∈ {0, ½, 1}`, `x_c/40`, one-hot
/// previous action (the reference script's `synth_obs`).
pub fn synth_obs(steps: usize, batch: usize, rng: &mut rand_pcg::Pcg64) -> Vec<f32> {
    let mut x = vec![0.0f32; steps * batch * 6];
    for row in x.chunks_exact_mut(6) {
        row[0] = seed::below(rng, 3) as f32 / 2.0;
        row[1] = seed::below(rng, 41) as f32 / 40.0;
        row[2 + seed::below(rng, 4) as usize] = 1.0;
    }
    x
}

struct A2cData {
    obs: Vec<f32>,
    actions: Vec<usize>,
    returns: Vec<f32>,
    masks: Vec<f32>,
}

fn a2c_data() -> A2cData {
    let mut r = seed::rng(1234, &[]);
    let obs = synth_obs(N_STEP, N_ENV, &mut r);
    let actions = (0..N_STEP * N_ENV).map(|_| seed::below(&mut r, NA as u64) as usize).collect();
    let returns = (0..N_STEP * N_ENV).map(|_| agents::init::normal(&mut r) as f32).collect();
    let masks = (0..N_STEP * N_ENV).map(|_| if seed::unit_f32(&mut r) > 0.05 { 1.0 } else { 0.0 }).collect();
    A2cData { obs, actions, returns, masks }
}

fn actor_critic() -> ActorCritic {
    ActorCritic::new(&RecurrentShape::default(), &mut seed::rng(0, &[seed::streams::INIT]), Backend::Auto)
        .expect("the default shape builds")
}

/// One A2C-LSTM update of the actor-critic `ac` on the rollout `d`, from the carried state.
fn a2c_update(ac: &mut ActorCritic, opt: &mut RmsProp, state: &mut LstmState, d: &A2cData) {
    let input = SeqInput { x: &d.obs, steps: N_STEP, batch: N_ENV, init: Some(state), masks: Some(&d.masks) };
    let stats = ac.a2c_loss_and_grad(&input, &d.actions, &d.returns, A2cCoefs::default());
    *state = ac.net().seq_final_state();
    let net = ac.net_mut();
    let (_, coef) = clip_coefficient(&[net.grads()], 0.5);
    let (p, g) = net.params_and_grads();
    opt.step_scaled(p, g, coef);
    black_box(stats);
}

/// (a) `train/a2c_lstm_update`: LSTM(6→256) and actor/critic MLPs, 16 envs × 5 steps
/// re-evaluated from the carried, masked state; A2C loss; clip 0.5; RMSprop.
pub fn a2c_lstm_update() -> Step {
    let d = a2c_data();
    let mut ac = actor_critic();
    let mut opt = RmsProp::new(RmsPropConfig::default(), ac.net().params().as_slice().len()).expect("config");
    let mut state = LstmState::zeros(N_ENV, H);
    Box::new(move || a2c_update(&mut ac, &mut opt, &mut state, &d))
}

/// (a') `train/a2c_lstm_iteration`: the 5 acting steps with sampling, then the update.
pub fn a2c_lstm_iteration() -> Step {
    let d = a2c_data();
    let mut ac = actor_critic();
    let mut opt = RmsProp::new(RmsPropConfig::default(), ac.net().params().as_slice().len()).expect("config");
    let mut state = LstmState::zeros(N_ENV, H);
    let mut act_rng = seed::rng(0, &[seed::streams::ACT]);
    let mut actions = vec![0usize; N_ENV];
    Box::new(move || {
        let mut s = state.clone();
        for t in 0..N_STEP {
            let (logits, _) = ac.act(
                &d.obs[t * N_ENV * 6..(t + 1) * N_ENV * 6],
                &mut s,
                Some(&d.masks[t * N_ENV..(t + 1) * N_ENV]),
            );
            policy::sample_rows(logits, NA, &mut act_rng, &mut actions);
        }
        a2c_update(&mut ac, &mut opt, &mut state, &d);
    })
}

/// (a) on stock candle: the same net and rollout, autograd, RMSprop as a candle `Optimizer`.
pub fn stock_a2c_lstm_update() -> Step {
    let d = a2c_data();
    let ac = actor_critic();
    let st = StockRecurrentNet::from_net(ac.net()).expect("stock net");
    let dev = Device::Cpu;
    let obs = Tensor::from_slice(&d.obs, (N_STEP, N_ENV, 6), &dev).expect("tensor");
    let masks = Tensor::from_slice(&d.masks, (N_STEP, N_ENV), &dev).expect("tensor");
    let acts: Vec<u32> = d.actions.iter().map(|&a| a as u32).collect();
    let acts = Tensor::from_slice(&acts, N_STEP * N_ENV, &dev).expect("tensor");
    let rets = Tensor::from_slice(&d.returns, N_STEP * N_ENV, &dev).expect("tensor");
    let mut sopt = stock::StockRmsProp::new(st.vars().to_vec(), RmsPropConfig::default()).expect("config");
    let zeros = Tensor::zeros((N_ENV, H), DType::F32, &dev).expect("tensor");
    let (mut h, mut cs) = (zeros.clone(), zeros);
    Box::new(move || {
        let (outs, (h1, c1)) =
            st.forward_seq(&obs, Some((&h, &cs)), Some(&masks), HeadRows::All).expect("forward");
        let loss = stock::a2c_loss(&outs[0], &outs[1], &acts, &rets, A2cCoefs::default()).expect("loss");
        let mut grads = loss.backward().expect("backward");
        stock::clip_grad_norm(&mut grads, st.vars(), 0.5).expect("clip");
        sopt.step(&grads).expect("step");
        h = h1.detach();
        cs = c1.detach();
    })
}

struct BcData {
    x: Vec<f32>,
    y: Vec<usize>,
}

const BC_T: usize = 16;
const BC_B: usize = 64;

fn bc_data() -> BcData {
    let mut r = seed::rng(1234, &[1]);
    let x = synth_obs(BC_T, BC_B, &mut r);
    let y = (0..BC_T * BC_B).map(|_| seed::below(&mut r, NA as u64) as usize).collect();
    BcData { x, y }
}

fn bc_targets(d: &BcData, rows: HeadRows) -> Vec<usize> {
    if rows == HeadRows::Last { d.y[(BC_T - 1) * BC_B..].to_vec() } else { d.y.clone() }
}

fn lstm_policy() -> LstmPolicy {
    LstmPolicy::new(&RecurrentShape::default(), &mut seed::rng(0, &[seed::streams::INIT]), Backend::Auto)
        .expect("the default shape builds")
}

/// (b) `train/bc_lstm_update` (`rows = Last`) and `train/bc_lstm_update_all` (`All`): 64
/// windows × 16 steps from zero state, cross-entropy, Adam.
pub fn bc_lstm_update(rows: HeadRows) -> Step {
    let d = bc_data();
    let targets = bc_targets(&d, rows);
    let mut net = lstm_policy();
    let mut opt = Adam::new(AdamConfig::default(), net.net().params().as_slice().len()).expect("config");
    Box::new(move || {
        let input = SeqInput { x: &d.x, steps: BC_T, batch: BC_B, init: None, masks: None };
        let s = net.bc_loss_and_grad(&input, rows, &targets, None);
        let (p, g) = net.net_mut().params_and_grads();
        opt.step(p, g);
        black_box(s);
    })
}

/// (b) on stock candle: the same net, `candle_nn::AdamW` with zero weight decay (Adam).
pub fn stock_bc_lstm_update(rows: HeadRows) -> Step {
    let d = bc_data();
    let targets = bc_targets(&d, rows);
    let net = lstm_policy();
    let st = StockRecurrentNet::from_net(net.net()).expect("stock net");
    let dev = Device::Cpu;
    let xt = Tensor::from_slice(&d.x, (BC_T, BC_B, 6), &dev).expect("tensor");
    let yt: Vec<u32> = targets.iter().map(|&a| a as u32).collect();
    let yt = Tensor::from_slice(&yt, targets.len(), &dev).expect("tensor");
    let params = candle_nn::ParamsAdamW { lr: 1e-3, weight_decay: 0.0, ..Default::default() };
    let mut sopt = candle_nn::AdamW::new(st.vars().to_vec(), params).expect("config");
    Box::new(move || {
        let (outs, _) = st.forward_seq(&xt, None, None, rows).expect("forward");
        let loss = candle_nn::loss::cross_entropy(&outs[0], &yt).expect("loss");
        sopt.backward_step(&loss).expect("step");
    })
}

struct BeliefData {
    x: Vec<f32>,
    actions: Vec<usize>,
    returns: Vec<f32>,
}

const BELIEF_ROWS: usize = N_ENV * N_STEP;

fn belief_data() -> BeliefData {
    let shape = MlpShape::default();
    let mut r = seed::rng(1234, &[2]);
    let mut x = vec![0.0f32; BELIEF_ROWS * shape.d_in];
    for row in x.chunks_exact_mut(shape.d_in) {
        row[0] = seed::unit_f32(&mut r);
        row[1] = seed::unit_f32(&mut r);
        let b = &mut row[2..];
        b.iter_mut().for_each(|v| *v = seed::unit_f32(&mut r));
        let s: f32 = b.iter().sum();
        b.iter_mut().for_each(|v| *v /= s);
    }
    let actions = (0..BELIEF_ROWS).map(|_| seed::below(&mut r, NA as u64) as usize).collect();
    let returns = (0..BELIEF_ROWS).map(|_| agents::init::normal(&mut r) as f32).collect();
    BeliefData { x, actions, returns }
}

fn belief_net() -> MlpActorCritic {
    MlpActorCritic::new(&MlpShape::default(), &mut seed::rng(0, &[seed::streams::INIT]), Backend::Auto)
        .expect("the default shape builds")
}

/// (c) `train/belief_mlp_update`: 1683 → 256 → 256 → actor 4 / critic 1, batch 80, A2C loss,
/// clip 0.5, RMSprop.
pub fn belief_mlp_update() -> Step {
    let d = belief_data();
    let mut net = belief_net();
    let mut opt =
        RmsProp::new(RmsPropConfig::default(), net.net().params().as_slice().len()).expect("config");
    Box::new(move || {
        let s = net.a2c_loss_and_grad(&d.x, BELIEF_ROWS, &d.actions, &d.returns, A2cCoefs::default());
        let n = net.net_mut();
        let (_, coef) = clip_coefficient(&[n.grads()], 0.5);
        let (p, g) = n.params_and_grads();
        opt.step_scaled(p, g, coef);
        black_box(s);
    })
}

/// (c) on stock candle.
pub fn stock_belief_mlp_update() -> Step {
    let d = belief_data();
    let net = belief_net();
    let st = StockMlpNet::from_net(net.net()).expect("stock net");
    let dev = Device::Cpu;
    let xt = Tensor::from_slice(&d.x, (BELIEF_ROWS, MlpShape::default().d_in), &dev).expect("tensor");
    let acts: Vec<u32> = d.actions.iter().map(|&a| a as u32).collect();
    let acts = Tensor::from_slice(&acts, BELIEF_ROWS, &dev).expect("tensor");
    let rets = Tensor::from_slice(&d.returns, BELIEF_ROWS, &dev).expect("tensor");
    let mut sopt = stock::StockRmsProp::new(st.vars().to_vec(), RmsPropConfig::default()).expect("config");
    Box::new(move || {
        let outs = st.forward(&xt).expect("forward");
        let loss = stock::a2c_loss(&outs[0], &outs[1], &acts, &rets, A2cCoefs::default()).expect("loss");
        let mut grads = loss.backward().expect("backward");
        stock::clip_grad_norm(&mut grads, st.vars(), 0.5).expect("clip");
        sopt.step(&grads).expect("step");
    })
}

/// (d) `infer/lstm_actor_b{batch}`: one LSTM step and the actor head.
pub fn lstm_actor(batch: usize) -> Step {
    let mut ac = actor_critic();
    let x = synth_obs(1, batch, &mut seed::rng(1234, &[3]));
    let mut state = LstmState::zeros(batch, H);
    Box::new(move || {
        black_box(ac.act_policy(&x, &mut state, None)[0]);
    })
}

/// (d) on stock candle.
pub fn stock_lstm_actor(batch: usize) -> Step {
    let ac = actor_critic();
    let st = StockRecurrentNet::from_net(ac.net()).expect("stock net");
    let dev = Device::Cpu;
    let x = synth_obs(1, batch, &mut seed::rng(1234, &[3]));
    let xt = Tensor::from_slice(&x, (batch, 6), &dev).expect("tensor");
    let z = Tensor::zeros((batch, H), DType::F32, &dev).expect("tensor");
    Box::new(move || {
        black_box(st.step(&xt, &z, &z, &[0]).expect("step"));
    })
}

/// Builds one bench's step.
pub type Build = fn() -> Step;

/// Every bench of `train.rs`, by criterion id, in the order they run.
pub fn all() -> Vec<(&'static str, Build)> {
    vec![
        ("train/a2c_lstm_update", a2c_lstm_update),
        ("train/a2c_lstm_iteration", a2c_lstm_iteration),
        ("stock/a2c_lstm_update", stock_a2c_lstm_update),
        ("train/bc_lstm_update", || bc_lstm_update(HeadRows::Last)),
        ("stock/bc_lstm_update", || stock_bc_lstm_update(HeadRows::Last)),
        ("train/bc_lstm_update_all", || bc_lstm_update(HeadRows::All)),
        ("stock/bc_lstm_update_all", || stock_bc_lstm_update(HeadRows::All)),
        ("train/belief_mlp_update", belief_mlp_update),
        ("stock/belief_mlp_update", stock_belief_mlp_update),
        ("infer/lstm_actor_b1", || lstm_actor(1)),
        ("stock/lstm_actor_b1", || stock_lstm_actor(1)),
        ("infer/lstm_actor_b16", || lstm_actor(16)),
        ("stock/lstm_actor_b16", || stock_lstm_actor(16)),
    ]
}

/// Sets what every bench of these steps needs before anything else runs: one thread for
/// candle's matrix products (the hand-written kernels never start one), and a valid
/// `FINGER_SIMD`.
pub fn single_threaded_setup() {
    // SAFETY: called first in `main`, before any thread has been started, so changing the
    // process environment cannot race with a reader.
    unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    if let Err(e) = isa::check_override() {
        panic!("{e}");
    }
}
