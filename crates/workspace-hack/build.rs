// Present only so that `syn` is a build-dependency (see Cargo.toml).
fn main() {}
