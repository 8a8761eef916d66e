//! Present only so that `syn` is a build-dependency of this crate (see `Cargo.toml`): it
//! joins the feature set that proc-macros and build scripts share.

fn main() {}
