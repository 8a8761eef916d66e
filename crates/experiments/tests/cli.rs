//! The `experiments train` / `eval` command line, run as a process: bad configs are refused
//! with a message naming the field, a run killed with SIGKILL and resumed ends with the same
//! curve as one never interrupted (no row lost or duplicated), `--cache` reuses a complete
//! run and moves a foreign one aside (a run of another binary's commit included), `eval` prints
//! its one JSON line, and the binary reports the label its build script recorded.

mod common;

use common::{curve_without_wall, exe, final_eval, manifest, run, tmp, write};

use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

use experiments::provenance::BUILD;
fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A tiny MDP-expert run: one worker (deterministic), a small network, frequent evaluations.
const TINY: &str = r#"{
  "run": {"env_steps": 240000, "eval_every": 12000, "eval_episodes": 20, "final_eval_episodes": 50},
  "a3c": {"workers": 1, "envs_per_worker": 4, "hidden": [16]}
}"#;
#[test]
fn configs_with_unknown_fields_or_impossible_values_are_refused_by_name() {
    let d = tmp("refuse");
    let cases = [
        (r#"{"a3c": {"lrr": 0.1}}"#, "lrr"),
        (r#"{"run": {"env_stpes": 10}}"#, "env_stpes"),
        (r#"{"a3c": {"lr": -1.0}}"#, "a3c.lr"),
        (r#"{"a3c": {"workers": 0}}"#, "a3c.workers"),
        (r#"{"run": {"eval_every": 0}}"#, "run.eval_every"),
        (r#"{"belief_input": "dense"}"#, "dense"),
    ];
    for (i, (text, field)) in cases.iter().enumerate() {
        let cfg = write(&d, &format!("c{i}.json"), text);
        let out = d.join(format!("run{i}"));
        let o = run(&["train", "--agent", "pomdp-expert", "--config", &cfg, "--out", out.to_str().unwrap()]);
        assert!(!o.status.success(), "{text} was accepted");
        assert!(stderr(&o).contains(field), "{text}: the message does not name {field}: {}", stderr(&o));
        assert!(!out.join("manifest.json").exists(), "{text}: a refused config still created a run");
    }
    let o = run(&["train", "--agent", "no-such-agent", "--out", "x"]);
    assert!(!o.status.success() && stderr(&o).contains("mdp-expert"), "{}", stderr(&o));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn print_threads_reports_the_worker_count() {
    let d = tmp("threads");
    let cfg = write(&d, "c.json", TINY);
    let o = run(&["train", "--agent", "mdp-expert", "--config", &cfg, "--print-threads"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "1");
    let o = run(&["train", "--agent", "pomdp-expert", "--print-threads"]);
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "2");
    // What the sweep's scheduler counts a run as: an asymmetric A2C config's own threads.
    for (agent, threads) in
        [("asym-a2c-history-state", "1"), ("asym-a2c-history-state", "2"), ("asym-a2c-belief", "2")]
    {
        let cfg = write(&d, "t.json", &format!(r#"{{"asym_a2c": {{"threads": {threads}}}}}"#));
        let o = run(&["train", "--agent", agent, "--config", &cfg, "--print-threads"]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), threads, "{agent}");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

fn data_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("curve.csv")).map_or(0, |t| t.matches('\n').count().saturating_sub(1))
}

#[test]
fn a_run_killed_with_sigkill_resumes_to_the_curve_of_an_uninterrupted_run() {
    let d = tmp("kill");
    let cfg = write(&d, "c.json", TINY);
    let straight = d.join("straight");
    let o = run(&[
        "train",
        "--agent",
        "mdp-expert",
        "--seed",
        "3",
        "--config",
        &cfg,
        "--out",
        straight.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    let killed = d.join("killed");
    let mut child = exe()
        .args(["train", "--agent", "mdp-expert", "--seed", "3", "--config", &cfg, "--out"])
        .arg(&killed)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while data_rows(&killed) < 4 {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it could be killed");
        assert!(started.elapsed() < Duration::from_secs(60), "the run wrote no rows");
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap(); // SIGKILL: no destructor, no flush, no cleanup runs.
    child.wait().unwrap();
    let rows_at_kill = data_rows(&killed);
    let total = data_rows(&straight);
    assert!(rows_at_kill < total, "killed after {rows_at_kill} of {total} rows: nothing left to resume");
    let o = exe().env("RUST_LOG", "info").args(["train", "--resume"]).arg(&killed).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // It continued from a checkpoint taken after some training, not from scratch (which
    // would also end with the same curve, the run being deterministic).
    let log = stderr(&o);
    let line =
        log.lines().find(|l| l.contains("resumed from the checkpoint")).unwrap_or_else(|| panic!("{log}"));
    let steps: u64 = line
        .split("env_steps")
        .nth(1)
        .and_then(|r| {
            r.trim_start_matches(|c: char| !c.is_ascii_digit()).split(|c: char| !c.is_ascii_digit()).next()
        })
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{line}"));
    assert!(steps >= 2 * 12_000, "resumed at {steps} steps: {line}");

    let (a, b) = (curve_without_wall(&straight), curve_without_wall(&killed));
    assert_eq!(a.len(), b.len(), "rows lost or duplicated");
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "row {i} differs after the resume");
    }
    assert_eq!(final_eval(&straight), final_eval(&killed));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn cache_reuses_a_complete_run_and_moves_a_foreign_one_aside_and_eval_prints_json() {
    let d = tmp("cache");
    let cfg = write(&d, "c.json", &TINY.replace("240000", "24000"));
    let out = d.join("run");
    let args = ["train", "--agent", "mdp-expert", "--seed", "1", "--cache", "--config", &cfg, "--out"];
    let o = exe().args(args).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let curve = std::fs::read_to_string(out.join("curve.csv")).unwrap();
    assert_eq!(manifest(&out)["commit"], BUILD.commit, "the run records the binary's label");
    let o = exe().args(args).arg(&out).output().unwrap();
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("nothing to do"));
    assert_eq!(std::fs::read_to_string(out.join("curve.csv")).unwrap(), curve, "a cached run was redone");

    // Another seed is another run: the old one is moved aside, a fresh one trained.
    let other = ["train", "--agent", "mdp-expert", "--seed", "2", "--cache", "--config", &cfg, "--out"];
    let o = exe().args(other).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let aside = PathBuf::from(format!("{}.stale-1", out.display()));
    assert_eq!(std::fs::read_to_string(aside.join("curve.csv")).unwrap(), curve);
    assert_eq!(final_eval(&out)["seed"], 2);

    let o = run(&["eval", out.to_str().unwrap(), "--episodes", "30", "--greedy", "--compare"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(stdout.lines().count(), 1, "{stdout}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    for key in ["agent", "success_rate", "mean_length", "episodes", "seed"] {
        assert!(v.get(key).is_some(), "{key} missing from {stdout}");
    }
    assert_eq!(v["agent"], "mdp-expert");
    assert_eq!(v["episodes"], 30);
    assert_eq!(v["scripted_sweep"]["success_rate"], 1.0);
    // A complete run of a binary built from another commit is retrained, and kept aside, not
    // deleted; the warning names both labels.
    let mut m = manifest(&out);
    m["commit"] = "0123abcd-dirty-00000000000000ff".into();
    std::fs::write(out.join("manifest.json"), serde_json::to_string_pretty(&m).unwrap()).unwrap();
    let o = exe().args(other).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let log = stderr(&o);
    assert!(log.contains("moved aside") && log.contains("0123abcd-dirty-00000000000000ff"), "{log}");
    assert!(log.contains(&format!("this binary's {}", BUILD.commit)), "{log}");
    let aside2 = PathBuf::from(format!("{}.stale-2", out.display()));
    assert_eq!(manifest(&aside2)["commit"], "0123abcd-dirty-00000000000000ff");
    assert_eq!(manifest(&aside2)["status"], "complete");
    assert_eq!(manifest(&out)["commit"], BUILD.commit);
    assert_eq!(final_eval(&out)["seed"], 2);

    // Without --cache, an occupied directory is refused.
    let o =
        exe().args(["train", "--agent", "mdp-expert", "--config", &cfg, "--out"]).arg(&out).output().unwrap();
    assert!(!o.status.success() && stderr(&o).contains("already holds a run"), "{}", stderr(&o));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn the_binary_reports_the_label_its_build_recorded() {
    let o = run(&["build-info", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v, BUILD.to_json());
    assert_eq!(v["commit"], BUILD.commit);
    assert!(!BUILD.commit.is_empty());
    let o = run(&["--version"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        format!("experiments {}\n", experiments::provenance::VERSION)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains(BUILD.commit));
    // The words name the same label.
    let o = run(&["build-info"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("commit {}\n", BUILD.commit)));
}
