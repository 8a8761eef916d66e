//! Belief-update throughput on recorded update sequences: the 9,119 steps of the golden file
//! (150 episodes of 10 behaviour policies; supports from 494 cells down), replayed in order.
//!
//! - `belief/finger_fast`: [`FingerBelief`] with the kernel this CPU runs best;
//! - `belief/finger_fast_scalar_kernel`: the same filter with the portable scalar kernel;
//! - `belief/finger_fast_weighted`: the fast filter from non-uniform priors (weighted path);
//! - `belief/finger_scalar_sparse`: the plain scalar sparse loop (one `transition` per cell);
//! - `belief/finger_reference`: the brute-force dense reference;
//! - `belief/tabular_finger`: the generic tabular filter on the Finger model as tables;
//! - `belief/sum_support_floor`: merely summing the `f64` support once, as fast as the
//!   selected path can (AVX-512 or AVX2 with four accumulators, else eight scalar sums), for
//!   the support size before each update;
//! - `belief/write_expert_input`, `belief/write_compact_input`: the features an expert reads;
//! - `belief/env_step`: one `BeliefEnv` step with random actions, resets included.
//!
//! The update benches time one update per iteration. Episode resets are done outside the
//! timed region (`iter_custom`, timing whole runs of updates), so every figure is the cost of
//! the updates alone, directly comparable with `finger_numpy.belief_update`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use episodes::{Cursor, Episode, recorded_episodes};

use belief::{
    BeliefEnv, COMPACT_INPUT_DIM, EXPERT_INPUT_DIM, FingerBelief, FingerTables, Kernel, ReferenceFilter,
    TabularFilter,
};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use finger_sim::{FingerObs, legal_pairs};
use rl_core::{Env, Privileged, seed};

#[path = "common/episodes.rs"]
mod episodes;

/// The wall clock, as criterion samples it.
fn wall() -> Duration {
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    START.get_or_init(Instant::now).elapsed()
}

fn bench_fast(c: &mut Criterion, episodes: &[Episode], name: &str, kernel: Kernel, weighted: bool) {
    let mut belief = FingerBelief::with_kernel(episodes[0].start, kernel).expect("kernel available");
    // A fixed non-uniform prior over the legal pairs for the weighted variant.
    let prior: Vec<f64> = {
        let mut p = vec![0.0; 41 * 41];
        for (k, pair) in legal_pairs().iter().enumerate() {
            p[pair.cell()] = 1.0 + (k % 7) as f64;
        }
        p
    };
    let mut cursor = Cursor::default();
    c.benchmark_group("belief").throughput(Throughput::Elements(1)).bench_function(name, |b| {
        b.iter_custom(|iters| {
            cursor.run(
                episodes,
                iters,
                &mut belief,
                |belief, ep| {
                    if weighted {
                        belief.set_prior(ep.start, &prior).expect("prior is valid");
                    } else {
                        belief.reset(ep.start).expect("start is valid");
                    }
                },
                |belief, ep, k| {
                    let u = ep.updates[k];
                    belief.update(u.prev, u.action, black_box(u.next), u.terminated).expect("possible");
                },
                wall,
            )
        })
    });
}

fn bench_reference(c: &mut Criterion, episodes: &[Episode]) {
    let mut reference = ReferenceFilter::new(episodes[0].start).expect("valid start");
    let mut cursor = Cursor::default();
    c.benchmark_group("belief").throughput(Throughput::Elements(1)).bench_function("finger_reference", |b| {
        b.iter_custom(|iters| {
            cursor.run(
                episodes,
                iters,
                &mut reference,
                |reference, ep| *reference = ReferenceFilter::new(ep.start).expect("valid start"),
                |reference, ep, k| {
                    let u = ep.updates[k];
                    reference.update(u.prev, u.action, black_box(u.next), u.terminated).expect("possible");
                },
                wall,
            )
        })
    });
}

fn bench_tabular(c: &mut Criterion, episodes: &[Episode]) {
    let tables = FingerTables::build().expect("the Finger tables build");
    let starts: Vec<Vec<f64>> = (0..=40u8)
        .map(|cart| tables.start_belief(FingerObs { theta: finger_sim::Theta::Zero, cart }))
        .collect();
    let mut filter = TabularFilter::new(tables.model());
    let mut cursor = Cursor::default();
    c.benchmark_group("belief").throughput(Throughput::Elements(1)).bench_function("tabular_finger", |b| {
        b.iter_custom(|iters| {
            cursor.run(
                episodes,
                iters,
                &mut filter,
                |filter, ep| filter.set_belief(&starts[usize::from(ep.start.cart)]).expect("valid belief"),
                |filter, ep, k| {
                    let u = ep.updates[k];
                    let o = FingerTables::observation_index(u.next, u.terminated);
                    filter.update(u.action.index(), black_box(o)).expect("possible");
                },
                wall,
            )
        })
    });
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn sum_avx512(w: &[f64]) -> f64 {
    use std::arch::x86_64::*;
    let mut acc = [_mm512_setzero_pd(); 4];
    let mut chunks = w.chunks_exact(32);
    for c in &mut chunks {
        for (j, a) in acc.iter_mut().enumerate() {
            // SAFETY: `c` has 32 doubles, so `c[8 * j..8 * j + 8]` is in bounds.
            let v = unsafe { _mm512_loadu_pd(c.as_ptr().add(8 * j)) };
            *a = _mm512_add_pd(*a, v);
        }
    }
    let rest = chunks.remainder();
    for (j, part) in rest.chunks(8).enumerate() {
        let k = ((1u16 << part.len()) - 1) as u8;
        // SAFETY: the masked load reads only the `part.len()` doubles of `part`.
        let v = unsafe { _mm512_maskz_loadu_pd(k, part.as_ptr()) };
        acc[j] = _mm512_add_pd(acc[j], v);
    }
    _mm512_reduce_add_pd(_mm512_add_pd(_mm512_add_pd(acc[0], acc[1]), _mm512_add_pd(acc[2], acc[3])))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sum_avx2(w: &[f64]) -> f64 {
    use std::arch::x86_64::*;
    let mut acc = [_mm256_setzero_pd(); 4];
    let mut chunks = w.chunks_exact(16);
    for c in &mut chunks {
        for (j, a) in acc.iter_mut().enumerate() {
            // SAFETY: `c` has 16 doubles, so `c[4 * j..4 * j + 4]` is in bounds.
            let v = unsafe { _mm256_loadu_pd(c.as_ptr().add(4 * j)) };
            *a = _mm256_add_pd(*a, v);
        }
    }
    let mut lanes = [0.0f64; 4];
    let s = _mm256_add_pd(_mm256_add_pd(acc[0], acc[1]), _mm256_add_pd(acc[2], acc[3]));
    // SAFETY: `lanes` holds 4 doubles.
    unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), s) };
    lanes.iter().sum::<f64>() + chunks.remainder().iter().sum::<f64>()
}

/// Sums the weights on the widest path the process runs (`isa::selected`, so that a forced
/// path is measured against a floor on the same instructions).
fn sum_support(w: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    match isa::selected() {
        // SAFETY: the selected path is supported by this CPU.
        isa::Isa::Avx512 => return unsafe { sum_avx512(w) },
        // SAFETY: as above.
        isa::Isa::Avx2 => return unsafe { sum_avx2(w) },
        _ => {}
    }
    // Eight independent sums, which LLVM vectorises with the baseline instructions (SSE2,
    // NEON).
    let mut acc = [0.0f64; 8];
    let mut chunks = w.chunks_exact(8);
    for c in &mut chunks {
        for (a, x) in acc.iter_mut().zip(c) {
            *a += x;
        }
    }
    acc.iter().sum::<f64>() + chunks.remainder().iter().sum::<f64>()
}

fn bench_floor(c: &mut Criterion, episodes: &[Episode]) {
    let weights: Vec<f64> = (0..512).map(|i| 1.0 / (1.0 + i as f64)).collect();
    let mut cursor = Cursor::default();
    let mut sink = 0.0;
    c.benchmark_group("belief").throughput(Throughput::Elements(1)).bench_function(
        "sum_support_floor",
        |b| {
            b.iter_custom(|iters| {
                cursor.run(
                    episodes,
                    iters,
                    &mut sink,
                    |_, _| {},
                    |sink: &mut f64, ep, k| {
                        let n = black_box(ep.support_before[k]);
                        *sink += sum_support(black_box(&weights[..n]));
                    },
                    wall,
                )
            })
        },
    );
    black_box(sink);
}

fn bench_features(c: &mut Criterion, episodes: &[Episode]) {
    // Beliefs after every fourth step of the first twenty episodes: realistic supports.
    let mut snapshots = Vec::new();
    for ep in &episodes[..20] {
        let mut b = FingerBelief::new(ep.start).expect("valid start");
        for (k, u) in ep.updates.iter().enumerate() {
            if u.terminated {
                break;
            }
            b.update(u.prev, u.action, u.next, u.terminated).expect("possible");
            if k % 4 == 0 {
                snapshots.push(b.clone());
            }
        }
    }
    let mut group = c.benchmark_group("belief");
    group.throughput(Throughput::Elements(1));
    let mut dense = vec![0.0f32; EXPERT_INPUT_DIM];
    let mut i = 0;
    group.bench_function("write_expert_input", |b| {
        b.iter(|| {
            snapshots[i % snapshots.len()].write_expert_input(black_box(&mut dense));
            i += 1;
        })
    });
    let mut compact = vec![0.0f32; COMPACT_INPUT_DIM];
    group.bench_function("write_compact_input", |b| {
        b.iter(|| {
            snapshots[i % snapshots.len()].write_compact_input(black_box(&mut compact));
            i += 1;
        })
    });
    let mut env = BeliefEnv::new();
    env.reset(Some(0)).expect("reset");
    let mut actions = seed::rng(1, &[]);
    let script: Vec<usize> = (0..4096).map(|_| seed::below(&mut actions, 4) as usize).collect();
    let mut k = 0;
    group.bench_function("env_step", |b| {
        b.iter(|| {
            let step = env.step(black_box(script[k & 4095])).expect("step");
            k += 1;
            if step.done() {
                env.reset(None).expect("reset");
            }
            black_box(step)
        })
    });
    group.bench_function("env_step_and_write_expert_input", |b| {
        b.iter(|| {
            let step = env.step(black_box(script[k & 4095])).expect("step");
            k += 1;
            if step.done() {
                env.reset(None).expect("reset");
            }
            env.write_privileged(black_box(&mut dense));
        })
    });
    group.finish();
}

fn bench(c: &mut Criterion) {
    if let Err(e) = isa::check_override() {
        panic!("{e}");
    }
    eprintln!("belief benches on {}, kernel {:?}", isa::describe(), Kernel::detect());
    let episodes = recorded_episodes();
    bench_fast(c, &episodes, "finger_fast", Kernel::detect(), false);
    bench_fast(c, &episodes, "finger_fast_scalar_kernel", Kernel::Scalar, false);
    bench_fast(c, &episodes, "finger_fast_weighted", Kernel::detect(), true);
    bench_fast(c, &episodes, "finger_scalar_sparse", Kernel::Plain, false);
    bench_floor(c, &episodes);
    bench_reference(c, &episodes);
    bench_tabular(c, &episodes);
    bench_features(c, &episodes);
}

criterion_group!(benches, bench);
criterion_main!(benches);
