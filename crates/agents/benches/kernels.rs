//! GEMM throughput at the shapes of the training steps (`kernels/gemm/...`), ours against the
//! `gemm` crate (candle's CPU matmul) single-threaded, in FLOP/s; and the fused LSTM cell
//! (`kernels/lstm_cell/...`), in elements/s.

use agents::kernels::gemm::{PackedB, View, gemm, gemm_packed};
use agents::kernels::{Backend, act};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut r = rl_core::seed::rng_from_seed(seed);
    (0..n).map(|_| rl_core::seed::unit_f32(&mut r) - 0.5).collect()
}

/// `(name, m, n, k, how)`: how 0 = `X · Wᵀ` with W packed, 1 = `dY · W` (B strided),
/// 2 = `dYᵀ · X` (A transposed, B strided).
const SHAPES: &[(&str, usize, usize, usize, u8)] = &[
    ("lstm_step_b16", 16, 1024, 256, 0),
    ("lstm_step_b64", 64, 1024, 256, 0),
    ("lstm_step_b1", 1, 1024, 256, 0),
    ("lstm_dh_b64", 64, 256, 1024, 1),
    ("lstm_dh_b16", 16, 256, 1024, 1),
    ("lstm_dh_b64_packed", 64, 256, 1024, 3),
    ("lstm_dw_hh_960", 1024, 256, 960, 2),
    ("mlp_fwd_80", 80, 256, 256, 0),
    ("belief_fwd_80", 80, 256, 1683, 0),
    ("belief_dw_80", 256, 1683, 80, 2),
];

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("kernels/gemm");
    for &(name, m, n, k, how) in SHAPES {
        group.throughput(Throughput::Elements((2 * m * n * k) as u64));
        let a = values(m * k, 1);
        let w = values(n * k, 2);
        let mut out = vec![0.0f32; m * n];
        let mut packed = PackedB::new();
        packed.pack_transposed(&w, n, k);
        let mut packed_w = PackedB::new();
        packed_w.pack(View::row_major(&w, k, n));
        group.bench_function(format!("{name}/ours"), |bch| {
            bch.iter(|| {
                match how {
                    0 => gemm_packed(&mut out, n, View::row_major(&a, m, k), &packed, false, Backend::Auto),
                    1 => gemm(
                        &mut out,
                        n,
                        View::row_major(&a, m, k),
                        View::row_major(&w, k, n),
                        false,
                        Backend::Auto,
                    ),
                    3 => gemm_packed(&mut out, n, View::row_major(&a, m, k), &packed_w, false, Backend::Auto),
                    _ => gemm(
                        &mut out,
                        n,
                        View::transposed(&a, k, m),
                        View::row_major(&w, k, n),
                        false,
                        Backend::Auto,
                    ),
                }
                black_box(&out);
            })
        });
        group.bench_function(format!("{name}/gemm_crate"), |bch| {
            bch.iter(|| {
                // SAFETY: all pointers cover the m×k, k×n and m×n extents given.
                unsafe {
                    let (lhs_cs, lhs_rs) = if how == 2 { (m as isize, 1) } else { (1, k as isize) };
                    let (rhs_cs, rhs_rs) =
                        if how == 0 || how == 3 { (k as isize, 1) } else { (1, n as isize) };
                    gemm::gemm(
                        m,
                        n,
                        k,
                        out.as_mut_ptr(),
                        1,
                        n as isize,
                        false,
                        a.as_ptr(),
                        lhs_cs,
                        lhs_rs,
                        w.as_ptr(),
                        rhs_cs,
                        rhs_rs,
                        0.0,
                        1.0,
                        false,
                        false,
                        false,
                        gemm::Parallelism::None,
                    )
                }
                black_box(&out);
            })
        });
    }
    group.finish();

    // The fused LSTM cell (3 sigmoids, 2 tanh per element) over one step of a batch.
    let mut group = c.benchmark_group("kernels/lstm_cell");
    for batch in [16usize, 64] {
        let h = 256;
        group.throughput(Throughput::Elements((batch * h) as u64));
        let pre = values(batch * 4 * h, 3).iter().map(|v| v * 6.0).collect::<Vec<_>>();
        let cp = values(batch * h, 4);
        let (mut c, mut tc, mut hh) = (vec![0.0; batch * h], vec![0.0; batch * h], vec![0.0; batch * h]);
        let mut gates = pre.clone();
        group.bench_function(format!("forward_b{batch}"), |b| {
            b.iter(|| {
                gates.copy_from_slice(&pre);
                act::lstm_cell_forward(Backend::Auto, h, &mut gates, &cp, &mut c, &mut tc, &mut hh, h);
                black_box(&hh);
            })
        });
        let dh = values(batch * h, 5);
        let mut dc = vec![0.0; batch * h];
        let mut dg = vec![0.0; batch * 4 * h];
        group.bench_function(format!("backward_b{batch}"), |b| {
            b.iter(|| {
                act::lstm_cell_backward(Backend::Auto, h, &gates, &cp, &tc, &dh, h, &mut dc, &mut dg);
                black_box(&dg);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
