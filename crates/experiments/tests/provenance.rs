//! The commit label end to end, through cargo and the build script: a run started from a clean
//! checkout records its bare commit, an edit to a compiled source makes the binary's label
//! `<sha>-dirty-<hash>`, and an edit to the docs or an untracked file outside the compiled
//! crates leaves it clean.
//!
//! The clean checkout is this working tree (tracked and untracked files that git does not
//! ignore) committed as the one commit of a fresh repository in a temporary directory, so that
//! the test checks the code under test whether or not it is committed yet.
//! It builds `experiments` there into this build's own target directory, so the dependencies
//! are not compiled again, and only in an optimised test build (`cargo test --release`, the
//! pass CI runs): a debug test pass would compile the whole workspace once more.
//! It rebuilds the workspace's own crates three times, minutes on 2 cores, so it is ignored
//! by the test command and run by CI as a step of its own
//! (`cargo test --release -p experiments --test provenance -- --ignored`).
//! The copy's workspace crates build with `incremental` on, which gives them other artifact
//! names than this build's (they never overwrite its libraries) and makes the two rebuilds
//! after an edit quick.
//! Cargo copies each build's binary to the same `release/experiments`, which the other test
//! files run: the test keeps this build's binary and puts it back when it ends, passed or not.
//! (Cargo runs one test file at a time, so no other test runs the binary meanwhile, and its
//! next build of this tree copies its own binary there again in any case.)

use std::path::{Path, PathBuf};
use std::process::Command;

use experiments::provenance::git::CRATES;

/// Git as the test runs it on its repository: no system or global configuration, fixed dates.
fn git(dir: &Path, args: &[&str]) -> Vec<u8> {
    let out = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .env("GIT_CONFIG_NOSYSTEM", "1")
        .env("GIT_CONFIG_GLOBAL", "/dev/null")
        .env("GIT_CEILING_DIRECTORIES", std::env::temp_dir())
        .env("GIT_AUTHOR_DATE", "2020-01-01T00:00:00Z")
        .env("GIT_COMMITTER_DATE", "2020-01-01T00:00:00Z")
        .output()
        .unwrap();
    assert!(out.status.success(), "git {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    out.stdout
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().parent().unwrap().to_path_buf()
}

/// A fresh repository whose one commit is the working tree at `root`; returns its sha.
fn clean_checkout(root: &Path, dest: &Path) -> String {
    let listed = git(root, &["ls-files", "-z", "--cached", "--others", "--exclude-standard"]);
    let mut n_files = 0;
    for rel in listed.split(|b| *b == 0).filter(|r| !r.is_empty()) {
        let rel = Path::new(std::str::from_utf8(rel).unwrap());
        let from = root.join(rel);
        // A tracked file deleted in the working tree is not part of it.
        if from.is_file() {
            let to = dest.join(rel);
            std::fs::create_dir_all(to.parent().unwrap()).unwrap();
            std::fs::copy(&from, &to).unwrap();
            n_files += 1;
        }
    }
    assert!(n_files > 100, "only {n_files} files listed in {}", root.display());
    git(dest, &["init", "-q", "-b", "main"]);
    git(dest, &["add", "-A"]);
    git(
        dest,
        &["-c", "user.name=Test", "-c", "user.email=test@example.com", "commit", "-q", "-m", "snapshot"],
    );
    String::from_utf8(git(dest, &["rev-parse", "HEAD"])).unwrap().trim().to_string()
}

/// Puts this build's `experiments` binary back where cargo put it when dropped.
struct KeptBinary {
    path: PathBuf,
    kept: PathBuf,
}

impl KeptBinary {
    fn new(path: &Path) -> KeptBinary {
        let kept = path.with_extension("kept-by-provenance-test");
        std::fs::copy(path, &kept).unwrap();
        KeptBinary { path: path.to_path_buf(), kept }
    }
}

impl Drop for KeptBinary {
    fn drop(&mut self) {
        // Copied, not renamed over: cargo hard-links the binary, and the link's other name
        // belongs to the copy's build.
        let _ = std::fs::remove_file(&self.path);
        let restored = std::fs::copy(&self.kept, &self.path).is_ok();
        if restored {
            let _ = std::fs::remove_file(&self.kept);
        } else {
            eprintln!("could not restore {} from {}", self.path.display(), self.kept.display());
        }
    }
}

/// Builds the copy's `experiments` into `target_dir`; returns its binary.
fn build(checkout: &Path, target_dir: &Path) -> PathBuf {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(checkout)
        .args([
            "build",
            "--release",
            "--quiet",
            "--locked",
            "--offline",
            "-p",
            "experiments",
            "--bin",
            "experiments",
        ])
        .env("CARGO_TARGET_DIR", target_dir)
        // It would override the profile setting that keeps the copy's artifacts apart.
        .env_remove("CARGO_INCREMENTAL")
        .env_remove("FINGER_COMMIT");
    for dir in CRATES {
        let name = Path::new(dir).file_name().unwrap().to_str().unwrap();
        cmd.arg("--config").arg(format!("profile.release.package.{name}.incremental=true"));
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "cargo build in {}: {}",
        checkout.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    target_dir.join("release").join("experiments")
}

fn build_info(exe: &Path) -> serde_json::Value {
    let out = Command::new(exe).args(["build-info", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A tiny run of the copy's binary; returns the commit its manifest records.
fn run_commit(exe: &Path, checkout: &Path, out: &Path) -> String {
    let o = Command::new(exe)
        .env("FINGER_NO_PROGRESS", "1")
        .env("RUST_LOG", "warn")
        .args(["train", "--agent", "mdp-expert", "--seed", "0", "--steps", "2000", "--config"])
        .arg(checkout.join("xtask/configs/tiny/mdp-expert.json"))
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    m["commit"].as_str().unwrap().to_string()
}

fn append(path: &Path, text: &str) {
    let mut s = std::fs::read_to_string(path).unwrap();
    s.push_str(text);
    std::fs::write(path, s).unwrap();
}

#[test]
#[ignore = "rebuilds the workspace's own crates in a copy, three times (minutes); CI runs it with --ignored"]
fn a_run_from_a_clean_checkout_records_its_commit_and_a_source_edit_marks_the_build_dirty() {
    if cfg!(debug_assertions) {
        eprintln!("skipped: it builds `experiments` in release, and runs in `cargo test --release`");
        return;
    }
    let ours = PathBuf::from(env!("CARGO_BIN_EXE_experiments"));
    // `TARGET/release/experiments`.
    let target_dir = ours.parent().unwrap().parent().unwrap().to_path_buf();
    let scratch = std::env::temp_dir().join(format!("experiments-provenance-e2e-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let checkout = scratch.join("checkout");
    let sha = clean_checkout(&workspace_root(), &checkout);
    let _kept = KeptBinary::new(&ours);

    // Clean: the bare sha, in the binary and in a run's manifest.
    let exe = build(&checkout, &target_dir);
    let info = build_info(&exe);
    assert_eq!(info["commit"], sha.as_str(), "{info}");
    assert_eq!(info["dirty"], false, "{info}");
    assert_eq!(run_commit(&exe, &checkout, &scratch.join("clean")), sha);

    // Docs edited, files added outside the compiled sources (a note, a page, a test), and a
    // compiled source edited: dirty.
    append(&checkout.join("README.md"), "\nAn edit to the docs.\n");
    std::fs::write(checkout.join("notes.txt"), "untracked\n").unwrap();
    std::fs::write(checkout.join("docs/new-page.md"), "A new page.\n").unwrap();
    std::fs::write(checkout.join("crates/experiments/tests/scratch.rs"), "#[test]\nfn t() {}\n").unwrap();
    let lib = checkout.join("crates/experiments/src/lib.rs");
    let original = std::fs::read(&lib).unwrap();
    append(&lib, "\n// An edit to a compiled source.\n");
    let exe = build(&checkout, &target_dir);
    let dirty = build_info(&exe)["commit"].as_str().unwrap().to_string();
    let hash = dirty.strip_prefix(&format!("{sha}-dirty-")).unwrap_or_else(|| panic!("{dirty}"));
    assert_eq!(hash.len(), 16, "{dirty}");
    assert_eq!(run_commit(&exe, &checkout, &scratch.join("dirty")), dirty);

    // The source put back, the rest left as it is: clean again (the build script ran again,
    // since the label changed back).
    std::fs::write(&lib, original).unwrap();
    let exe = build(&checkout, &target_dir);
    assert_eq!(build_info(&exe)["commit"], sha.as_str());
    std::fs::remove_dir_all(&scratch).unwrap();
}
