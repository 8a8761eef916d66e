//! Same seed, same bits: training twice from one root seed gives bitwise-equal weights, and
//! a run saved at step k, loaded into a fresh process state and continued to N equals the run
//! that went straight to N, bit for bit. Covers the recurrent A2C update (acting with sampled
//! actions, carried and masked LSTM state, clipping, RMSprop) and the BC update (Adam).

mod common;

use agents::checkpoint::Checkpoint;
use agents::kernels::Backend;
use agents::loss::A2cCoefs;
use agents::nn::{HeadRows, LstmState};
use agents::{
    ActorCritic, Adam, AdamConfig, LstmPolicy, Optimizer, RecurrentShape, RmsProp, RmsPropConfig, SeqInput,
};
use agents::{clip_grad_norm, policy};
use rand_pcg::Pcg64;
use rl_core::seed::{self, streams};

const T: usize = 5;
const B: usize = 4;

fn shape() -> RecurrentShape {
    RecurrentShape { hidden: 24, head_hidden: vec![16, 16], ..RecurrentShape::default() }
}

/// Everything an A2C run carries from one iteration to the next.
struct A2cRun {
    net: ActorCritic,
    opt: RmsProp,
    state: LstmState,
    act_rng: Pcg64,
    data_rng: Pcg64,
    iteration: u64,
}

impl A2cRun {
    fn new(root: u64) -> Self {
        let net = ActorCritic::new(&shape(), &mut seed::rng(root, &[streams::INIT]), Backend::Auto).unwrap();
        let opt = RmsProp::new(RmsPropConfig::default(), net.net().params().as_slice().len()).unwrap();
        Self {
            net,
            opt,
            state: LstmState::zeros(B, 24),
            act_rng: seed::rng(root, &[streams::ACT, 0]),
            data_rng: seed::rng(root, &[streams::ENV, 0]),
            iteration: 0,
        }
    }

    /// One ikostrikov-style iteration on synthetic observations: act T steps (sampling from
    /// the policy), then re-evaluate the rollout, clip, step.
    fn iterate(&mut self) {
        let mut obs = vec![0.0f32; T * B * 6];
        let mut masks = vec![1.0f32; T * B];
        let mut actions = vec![0usize; T * B];
        let start = self.state.clone();
        let mut state = self.state.clone();
        for t in 0..T {
            for b in 0..B {
                let row = &mut obs[(t * B + b) * 6..(t * B + b + 1) * 6];
                row[0] = seed::below(&mut self.data_rng, 3) as f32 / 2.0;
                row[1] = seed::below(&mut self.data_rng, 41) as f32 / 40.0;
                let prev = if t > 0 { actions[(t - 1) * B + b] } else { 0 };
                row[2 + prev] = 1.0;
                masks[t * B + b] = if seed::below(&mut self.data_rng, 10) == 0 { 0.0 } else { 1.0 };
            }
            let (logits, _) =
                self.net.act(&obs[t * B * 6..(t + 1) * B * 6], &mut state, Some(&masks[t * B..(t + 1) * B]));
            assert!(policy::sample_rows(logits, 4, &mut self.act_rng, &mut actions[t * B..(t + 1) * B]));
        }
        let returns: Vec<f32> = (0..T * B).map(|_| seed::unit_f32(&mut self.data_rng) * 2.0 - 1.0).collect();
        let input = SeqInput { x: &obs, steps: T, batch: B, init: Some(&start), masks: Some(&masks) };
        self.net.a2c_loss_and_grad(&input, &actions, &returns, A2cCoefs::default());
        let final_state = self.net.net().seq_final_state();
        assert_eq!(final_state, state, "the update's window ends where acting ended");
        self.state = final_state;
        let net = self.net.net_mut();
        clip_grad_norm(net.grads_mut(), 0.5);
        let (p, g) = net.params_and_grads();
        self.opt.step(p, g);
        self.iteration += 1;
    }

    fn save(&self) -> Vec<u8> {
        let mut ck = Checkpoint::new();
        ck.manifest.config = serde_json::to_value(shape()).unwrap();
        ck.manifest.counters.insert("iteration".into(), self.iteration);
        ck.put_params("params", self.net.net().params());
        ck.put_optimizer("optim", &self.opt, self.net.net().params());
        ck.put_rng("act", &self.act_rng);
        ck.put_rng("data", &self.data_rng);
        ck.put_tensor("state/h", &[B, 24], &self.state.h);
        ck.put_tensor("state/c", &[B, 24], &self.state.c);
        ck.to_bytes().unwrap()
    }

    /// A fresh run (built from a different seed, so nothing survives by accident) restored
    /// from `bytes`.
    fn load(bytes: &[u8]) -> Self {
        let ck = Checkpoint::from_bytes(bytes).unwrap();
        let mut run = Self::new(12345);
        ck.load_params("params", run.net.net_mut().params_mut()).unwrap();
        ck.load_optimizer("optim", &mut run.opt, run.net.net().params()).unwrap();
        run.act_rng = ck.rng("act").unwrap();
        run.data_rng = ck.rng("data").unwrap();
        run.state.h = ck.tensor("state/h").unwrap().1;
        run.state.c = ck.tensor("state/c").unwrap().1;
        run.iteration = ck.manifest.counters["iteration"];
        run
    }
}

#[test]
fn a2c_same_seed_same_weights() {
    let mut a = A2cRun::new(7);
    let mut b = A2cRun::new(7);
    for _ in 0..6 {
        a.iterate();
        b.iterate();
    }
    assert_eq!(a.net.net().params(), b.net.net().params());
    let mut c = A2cRun::new(8);
    c.iterate();
    assert_ne!(a.net.net().params(), c.net.net().params(), "a different seed must give different weights");
}

#[test]
fn a2c_resume_equals_straight_run() {
    let n = 8;
    let mut straight = A2cRun::new(21);
    for _ in 0..n {
        straight.iterate();
    }
    let mut first = A2cRun::new(21);
    for _ in 0..3 {
        first.iterate();
    }
    let bytes = first.save();
    drop(first);
    let mut resumed = A2cRun::load(&bytes);
    assert_eq!(resumed.iteration, 3);
    while resumed.iteration < n {
        resumed.iterate();
    }
    assert_eq!(resumed.net.net().params(), straight.net.net().params());
    assert_eq!(resumed.opt.buffers()[0].1, straight.opt.buffers()[0].1);
    assert_eq!(resumed.state, straight.state);
    assert_eq!(resumed.act_rng, straight.act_rng);
}

struct BcRun {
    net: LstmPolicy,
    opt: Adam,
    data_rng: Pcg64,
    updates: u64,
}

impl BcRun {
    fn new(root: u64) -> Self {
        let net = LstmPolicy::new(&shape(), &mut seed::rng(root, &[streams::INIT]), Backend::Auto).unwrap();
        let opt = Adam::new(AdamConfig::default(), net.net().params().as_slice().len()).unwrap();
        Self { net, opt, data_rng: seed::rng(root, &[streams::BATCH]), updates: 0 }
    }

    fn update(&mut self) {
        let (t, b) = (16, 8);
        let mut x = vec![0.0f32; t * b * 6];
        for row in x.chunks_exact_mut(6) {
            row[0] = seed::unit_f32(&mut self.data_rng);
            row[2 + seed::below(&mut self.data_rng, 4) as usize] = 1.0;
        }
        let y: Vec<usize> = (0..b).map(|_| seed::below(&mut self.data_rng, 4) as usize).collect();
        let input = SeqInput { x: &x, steps: t, batch: b, init: None, masks: None };
        self.net.bc_loss_and_grad(&input, HeadRows::Last, &y, None);
        let (p, g) = self.net.net_mut().params_and_grads();
        self.opt.step(p, g);
        self.updates += 1;
    }
}

#[test]
fn bc_resume_equals_straight_run() {
    let mut straight = BcRun::new(5);
    for _ in 0..7 {
        straight.update();
    }
    let mut first = BcRun::new(5);
    for _ in 0..4 {
        first.update();
    }
    let mut ck = Checkpoint::new();
    ck.put_params("policy", first.net.net().params());
    ck.put_optimizer("adam", &first.opt, first.net.net().params());
    ck.put_rng("batch", &first.data_rng);
    ck.manifest.counters.insert("updates".into(), first.updates);
    let bytes = ck.to_bytes().unwrap();
    let ck = Checkpoint::from_bytes(&bytes).unwrap();
    let mut resumed = BcRun::new(99);
    ck.load_params("policy", resumed.net.net_mut().params_mut()).unwrap();
    ck.load_optimizer("adam", &mut resumed.opt, resumed.net.net().params()).unwrap();
    resumed.data_rng = ck.rng("batch").unwrap();
    resumed.updates = ck.manifest.counters["updates"];
    while resumed.updates < 7 {
        resumed.update();
    }
    assert_eq!(resumed.net.net().params(), straight.net.net().params());
    assert_eq!(resumed.opt.steps(), 7);
}
