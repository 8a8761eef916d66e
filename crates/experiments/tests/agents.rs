//! Every Finger agent of the registry round-trips through a run: a tiny run of each of its rows
//! (`xtask/configs/tiny/<row>.json`, the configs `cargo xtask check-shards` sweeps, cut to
//! 2,000 steps), trained through the command line with its expert's run where it imitates one,
//! loads back through the policy loader its registry entry names, and the loaded policy plays
//! episodes in simulation. (The RockSample agents, which are no Finger policies, round-trip
//! in `tests/rocksample.rs` and in the xtask test of their tiny sweep.)

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use agents::history::HistoryLen;
use agents::trainer::{eval_action_rng, eval_episode_seed};
use experiments::contract::PolicySpec;
use experiments::experts::LoadedExpert;
use experiments::features::ExpertInput;
use experiments::finger::FINGER;
use experiments::policy::{self, ActMode};
use experiments::registry;
use experiments::run::RunDir;
use finger_sim::FingerEnv;

fn tiny(row: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../xtask/configs/tiny").join(format!("{row}.json"))
}

fn train(agent: &str, config: &Path, out: &Path, expert: Option<&Path>) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_experiments"));
    c.env("FINGER_NO_PROGRESS", "1").env("RUST_LOG", "warn");
    c.args(["train", "--agent", agent, "--seed", "1", "--steps", "2000", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out);
    if let Some(e) = expert {
        c.arg("--expert").arg(e);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{agent} ({}): {}", config.display(), String::from_utf8_lossy(&o.stderr));
}

fn play(dir: &Path, mode: ActMode) {
    let mut p = policy::load(dir, mode).unwrap();
    for i in 0..3 {
        let mut rng = eval_action_rng(5, i);
        let ep = policy::play(p.as_mut(), &mut FingerEnv::new(), eval_episode_seed(5, i), &mut rng).unwrap();
        assert!(!ep.is_empty() && (ep.terminated || ep.truncated), "{}", dir.display());
    }
}

#[test]
fn a_tiny_run_of_every_row_loads_back_through_its_policy_loader() {
    let root = std::env::temp_dir().join(format!("experiments-agents-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    // Run order: every expert is trained before the agents that imitate it.
    for (agent, row) in registry::rows_of(&FINGER) {
        let config = tiny(row.name);
        assert!(config.is_file(), "{} has no tiny config {}", row.name, config.display());
        let dir = root.join(row.name);
        let expert = agent.expert().map(|e| root.join(e.name()));
        train(agent.name(), &config, &dir, expert.as_deref());
        let run = RunDir::open(&dir).unwrap();
        let manifest = run.manifest().unwrap();
        assert_eq!(manifest.agent, agent.name());
        // The run records what built the binary that made it.
        assert_eq!(manifest.commit, experiments::provenance::BUILD.commit);
        let config: serde_json::Value = run.config().unwrap();
        assert_eq!(experiments::results::row_of(agent.name(), &config), row.name);
        let spec = agent.policy(&config).unwrap();
        assert_eq!(spec.kind(), agent.policy_kind(), "{}", row.name);
        match spec {
            PolicySpec::Expert { input, .. } => {
                let e = LoadedExpert::load(&dir, agent).unwrap();
                assert_eq!((e.agent.as_str(), e.input), (agent.name(), input));
                if input == ExpertInput::State {
                    let err = format!("{:#}", policy::load(&dir, ActMode::Greedy).err().unwrap());
                    assert!(err.contains(agent.name()) && err.contains("true bump positions"), "{err}");
                } else {
                    play(&dir, ActMode::Greedy);
                    play(&dir, ActMode::Sample);
                }
            }
            PolicySpec::History { len, .. } => {
                let p = policy::load_history(&dir, ActMode::Greedy).unwrap();
                assert_eq!(p.history_len(), len, "{}", row.name);
                assert_eq!(len == HistoryLen::Full, row.full_history, "{}", row.name);
                assert!(LoadedExpert::load(&dir, agent).is_err(), "{} loaded as an expert", row.name);
                play(&dir, ActMode::Greedy);
                play(&dir, ActMode::Sample);
            }
            PolicySpec::OtherDomain { domain, .. } => {
                panic!("{} is a row of Fig. 2 but a {domain} agent", row.name)
            }
        }
    }
    std::fs::remove_dir_all(&root).unwrap();
}
