//! What built this binary: the commit of the source tree it was compiled from, and whether the
//! sources compiled into it differed from that commit, recorded once at build time by
//! `build.rs` ([`git::probe`]) and never asked of git at run time.
//!
//! A run records [`BUILD`]'s label in its manifest, `--cache` reuses a run only when its label
//! is the binary's, and `experiments --version` and `experiments build-info --json` print it.
//! The label is the commit's full sha when the sources match it, `<sha>-dirty-<hash>` when they
//! do not (the hash names the difference, so two different uncommitted trees never share a
//! label), the value of `FINGER_COMMIT` at build time when the sources are not a git checkout,
//! or `unknown`.

pub mod git;

/// What built this binary, as `build.rs` found it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BuildInfo {
    /// The crate's version.
    pub version: &'static str,
    /// The label runs record ([`git::Provenance::label`]).
    pub commit: &'static str,
    /// The commit's sha, when built from a git checkout.
    pub sha: Option<&'static str>,
    /// The hash of the sources' difference from that commit, when they differed.
    pub dirty: Option<&'static str>,
    /// Where the label came from: `git`, `FINGER_COMMIT`, or `none` (the label is `unknown`).
    pub origin: &'static str,
}

const fn non_empty(s: &'static str) -> Option<&'static str> {
    if s.is_empty() { None } else { Some(s) }
}

/// This binary's provenance.
pub const BUILD: BuildInfo = BuildInfo {
    version: env!("CARGO_PKG_VERSION"),
    commit: env!("FINGER_BUILD_COMMIT"),
    sha: non_empty(env!("FINGER_BUILD_SHA")),
    dirty: non_empty(env!("FINGER_BUILD_DIRTY")),
    origin: env!("FINGER_BUILD_ORIGIN"),
};

/// What `experiments --version` prints after the name: the version and the label.
pub const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("FINGER_BUILD_COMMIT"), ")");

impl BuildInfo {
    /// Whether the compiled sources differed from the commit.
    pub fn is_dirty(&self) -> bool {
        self.dirty.is_some()
    }

    /// The JSON object `experiments build-info --json` prints.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "version": self.version,
            "commit": self.commit,
            "sha": self.sha,
            "dirty": self.is_dirty(),
            "diff_hash": self.dirty,
            "origin": self.origin,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::git::{self, NotACheckout, Provenance};
    use std::collections::BTreeSet;
    use std::path::{Path, PathBuf};
    use std::process::Command;

    /// Git as the tests run it: no system or global configuration, nothing above the
    /// temporary directory taken for a repository.
    fn isolated(cmd: &mut Command) {
        cmd.env("GIT_CONFIG_NOSYSTEM", "1")
            .env("GIT_CONFIG_GLOBAL", "/dev/null")
            .env("GIT_CEILING_DIRECTORIES", std::env::temp_dir())
            .env("GIT_AUTHOR_DATE", "2020-01-01T00:00:00Z")
            .env("GIT_COMMITTER_DATE", "2020-01-01T00:00:00Z");
    }

    fn git(dir: &Path, args: &[&str]) -> String {
        let mut cmd = Command::new("git");
        cmd.arg("-C").arg(dir).args(args);
        isolated(&mut cmd);
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "git {args:?}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    }

    /// A fresh directory under the system's temporary directory.
    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("experiments-provenance-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A repository with one committed source file (`crates/a/src/lib.rs`) and one committed
    /// document (`docs/x.md`).
    fn repo(name: &str) -> PathBuf {
        let d = scratch(name);
        git(&d, &["init", "-q", "-b", "main"]);
        git(&d, &["config", "user.name", "Test"]);
        git(&d, &["config", "user.email", "test@example.com"]);
        write(&d, "crates/a/src/lib.rs", "pub fn a() {}\n");
        write(&d, "docs/x.md", "A page.\n");
        git(&d, &["add", "."]);
        git(&d, &["commit", "-q", "-m", "first"]);
        d
    }

    fn write(root: &Path, path: &str, text: &str) {
        let p = root.join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }

    fn sources() -> Vec<String> {
        vec!["crates/a/src".to_string(), "crates/a/build.rs".to_string(), "crates/a/Cargo.toml".to_string()]
    }

    fn probe(root: &Path) -> Result<Provenance, NotACheckout> {
        git::probe(root, &sources(), &isolated)
    }

    fn label(root: &Path) -> String {
        probe(root).unwrap().label()
    }

    /// Sets a file's modification time a minute into the future, leaving its bytes alone.
    fn touch(path: &Path) {
        let f = std::fs::File::options().append(true).open(path).unwrap();
        f.set_modified(std::time::SystemTime::now() + std::time::Duration::from_secs(60)).unwrap();
    }

    fn index_mtime(root: &Path) -> std::time::SystemTime {
        std::fs::metadata(root.join(".git/index")).unwrap().modified().unwrap()
    }

    #[test]
    fn a_committed_tree_is_clean_and_an_edit_to_a_source_is_dirty_with_a_hash_of_it() {
        let d = repo("edit");
        let sha = git(&d, &["rev-parse", "HEAD"]);
        assert_eq!(probe(&d).unwrap(), Provenance::Git { sha: sha.clone(), dirty: None });
        assert_eq!(label(&d), sha);

        write(&d, "crates/a/src/lib.rs", "pub fn a() { let _ = 1; }\n");
        let first = label(&d);
        let hash = first.strip_prefix(&format!("{sha}-dirty-")).unwrap_or_else(|| panic!("{first}"));
        assert_eq!(hash.len(), 16);
        assert!(hash.chars().all(|c| c.is_ascii_hexdigit()), "{first}");
        // The same tree again: the same label.
        assert_eq!(label(&d), first);

        // A different change: a different label; back to the first: the first label.
        write(&d, "crates/a/src/lib.rs", "pub fn a() { let _ = 2; }\n");
        let second = label(&d);
        assert!(second.starts_with(&format!("{sha}-dirty-")) && second != first, "{second}");
        write(&d, "crates/a/src/lib.rs", "pub fn a() { let _ = 1; }\n");
        assert_eq!(label(&d), first);

        // Staging the change changes nothing: what was compiled is the working tree.
        git(&d, &["add", "crates/a/src/lib.rs"]);
        assert_eq!(label(&d), first);

        // Reverted (in the index too): clean again, at the same commit.
        git(&d, &["reset", "-q", "--hard"]);
        assert_eq!(label(&d), sha);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_staged_edit_undone_in_the_working_tree_is_clean() {
        let d = repo("staged");
        let sha = git(&d, &["rev-parse", "HEAD"]);
        write(&d, "crates/a/src/lib.rs", "pub fn a() { let _ = 1; }\n");
        git(&d, &["add", "crates/a/src/lib.rs"]);
        write(&d, "crates/a/src/lib.rs", "pub fn a() {}\n");
        assert_eq!(label(&d), sha);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_untracked_source_file_or_a_deleted_one_is_dirty() {
        let d = repo("untracked");
        let sha = git(&d, &["rev-parse", "HEAD"]);
        write(&d, "crates/a/src/new.rs", "pub fn b() {}\n");
        let with_new = label(&d);
        assert!(with_new.starts_with(&format!("{sha}-dirty-")), "{with_new}");
        // A build script is a source even before any commit has one.
        write(&d, "crates/a/build.rs", "fn main() {}\n");
        let with_build = label(&d);
        assert!(with_build.starts_with(&format!("{sha}-dirty-")) && with_build != with_new, "{with_build}");
        std::fs::remove_file(d.join("crates/a/src/new.rs")).unwrap();
        std::fs::remove_file(d.join("crates/a/build.rs")).unwrap();
        assert_eq!(label(&d), sha);

        std::fs::remove_file(d.join("crates/a/src/lib.rs")).unwrap();
        let deleted = label(&d);
        assert!(deleted.starts_with(&format!("{sha}-dirty-")), "{deleted}");
        // An ignored file is not a source.
        git(&d, &["checkout", "-q", "--", "crates/a/src/lib.rs"]);
        write(&d, ".gitignore", "*.tmp\n");
        write(&d, "crates/a/src/scratch.tmp", "notes\n");
        assert_eq!(label(&d), sha);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn touching_a_source_without_changing_it_is_clean_and_leaves_the_index_alone() {
        let d = repo("touch");
        let sha = git(&d, &["rev-parse", "HEAD"]);
        let index = index_mtime(&d);
        touch(&d.join("crates/a/src/lib.rs"));
        assert_eq!(label(&d), sha);
        // Probing re-hashed the touched file in memory only: the index (a file the build
        // script is re-run for) was not rewritten.
        assert_eq!(index_mtime(&d), index);
        // While dirty, a touch of another file does not change the hash.
        write(&d, "crates/a/Cargo.toml", "[package]\n");
        let dirty = label(&d);
        write(&d, "crates/a/src/other.rs", "");
        git(&d, &["add", "crates/a/src/other.rs"]);
        git(&d, &["commit", "-q", "-m", "other"]);
        let sha2 = git(&d, &["rev-parse", "HEAD"]);
        let dirty2 = label(&d);
        touch(&d.join("crates/a/src/other.rs"));
        assert_eq!(label(&d), dirty2);
        assert_eq!(
            dirty2.strip_prefix(&sha2),
            dirty.strip_prefix(&sha),
            "the same difference, the same hash"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_edit_outside_the_sources_is_clean() {
        let d = repo("docs");
        let sha = git(&d, &["rev-parse", "HEAD"]);
        write(&d, "docs/x.md", "Another page.\n");
        write(&d, "docs/y.md", "A new page.\n");
        write(&d, "crates/a/tests/t.rs", "#[test] fn t() {}\n");
        assert_eq!(label(&d), sha);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_workspace_below_the_top_level_reads_its_own_paths() {
        let d = scratch("nested");
        git(&d, &["init", "-q", "-b", "main"]);
        git(&d, &["config", "user.name", "Test"]);
        git(&d, &["config", "user.email", "test@example.com"]);
        write(&d, "ws/crates/a/src/lib.rs", "pub fn a() {}\n");
        write(&d, "crates/a/src/lib.rs", "outside the workspace\n");
        git(&d, &["add", "."]);
        git(&d, &["commit", "-q", "-m", "first"]);
        let sha = git(&d, &["rev-parse", "HEAD"]);
        let ws = d.join("ws");
        assert_eq!(label(&ws), sha);
        write(&d, "crates/a/src/lib.rs", "still outside\n");
        assert_eq!(label(&ws), sha);
        write(&d, "ws/crates/a/src/lib.rs", "pub fn a() { let _ = 1; }\n");
        assert!(label(&ws).starts_with(&format!("{sha}-dirty-")));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn outside_a_checkout_the_label_is_unknown_or_the_given_one() {
        let d = scratch("plain");
        write(&d, "crates/a/src/lib.rs", "pub fn a() {}\n");
        let err = probe(&d).unwrap_err();
        let (p, warning) = git::resolve(Err(err.clone()), None);
        assert_eq!(p.label(), "unknown");
        assert!(warning.unwrap().contains(&err.0));
        assert_eq!(
            git::resolve(Err(err.clone()), Some("v1.2 from a tarball")).0.label(),
            "v1.2 from a tarball"
        );
        assert_eq!(git::resolve(Err(err.clone()), Some("  ")).0, Provenance::Unknown);
        assert_eq!(git::resolve(Err(err), Some("a\nb")).0.label(), "a_b");

        // A repository without a commit, and one that tracks none of the sources, are no
        // checkout of them either.
        git(&d, &["init", "-q", "-b", "main"]);
        assert!(probe(&d).unwrap_err().0.contains("no commit"));
        git(&d, &["config", "user.name", "Test"]);
        git(&d, &["config", "user.email", "test@example.com"]);
        write(&d, "README", "hello\n");
        git(&d, &["add", "README"]);
        git(&d, &["commit", "-q", "-m", "first"]);
        assert!(probe(&d).unwrap_err().0.contains("tracks none of its sources"));

        // Inside a checkout the checkout decides, whatever FINGER_COMMIT says.
        let r = repo("given");
        let sha = git(&r, &["rev-parse", "HEAD"]);
        let (p, warning) = git::resolve(probe(&r), Some("elsewhere"));
        assert_eq!(p.label(), sha);
        assert!(warning.unwrap().contains("ignored"));
        std::fs::remove_dir_all(&d).unwrap();
        std::fs::remove_dir_all(&r).unwrap();
    }

    #[test]
    fn the_watched_git_files_follow_head_the_branch_and_a_linked_worktree() {
        let d = repo("watch");
        let files: Vec<PathBuf> = git::watched_files(&d, &isolated);
        for want in [".git/HEAD", ".git/index", ".git/refs/heads/main"] {
            assert!(files.contains(&d.join(want)), "{want} not in {files:?}");
        }
        // Only existing files: cargo re-runs a build script for a missing one on every build.
        assert!(files.iter().all(|f| f.is_file()), "{files:?}");

        let wt = d.with_extension("wt");
        let _ = std::fs::remove_dir_all(&wt);
        git(&d, &["worktree", "add", "-q", "-b", "side", wt.to_str().unwrap()]);
        assert!(wt.join(".git").is_file(), "a linked worktree has a .git file");
        let files = git::watched_files(&wt, &isolated);
        let admin = d.join(".git/worktrees").join(wt.file_name().unwrap());
        for want in [admin.join("HEAD"), admin.join("index"), d.join(".git/refs/heads/side")] {
            assert!(files.contains(&want), "{} not in {files:?}", want.display());
        }
        // A commit in the worktree moves a watched file.
        let before: Vec<_> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
        write(&wt, "crates/a/src/lib.rs", "pub fn a() { let _ = 3; }\n");
        git(&wt, &["commit", "-q", "-am", "second"]);
        let after: Vec<_> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
        assert_ne!(before, after);
        assert_eq!(label(&wt), git(&wt, &["rev-parse", "HEAD"]));
        std::fs::remove_dir_all(&wt).unwrap();
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// The workspace root, as `build.rs` finds it (two levels above this crate).
    fn workspace_root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().parent().unwrap().to_path_buf()
    }

    fn cargo_metadata() -> serde_json::Value {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
        let out = Command::new(cargo)
            .current_dir(workspace_root())
            .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
            .output()
            .unwrap();
        assert!(out.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    }

    #[test]
    fn the_source_crates_are_the_dependency_closure_of_experiments() {
        // Hard-coded rather than derived in build.rs: a build script that runs `cargo metadata`
        // can wait forever on a lock the building cargo holds. This test keeps the list true.
        let meta = cargo_metadata();
        let root = PathBuf::from(meta["workspace_root"].as_str().unwrap());
        assert_eq!(root, workspace_root());
        let packages = meta["packages"].as_array().unwrap();
        let dir_of = |p: &serde_json::Value| {
            let manifest = Path::new(p["manifest_path"].as_str().unwrap());
            manifest.parent().unwrap().strip_prefix(&root).unwrap().to_string_lossy().replace('\\', "/")
        };
        let by_name = |name: &str| packages.iter().find(|p| p["name"] == name);
        let mut closure = BTreeSet::new();
        let mut todo = vec!["experiments".to_string()];
        while let Some(name) = todo.pop() {
            let p = by_name(&name).unwrap();
            if !closure.insert(dir_of(p)) {
                continue;
            }
            for d in p["dependencies"].as_array().unwrap() {
                // Normal and build dependencies are compiled into the binary; dev ones are not.
                if d["kind"] != "dev" && d.get("path").is_some_and(|p| !p.is_null()) {
                    todo.push(d["name"].as_str().unwrap().to_string());
                }
            }
        }
        let listed: BTreeSet<String> = git::CRATES.iter().map(|c| c.to_string()).collect();
        assert_eq!(listed, closure, "provenance::git::CRATES is not the closure cargo metadata gives");
    }

    fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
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
    fn every_file_the_sources_include_is_a_source() {
        let root = workspace_root();
        let sources = git::source_paths();
        let is_source = |p: &Path| sources.iter().any(|s| p.starts_with(root.join(s)));
        let mut files = Vec::new();
        for c in git::CRATES {
            rust_files(&root.join(c).join("src"), &mut files);
            let build = root.join(c).join("build.rs");
            if build.is_file() {
                files.push(build);
            }
        }
        let mut n_includes = 0;
        let mut outside = Vec::new();
        for f in &files {
            let text = std::fs::read_to_string(f).unwrap();
            for mac in ["include_bytes!(\"", "include_str!(\"", "include!(\"", "#[path = \""] {
                for (at, _) in text.match_indices(mac) {
                    let rest = &text[at + mac.len()..];
                    let rel = &rest[..rest.find('"').unwrap()];
                    let target = f.parent().unwrap().join(rel);
                    let target = std::fs::canonicalize(&target).unwrap_or(target);
                    n_includes += 1;
                    if !is_source(&target) {
                        outside.push(format!("{} includes {rel}", f.display()));
                    }
                }
            }
        }
        assert!(n_includes >= 2, "the font and build.rs's module were not found: {n_includes}");
        assert!(
            outside.is_empty(),
            "compiled in but not a source path of provenance::git:\n{}",
            outside.join("\n")
        );
    }

    #[test]
    fn the_build_recorded_what_the_probe_finds_in_this_tree() {
        // The build script ran the same probe on this tree when this test was compiled; the
        // tree has not changed since (cargo would have re-run it).
        let (p, _) = git::resolve(git::probe(&workspace_root(), &git::source_paths(), &|_| {}), None);
        if super::BUILD.origin != "FINGER_COMMIT" {
            assert_eq!(super::BUILD.commit, p.label());
        }
        match &p {
            Provenance::Git { sha, dirty } => {
                assert_eq!(super::BUILD.sha, Some(sha.as_str()));
                assert_eq!(super::BUILD.dirty, dirty.as_deref());
                assert_eq!(super::BUILD.origin, "git");
            }
            _ => assert_eq!(super::BUILD.sha, None),
        }
        assert!(super::VERSION.contains(super::BUILD.commit));
        let json = super::BUILD.to_json();
        assert_eq!(json["commit"], super::BUILD.commit);
        assert_eq!(json["dirty"], super::BUILD.is_dirty());
    }
}
