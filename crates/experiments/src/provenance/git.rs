//! The build-time probe behind [`super::BUILD`]: the commit a source tree is at and whether the
//! sources compiled into `experiments` differ from it, asked of git.
//!
//! `build.rs` includes this file with `#[path]`, so it uses `std` only and names nothing of the
//! crate; the library compiles it too, so that its tests run the probe on temporary
//! repositories.
//!
//! Git runs with `--no-optional-locks` and only commands that read (`status`, `rev-parse`,
//! `ls-files`, `symbolic-ref`, and `hash-object` without `-w`), so it never takes the index
//! lock and cannot race a git command the user runs during a build: `status` re-hashes a file
//! whose modification time changed (so a `touch` is not a change) without writing the
//! refreshed index back. `git diff` is avoided on purpose: it rewrites
//! `.git/index` even under `--no-optional-locks`, and the index is one of the files the build
//! script is re-run for.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace crates compiled into the `experiments` binary: its own crate and every
/// workspace crate among its normal and build dependencies, transitively.
/// A test compares this list with `cargo metadata`, so it fails when the closure changes.
pub const CRATES: &[&str] = &[
    "crates/rl-core",
    "crates/isa",
    "crates/finger-sim",
    "crates/belief",
    "crates/agents",
    "crates/rock-sample",
    "crates/pomdp-env",
    "crates/robot-ur5e",
    "crates/ur-emulator",
    "crates/workspace-hack",
    "crates/experiments",
];

/// The parts of each crate of [`CRATES`] that are compiled (tests, benches, examples and docs
/// are not).
pub const CRATE_PARTS: &[&str] = &["src", "build.rs", "Cargo.toml"];

/// Files outside a `src/` that a crate compiles in with `include_bytes!` (the figures' font).
/// A test checks that every `include_*!` of the sources lies under a source path.
pub const INCLUDED: &[&str] = &["crates/experiments/assets"];

/// Workspace files that change what every crate compiles to.
pub const WORKSPACE_FILES: &[&str] =
    &["Cargo.toml", "Cargo.lock", "rust-toolchain.toml", ".cargo/config.toml"];

/// The sources of the binary, relative to the workspace root (`/`-separated, as git's
/// pathspecs take them): the parts of every crate, the included files and the workspace files.
pub fn source_paths() -> Vec<String> {
    let mut paths: Vec<String> =
        CRATES.iter().flat_map(|c| CRATE_PARTS.iter().map(move |p| format!("{c}/{p}"))).collect();
    paths.extend(INCLUDED.iter().chain(WORKSPACE_FILES).map(|p| p.to_string()));
    paths
}

/// What built a binary.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Provenance {
    /// A git checkout at commit `sha`; `dirty` is a hash of the sources' difference from it,
    /// when they differ.
    Git { sha: String, dirty: Option<String> },
    /// Not a checkout; the label `FINGER_COMMIT` gave at build time.
    Given(String),
    /// Not a checkout, and no label given.
    Unknown,
}

impl Provenance {
    /// The label a run records: `<sha>`, `<sha>-dirty-<hash>`, the given label, or `unknown`.
    pub fn label(&self) -> String {
        match self {
            Provenance::Git { sha, dirty: None } => sha.clone(),
            Provenance::Git { sha, dirty: Some(h) } => format!("{sha}-dirty-{h}"),
            Provenance::Given(label) => label.clone(),
            Provenance::Unknown => "unknown".to_string(),
        }
    }
}

/// Why a tree has no git provenance, in words (no git, not a repository, no commit yet, or a
/// repository that tracks none of the sources, such as a source archive unpacked in another
/// project's ignored directory).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NotACheckout(pub String);

/// Runs git in `root`; `configure` may add to the command (tests isolate git from the user's
/// configuration with it).
struct Git<'a> {
    root: &'a Path,
    configure: &'a dyn Fn(&mut Command),
}

impl Git<'_> {
    fn run(&self, args: &[&str]) -> Result<Vec<u8>, NotACheckout> {
        let mut cmd = Command::new("git");
        // A build started from a git hook inherits these; the tree decides, not the hook.
        for var in ["GIT_DIR", "GIT_WORK_TREE", "GIT_INDEX_FILE", "GIT_COMMON_DIR", "GIT_PREFIX"] {
            cmd.env_remove(var);
        }
        cmd.arg("--no-optional-locks").arg("-C").arg(self.root).args(args);
        (self.configure)(&mut cmd);
        let out = cmd.output().map_err(|e| NotACheckout(format!("cannot run git: {e}")))?;
        if !out.status.success() {
            let stderr = String::from_utf8_lossy(&out.stderr);
            return Err(NotACheckout(format!("git {} failed: {}", args.join(" "), stderr.trim())));
        }
        Ok(out.stdout)
    }

    fn line(&self, args: &[&str]) -> Result<String, NotACheckout> {
        Ok(String::from_utf8_lossy(&self.run(args)?).trim().to_string())
    }
}

/// The provenance of the tree at `root` (a workspace root, possibly below the repository's
/// top level) for the source paths `sources` (relative to `root`).
///
/// Dirty means that a tracked source differs from HEAD in the working tree (staged or not) or
/// that an untracked, non-ignored file lies under a source path; the hash covers the path and
/// bytes of each such file (or its absence), so two different uncommitted trees get different
/// labels and the same tree, rebuilt, the same label.
pub fn probe(
    root: &Path,
    sources: &[String],
    configure: &dyn Fn(&mut Command),
) -> Result<Provenance, NotACheckout> {
    let git = Git { root, configure };
    let top = PathBuf::from(git.line(&["rev-parse", "--show-toplevel"])?);
    let sha = git
        .line(&["rev-parse", "--verify", "--quiet", "HEAD^{commit}"])
        .map_err(|_| NotACheckout(format!("{} has no commit yet", top.display())))?;
    let with_paths = |args: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = args.iter().map(|a| a.to_string()).collect();
        v.push("--".to_string());
        v.extend(sources.iter().cloned());
        v
    };
    let run_with_paths = |args: &[&str]| {
        let v = with_paths(args);
        git.run(&v.iter().map(String::as_str).collect::<Vec<_>>())
    };
    if run_with_paths(&["ls-files", "-z"])?.is_empty() {
        return Err(NotACheckout(format!(
            "{} is inside the repository {}, which tracks none of its sources",
            root.display(),
            top.display()
        )));
    }
    let status =
        run_with_paths(&["status", "--porcelain=v1", "-z", "--untracked-files=all", "--no-renames"])?;
    let mut changed = Vec::new();
    for entry in status.split(|b| *b == 0).filter(|e| e.len() > 3) {
        let (x, y) = (entry[0], entry[1]);
        let path = String::from_utf8_lossy(&entry[3..]).into_owned();
        // `x` compares HEAD with the index, `y` the index with the working tree. When both
        // changed, the working tree may still equal HEAD (a staged edit undone in the file).
        if x != b' ' && y != b' ' && x != b'?' && same_as_head(&git, &top, &path) {
            continue;
        }
        changed.push(path);
    }
    if changed.is_empty() {
        return Ok(Provenance::Git { sha, dirty: None });
    }
    changed.sort();
    changed.dedup();
    let mut hash = Fnv::new();
    for path in &changed {
        hash.write(path.as_bytes());
        hash.write(&[0]);
        let file = top.join(path);
        match std::fs::symlink_metadata(&file) {
            Ok(m) if m.file_type().is_symlink() => {
                hash.write(b"L");
                let target = std::fs::read_link(&file).unwrap_or_default();
                hash.write_framed(target.to_string_lossy().as_bytes());
            }
            Ok(_) => match std::fs::read(&file) {
                Ok(bytes) => {
                    hash.write(b"F");
                    hash.write_framed(&bytes);
                }
                Err(e) => return Err(NotACheckout(format!("reading {}: {e}", file.display()))),
            },
            Err(_) => hash.write(b"D"),
        }
    }
    Ok(Provenance::Git { sha, dirty: Some(format!("{:016x}", hash.0)) })
}

/// Whether the working-tree file `path` (relative to the top level `top`) has the blob HEAD
/// has, after git's filters (line endings) are applied.
fn same_as_head(git: &Git, top: &Path, path: &str) -> bool {
    let top = top.to_string_lossy();
    let head = git.line(&["-C", &top, "rev-parse", "--verify", "--quiet", &format!("HEAD:{path}")]);
    let tree = git.line(&["-C", &top, "hash-object", "--", path]);
    matches!((head, tree), (Ok(h), Ok(t)) if h == t)
}

/// The provenance a build records: the probe's, or, outside a checkout, the label `given`
/// (`FINGER_COMMIT` at build time) if any, else [`Provenance::Unknown`]. The second value is a
/// warning for the build's output.
pub fn resolve(
    probed: Result<Provenance, NotACheckout>,
    given: Option<&str>,
) -> (Provenance, Option<String>) {
    let given = given.map(str::trim).filter(|g| !g.is_empty());
    match (probed, given) {
        (Ok(p), None) => (p, None),
        (Ok(p), Some(g)) => {
            let warning = format!("FINGER_COMMIT={g} is ignored: the checkout says {}", p.label());
            (p, Some(warning))
        }
        (Err(_), Some(g)) => {
            // A label becomes one `cargo:rustc-env` line: no control characters in it.
            let clean: String = g.chars().map(|c| if c.is_control() { '_' } else { c }).collect();
            (Provenance::Given(clean), None)
        }
        (Err(NotACheckout(why)), None) => (
            Provenance::Unknown,
            Some(format!(
                "{why}; runs will record commit `unknown` (set FINGER_COMMIT when building to name it)"
            )),
        ),
    }
}

/// The git files that change when HEAD moves or the index is rewritten, for
/// `cargo:rerun-if-changed`: HEAD, the current branch's ref, `packed-refs` and the index, as
/// `git rev-parse --git-path` resolves them (in a linked worktree HEAD and the index are the
/// worktree's, the refs the common directory's). Only files that exist are listed: cargo
/// re-runs a build script on every build for a listed file that does not exist.
pub fn watched_files(root: &Path, configure: &dyn Fn(&mut Command)) -> Vec<PathBuf> {
    let git = Git { root, configure };
    let mut names = vec!["HEAD".to_string(), "index".to_string(), "packed-refs".to_string()];
    if let Ok(branch) = git.line(&["symbolic-ref", "-q", "HEAD"])
        && !branch.is_empty()
    {
        names.push(branch);
    }
    let mut files = Vec::new();
    for name in &names {
        if let Ok(p) = git.line(&["rev-parse", "--git-path", name]) {
            let p = root.join(p);
            if p.is_file() {
                files.push(p);
            }
        }
    }
    files
}

/// FNV-1a, 64 bits: a label, not a security measure.
struct Fnv(u64);

impl Fnv {
    fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }

    /// Writes the length, then the bytes, so that no two sequences of fields hash alike by
    /// shifting a boundary.
    fn write_framed(&mut self, bytes: &[u8]) {
        self.write(&(bytes.len() as u64).to_le_bytes());
        self.write(bytes);
    }
}
