//! Policies loaded from run directories (`experiments::policy`) act exactly as the agents'
//! own evaluations on the same start states in simulation: the same actions step for step,
//! and the same successes, truncations and lengths as `Trainer::evaluate` of the trainer
//! restored from the same checkpoint, greedy and sampled, for four agent families: the POMDP
//! expert (A3C on the belief the policy tracks itself), DAgger's learner, asymmetric A2C's
//! actor and DRQN's Q-network. The MDP expert is refused by name.
//!
//! The POMDP expert is the shipped fixture (`tests/fixtures/pomdp-expert`, see its README);
//! the history agents are trained here through the command line for a second or two each.

#![allow(clippy::unwrap_used)]

mod common;

use common::tmp;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};

use agents::history_reader::evaluate_histories;
use agents::policy as categorical;
use agents::trainer::{eval_action_rng, eval_episode_seed};
use belief::BeliefEnv;
use experiments::experts::LoadedExpert;
use experiments::policy::{self, ActMode, FingerPolicy, Played};
use experiments::train::load_trainer;
use finger_sim::{FingerEnv, FingerError, FingerObs};
use rl_core::{Env, EnvSpec, Step};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}
/// Trains `agent` with `config` through the command line; returns the run directory.
fn train(agent: &str, config: &str, expert: Option<&Path>) -> PathBuf {
    let d = tmp(agent);
    let cfg = d.join("config-in.json");
    std::fs::write(&cfg, config).unwrap();
    let out = d.join("run");
    let mut c = Command::new(env!("CARGO_BIN_EXE_experiments"));
    c.env("FINGER_NO_PROGRESS", "1").env("RUST_LOG", "warn");
    c.args(["train", "--agent", agent, "--seed", "7", "--config"]).arg(&cfg).arg("--out").arg(&out);
    if let Some(e) = expert {
        c.arg("--expert").arg(e);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{agent}: {}", String::from_utf8_lossy(&o.stderr));
    out
}

/// Plays episodes `0..n` of evaluation seed `seed` with the loaded policy in simulation.
fn play_all(p: &mut dyn FingerPolicy, n: u64, seed: u64) -> Vec<Played> {
    (0..n)
        .map(|i| {
            let mut rng = eval_action_rng(seed, i);
            policy::play(p, &mut FingerEnv::new(), eval_episode_seed(seed, i), &mut rng).unwrap()
        })
        .collect()
}

/// The loaded policy and the restored trainer agree on `n` episodes of `seed` (the trainer's
/// batched evaluation) and on single episodes of other seeds (its evaluation of one).
fn check_against_trainer(dir: &Path, mode: ActMode, n: u64, seed: u64) {
    let greedy = mode == ActMode::Greedy;
    let (_, _, mut trainer) = load_trainer(dir, Default::default()).unwrap();
    let mut p = policy::load(dir, mode).unwrap();
    let stats = trainer.evaluate(n, seed, greedy).unwrap();
    let played = play_all(p.as_mut(), n, seed);
    let successes = played.iter().filter(|e| e.success()).count() as u64;
    let truncations = played.iter().filter(|e| e.truncated).count() as u64;
    let total: usize = played.iter().map(Played::len).sum();
    let what = format!("{} ({mode:?})", p.agent());
    assert_eq!(successes, stats.successes, "{what}: successes");
    assert_eq!(truncations, stats.truncations, "{what}: truncations");
    assert_eq!(total as f64 / n as f64, stats.mean_length, "{what}: mean length");
    // One episode at a time: the same length and outcome for each.
    for s in 0..8 {
        let one = trainer.evaluate(1, 1000 + s, greedy).unwrap();
        let ep = &play_all(p.as_mut(), 1, 1000 + s)[0];
        assert_eq!(
            (ep.len() as f64, u64::from(ep.success())),
            (one.mean_length, one.successes),
            "{what}: seed {s}"
        );
    }
    // Sampled, every one of these agents succeeds in some episodes, at many lengths, so that
    // equal counts say something. (A barely trained greedy LSTM may loop until the time limit in
    // every episode; its actions are compared step for step in `check_history_actions`.)
    if mode == ActMode::Sample {
        let lengths: std::collections::BTreeSet<usize> = played.iter().map(Played::len).collect();
        assert!(successes > 0 && lengths.len() > 5, "{what}: {successes} successes, lengths {lengths:?}");
    }
}

/// An environment that records the actions of every episode, keyed by its seed.
struct Recorder {
    env: FingerEnv,
    seed: u64,
    log: Arc<Mutex<HashMap<u64, Vec<usize>>>>,
}

impl Env for Recorder {
    type Obs = FingerObs;
    type Error = FingerError;

    fn spec(&self) -> EnvSpec {
        self.env.spec()
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<FingerObs, FingerError> {
        self.seed = seed.unwrap();
        self.log.lock().unwrap().insert(self.seed, Vec::new());
        self.env.reset(seed)
    }

    fn step(&mut self, action: usize) -> Result<Step<FingerObs>, FingerError> {
        self.log.lock().unwrap().get_mut(&self.seed).unwrap().push(action);
        self.env.step(action)
    }
}

/// The actions `evaluate_histories` (the asymmetric actor's and DRQN's evaluation) takes with
/// the loaded network are the loaded policy's, step for step.
fn check_history_actions(dir: &Path, n: u64, seed: u64) {
    for mode in [ActMode::Greedy, ActMode::Sample] {
        let mut p = policy::load_history(dir, mode).unwrap();
        let log = Arc::new(Mutex::new(HashMap::new()));
        let l = log.clone();
        let make = move || Recorder { env: FingerEnv::new(), seed: 0, log: l.clone() };
        let len = p.history_len();
        evaluate_histories(p.network_mut(), len, &make, n, seed, |row, rng| match mode {
            ActMode::Greedy => categorical::argmax(row),
            ActMode::Sample => categorical::sample(row, rng),
        })
        .unwrap();
        let played = play_all(&mut p, n, seed);
        let log = log.lock().unwrap();
        for (i, ep) in played.iter().enumerate() {
            let want = &log[&eval_episode_seed(seed, i as u64)];
            let got: Vec<usize> = ep.actions.iter().map(|a| a.index()).collect();
            assert_eq!(&got, want, "{} ({mode:?}), episode {i}", p.agent());
        }
    }
}

#[test]
fn the_pomdp_expert_tracks_its_own_belief_and_acts_as_its_evaluation() {
    let dir = fixture("pomdp-expert");
    check_against_trainer(&dir, ActMode::Greedy, 100, 3);
    check_against_trainer(&dir, ActMode::Sample, 100, 4);
    // Step for step against the loaded expert on the simulator's own belief.
    let mut expert = LoadedExpert::load(&dir, &experiments::experts::POMDP_EXPERT).unwrap();
    for mode in [ActMode::Greedy, ActMode::Sample] {
        let mut p = policy::load(&dir, mode).unwrap();
        for i in 0..20 {
            let episode_seed = eval_episode_seed(9, i);
            let mut env = BeliefEnv::new();
            let obs = env.reset(Some(episode_seed)).unwrap();
            p.reset(obs).unwrap();
            let (mut r1, mut r2) = (eval_action_rng(9, i), eval_action_rng(9, i));
            loop {
                let want = expert.act(&env, mode == ActMode::Greedy, &mut r1).unwrap();
                let got = p.act(&mut r2).unwrap();
                assert_eq!(got.index(), want, "{mode:?} episode {i}");
                let step = env.step_action(got).unwrap();
                if step.done() {
                    break;
                }
                p.observe(got, step.obs, step.terminated).unwrap();
            }
        }
    }
}

#[test]
fn dagger_learners_act_as_their_evaluation() {
    let dagger = train(
        "dagger-pomdp",
        r#"{"run": {"env_steps": 30000, "eval_every": 30000, "eval_episodes": 10, "final_eval_episodes": 10},
            "dagger": {"hidden": 32, "head_hidden": [32], "episodes_per_iter": 16}}"#,
        Some(&fixture("pomdp-expert")),
    );
    check_against_trainer(&dagger, ActMode::Sample, 64, 3);
    check_against_trainer(&dagger, ActMode::Greedy, 64, 3);
    check_history_actions(&dagger, 32, 5);
}

#[test]
fn asymmetric_actors_and_drqn_act_as_their_evaluation() {
    let asym = train(
        "asym-a2c-state",
        r#"{"run": {"env_steps": 60000, "eval_every": 60000, "eval_episodes": 10, "final_eval_episodes": 10},
            "asym_a2c": {"envs": 8, "lstm_hidden": 32, "actor_hidden": [32], "critic_hidden": [32]}}"#,
        None,
    );
    check_against_trainer(&asym, ActMode::Sample, 64, 3);
    check_against_trainer(&asym, ActMode::Greedy, 64, 3);
    check_history_actions(&asym, 32, 5);
    // DRQN with the carried state of the whole episode: the other history mode; with
    // validation, so that what a loader reads is the best iterate the trainer evaluates.
    let drqn = train(
        "drqn",
        r#"{"run": {"env_steps": 20000, "eval_every": 20000, "eval_episodes": 10, "final_eval_episodes": 10},
            "drqn": {"history": "full", "envs": 8, "lstm_hidden": 32, "q_hidden": [32], "replay_capacity": 5000,
                     "learning_starts": 2000, "epsilon_decay_steps": 15000,
                     "validation_every": 5000, "validation_episodes": 20}}"#,
        None,
    );
    let p = policy::load_history(&drqn, ActMode::Greedy).unwrap();
    assert_eq!(p.history_len(), agents::history::HistoryLen::Full);
    check_against_trainer(&drqn, ActMode::Sample, 64, 3);
    check_against_trainer(&drqn, ActMode::Greedy, 64, 3);
}

#[test]
fn the_mdp_expert_is_refused_because_it_reads_the_true_state() {
    let d = tmp("mdp");
    let src = fixture("pomdp-expert");
    std::fs::copy(src.join("config.json"), d.join("config.json")).unwrap();
    let manifest = std::fs::read_to_string(src.join("manifest.json")).unwrap();
    std::fs::write(d.join("manifest.json"), manifest.replace("\"pomdp-expert\"", "\"mdp-expert\"")).unwrap();
    let err = format!("{:#}", policy::load(&d, ActMode::Greedy).err().unwrap());
    assert!(err.contains("mdp-expert") && err.contains("true bump positions"), "{err}");
    // And a run without a checkpoint is an error, not a random policy.
    let d2 = tmp("nockpt");
    std::fs::copy(src.join("config.json"), d2.join("config.json")).unwrap();
    std::fs::copy(src.join("manifest.json"), d2.join("manifest.json")).unwrap();
    assert!(policy::load(&d2, ActMode::Greedy).is_err());
}
