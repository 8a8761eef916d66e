//! The training steps of the workspace at the exact shapes of the PyTorch reference benchmark,
//! hand-written passes (`train/...`, `infer/...`) against the same networks built from stock
//! candle layers with autograd (`stock/...`); the steps themselves are in `common/steps.rs`:
//! - (a) `train/a2c_lstm_update`: LSTM(6→256) + actor/critic MLPs 256-256-256, 16 envs × 5
//!   steps re-evaluated from the carried, masked state; A2C loss; clip 0.5; RMSprop;
//!   `train/a2c_lstm_iteration` adds the 5 acting steps with sampling before it;
//! - (b) `train/bc_lstm_update`: 64 windows × 16 steps from zero state, cross-entropy on the
//!   last step, Adam; `train/bc_lstm_update_all` with the loss on every step;
//! - (c) `train/belief_mlp_update`: 1683 → 256 → 256 → actor 4 / critic 1, batch 80, A2C loss,
//!   clip 0.5, RMSprop;
//! - (d) `infer/lstm_actor_b1`, `infer/lstm_actor_b16`: one LSTM step and the actor head.
//!
//! Everything runs on one thread: the hand-written kernels never start one, and this binary
//! sets `RAYON_NUM_THREADS=1` before anything else so candle's matmul (stock paths) does not
//! either. The benchmark gate times the same steps in interleaved pairs (`gate.rs`).
//!
//! `AGENTS_BENCH_CLOCK=thread` times each sample with the thread's CPU clock instead of the
//! wall clock (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`, Linux): on a machine shared with
//! other jobs that oversubscribe its cores, the wall clock mostly measures the scheduler.
//! The PyTorch reference can be run the same way (see `docs/results/training-core-bench.md`).

use clock::measure;
use criterion::Criterion;
use std::time::Duration;

#[path = "common/clock.rs"]
mod clock;
#[path = "common/steps.rs"]
mod steps;

fn main() {
    steps::single_threaded_setup();
    eprintln!("training benches on {}", isa::describe());
    let mut c = Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    for (name, build) in steps::all() {
        let mut step = build();
        c.bench_function(name, |b| measure(b, &mut step));
    }
    c.final_summary();
}
