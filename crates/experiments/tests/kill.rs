//! A run killed with SIGKILL at many random instants, and restarted after each kill, ends with
//! the curve, final evaluation and final checkpoint of a run never interrupted; after every
//! kill, each file a reader trusts (config, manifest, checkpoint, curve) reads whole.
//!
//! The instants come from a seeded generator, so a failure replays. Every write of the run is
//! slowed by `FINGER_TEST_WRITE_PAUSE_MS` (a pause in the middle of the data, before the rename
//! and after it), so that a good share of the kills land inside a write; the test counts those
//! that did, by the temporary files they left.
//!
//! Each restart is `experiments train --cache`, the command `cargo xtask reproduce-figures`
//! issues: it resumes an unfinished run, and moves aside a directory killed before its
//! manifest existed.

mod common;

use common::{curve_without_wall, final_eval, tmp};

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use agents::checkpoint::Checkpoint;
use experiments::durable;

/// The cheapest run that checkpoints often: the MDP expert, one worker (deterministic), a
/// small network, an evaluation and a checkpoint every 3,000 steps.
const TINY: &str = r#"{
  "run": {"env_steps": 60000, "eval_every": 3000, "eval_episodes": 8, "final_eval_episodes": 20},
  "a3c": {"workers": 1, "envs_per_worker": 4, "hidden": [16]}
}"#;

const N_KILLS: usize = 20;
const PAUSE_MS: &str = "15";
fn train(cfg: &Path, out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_experiments"));
    c.env("FINGER_NO_PROGRESS", "1")
        .env("RUST_LOG", "warn")
        .env("FINGER_COMMIT", "test-commit")
        .env("FINGER_TEST_WRITE_PAUSE_MS", PAUSE_MS)
        .args(["train", "--agent", "mdp-expert", "--seed", "5", "--cache", "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

/// SplitMix64: the test's own seeded instants.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn temps_in(dir: &Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |es| {
        es.flatten().filter(|e| e.file_name().to_str().is_some_and(durable::is_temp_name)).count()
    })
}

/// Every file of the run directory that a reader trusts reads whole.
fn check_whole(dir: &Path, kill: usize) {
    for name in ["config.json", "manifest.json"] {
        let p = dir.join(name);
        if let Ok(text) = std::fs::read_to_string(&p) {
            serde_json::from_str::<serde_json::Value>(&text)
                .unwrap_or_else(|e| panic!("kill {kill}: {} is half-written: {e}", p.display()));
        }
    }
    let ck = dir.join("checkpoint").join("latest.safetensors");
    if let Ok(bytes) = std::fs::read(&ck) {
        Checkpoint::from_bytes(&bytes)
            .unwrap_or_else(|e| panic!("kill {kill}: {} is damaged: {e}", ck.display()));
    }
    let curve = dir.join("curve.csv");
    if curve.is_file() {
        experiments::curve::read(&curve).unwrap_or_else(|e| panic!("kill {kill}: {e:#}"));
    }
}

/// The final checkpoint's bytes, with the wall time it records set to zero.
fn checkpoint_bytes(dir: &Path) -> Vec<u8> {
    let bytes = std::fs::read(dir.join("checkpoint").join("latest.safetensors")).unwrap();
    let mut ck = Checkpoint::from_bytes(&bytes).unwrap();
    ck.manifest.counters.insert("run/wall_ms".into(), 0);
    ck.to_bytes().unwrap()
}

#[test]
fn a_run_killed_at_twenty_random_instants_ends_as_an_uninterrupted_run() {
    let d = tmp("random");
    let cfg = d.join("c.json");
    std::fs::write(&cfg, TINY).unwrap();
    let straight = d.join("straight");
    let started = Instant::now();
    let o = train(&cfg, &straight).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t_straight = started.elapsed();

    // Each kill comes after a uniform delay in [0, 2 T / N_KILLS]: on average the kills
    // spread over the whole run, from before the directory exists to its final manifest.
    let killed = d.join("killed");
    let mut rng = 0x5EED_u64;
    let (mut inside_writes, mut finished_early) = (0, 0);
    for kill in 0..N_KILLS {
        let max_us = 2 * t_straight.as_micros() as u64 / N_KILLS as u64;
        let delay = Duration::from_micros(splitmix(&mut rng) % max_us.max(1));
        let mut child = train(&cfg, &killed).stderr(Stdio::null()).spawn().unwrap();
        std::thread::sleep(delay);
        if child.try_wait().unwrap().is_some() {
            finished_early += 1; // complete already: the restart found nothing to do
            continue;
        }
        child.kill().unwrap(); // SIGKILL: no destructor, no flush, no cleanup runs.
        child.wait().unwrap();
        if temps_in(&killed) + temps_in(&killed.join("checkpoint")) > 0 {
            inside_writes += 1;
        }
        check_whole(&killed, kill);
    }
    let o = train(&cfg, &killed).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    eprintln!(
        "uninterrupted run {:.1} s; {N_KILLS} kills, {inside_writes} inside a write, {finished_early} after the run ended; {:.1} s in all",
        t_straight.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    assert!(inside_writes > 0, "no kill landed inside a write: the test does not test what it says");
    assert!(finished_early < N_KILLS / 2, "{finished_early} of {N_KILLS} restarts found the run complete");

    let (a, b) = (curve_without_wall(&straight), curve_without_wall(&killed));
    assert_eq!(a.len(), b.len(), "rows lost or duplicated");
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "row {i} differs after the kills");
    }
    assert_eq!(final_eval(&straight), final_eval(&killed));
    assert!(checkpoint_bytes(&straight) == checkpoint_bytes(&killed), "the final checkpoints differ");
    assert_eq!(
        temps_in(&killed) + temps_in(&killed.join("checkpoint")),
        0,
        "temporary files were left behind"
    );
    std::fs::remove_dir_all(&d).unwrap();
}
