//! Nothing to import: see this crate's `Cargo.toml` for why it exists.
