//! The benchmark gate's pairs in this crate: each hand-written training step against the same
//! step on stock candle layers with autograd (`common/steps.rs`), timed in alternation by
//! `bench-pair` so that both sides of a ratio see the same machine. `cargo xtask bench-gate`
//! runs this and reads its records; `bench-floors.json` holds the floors.

use bench_pair::Pair;

#[path = "common/steps.rs"]
#[allow(dead_code)]
mod steps;

fn main() {
    steps::single_threaded_setup();
    eprintln!("agents gate on {}", isa::describe());
    let step = |f: fn() -> steps::Step| {
        let mut s = f();
        move || s()
    };
    let pairs = vec![
        Pair::calls(
            "train/a2c_lstm_update",
            "stock/a2c_lstm_update",
            step(steps::a2c_lstm_update),
            step(steps::stock_a2c_lstm_update),
        ),
        Pair::calls(
            "train/bc_lstm_update",
            "stock/bc_lstm_update",
            step(|| steps::bc_lstm_update(agents::nn::HeadRows::Last)),
            step(|| steps::stock_bc_lstm_update(agents::nn::HeadRows::Last)),
        ),
        Pair::calls(
            "train/belief_mlp_update",
            "stock/belief_mlp_update",
            step(steps::belief_mlp_update),
            step(steps::stock_belief_mlp_update),
        ),
        Pair::calls(
            "infer/lstm_actor_b16",
            "stock/lstm_actor_b16",
            step(|| steps::lstm_actor(16)),
            step(|| steps::stock_lstm_actor(16)),
        ),
        Pair::calls(
            "infer/lstm_actor_b1",
            "stock/lstm_actor_b1",
            step(|| steps::lstm_actor(1)),
            step(|| steps::stock_lstm_actor(1)),
        ),
    ];
    bench_pair::main(env!("CARGO_PKG_NAME"), pairs);
}
