//! The coefficient that reaches the gradient follows its schedule, for every
//! algorithm that anneals one (A3C's and asymmetric A2C's learning rate and entropy bonus,
//! DAgger's and DRQN's learning rates, DRQN's ε, which reaches the action choice).
//!
//! The bug it pins: asymmetric A2C computed the annealed entropy bonus but handed the raw
//! `entropy_coef` to the policy gradient and the loss, so only the `charts/entropy_coef`
//! metric decayed. A metric can therefore not be the witness. The test compares runs instead:
//! at every update of a scheduled run, the same update made by a twin whose coefficient is a
//! constant equal to the schedule's value there (restored from the scheduled run's checkpoint)
//! must leave exactly the same state, bit for bit. The values are chosen exact in binary
//! (powers of two, budgets of whole updates), so "the same" can be bitwise.

mod cue_recall;
mod memory_envs;
mod tiny_envs;

use agents::Checkpoint;
use agents::a3c::{A3c, A3cConfig};
use agents::asym_a2c::{AsymA2c, AsymA2cConfig, CriticKind};
use agents::dagger::{Dagger, DaggerConfig};
use agents::drqn::{Drqn, DrqnConfig};
use agents::history::HistoryLen;
use agents::trainer::{ObsFeatures, PrivilegedFeatures, Trainer};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::json;

/// A learning rate exact in binary (2^-10).
const LR: f32 = 1.0 / 1024.0;
/// An entropy bonus exact in binary, large enough to move the weights visibly.
const ENTROPY: f32 = 0.5;

/// The bytes of a checkpoint, without the config (which differs between a run and its twin
/// by construction).
fn state_bytes(mut ck: Checkpoint) -> Vec<u8> {
    ck.manifest.config = serde_json::Value::Null;
    ck.to_bytes().unwrap()
}

/// Steps `scheduled` one unit at a time (`train_until(now + 1)`: one update, iteration or
/// acting step) for `stages` units; before each, a twin built by `constant(value)` — `value`
/// being `expected(steps before, steps after)` — is restored from the scheduled run's
/// checkpoint, made to take the same unit, and must end in the same state.
fn follows_schedule(
    what: &str,
    mut scheduled: Box<dyn Trainer>,
    constant: &dyn Fn(f32) -> Box<dyn Trainer>,
    expected: &dyn Fn(u64, u64) -> f32,
    stages: usize,
) {
    let mut values = Vec::new();
    for _ in 0..stages {
        let mut ck = scheduled.checkpoint().unwrap();
        let before = scheduled.env_steps();
        scheduled.train_until(before + 1, &mut |_| {}).unwrap();
        let after = scheduled.env_steps();
        let value = expected(before, after);
        values.push(value);
        let mut twin = constant(value);
        // The twin's checkpoint would hold its own learning rate: a constant-rate run never
        // had the scheduled one.
        let own = twin.checkpoint().unwrap().manifest.optimizers;
        for (name, record) in &mut ck.manifest.optimizers {
            record.lr = own[name].lr;
        }
        twin.restore(&ck).unwrap();
        twin.train_until(before + 1, &mut |_| {}).unwrap();
        assert_eq!(twin.env_steps(), after, "{what}: the twin took another number of steps");
        assert!(
            state_bytes(scheduled.checkpoint().unwrap()) == state_bytes(twin.checkpoint().unwrap()),
            "{what}: the unit from step {before} to {after} is not the one a constant {value} makes \
             (schedule so far: {values:?})"
        );
    }
    // The schedule moved: a constant schedule would make the test vacuous.
    assert!(values.first() != values.last(), "{what}: {values:?}");
}

/// `config` with the fields of `patch` replaced, through the JSON format (which the configs
/// shipped in `crates/experiments/configs` use, and which this test therefore also pins).
fn with<C: Serialize + DeserializeOwned>(config: &C, patch: serde_json::Value) -> C {
    let mut v = serde_json::to_value(config).unwrap();
    for (k, x) in patch.as_object().unwrap() {
        assert!(v.get(k).is_some(), "no field {k}");
        v[k] = x.clone();
    }
    serde_json::from_value(v).unwrap()
}

/// The linear decay to 0 over a budget of `budget` steps, at the step count an update brings
/// the run to (the rule of both actor-critics).
fn to_zero(start: f32, budget: u64) -> impl Fn(u64, u64) -> f32 {
    move |_, after| start * (1.0 - after.min(budget) as f32 / budget as f32)
}

// -------------------------------------------------------------------------------------------
// A3C (one worker: bit-reproducible)
// -------------------------------------------------------------------------------------------

fn a3c_config() -> A3cConfig {
    let c = A3cConfig { workers: 1, envs_per_worker: 4, hidden: vec![16], ..A3cConfig::default() };
    with(&c, json!({"lr": LR, "entropy_coef": ENTROPY, "lr_anneal": false, "entropy_anneal": false}))
}

fn a3c(config: A3cConfig, budget: u64) -> Box<dyn Trainer> {
    Box::new(A3c::new(config, budget, 3, Box::new(|| tiny_envs::Corridor::new(6, 20)), ObsFeatures).unwrap())
}

#[test]
fn a3c_entropy_bonus_follows_its_schedule() {
    let c = a3c_config();
    let budget = 4 * c.steps_per_update();
    let annealed = with(&c, json!({"entropy_anneal": true}));
    let constant = |v: f32| a3c(with(&c, json!({ "entropy_coef": v })), budget);
    follows_schedule("a3c entropy", a3c(annealed, budget), &constant, &to_zero(ENTROPY, budget), 5);
}

#[test]
fn a3c_learning_rate_follows_its_schedule() {
    let c = a3c_config();
    let budget = 4 * c.steps_per_update();
    let annealed = with(&c, json!({"lr_anneal": true}));
    // Three updates: the fourth's rate is 0, which a constant config cannot have.
    let constant = |v: f32| a3c(with(&c, json!({ "lr": v })), budget);
    follows_schedule("a3c lr", a3c(annealed, budget), &constant, &to_zero(LR, budget), 3);
}

// -------------------------------------------------------------------------------------------
// Asymmetric A2C
// -------------------------------------------------------------------------------------------

fn asym_config() -> AsymA2cConfig {
    let c = AsymA2cConfig {
        critic: CriticKind::Privileged,
        history: HistoryLen::Window(4),
        envs: 4,
        lstm_hidden: 16,
        actor_hidden: vec![16],
        critic_hidden: vec![16],
        critic_lstm_hidden: 16,
        ..AsymA2cConfig::default()
    };
    with(&c, json!({"lr": LR, "entropy_coef": ENTROPY, "lr_anneal": false, "entropy_anneal": false}))
}

fn asym(config: AsymA2cConfig, budget: u64) -> Box<dyn Trainer> {
    Box::new(
        AsymA2c::new(config, budget, 5, Box::new(|| memory_envs::CueRecall::new(4, 3)), PrivilegedFeatures)
            .unwrap(),
    )
}

#[test]
fn asym_a2c_entropy_bonus_follows_its_schedule() {
    let c = asym_config();
    let budget = 4 * c.steps_per_update();
    let annealed = with(&c, json!({"entropy_anneal": true}));
    let constant = |v: f32| asym(with(&c, json!({ "entropy_coef": v })), budget);
    follows_schedule("asym_a2c entropy", asym(annealed, budget), &constant, &to_zero(ENTROPY, budget), 5);
}

#[test]
fn asym_a2c_learning_rate_follows_its_schedule() {
    let c = asym_config();
    let budget = 4 * c.steps_per_update();
    let annealed = with(&c, json!({"lr_anneal": true}));
    let constant = |v: f32| asym(with(&c, json!({ "lr": v })), budget);
    follows_schedule("asym_a2c lr", asym(annealed, budget), &constant, &to_zero(LR, budget), 3);
}

// -------------------------------------------------------------------------------------------
// DAgger: the learning rate of an iteration's updates is the schedule's at the steps its
// rollouts brought the run to
// -------------------------------------------------------------------------------------------

fn dagger(config: DaggerConfig) -> Box<dyn Trainer> {
    Box::new(
        Dagger::new(
            config,
            7,
            Box::new(|| cue_recall::CueRecall::new(3, 3)),
            cue_recall::CueExpert::default(),
        )
        .unwrap(),
    )
}

#[test]
fn dagger_learning_rate_follows_its_schedule() {
    let c = DaggerConfig {
        hidden: 16,
        head_hidden: vec![16],
        episodes_per_iter: 8,
        max_updates_per_iter: 4,
        batch_size: 16,
        lr: LR,
        ..DaggerConfig::default()
    };
    // 128 steps (a power of two) to half the rate: 8 episodes of 5 steps an iteration cross
    // it in the fourth iteration, so the constant tail is tested too.
    let (decay, frac) = (128u64, 0.5f32);
    let scheduled = DaggerConfig { lr_decay_steps: decay, lr_final_frac: frac, ..c.clone() };
    let constant = |v: f32| dagger(DaggerConfig { lr: v, lr_decay_steps: 0, ..c.clone() });
    let expected = move |_: u64, after: u64| LR + (LR * frac - LR) * (after.min(decay) as f32 / decay as f32);
    follows_schedule("dagger lr", dagger(scheduled), &constant, &expected, 5);
}

// -------------------------------------------------------------------------------------------
// DRQN: the ε of an acting step is the schedule's at the steps before it
// -------------------------------------------------------------------------------------------

#[test]
fn drqn_epsilon_follows_its_schedule() {
    let c = DrqnConfig {
        history: HistoryLen::Window(4),
        envs: 16,
        lstm_hidden: 16,
        q_hidden: vec![16],
        learning_starts: 1_000_000,
        ..DrqnConfig::default()
    };
    let drqn = |config: DrqnConfig| -> Box<dyn Trainer> {
        Box::new(Drqn::new(config, 11, Box::new(|| memory_envs::CueRecall::new(4, 3))).unwrap())
    };
    // 64 steps = 4 acting steps of the 16 environments: ε = 1, 0.75, 0.5, 0.25, then 0.
    let scheduled = DrqnConfig { epsilon_start: 1.0, epsilon_end: 0.0, epsilon_decay_steps: 64, ..c.clone() };
    let constant =
        |v: f32| drqn(DrqnConfig { epsilon_start: v, epsilon_end: v, epsilon_decay_steps: 64, ..c.clone() });
    let expected = |before: u64, _: u64| 1.0 - before.min(64) as f32 / 64.0;
    follows_schedule("drqn epsilon", drqn(scheduled), &constant, &expected, 6);
}

// -------------------------------------------------------------------------------------------
// DRQN: the learning rate of an update is the schedule's at the steps collected when it is due
// -------------------------------------------------------------------------------------------

#[test]
fn drqn_learning_rate_follows_its_schedule() {
    let c = DrqnConfig {
        history: HistoryLen::Window(4),
        envs: 16,
        lstm_hidden: 16,
        q_hidden: vec![16],
        batch_size: 4,
        learning_starts: 0,
        // One update per acting step of the 16 environments.
        train_every: 16,
        lr: LR,
        ..DrqnConfig::default()
    };
    let drqn = |config: DrqnConfig| -> Box<dyn Trainer> {
        Box::new(Drqn::new(config, 13, Box::new(|| memory_envs::CueRecall::new(4, 3))).unwrap())
    };
    // Half the rate over 256 steps (16 acting steps): LR · (1 - t/512) at t = 16 k, all exact
    // in binary, then LR/2 from 256 on. No update is made before the first episode (5 steps)
    // is stored, and a unit without an update leaves the optimizer's recorded rate where it
    // was, so the scheduled run first takes 8 acting steps (128) alone; each of the 10 units
    // compared (t = 144 ..= 288) then makes exactly one update, the last two on the tail.
    let (decay, frac) = (256u64, 0.5f32);
    let mut scheduled = drqn(DrqnConfig { lr_decay_steps: decay, lr_final_frac: frac, ..c.clone() });
    scheduled.train_until(128, &mut |_| {}).unwrap();
    let constant = |v: f32| drqn(DrqnConfig { lr: v, lr_decay_steps: 0, ..c.clone() });
    let expected = move |_: u64, after: u64| LR + (LR * frac - LR) * (after.min(decay) as f32 / decay as f32);
    follows_schedule("drqn lr", scheduled, &constant, &expected, 10);
}
