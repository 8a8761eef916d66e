//! The clock a bench samples with: the wall clock, or with `AGENTS_BENCH_CLOCK=thread` the
//! calling thread's CPU clock (`bench_pair::now`, Linux), for machines whose cores other jobs
//! oversubscribe.

use criterion::Bencher;
use std::hint::black_box;

/// Runs `f` under the clock chosen by `AGENTS_BENCH_CLOCK` (wall unless `thread`).
pub fn measure<R>(b: &mut Bencher<'_>, mut f: impl FnMut() -> R) {
    if cfg!(target_os = "linux") && std::env::var("AGENTS_BENCH_CLOCK").as_deref() == Ok("thread") {
        b.iter_custom(|iters| {
            let t0 = bench_pair::now();
            for _ in 0..iters {
                black_box(f());
            }
            bench_pair::now() - t0
        });
        return;
    }
    b.iter(f);
}
