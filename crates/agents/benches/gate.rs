//! The benchmark gate's pairs in this crate: each hand-written training step against the same
//! step on stock candle layers with autograd (`common/steps.rs`), timed in alternation by
//! `bench-pair` so that both sides of a ratio see the same machine. `cargo xtask bench-gate`
//! runs this and reads its records; `bench-floors.json` holds the floors.

use bench_pair::Pair;

#[path = "common/steps.rs"]
#[allow(dead_code)]
mod steps;

/// The gated pairs, as (fast, reference) ids of `steps::all()`, the table criterion's
/// `train.rs` times one by one; the floors in `bench-floors.json` use the same ids.
const PAIRS: [(&str, &str); 5] = [
    ("train/a2c_lstm_update", "stock/a2c_lstm_update"),
    ("train/bc_lstm_update", "stock/bc_lstm_update"),
    ("train/belief_mlp_update", "stock/belief_mlp_update"),
    ("infer/lstm_actor_b16", "stock/lstm_actor_b16"),
    ("infer/lstm_actor_b1", "stock/lstm_actor_b1"),
];

fn main() {
    steps::single_threaded_setup();
    eprintln!("agents gate on {}", isa::describe());
    let table = steps::all();
    let build = |id: &str| {
        let (_, build) = table.iter().find(|(name, _)| *name == id).unwrap_or_else(|| panic!("no step {id}"));
        let mut step = build();
        move || step()
    };
    let pairs = PAIRS.iter().map(|&(fast, slow)| Pair::calls(fast, slow, build(fast), build(slow))).collect();
    bench_pair::main(env!("CARGO_PKG_NAME"), pairs);
}
