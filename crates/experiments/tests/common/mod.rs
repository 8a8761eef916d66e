//! What several test files read back from a run directory.

#![allow(dead_code)]

use std::path::Path;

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
