//! The RockSample agents through the command line, on RockSample(4,4) with tiny budgets: each
//! expert trains and writes a complete run, DAgger learns from each expert run (16-step and
//! full history) and behaviour cloning from the POMDP expert's, `eval` prints the discounted return of every run (the one its final evaluation recorded), and a DAgger
//! agent refuses an expert of the other kind or of another instance.

mod common;

use common::{assert_bc_and_dagger, manifest, ok, run, tmp, write};

use std::path::Path;
const EXPERT: &str = r#"{
  "instance": "4_4",
  "run": {"env_steps": 4000, "eval_every": 2000, "eval_episodes": 10, "final_eval_episodes": 20},
  "a3c": {"workers": 1, "envs_per_worker": 2, "hidden": [8]}
}"#;

const DAGGER: &str = r#"{
  "instance": "4_4",
  "run": {"env_steps": 600, "eval_every": 300, "eval_episodes": 5, "final_eval_episodes": 10},
  "dagger": {"hidden": 8, "head_hidden": [8], "episodes_per_iter": 4, "max_updates_per_iter": 2, "batch_size": 4}
}"#;

fn discounted(dir: &Path) -> serde_json::Value {
    let o = ok(run(&["eval", dir.to_str().unwrap(), "--episodes", "20", "--greedy"]));
    let line: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let mean = line["metrics"]["eval/discounted_return"].as_f64().unwrap();
    // Every return lies between an illegal first action (-100) and eight good samples and
    // an exit at once (a loose bound).
    assert!((-100.0..=100.0).contains(&mean), "{line}");
    assert_eq!(line["episodes"], 20);
    // The final evaluation was these episodes (20, greedy, the run's evaluation seed), so its
    // recorded return is this one, up to the order of the sum (the batch widths may differ).
    let recorded = manifest(dir)["final_eval"]["metrics"]["eval/discounted_return"].as_f64().unwrap();
    assert!((recorded - mean).abs() < 1e-9, "{recorded} {line}");
    line
}

#[test]
fn the_rocksample_agents_train_imitate_and_report_the_discounted_return() {
    let d = tmp("agents");
    let expert_cfg = write(&d, "expert.json", EXPERT);
    let dagger_cfg = write(&d, "dagger.json", DAGGER);
    for (expert, learner) in [
        ("rocksample-pomdp-expert", "rocksample-dagger-pomdp"),
        ("rocksample-mdp-expert", "rocksample-dagger-mdp"),
    ] {
        let e = d.join(expert);
        ok(run(&["train", "--agent", expert, "--config", &expert_cfg, "--out", e.to_str().unwrap()]));
        assert_eq!(manifest(&e)["status"], "complete");
        assert_eq!(discounted(&e)["agent"], expert);
        for history in ["16", "full"] {
            let l = d.join(format!("{learner}-{history}"));
            ok(run(&[
                "train",
                "--agent",
                learner,
                "--config",
                &dagger_cfg,
                "--expert",
                e.to_str().unwrap(),
                "--history",
                history,
                "--out",
                l.to_str().unwrap(),
            ]));
            let m = manifest(&l);
            assert_eq!(m["status"], "complete");
            assert!(m["env_steps"].as_u64().unwrap() >= 600);
            assert_eq!(discounted(&l)["agent"], learner);
        }
    }
    // Behaviour cloning learns from the same POMDP expert, with the expert in every rollout.
    let bc = d.join("rocksample-bc-pomdp");
    ok(run(&[
        "train",
        "--agent",
        "rocksample-bc-pomdp",
        "--config",
        &dagger_cfg,
        "--expert",
        d.join("rocksample-pomdp-expert").to_str().unwrap(),
        "--out",
        bc.to_str().unwrap(),
    ]));
    assert_eq!(discounted(&bc)["agent"], "rocksample-bc-pomdp");
    assert_bc_and_dagger(&bc, &d.join("rocksample-dagger-pomdp-16"));
    // The wrong kind of expert, and an expert of another instance, are refused by name.
    let o = run(&[
        "train",
        "--agent",
        "rocksample-dagger-pomdp",
        "--config",
        &dagger_cfg,
        "--expert",
        d.join("rocksample-mdp-expert").to_str().unwrap(),
        "--out",
        d.join("wrong").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("rocksample-pomdp-expert"));
    let other = write(&d, "other.json", &DAGGER.replace("4_4", "5_5"));
    let o = run(&[
        "train",
        "--agent",
        "rocksample-dagger-mdp",
        "--config",
        &other,
        "--expert",
        d.join("rocksample-mdp-expert").to_str().unwrap(),
        "--out",
        d.join("other").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("instance"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::remove_dir_all(&d).unwrap();
}
