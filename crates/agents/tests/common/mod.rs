//! Helpers shared by the integration tests: seeded data and closeness checks.

#![allow(dead_code)]

use rl_core::seed;

/// `n` values uniform in `[-scale, scale)` from stream `(root, path)`.
pub fn uniform(n: usize, scale: f32, root: u64, path: &[u64]) -> Vec<f32> {
    let mut r = seed::rng(root, path);
    (0..n).map(|_| (seed::unit_f32(&mut r) * 2.0 - 1.0) * scale).collect()
}

/// Recurrent inputs `[T, B, 6]` shaped like the Finger features: `θ/2 ∈ {0, ½, 1}`, `x_c/40`,
/// and a one-hot previous action.
pub fn finger_like_inputs(t: usize, b: usize, root: u64) -> Vec<f32> {
    let mut r = seed::rng(root, &[99]);
    let mut x = vec![0.0; t * b * 6];
    for row in x.chunks_exact_mut(6) {
        row[0] = seed::below(&mut r, 3) as f32 / 2.0;
        row[1] = seed::below(&mut r, 41) as f32 / 40.0;
        row[2 + seed::below(&mut r, 4) as usize] = 1.0;
    }
    x
}

/// Asserts `got ≈ want` elementwise: `|g − w| ≤ abs + rel·|w|`, naming the worst element.
pub fn assert_close(what: &str, got: &[f32], want: &[f32], abs: f32, rel: f32) {
    assert_eq!(got.len(), want.len(), "{what}: lengths differ");
    let mut worst = (0usize, 0.0f32);
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let excess = (g - w).abs() - (abs + rel * w.abs());
        if excess > worst.1 {
            worst = (i, excess);
        }
    }
    assert!(
        worst.1 <= 0.0,
        "{what}: element {} is {} but should be {} (beyond tolerance by {})",
        worst.0,
        got[worst.0],
        want[worst.0],
        worst.1
    );
}
