//! Records what the `experiments` binary is built from: the commit of the source tree and
//! whether the sources compiled into it differ from it (`src/provenance/git.rs`, shared with
//! the library and tested there), as `FINGER_BUILD_*` variables for `src/provenance.rs`.
//!
//! Re-run when a source path or one of the git files that move with HEAD changes, or when
//! `FINGER_COMMIT` (the label of a build outside a git checkout) does; not otherwise, so that
//! building twice does not recompile the crate.

#[allow(dead_code, reason = "the library's tests use the rest")]
#[path = "src/provenance/git.rs"]
mod git;

use std::path::PathBuf;

use git::Provenance;

fn main() {
    let manifest_dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    // `crates/experiments` in the workspace; the test of the source list checks this.
    let root = manifest_dir.parent().and_then(|p| p.parent()).map(PathBuf::from).unwrap_or(manifest_dir);
    let sources = git::source_paths();
    for s in &sources {
        let p = root.join(s);
        // Cargo re-runs a build script on every build for a path that does not exist.
        if p.exists() {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
    for f in git::watched_files(&root, &|_| {}) {
        println!("cargo:rerun-if-changed={}", f.display());
    }
    println!("cargo:rerun-if-env-changed=FINGER_COMMIT");
    let given = std::env::var("FINGER_COMMIT").ok();
    let (provenance, warning) = git::resolve(git::probe(&root, &sources, &|_| {}), given.as_deref());
    if let Some(w) = warning {
        println!("cargo:warning={w}");
    }
    let (sha, dirty, origin) = match &provenance {
        Provenance::Git { sha, dirty } => (sha.as_str(), dirty.as_deref().unwrap_or(""), "git"),
        Provenance::Given(_) => ("", "", "FINGER_COMMIT"),
        Provenance::Unknown => ("", "", "none"),
    };
    println!("cargo:rustc-env=FINGER_BUILD_COMMIT={}", provenance.label());
    println!("cargo:rustc-env=FINGER_BUILD_SHA={sha}");
    println!("cargo:rustc-env=FINGER_BUILD_DIRTY={dirty}");
    println!("cargo:rustc-env=FINGER_BUILD_ORIGIN={origin}");
}
