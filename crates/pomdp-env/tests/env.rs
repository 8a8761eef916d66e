//! `PomdpEnv` on the classic models and on small hand-written ones: the environment contract,
//! the belief against a filter run apart on the same actions and observations, the sampled
//! frequencies against the model, the rewards, the ends of an episode and the refusals.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::sync::Arc;

use belief::{TabularFilter, parse_pomdp};
use pomdp_env::{MAX_STATES, PomdpEnv, PomdpEnvError, PomdpModel, PomdpObs};
use proptest::prelude::*;
use rl_core::{Env, Observation, Privileged, check_env, seed};

fn classic(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../pomdp-classics/models").join(name);
    std::fs::read_to_string(&p).unwrap()
}

fn model(text: &str) -> Arc<PomdpModel> {
    Arc::new(PomdpModel::parse(text).unwrap())
}

/// A two-state chain: `go` moves from 0 to the absorbing, unrewarded state 1 with probability
/// 0.5 and pays 1 when it does; `stay` pays −1. Observations say the state.
const CHAIN: &str = "discount: 0.9\nvalues: reward\nstates: 2\nactions: go stay\nobservations: 2\n\
    start: 1.0 0.0\n\
    T: go : 0 : 0 0.5\nT: go : 0 : 1 0.5\nT: go : 1 : 1 1.0\nT: stay identity\n\
    O: * : 0 : 0 1.0\nO: * : 1 : 1 1.0\n\
    R: go : 0 : 1 : * 2.0\nR: stay : 0 : * : * -1.0\n";

#[test]
fn every_classic_conforms_to_the_env_contract() {
    for name in ["tiger.pomdp", "tag.pomdp", "hallway2.pomdp"] {
        let mut env = PomdpEnv::new(model(&classic(name)), 30).unwrap();
        check_env(&mut env, 4).unwrap_or_else(|e| panic!("{name}: {e}"));
        let spec = env.spec();
        assert_eq!(spec.obs_dim, env.model().n_observations() + 1, "{name}");
        assert_eq!(env.discount(), Some(0.95), "{name}");
    }
}

#[test]
fn tigers_expected_rewards_and_listening_accuracy_are_the_models() {
    let m = model(&classic("tiger.pomdp"));
    // States tiger-left, tiger-right; actions listen, open-left, open-right.
    assert_eq!((m.reward(0, 0), m.reward(0, 1), m.reward(0, 2)), (-1.0, -100.0, 10.0));
    assert_eq!((m.reward(1, 0), m.reward(1, 1), m.reward(1, 2)), (-1.0, 10.0, -100.0));
    assert!(!(0..2).any(|s| m.is_terminal(s)));
    // Listening is right 85% of the time: 20,000 listens from a fixed seed.
    let mut env = PomdpEnv::new(Arc::clone(&m), 1_000).unwrap();
    let (mut right, mut n) = (0u32, 0u32);
    env.reset(Some(11)).unwrap();
    for _ in 0..20_000 {
        let step = env.step(0).unwrap();
        right += u32::from(step.obs.0 == Some(env.state() as u32));
        n += 1;
        if step.done() {
            env.reset(None).unwrap();
        }
    }
    let rate = f64::from(right) / f64::from(n);
    assert!((rate - 0.85).abs() < 0.01, "{rate}");
}

#[test]
fn an_absorbing_unrewarded_state_ends_the_episode_and_the_horizon_truncates_it() {
    let m = model(CHAIN);
    assert!(!m.is_terminal(0) && m.is_terminal(1));
    // R(0, go) = 0.5 · 2: the expected reward over the next state.
    assert_eq!(m.reward(0, 0), 1.0);
    let mut env = PomdpEnv::new(Arc::clone(&m), 5).unwrap();
    // Staying never ends it before the horizon.
    env.reset(Some(0)).unwrap();
    for t in 1..=5 {
        let step = env.step(1).unwrap();
        assert_eq!((step.terminated, step.truncated), (false, t == 5), "step {t}");
        assert_eq!(step.reward, -1.0);
    }
    let want: f64 = (0..5).map(|t| -0.9f64.powi(t)).sum();
    assert!((env.discounted_return() - want).abs() < 1e-12);
    assert_eq!(env.step(1), Err(PomdpEnvError::NotRunning));
    // Going ends it when state 1 is reached, and the belief knows the state there.
    let mut ended = 0;
    for s in 0..200 {
        env.reset(Some(s)).unwrap();
        loop {
            let step = env.step(0).unwrap();
            if step.terminated {
                assert_eq!(env.state(), 1);
                assert_eq!(env.belief(), [0.0, 1.0]);
                ended += 1;
            }
            if step.done() {
                break;
            }
        }
    }
    // The chance of 5 failed moves in a row is 1/32.
    assert!((170..=200).contains(&ended), "{ended}");
}

#[test]
fn the_features_are_the_observation_one_hot_and_the_state_one_hot() {
    let mut env = PomdpEnv::new(model(CHAIN), 5).unwrap();
    let first = env.reset(Some(2)).unwrap();
    assert_eq!(first, PomdpObs(None));
    let mut x = vec![f32::NAN; 3];
    first.write_features(&mut x);
    assert_eq!(x, [0.0, 0.0, 1.0]);
    let step = env.step(1).unwrap();
    step.obs.write_features(&mut x);
    assert_eq!(x, [1.0, 0.0, 0.0]);
    let mut s = vec![f32::NAN; env.privileged_dim()];
    env.write_privileged(&mut s);
    assert_eq!(s, [1.0, 0.0]);
    let mut b = vec![f32::NAN; 2];
    env.write_belief(&mut b);
    assert_eq!(b, [1.0, 0.0]);
}

#[test]
fn bad_models_and_bad_calls_are_typed_errors() {
    // A row that sums to 1.5, with its line.
    let bad = CHAIN.replace("T: go : 0 : 1 0.5", "T: go : 0 : 1 1.0");
    match PomdpModel::parse(&bad) {
        Err(PomdpEnvError::Parse(e)) => assert!(e.to_string().starts_with("line 8:"), "{e}"),
        other => panic!("{other:?}"),
    }
    let big = format!(
        "discount: 0.9\nvalues: reward\nstates: {}\nactions: 1\nobservations: 1\nT: * identity\nO: * : * : 0 1.0\n",
        MAX_STATES + 1
    );
    assert_eq!(PomdpModel::parse(&big).unwrap_err(), PomdpEnvError::TooLarge { states: MAX_STATES + 1 });
    let undiscounted = CHAIN.replace("discount: 0.9", "discount: 0");
    assert_eq!(PomdpModel::parse(&undiscounted).unwrap_err(), PomdpEnvError::Discount(0.0));
    assert_eq!(PomdpEnv::new(model(CHAIN), 0).unwrap_err(), PomdpEnvError::Horizon);
    let mut env = PomdpEnv::new(model(CHAIN), 5).unwrap();
    assert_eq!(env.step(0), Err(PomdpEnvError::NotRunning));
    env.reset(Some(0)).unwrap();
    assert_eq!(env.step(2), Err(PomdpEnvError::BadAction { action: 2, count: 2 }));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// On Tag and Hallway2, whatever the actions: the belief is the one a filter run apart
    /// computes from the same actions and observations, and the true state is always in its
    /// support.
    #[test]
    fn the_belief_is_the_filters_and_holds_the_true_state(
        which in 0usize..2,
        episode_seed in any::<u64>(),
        action_seed in any::<u64>(),
    ) {
        let text = classic(["tag.pomdp", "hallway2.pomdp"][which]);
        let file = parse_pomdp(&text).unwrap();
        let mut filter = TabularFilter::new(&file.model);
        let mut env = PomdpEnv::new(model(&text), 60).unwrap();
        let mut rng = seed::rng_from_seed(action_seed);
        env.reset(Some(episode_seed)).unwrap();
        loop {
            let a = seed::below(&mut rng, env.spec().n_actions as u64) as usize;
            let step = env.step(a).unwrap();
            filter.update(a, step.obs.0.unwrap() as usize).unwrap();
            prop_assert_eq!(env.belief(), filter.probs());
            prop_assert!(env.belief_support().contains(&(env.state() as u32)));
            if step.done() {
                break;
            }
        }
    }
}
