//! House rules checked by `cargo test`: module headers, the crate map, the dependency direction.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

use crate::workspace::root;

/// The allowed workspace-internal dependencies of each crate (normal and build dependencies;
/// dev-dependencies may reach further down for tests, never up). This table is the dependency
/// direction of ARCHITECTURE.md; change both together.
const ALLOWED: &[(&str, &[&str])] = &[
    ("rl-core", &[]),
    ("workspace-hack", &[]),
    ("bench-pair", &[]),
    ("isa", &[]),
    ("finger-sim", &["rl-core"]),
    ("belief", &["rl-core", "finger-sim", "isa"]),
    ("agents", &["rl-core", "isa"]),
    ("robot-ur5e", &["rl-core", "finger-sim"]),
    ("ur-emulator", &["rl-core", "finger-sim", "robot-ur5e"]),
    ("ur-tools", &["robot-ur5e", "ur-emulator"]),
    ("finger-py", &["rl-core", "finger-sim", "belief", "pomdp-env"]),
    ("rock-sample", &["rl-core"]),
    ("pomdp-classics", &[]),
    ("pomdp-env", &["rl-core", "belief"]),
    (
        "experiments",
        &[
            "rl-core",
            "isa",
            "finger-sim",
            "belief",
            "agents",
            "robot-ur5e",
            "ur-emulator",
            "rock-sample",
            "pomdp-env",
            "workspace-hack",
        ],
    ),
    (
        "xtask",
        &["rl-core", "isa", "finger-sim", "belief", "agents", "robot-ur5e", "experiments", "workspace-hack"],
    ),
];

/// Dev-dependencies between siblings that the direction rule would call "up", each a test that
/// checks one crate's model against another's generic code. Keep this list short; each entry
/// is named in ARCHITECTURE.md.
const DEV_SIDEWAYS: &[(&str, &str)] = &[
    // `tests/tabular.rs` runs `belief`'s generic tabular filter beside `RockBelief`.
    ("rock-sample", "belief"),
    // `tests/files.rs` reads the generated `.pomdp` text with `belief`'s reader and runs its
    // tabular filter on every model; the example measures QMDP on any file through them.
    ("pomdp-classics", "belief"),
];

/// Dev-only leaves any crate's tests and benches may use: they depend on no workspace crate.
const DEV_LEAVES: &[&str] = &["bench-pair"];

pub(crate) fn metadata() -> serde_json::Value {
    let out = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .current_dir(root())
        .args(["metadata", "--format-version", "1", "--no-deps"])
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON")
}

/// Workspace-internal dependencies of each workspace package: (normal+build, dev).
fn internal_deps() -> BTreeMap<String, (BTreeSet<String>, BTreeSet<String>)> {
    let meta = metadata();
    let packages = meta["packages"].as_array().expect("packages");
    let names: BTreeSet<String> = packages.iter().map(|p| p["name"].as_str().unwrap().to_string()).collect();
    let mut out = BTreeMap::new();
    for p in packages {
        let mut normal = BTreeSet::new();
        let mut dev = BTreeSet::new();
        for d in p["dependencies"].as_array().unwrap() {
            let name = d["name"].as_str().unwrap().to_string();
            if !names.contains(&name) {
                continue;
            }
            if d["kind"].as_str() == Some("dev") {
                dev.insert(name);
            } else {
                normal.insert(name);
            }
        }
        out.insert(p["name"].as_str().unwrap().to_string(), (normal, dev));
    }
    out
}

#[test]
fn dependency_direction_is_respected() {
    let allowed: BTreeMap<&str, BTreeSet<&str>> =
        ALLOWED.iter().map(|(k, v)| (*k, v.iter().copied().collect())).collect();
    let mut problems = Vec::new();
    for (krate, (normal, dev)) in internal_deps() {
        let Some(ok) = allowed.get(krate.as_str()) else {
            problems.push(format!("{krate} is not in the tidy table (and probably not in ARCHITECTURE.md)"));
            continue;
        };
        for d in &normal {
            if !ok.contains(d.as_str()) {
                problems.push(format!("{krate} depends on {d}, which ARCHITECTURE.md does not allow"));
            }
        }
        // A dev-dependency may only point down: to something the crate may depend on, or to a
        // crate below those.
        for d in &dev {
            let below = ok.contains(d.as_str())
                || ok.iter().any(|o| allowed.get(o).is_some_and(|s| s.contains(d.as_str())));
            let sideways = DEV_SIDEWAYS.contains(&(krate.as_str(), d.as_str()));
            if !below && !sideways && !DEV_LEAVES.contains(&d.as_str()) && d != &krate {
                problems.push(format!("{krate} has a dev-dependency on {d}, which points up"));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn every_crate_is_in_the_architecture_document() {
    let arch = std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md exists");
    for krate in internal_deps().keys() {
        assert!(arch.contains(&format!("`{krate}`")), "ARCHITECTURE.md does not mention `{krate}`");
    }
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if p.is_dir() {
            if !matches!(name, "target" | ".git" | "fuzz" | "corpus") {
                rust_files(&p, out);
            }
        } else if name.ends_with(".rs") {
            out.push(p);
        }
    }
}

#[test]
fn every_module_starts_with_a_doc_comment() {
    let mut files = Vec::new();
    rust_files(&root().join("crates"), &mut files);
    rust_files(&root().join("xtask"), &mut files);
    rust_files(&root().join("tests"), &mut files);
    let mut missing = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let first = text.lines().find(|l| !l.trim().is_empty() && !l.starts_with("#!")).unwrap_or("");
        if !first.starts_with("//!") {
            missing.push(f.strip_prefix(root()).unwrap().display().to_string());
        }
    }
    assert!(missing.is_empty(), "modules without a leading `//!` comment:\n{}", missing.join("\n"));
}
