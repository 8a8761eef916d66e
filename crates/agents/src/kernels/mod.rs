//! The numeric kernels under the hand-written passes: GEMM, activations, small reductions.
//!
//! Every kernel has two implementations: an AVX-512 one (`std::arch`, chosen at run time with
//! `is_x86_feature_detected!`) and a portable scalar one that the tests compare it against.
//! Which one runs is a [`Backend`] value carried by the caller (a network keeps its own), not
//! a global switch, so that tests of both paths can run side by side in one process.
//!
//! All kernels are single-threaded and reduce in a fixed order: the same inputs on the same
//! backend give the same bits. The two backends differ in rounding (the AVX-512 GEMM fuses
//! multiply and add), so their results agree to a tolerance, not bit for bit.

/// Defines a slice kernel from a generic body, with a scalar and an AVX-512 instance and a
/// dispatcher on [`Backend`] (the body must be plain arithmetic, so both give the same bits).
macro_rules! dual {
    ($(#[$doc:meta])* pub fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $body:block) => {
        $(#[$doc])*
        #[allow(clippy::too_many_arguments)]
        pub fn $name(backend: $crate::kernels::Backend, $($arg: $ty),*) {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,fma")]
            #[allow(clippy::too_many_arguments)]
            unsafe fn wide($($arg: $ty),*) { body($($arg),*) }
            #[cfg(target_arch = "x86_64")]
            if backend.uses_avx512() {
                // SAFETY: the CPU supports the enabled features (checked by `uses_avx512`).
                unsafe { wide($($arg),*) };
                return;
            }
            let _ = backend;
            body($($arg),*)
        }
    };
}

pub mod act;
pub mod gemm;

/// Which implementation of the kernels runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub enum Backend {
    /// AVX-512 where the CPU has it, scalar otherwise (decided once per call, cheaply: the
    /// standard library caches the CPUID answer).
    #[default]
    Auto,
    /// The portable scalar code, whatever the CPU.
    Scalar,
}

impl Backend {
    /// Whether this backend runs the AVX-512 kernels on this machine.
    #[inline]
    pub fn uses_avx512(self) -> bool {
        match self {
            Backend::Auto => avx512_available(),
            Backend::Scalar => false,
        }
    }
}

/// Whether the CPU has the AVX-512 subsets the kernels use (F for arithmetic, VL/DQ/BW for
/// masked and narrow forms).
#[inline]
pub fn avx512_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Sum of squares of `x`, accumulated in `f64` in a fixed order: sixteen partial sums over
/// interleaved elements, combined pairwise, then the tail. The AVX-512 instance computes the
/// same sums lane for lane, so both backends give the same bits.
pub fn sum_squares_f64(backend: Backend, x: &[f32]) -> f64 {
    let mut out = 0.0f64;
    sum_squares_into(backend, x, &mut out);
    out
}

dual! {
    /// [`sum_squares_f64`] writing its result to `out`.
    pub fn sum_squares_into(x: &[f32], out: &mut f64) {
        let mut acc = [0.0f64; 16];
        let chunks = x.chunks_exact(16);
        let rest = chunks.remainder();
        for c in chunks {
            for (a, &v) in acc.iter_mut().zip(c) {
                let v = f64::from(v);
                *a += v * v;
            }
        }
        let mut width = 8;
        while width >= 1 {
            for i in 0..width {
                acc[i] += acc[i + width];
            }
            width /= 2;
        }
        let mut tail = 0.0f64;
        for &v in rest {
            let v = f64::from(v);
            tail += v * v;
        }
        *out = acc[0] + tail;
    }
}

/// `db[j] (+)= Σ_i dy[i·cols + j]` over `rows` rows, summed in row order (starting from 0,
/// then added to `db` when `accumulate`, else written).
///
/// # Panics
/// If the lengths do not match `rows × cols`.
pub fn col_sums(db: &mut [f32], dy: &[f32], rows: usize, cols: usize, accumulate: bool) {
    assert_eq!(db.len(), cols, "column sums: bias has the wrong length");
    assert_eq!(dy.len(), rows * cols, "column sums: gradient has the wrong length");
    if !accumulate {
        db.fill(0.0);
    }
    for row in dy.chunks_exact(cols.max(1)) {
        for (b, &d) in db.iter_mut().zip(row) {
            *b += d;
        }
    }
}

/// Fills each of `rows` rows (stride `cols`) of `out` with `bias`.
///
/// # Panics
/// If the lengths do not match.
pub fn fill_rows(out: &mut [f32], bias: &[f32], rows: usize) {
    let cols = bias.len();
    assert_eq!(out.len(), rows * cols, "fill rows: output has the wrong length");
    for row in out.chunks_exact_mut(cols.max(1)) {
        row.copy_from_slice(bias);
    }
}

dual! {
    /// RMSprop update, PyTorch's `torch.optim.RMSprop` without momentum or centring, on the
    /// gradient scaled by `gs` (a clipping coefficient, 1 for none: `g·1` is `g` exactly):
    /// `g ← gs·g`, `s ← α·s + (1 − α)·g²`, `p ← p − lr · g / (√s + ε)`.
    pub fn rmsprop_update(p: &mut [f32], g: &[f32], s: &mut [f32], gs: f32, lr: f32, alpha: f32, eps: f32) {
        assert!(p.len() == g.len() && p.len() == s.len(), "RMSprop: buffers differ in length");
        let one_minus = 1.0 - alpha;
        for ((pv, &gv), sv) in p.iter_mut().zip(g).zip(s.iter_mut()) {
            let gv = gv * gs;
            let sq = *sv * alpha + one_minus * gv * gv;
            *sv = sq;
            *pv -= lr * gv / (sq.sqrt() + eps);
        }
    }
}

dual! {
    /// Adam update, PyTorch's `torch.optim.Adam` (no AMSGrad, no weight decay) with the bias
    /// corrections of step `t` precomputed, on the gradient scaled by `gs`: `g ← gs·g`,
    /// `m ← β₁m + (1 − β₁)g`, `v ← β₂v + (1 − β₂)g²`, `p ← p − (lr / bc₁) · m / (√v / √bc₂ + ε)`.
    pub fn adam_update(
        p: &mut [f32],
        g: &[f32],
        m: &mut [f32],
        v: &mut [f32],
        gs: f32,
        step_size: f32,
        beta1: f32,
        beta2: f32,
        sqrt_bc2: f32,
        eps: f32,
    ) {
        assert!(p.len() == g.len() && p.len() == m.len() && p.len() == v.len(), "Adam: buffers differ in length");
        let (c1, c2) = (1.0 - beta1, 1.0 - beta2);
        for (((pv, &gv), mv), vv) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            let gv = gv * gs;
            let mn = *mv * beta1 + c1 * gv;
            let vn = *vv * beta2 + c2 * gv * gv;
            *mv = mn;
            *vv = vn;
            *pv -= step_size * mn / (vn.sqrt() / sqrt_bc2 + eps);
        }
    }
}

dual! {
    /// `x ← x · s`.
    pub fn scale(x: &mut [f32], s: f32) {
        for v in x.iter_mut() {
            *v *= s;
        }
    }
}

dual! {
    /// `out[r] = bias + Σ_k x[r, k] · wt[k]` over the rows of `out` (`cols` wide), skipping the
    /// exact zeros of `x`: the input projection of a narrow, mostly one-hot input (the
    /// recurrent nets' observation and previous action), where a GEMM would spend its time
    /// loading and storing `C` for six multiply-adds per element. Summed in `k` order.
    pub fn sparse_projection(out: &mut [f32], bias: &[f32], x: &[f32], d_in: usize, wt: &[f32]) {
        let cols = bias.len();
        assert_eq!(wt.len(), d_in * cols, "sparse projection: weight is not {d_in} x {cols}");
        assert_eq!(out.len() / cols.max(1) * d_in, x.len(), "sparse projection: input and output rows differ");
        for (r, row) in out.chunks_exact_mut(cols.max(1)).enumerate() {
            row.copy_from_slice(bias);
            for k in 0..d_in {
                let a = x[r * d_in + k];
                if a != 0.0 {
                    for (y, &w) in row.iter_mut().zip(&wt[k * cols..(k + 1) * cols]) {
                        *y += a * w;
                    }
                }
            }
        }
    }
}
