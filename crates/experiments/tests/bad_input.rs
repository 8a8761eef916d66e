//! Bad input given to the `experiments` binary: truncated and damaged checkpoints, configs
//! with values of the wrong type, and a safety file that lacks a field. Each is refused with a
//! message that names the file and the field, and leaves every file as it was. (The cases of
//! `docs/results/bad-input.md` that other crates handle are tested there.)

mod common;

use common::{refused, tmp};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn exe() -> Command {
    let mut c = common::exe();
    c.env("FINGER_COMMIT", "test-commit");
    c
}

/// Every file under `dir`, with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            if e.file_type().unwrap().is_dir() {
                stack.push(e.path());
            } else {
                out.insert(e.path(), std::fs::read(e.path()).unwrap());
            }
        }
    }
    out
}

const TINY: &str = r#"{
  "run": {"env_steps": 6000, "eval_every": 3000, "eval_episodes": 4, "final_eval_episodes": 4},
  "a3c": {"workers": 1, "envs_per_worker": 4, "hidden": [16]}
}"#;

#[test]
fn a_truncated_or_damaged_checkpoint_is_refused_by_name_and_the_run_is_left_as_it_was() {
    let d = tmp("checkpoint");
    let cfg = d.join("c.json");
    std::fs::write(&cfg, TINY).unwrap();
    let run = d.join("run");
    let o = exe()
        .args(["train", "--agent", "mdp-expert", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ck = run.join("checkpoint").join("latest.safetensors");
    let good = std::fs::read(&ck).unwrap();
    let mut damaged = good.clone();
    let last = damaged.len() - 3;
    damaged[last] ^= 0x10;
    for (bytes, says) in
        [(good[..good.len() / 2].to_vec(), "not a readable checkpoint"), (damaged, "is damaged")]
    {
        std::fs::write(&ck, &bytes).unwrap();
        let before = snapshot(&run);
        for args in [vec!["train", "--steps", "9000", "--resume"], vec!["eval"]] {
            let msg = refused(&exe().args(&args).arg(&run).output().unwrap());
            assert!(msg.contains("checkpoint/latest.safetensors") && msg.contains(says), "{args:?}: {msg}");
            if says == "is damaged" {
                assert!(msg.contains("tensor "), "the damaged tensor is not named: {msg}");
            }
            assert_eq!(snapshot(&run), before, "{args:?} changed the run directory");
        }
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_config_value_of_the_wrong_type_is_refused_naming_the_file_and_the_field() {
    let d = tmp("types");
    for (text, field) in [
        (r#"{"a3c": {"lr": "fast"}}"#, "field a3c.lr"),
        (r#"{"run": {"env_steps": -5}}"#, "field run.env_steps"),
        (r#"{"a3c": {"hidden": 64}}"#, "field a3c.hidden"),
        (r#"{"run": {"eval_greedy": "yes"}}"#, "field run.eval_greedy"),
    ] {
        let cfg = d.join("c.json");
        std::fs::write(&cfg, text).unwrap();
        let out = d.join("run");
        let msg = refused(
            &exe()
                .args(["train", "--agent", "mdp-expert", "--config"])
                .arg(&cfg)
                .arg("--out")
                .arg(&out)
                .output()
                .unwrap(),
        );
        assert!(msg.contains(&cfg.display().to_string()) && msg.contains(field), "{text}: {msg}");
        assert!(!out.exists(), "{text}: a refused config created {}", out.display());
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_safety_file_without_a_field_is_refused_naming_the_file_and_the_field() {
    let d = tmp("safety");
    let safety = d.join("safety.json");
    std::fs::write(&safety, r#"{"workspace": {"min": [0, 0, 0], "max": [1, 1, 1]}, "max_stop_distance_m": 0.01, "orientation_tolerance_rad": 0.05, "lateral_tolerance_m": 0.01}"#).unwrap();
    let out = d.join("robot-out");
    let msg = refused(
        &exe()
            .args(["robot", "--dry-run", "--policy"])
            .arg(d.join("no-run"))
            .arg("--safety")
            .arg(&safety)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap(),
    );
    assert!(msg.contains("safety.json") && msg.contains("missing field `max`"), "{msg}");
    assert!(!out.exists(), "a refused safety file created {}", out.display());
    std::fs::remove_dir_all(&d).unwrap();
}
