//! Seeded initialisation from a caller's `rand_pcg` stream.
//!
//! candle's CPU device cannot be seeded (candle issue 2651), so nothing here touches candle's
//! RNG: every value comes from [`rl_core::seed`]'s `next_u64`-only sampling, and the same
//! stream gives the same weights on every run.

use rand_pcg::Pcg64;
use rl_core::seed;

/// A standard normal draw (Box–Muller on two 53-bit uniforms; one of the pair is used, so
/// that the number of draws per value is fixed).
pub fn normal(rng: &mut Pcg64) -> f64 {
    // `1 − u` lies in (0, 1], so the logarithm is finite.
    let u1 = 1.0 - seed::unit_f64(rng);
    let u2 = seed::unit_f64(rng);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Fills a row-major `rows × cols` matrix with a (semi-)orthogonal matrix times `gain`, as
/// `torch.nn.init.orthogonal_` does: QR of a Gaussian matrix (transposed when it is wide),
/// signs fixed so that `R` has a positive diagonal.
///
/// The QR is modified Gram–Schmidt with one re-orthogonalisation pass, in `f64`.
///
/// # Panics
/// If `out.len() != rows * cols`.
pub fn orthogonal(out: &mut [f32], rows: usize, cols: usize, gain: f32, rng: &mut Pcg64) {
    assert_eq!(out.len(), rows * cols, "orthogonal: buffer is not {rows} x {cols}");
    if rows == 0 || cols == 0 {
        return;
    }
    // Work on the tall orientation `m × n` (m ≥ n), stored column by column.
    let (m, n) = if rows >= cols { (rows, cols) } else { (cols, rows) };
    let mut a: Vec<f64> = (0..rows * cols).map(|_| normal(rng)).collect();
    // `a` is the row-major `rows × cols` draw; column `j` of the tall matrix is:
    // - tall case: column j of the draw; - wide case: row j of the draw.
    let mut q = vec![0.0f64; m * n];
    for j in 0..n {
        for i in 0..m {
            q[j * m + i] = if rows >= cols { a[i * cols + j] } else { a[j * cols + i] };
        }
    }
    for j in 0..n {
        for _pass in 0..2 {
            for p in 0..j {
                let (head, tail) = q.split_at_mut(j * m);
                let qp = &head[p * m..(p + 1) * m];
                let qj = &mut tail[..m];
                let d: f64 = qp.iter().zip(qj.iter()).map(|(x, y)| x * y).sum();
                for (y, x) in qj.iter_mut().zip(qp) {
                    *y -= d * x;
                }
            }
        }
        let qj = &mut q[j * m..(j + 1) * m];
        let norm = qj.iter().map(|x| x * x).sum::<f64>().sqrt();
        // A zero column has probability zero for a Gaussian draw; guard anyway.
        let inv = if norm > 0.0 { 1.0 / norm } else { 0.0 };
        for y in qj.iter_mut() {
            *y *= inv;
        }
    }
    for i in 0..rows {
        for j in 0..cols {
            let v = if rows >= cols { q[j * m + i] } else { q[i * m + j] };
            out[i * cols + j] = (v * f64::from(gain)) as f32;
        }
    }
    a.clear();
}

/// Fills `out` with uniform values in `[-bound, bound)` (PyTorch's default `nn.LSTM` init uses
/// `bound = 1/√hidden`).
pub fn uniform(out: &mut [f32], bound: f32, rng: &mut Pcg64) {
    for v in out {
        *v = ((seed::unit_f64(rng) * 2.0 - 1.0) * f64::from(bound)) as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gram(w: &[f32], rows: usize, cols: usize, by_rows: bool) -> Vec<f64> {
        let (k, len) = if by_rows { (rows, cols) } else { (cols, rows) };
        let at = |v: usize, e: usize| if by_rows { w[v * cols + e] } else { w[e * cols + v] };
        let mut g = vec![0.0; k * k];
        for a in 0..k {
            for b in 0..k {
                g[a * k + b] = (0..len).map(|e| f64::from(at(a, e)) * f64::from(at(b, e))).sum();
            }
        }
        g
    }

    #[test]
    fn orthogonal_is_orthonormal_and_seeded() {
        for &(rows, cols) in &[(16, 8), (8, 16), (12, 12), (1024, 6)] {
            let mut w = vec![0.0; rows * cols];
            orthogonal(&mut w, rows, cols, 2.0, &mut seed::rng(7, &[seed::streams::INIT]));
            // Tall: columns orthonormal; wide: rows orthonormal (scaled by gain² = 4).
            let by_rows = rows < cols;
            let k = rows.min(cols);
            let g = gram(&w, rows, cols, by_rows);
            for a in 0..k {
                for b in 0..k {
                    let want = if a == b { 4.0 } else { 0.0 };
                    assert!(
                        (g[a * k + b] - want).abs() < 1e-5,
                        "{rows}x{cols} gram[{a},{b}] = {}",
                        g[a * k + b]
                    );
                }
            }
            let mut again = vec![0.0; rows * cols];
            orthogonal(&mut again, rows, cols, 2.0, &mut seed::rng(7, &[seed::streams::INIT]));
            assert_eq!(w, again);
        }
    }

    #[test]
    fn normal_has_unit_moments() {
        let mut r = seed::rng_from_seed(11);
        let xs: Vec<f64> = (0..200_000).map(|_| normal(&mut r)).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.01, "mean {mean} var {var}");
    }
}
