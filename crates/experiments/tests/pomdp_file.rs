//! The `file-*` agents through the command line, on the Tiger file with tiny budgets: each
//! expert trains on `--domain pomdp:FILE` and records its file's hash and the evaluations'
//! discounted return; DAgger learns from each expert run (16-step and full history) and
//! behaviour cloning from the POMDP expert's; a bad file
//! is refused with its line before any run directory exists; DAgger refuses an expert of
//! another file, and a run refuses a file that changed under it, unless pointed at its own
//! file where it is now.

mod common;

use common::{assert_bc_and_dagger, manifest, ok, refused, run, tmp, write};

use std::path::Path;
fn tiger() -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../pomdp-classics/models/tiger.pomdp");
    std::fs::read_to_string(p).unwrap()
}

const EXPERT: &str = r#"{
  "run": {"env_steps": 4000, "eval_every": 2000, "eval_episodes": 10, "final_eval_episodes": 20},
  "pomdp": {"horizon": 20},
  "a3c": {"workers": 1, "envs_per_worker": 2, "hidden": [8]}
}"#;

const DAGGER: &str = r#"{
  "run": {"env_steps": 600, "eval_every": 300, "eval_episodes": 5, "final_eval_episodes": 10},
  "pomdp": {"horizon": 20},
  "dagger": {"hidden": 8, "head_hidden": [8], "episodes_per_iter": 4, "max_updates_per_iter": 2, "batch_size": 4}
}"#;

/// The final evaluation's mean discounted return, checked against what any Tiger policy can
/// score in 20 steps (every step is worth between −100 and 10), with its standard error.
fn discounted(dir: &Path) -> f64 {
    let metrics = &manifest(dir)["final_eval"]["metrics"];
    let r = metrics["eval/discounted_return"].as_f64().unwrap();
    let steps = (1.0 - 0.95f64.powi(20)) / 0.05;
    assert!((-100.0 * steps..=10.0 * steps).contains(&r), "{r}");
    let se = metrics["eval/discounted_return_stderr"].as_f64().unwrap();
    assert!((0.0..=110.0 * steps).contains(&se), "{se}");
    let curve = std::fs::read_to_string(dir.join("curve.csv")).unwrap();
    assert!(curve.lines().next().unwrap().ends_with(",eval/discounted_return"), "{curve}");
    r
}

#[test]
fn the_file_agents_train_imitate_and_report_the_discounted_return() {
    let d = tmp("agents");
    let file = write(&d, "tiger.pomdp", &tiger());
    let domain = format!("pomdp:{file}");
    let expert_cfg = write(&d, "expert.json", EXPERT);
    let dagger_cfg = write(&d, "dagger.json", DAGGER);
    for (expert, learner) in
        [("file-pomdp-expert", "file-dagger-pomdp"), ("file-mdp-expert", "file-dagger-mdp")]
    {
        let e = d.join(expert);
        let e_dir = e.to_str().unwrap();
        ok(run(&["train", "--agent", expert, "--config", &expert_cfg, "--domain", &domain, "--out", e_dir]));
        assert_eq!(manifest(&e)["status"], "complete");
        discounted(&e);
        let config: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(e.join("config.json")).unwrap()).unwrap();

        assert_eq!(config["pomdp"]["file_fnv"].as_str().unwrap().len(), 16);
        for history in ["16", "full"] {
            let l = d.join(format!("{learner}-{history}"));
            ok(run(&[
                "train",
                "--agent",
                learner,
                "--config",
                &dagger_cfg,
                "--domain",
                &domain,
                "--expert",
                e_dir,
                "--history",
                history,
                "--out",
                l.to_str().unwrap(),
            ]));
            assert!(manifest(&l)["env_steps"].as_u64().unwrap() >= 600);
            discounted(&l);
        }
    }
    // Behaviour cloning learns from the same POMDP expert, with the expert in every rollout.
    let bc = d.join("file-bc-pomdp");
    ok(run(&[
        "train",
        "--agent",
        "file-bc-pomdp",
        "--config",
        &dagger_cfg,
        "--domain",
        &domain,
        "--expert",
        d.join("file-pomdp-expert").to_str().unwrap(),
        "--out",
        bc.to_str().unwrap(),
    ]));
    discounted(&bc);
    assert_bc_and_dagger(&bc, &d.join("file-dagger-pomdp-16"));
    // The ablation whose learner reads the belief instead of the history trains from the
    // same expert and records what it read.
    let belief_cfg = write(
        &d,
        "belief.json",
        &DAGGER.replace("\"dagger\":", "\"learner_input\": \"belief\",\n  \"dagger\":"),
    );
    let l = d.join("belief-learner");
    ok(run(&[
        "train",
        "--agent",
        "file-dagger-pomdp",
        "--config",
        &belief_cfg,
        "--domain",
        &domain,
        "--expert",
        d.join("file-pomdp-expert").to_str().unwrap(),
        "--out",
        l.to_str().unwrap(),
    ]));
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(l.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["learner_input"], "belief");
    discounted(&l);
    // A row that does not sum to 1 is refused with its line, and no run directory is made.
    let bad = write(
        &d,
        "bad.pomdp",
        &tiger().replace("tiger-left : hear-left 0.85", "tiger-left : hear-left 0.95"),
    );
    let out = d.join("bad");
    let o = run(&[
        "train",
        "--agent",
        "file-pomdp-expert",
        "--config",
        &expert_cfg,
        "--domain",
        &format!("pomdp:{bad}"),
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = refused(&o);
    assert!(err.contains("line ") && err.contains("sums to"), "{err}");
    assert!(!out.exists());
    // DAgger refuses an expert of another file.
    let other = write(&d, "other.pomdp", &tiger().replace("-100", "-90"));
    let o = run(&[
        "train",
        "--agent",
        "file-dagger-pomdp",
        "--config",
        &dagger_cfg,
        "--domain",
        &format!("pomdp:{other}"),
        "--expert",
        d.join("file-pomdp-expert").to_str().unwrap(),
        "--out",
        d.join("other").to_str().unwrap(),
    ]);
    assert!(refused(&o).contains("another file"));
    // A Finger agent takes no model file, and a file agent needs one.
    let o = run(&[
        "train",
        "--agent",
        "pomdp-expert",
        "--domain",
        &domain,
        "--out",
        d.join("f").to_str().unwrap(),
    ]);
    assert!(refused(&o).contains("built-in domain"));
    let o = run(&[
        "train",
        "--agent",
        "file-mdp-expert",
        "--config",
        &expert_cfg,
        "--out",
        d.join("g").to_str().unwrap(),
    ]);
    assert!(refused(&o).contains("--domain pomdp:FILE"));
    // An imitation run's evaluation plays its learner alone: the expert's run need not be
    // where the manifest says, or anywhere.
    let eval_of = |dir: &Path, extra: &[&str]| {
        let mut args = vec!["eval", dir.to_str().unwrap(), "--episodes", "20", "--greedy"];
        args.extend_from_slice(extra);
        run(&args)
    };
    let learner = d.join("file-dagger-pomdp-16");
    let eval_learner = |extra: &[&str]| eval_of(&learner, extra);
    let learner_before = ok(eval_learner(&[])).stdout;
    let moved_expert = d.join("moved-expert");
    std::fs::rename(d.join("file-pomdp-expert"), &moved_expert).unwrap();
    assert_eq!(ok(eval_learner(&[])).stdout, learner_before);
    // The same for the learner that reads the belief (the ablation builds its own learner):
    // evaluated again on its final evaluation's episodes, it reads the manifest's return.
    let belief_learner = d.join("belief-learner");
    let fin = &manifest(&belief_learner)["final_eval"];
    let episodes = fin["episodes"].to_string();
    let mut extra = vec!["--episodes", episodes.as_str()];
    if fin["greedy"].as_bool().unwrap() {
        extra.push("--greedy");
    }
    let o = run(&[&["eval", belief_learner.to_str().unwrap()], &extra[..]].concat());
    let line: serde_json::Value = serde_json::from_slice(&ok(o).stdout).unwrap();
    assert_eq!(line["metrics"]["eval/discounted_return"], fin["metrics"]["eval/discounted_return"], "{line}");
    std::fs::rename(&moved_expert, d.join("file-pomdp-expert")).unwrap();
    // A run evaluated again reads its file, the one it recorded.
    let expert_dir = d.join("file-mdp-expert");
    let eval = |extra: &[&str]| eval_of(&expert_dir, extra);
    let before = ok(eval(&[])).stdout;
    let line: serde_json::Value = serde_json::from_slice(&before).unwrap();
    let stderr = line["discounted_return_stderr"].as_f64().unwrap();
    assert!(stderr.is_finite() && stderr >= 0.0, "{line}");
    // `--compare` is Finger's, refused before the checkpoint is read: even without one.
    let ck = expert_dir.join("checkpoint/latest.safetensors");
    let aside = expert_dir.join("checkpoint/aside");
    std::fs::rename(&ck, &aside).unwrap();
    assert!(refused(&eval(&[])).contains("has no checkpoint"));
    assert!(refused(&eval(&["--compare"])).contains("Finger's scripted policies"));
    std::fs::rename(&aside, &ck).unwrap();
    // The expert's file changed since it was trained: DAgger on the changed file is refused
    // (its hash is no longer the expert's).
    std::fs::write(&file, tiger().replace("-100", "-50")).unwrap();
    let o = run(&[
        "train",
        "--agent",
        "file-dagger-mdp",
        "--config",
        &dagger_cfg,
        "--domain",
        &domain,
        "--expert",
        d.join("file-mdp-expert").to_str().unwrap(),
        "--out",
        d.join("changed").to_str().unwrap(),
    ]);
    assert!(refused(&o).contains("another file"));
    // So is the expert's own evaluation, and pointing it at another file; pointed at its own
    // file, copied elsewhere, it evaluates as before.
    let err = refused(&eval(&[]));
    assert!(err.contains("changed since"), "{err}");
    let err = refused(&eval(&["--domain", &domain]));
    assert!(err.contains("is not the model the run played"), "{err}");
    std::fs::create_dir_all(d.join("moved")).unwrap();
    let moved = format!("pomdp:{}", write(&d.join("moved"), "tiger.pomdp", &tiger()));
    assert_eq!(ok(eval(&["--domain", &moved])).stdout, before);
    std::fs::remove_dir_all(&d).unwrap();
}
