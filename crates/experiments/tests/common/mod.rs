//! What several test files share: running the binary, a scratch directory, and what they
//! read back from a run directory.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `experiments` binary, quiet: no progress bars, warnings only.
pub fn exe() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_experiments"));
    c.env("FINGER_NO_PROGRESS", "1").env("RUST_LOG", "warn");
    c
}

/// Runs the binary with `args` to its end.
pub fn run(args: &[&str]) -> Output {
    exe().args(args).output().unwrap()
}

/// `o`, after checking that it succeeded (its stderr is the failure message).
pub fn ok(o: Output) -> Output {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// The stderr of `o`, after checking that it failed.
pub fn refused(o: &Output) -> String {
    assert!(!o.status.success(), "accepted: {}", String::from_utf8_lossy(&o.stdout));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// An empty scratch directory of this test binary, process and `name`.
pub fn tmp(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let stem = exe.file_stem().unwrap().to_string_lossy();
    let binary = stem.split('-').next().unwrap_or("test");
    let d = std::env::temp_dir().join(format!("experiments-{binary}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes `text` to `dir/name`; returns the path.
pub fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// `DIR/manifest.json`.
pub fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap()
}

/// The final evaluation of a complete run.
pub fn final_eval(dir: &Path) -> serde_json::Value {
    let m = manifest(dir);
    assert_eq!(m["status"], "complete");
    m["final_eval"].clone()
}

/// `DIR/curve.csv` line by line, without its wall-clock column.
pub fn curve_without_wall(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("curve.csv")).unwrap();
    text.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(1);
            f.join(",")
        })
        .collect()
}

/// The values of column `name` of `DIR/curve.csv`, one per evaluation (NaN where it was not
/// measured).
pub fn curve_column(dir: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join("curve.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}: {header:?}"));
    lines.map(|l| l.split(',').nth(i).unwrap().parse().unwrap()).collect()
}

/// Checks that the imitation run in `bc` let the expert play every rollout (β = 1 at every
/// evaluation), while the DAgger run in `dagger` handed some rollout to its learner.
pub fn assert_bc_and_dagger(bc: &Path, dagger: &Path) {
    let measured = |dir: &Path| -> Vec<f64> {
        curve_column(dir, "charts/beta").into_iter().filter(|b| !b.is_nan()).collect()
    };
    let (bc_beta, dagger_beta) = (measured(bc), measured(dagger));
    assert!(!bc_beta.is_empty() && bc_beta.iter().all(|&b| b == 1.0), "{bc_beta:?}");
    assert!(dagger_beta.iter().any(|&b| b < 1.0), "{dagger_beta:?}");
}
