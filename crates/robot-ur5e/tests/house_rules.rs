//! House rules of this crate that a grep or `cargo tree` can check: the library never names
//! `anyhow` and never uses a thread RNG, `codec` and `session` stay sans-IO, no two modules
//! import each other, and the library's dependency tree holds no command-line crate and no
//! emulator.

#![allow(clippy::disallowed_types, clippy::disallowed_methods)] // sockets and clocks: see clippy.toml

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn the_library_uses_no_anyhow_and_no_thread_rng() {
    let mut files = Vec::new();
    rust_files(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"), &mut files);
    assert!(files.len() > 10);
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        for forbidden in [concat!("any", "how"), concat!("thread", "_rng"), concat!("rand::", "rng()")] {
            assert!(!text.contains(forbidden), "{} mentions {forbidden}", f.display());
        }
    }
}

#[test]
fn codec_and_session_deny_sockets_clocks_threads_and_files() {
    // The sans-IO rule is clippy's (`disallowed_types` / `disallowed_methods`, listed in the
    // crate's clippy.toml); this checks that the two modules keep it denied, and scans their
    // text for `std::net`, `std::time`, `std::thread`, `std::fs`, grouped `std::{…}` imports
    // (which a scan for full paths would miss) and `Instant::now`.
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let config = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("clippy.toml")).unwrap();
    for name in [
        "std::net::TcpStream",
        "std::time::Instant",
        "std::time::Instant::now",
        "std::thread::sleep",
        "std::thread::spawn",
        "std::thread::JoinHandle",
        "std::fs::File",
        "std::fs::read",
        "std::fs::write",
    ] {
        assert!(config.contains(&format!("\"{name}\"")), "clippy.toml does not list {name}");
    }
    for module in ["codec.rs", "session.rs"] {
        let text = std::fs::read_to_string(src.join(module)).unwrap();
        assert!(
            text.contains("#![deny(clippy::disallowed_types, clippy::disallowed_methods)]"),
            "{module} does not deny the disallowed types and methods"
        );
        assert!(!text.contains(concat!("allow(clippy::disallowed", "_")), "{module} allows them somewhere");
        for forbidden in ["net", "time", "thread", "fs", "{"] {
            let path = format!("std::{forbidden}");
            assert!(!text.contains(&path), "{module} names {path}");
        }
        assert!(!text.contains(concat!("Instant", "::now")), "{module} reads the clock");
    }
}

/// The modules of the crate that `module`'s code (not its comments) names as `crate::m`.
fn imports(text: &str, modules: &BTreeSet<String>) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in text.lines().filter(|l| !l.trim_start().starts_with("//")) {
        for (at, _) in line.match_indices("crate::") {
            let rest = &line[at + "crate::".len()..];
            // `use crate::{a, b::C}` names every module of the group.
            let names: Vec<&str> = match rest.strip_prefix('{') {
                Some(group) => group.split([',', '}']).map(|n| n.trim()).collect(),
                None => vec![rest],
            };
            for n in names {
                let end = n.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(n.len());
                if modules.contains(&n[..end]) {
                    out.insert(n[..end].to_string());
                }
            }
        }
    }
    out
}

#[test]
fn the_modules_import_each_other_one_way() {
    // The graph of `crate::` paths has no cycle, so every pair of modules points one way (the
    // control program and the safety envelope both read `track`, and neither the other).
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let name = |f: &Path| f.file_stem().unwrap().to_string_lossy().into_owned();
    let modules: BTreeSet<String> = files.iter().map(|f| name(f)).filter(|n| n != "lib").collect();
    let graph: BTreeMap<String, BTreeSet<String>> = files
        .iter()
        .filter(|f| name(f) != "lib")
        .map(|f| {
            let mut deps = imports(&std::fs::read_to_string(f).unwrap(), &modules);
            deps.remove(&name(f));
            (name(f), deps)
        })
        .collect();
    assert!(graph["arm"].contains("control") && graph["arm"].contains("safety"), "{graph:?}");
    assert_eq!(graph["track"], BTreeSet::new(), "track is a leaf");
    assert!(!graph["control"].contains("safety") && !graph["safety"].contains("control"), "{graph:?}");
    // A depth-first walk from every module: reaching the start again is a cycle.
    for start in graph.keys() {
        let mut stack: Vec<Vec<&str>> = vec![vec![start.as_str()]];
        while let Some(path) = stack.pop() {
            for next in &graph[*path.last().unwrap()] {
                assert!(next != start, "the modules import each other: {} -> {next}", path.join(" -> "));
                if !path.contains(&next.as_str()) {
                    let mut longer = path.clone();
                    longer.push(next);
                    stack.push(longer);
                }
            }
        }
    }
}

/// The names of the packages in `cargo tree -p robot-ur5e -e normal` with `extra` arguments.
fn normal_dependency_tree(extra: &[&str]) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["tree", "-p", "robot-ur5e", "-e", "normal", "--prefix", "none", "--format", "{p}"])
        .args(extra)
        .output()
        .expect("cargo tree runs");
    assert!(out.status.success(), "cargo tree failed: {}", String::from_utf8_lossy(&out.stderr));
    // Each line is `name vX.Y.Z (source)`, with ` (*)` after a package printed before.
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect()
}

#[test]
fn the_library_builds_without_the_binaries_dependencies() {
    // What a user of the driver compiles, as cargo resolves it: no command-line crate and no
    // emulator (the binaries are `ur-tools`', the emulator is `ur-emulator`). CI builds the
    // library with `--no-default-features` too, so that tree is checked as well.
    for extra in [&[][..], &["--no-default-features"][..]] {
        let tree = normal_dependency_tree(extra);
        assert!(
            tree.contains("robot-ur5e") && tree.contains("finger-sim") && tree.contains("serde"),
            "{tree:?}"
        );
        for banned in
            ["clap", "anyhow", "tracing-subscriber", "indicatif", "ur-emulator", "ur-tools", "candle-core"]
        {
            assert!(!tree.contains(banned), "robot-ur5e {extra:?} depends on {banned}: {tree:?}");
        }
    }
}
