//! House rules of this crate that a grep can check: the library (everything but `src/bin/`)
//! never names `anyhow` and never uses a thread RNG.

use std::path::Path;

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n != "bin") {
                rust_files(&p, out);
            }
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
