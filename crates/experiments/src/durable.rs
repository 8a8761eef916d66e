//! Files that survive a kill: every file a later reader trusts is written whole under a
//! temporary name, flushed to the disk, and renamed over its final name.
//!
//! A reader therefore finds the previous file or the new one, never a part of either, whatever
//! instant the writer dies at (`kill -9` included). This module is the one place that writes
//! such files: run directories (`config.json`, `manifest.json`, the checkpoint, the rewritten
//! curve), results (`results.json`, `results.md`, `fig4.json`, the figures) and the runs that
//! `cargo xtask merge-results` gathers. `xtask` compiles this same file as its own module, so
//! that both sides of the process boundary write the same way.
//!
//! Where each `fsync` is and why:
//! - the temporary file, before the rename: without it, after a power loss or an OS crash, a
//!   file system may have recorded the rename but not the data, leaving an empty or zero-filled
//!   file under the final name, which is exactly the file a reader trusts;
//! - the directory, after the rename: the rename itself is only durable once the directory
//!   is. A run writes its files in an order that resumption relies on (the curve row at step
//!   `S`, then the checkpoint at `S`, then the manifest), and without this a crash could keep a
//!   later file's rename and lose an earlier one's;
//! - an appended curve row ([`append`]): it must be on the disk before the checkpoint that
//!   follows it, for the same ordering.
//!
//! A `kill -9` alone needs none of them (the kernel's page cache outlives the process); the
//! rename is what makes a kill harmless, the fsyncs make a power cut harmless too.
//! [`write_volatile`] is the rename without the fsyncs, for display files (the progress file)
//! that are rewritten every second and that nothing trusts.
//!
//! The temporary name is `.<stem>.tmp<pid>.<extension>` in the same directory: hidden, of the
//! process that writes it (two writers never share one), and with the final name's extension,
//! which the figure backends read to choose their format. A kill can leave one behind; no
//! reader opens it, and a resumed run removes those of its directory ([`remove_temps`]).
//!
//! For the kill tests only, `FINGER_TEST_WRITE_PAUSE_MS=N` makes every write here pause N ms
//! in the middle of the data, before the rename and after it, so that kills at random
//! instants land inside writes often, not once in thousands of tries.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use anyhow::{Context, Result};

/// The pause of `FINGER_TEST_WRITE_PAUSE_MS`, read once.
fn pause_time() -> Option<Duration> {
    static PAUSE: OnceLock<Option<Duration>> = OnceLock::new();
    *PAUSE.get_or_init(|| {
        std::env::var("FINGER_TEST_WRITE_PAUSE_MS").ok()?.parse().ok().map(Duration::from_millis)
    })
}

fn pause() {
    if let Some(d) = pause_time() {
        std::thread::sleep(d);
    }
}

/// Writes `bytes`, in two halves with a pause between them under `FINGER_TEST_WRITE_PAUSE_MS`.
fn write_halves(file: &mut File, bytes: &[u8]) -> std::io::Result<()> {
    if pause_time().is_some() {
        let (a, b) = bytes.split_at(bytes.len() / 2);
        file.write_all(a)?;
        file.flush()?;
        pause();
        file.write_all(b)
    } else {
        file.write_all(bytes)
    }
}

/// The temporary name [`write`] and [`write_with`] fill before the rename.
pub fn temp_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let ext = path.extension().map_or_else(String::new, |e| format!(".{}", e.to_string_lossy()));
    path.with_file_name(format!(".{stem}.tmp{}{ext}", std::process::id()))
}

/// Whether `name` is a temporary name of [`temp_path`]'s form (`.<stem>.tmp<pid>[.<ext>]`).
pub fn is_temp_name(name: &str) -> bool {
    let Some(rest) = name.strip_prefix('.') else { return false };
    rest.rsplit_once(".tmp").is_some_and(|(_, tail)| {
        let pid = tail.split('.').next().unwrap_or_default();
        !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())
    })
}

/// Removes the temporary files a killed writer left in `dir` (not in its subdirectories), and
/// returns how many there were. Only for a directory no other process is writing to: a live
/// writer's temporary file would be taken from under it.
pub fn remove_temps(dir: &Path) -> Result<usize> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(0) };
    let mut n = 0;
    for e in entries {
        let e = e.with_context(|| format!("reading {}", dir.display()))?;
        if e.file_type().is_ok_and(|t| t.is_file()) && e.file_name().to_str().is_some_and(is_temp_name) {
            std::fs::remove_file(e.path()).with_context(|| format!("removing {}", e.path().display()))?;
            n += 1;
        }
    }
    Ok(n)
}

/// Flushes a directory's entries (a rename in it) to the disk. A no-op where directories
/// cannot be opened as files (Windows).
pub fn sync_dir(dir: &Path) -> Result<()> {
    #[cfg(unix)]
    {
        let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
        File::open(dir)
            .and_then(|d| d.sync_all())
            .with_context(|| format!("flushing the directory {}", dir.display()))?;
    }
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

fn parent(path: &Path) -> &Path {
    path.parent().unwrap_or(Path::new("."))
}

/// Writes `bytes` to `path`: a reader sees the old file or all of the new one, and once this
/// returns the new one is on the disk.
pub fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    write_with(path, |tmp| {
        let mut f = File::create(tmp)?;
        write_halves(&mut f, bytes)?;
        Ok(())
    })
}

/// Like [`write`] for a writer that takes a path (the figure backends): `fill` writes the
/// whole file at the temporary path it is given; then it is flushed and renamed over `path`.
/// If `fill` fails, the temporary file is removed and `path` is left as it was.
pub fn write_with(path: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = temp_path(path);
    let done = fill(&tmp).and_then(|()| {
        File::open(&tmp).and_then(|f| f.sync_all())?;
        pause();
        std::fs::rename(&tmp, path)?;
        pause();
        sync_dir(parent(path))
    });
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done.with_context(|| format!("writing {}", path.display()))
}

/// Writes `bytes` to `path` through a rename, without flushing anything to the disk: a reader
/// never sees half of it, but a power cut may lose it. For files nothing trusts.
pub fn write_volatile(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temp_path(path);
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .with_context(|| format!("writing {}", path.display()))
}

/// Appends `bytes` (one whole record, such as a curve row) to `file` and flushes them to the
/// disk. A kill during the call leaves at most a torn record at the end, which the reader of
/// that file must drop.
pub fn append(file: &mut File, bytes: &[u8]) -> std::io::Result<()> {
    write_halves(file, bytes)?;
    file.flush()?;
    file.sync_data()
}

/// Copies the directory `from` to `to` (which must not exist) as one unit: into a fresh
/// directory under `staging` (on the same file system as `to`, and a place no reader lists),
/// every file flushed, then renamed to `to`. A kill leaves `to` absent or complete.
pub fn copy_dir(from: &Path, to: &Path, staging: &Path) -> Result<()> {
    anyhow::ensure!(!to.exists(), "{} exists already: nothing is copied over it", to.display());
    std::fs::create_dir_all(staging).with_context(|| format!("creating {}", staging.display()))?;
    let name = to.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let tmp = staging.join(format!("{name}.tmp{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).with_context(|| format!("emptying {}", tmp.display()))?;
    }
    let done = copy_tree(from, &tmp).and_then(|()| {
        pause();
        std::fs::rename(&tmp, to)
            .with_context(|| format!("renaming {} to {}", tmp.display(), to.display()))?;
        sync_dir(parent(to))
    });
    if done.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    done.with_context(|| format!("copying {} to {}", from.display(), to.display()))
}

fn copy_tree(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("creating {}", to.display()))?;
    for e in std::fs::read_dir(from).with_context(|| format!("reading {}", from.display()))? {
        let e = e?;
        let target = to.join(e.file_name());
        if e.file_type()?.is_dir() {
            copy_tree(&e.path(), &target)?;
        } else {
            std::fs::copy(e.path(), &target)
                .and_then(|_| File::open(&target)?.sync_all())
                .with_context(|| format!("copying {}", e.path().display()))?;
        }
    }
    sync_dir(to)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("durable-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn temporary_names_are_hidden_and_keep_the_extension() {
        let p = temp_path(Path::new("/r/fig2.png"));
        let name = p.file_name().unwrap().to_str().unwrap();
        assert!(name.starts_with(".fig2.tmp") && name.ends_with(".png"), "{name}");
        assert_eq!(p.parent(), Some(Path::new("/r")));
        assert!(is_temp_name(name));
        assert!(is_temp_name(".manifest.tmp12.json") && is_temp_name(".progress.tmp7"));
        for other in ["manifest.json", ".hidden", ".a.tmp.json", ".a.tmpx.json", "a.tmp1.json"] {
            assert!(!is_temp_name(other), "{other}");
        }
    }

    #[test]
    fn a_failed_fill_leaves_the_old_file_and_no_temporary() {
        let d = tmp("fill");
        let p = d.join("results.json");
        write(&p, b"old").unwrap();
        let err = write_with(&p, |t| {
            std::fs::write(t, b"half")?;
            anyhow::bail!("the writer died")
        })
        .unwrap_err();
        assert!(format!("{err:#}").contains("results.json"), "{err:#}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1, "a temporary file was left");
        write(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn directories_are_copied_whole_or_not_at_all() {
        let d = tmp("copy");
        let from = d.join("run");
        std::fs::create_dir_all(from.join("checkpoint")).unwrap();
        std::fs::write(from.join("manifest.json"), b"{}").unwrap();
        std::fs::write(from.join("checkpoint").join("latest.safetensors"), b"weights").unwrap();
        let to = d.join("runs").join("run");
        std::fs::create_dir_all(d.join("runs")).unwrap();
        copy_dir(&from, &to, &d.join(".staging")).unwrap();
        assert_eq!(std::fs::read(to.join("checkpoint").join("latest.safetensors")).unwrap(), b"weights");
        // A target that exists is refused, and left as it was.
        assert!(copy_dir(&from, &to, &d.join(".staging")).is_err());
        assert_eq!(std::fs::read(to.join("manifest.json")).unwrap(), b"{}");
        assert_eq!(std::fs::read_dir(d.join(".staging")).unwrap().count(), 0);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
