//! The categorical policy over logits: log-probabilities, entropy, sampling from a caller's
//! `rl_core::seed` stream, and the greedy action.

use rand_pcg::Pcg64;
use rl_core::seed;

/// `out = log_softmax(logits)` for one row, computed as `z − max − ln Σ e^{z − max}` in
/// `f64` (so that a row's probabilities sum to 1 to within `f32` rounding).
///
/// # Panics
/// If the lengths differ.
pub fn log_softmax(logits: &[f32], out: &mut [f32]) {
    assert_eq!(logits.len(), out.len(), "log_softmax: lengths differ");
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let sum: f64 = logits.iter().map(|&z| f64::from(z - max).exp()).sum();
    let lse = sum.ln();
    for (o, &z) in out.iter_mut().zip(logits) {
        *o = (f64::from(z - max) - lse) as f32;
    }
}

/// Probabilities of one row of logits.
pub fn softmax(logits: &[f32], out: &mut [f32]) {
    log_softmax(logits, out);
    for v in out.iter_mut() {
        *v = v.exp();
    }
}

/// The entropy `−Σ p ln p` of one row of logits.
pub fn entropy(logits: &[f32]) -> f32 {
    let mut buf = [0.0f32; 64];
    let mut heap;
    let lp: &mut [f32] = if logits.len() <= buf.len() {
        &mut buf[..logits.len()]
    } else {
        heap = vec![0.0; logits.len()];
        &mut heap
    };
    log_softmax(logits, lp);
    -lp.iter().map(|&l| f64::from(l.exp()) * f64::from(l)).sum::<f64>() as f32
}

/// Samples an action from one row of logits with `rng` (an `rl_core::seed` stream: the draw
/// depends only on the stream and the logits). `None` if a logit is not finite.
pub fn sample(logits: &[f32], rng: &mut Pcg64) -> Option<usize> {
    if logits.iter().any(|z| !z.is_finite()) {
        return None;
    }
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut buf = [0.0f32; 64];
    let mut heap;
    let w: &mut [f32] = if logits.len() <= buf.len() {
        &mut buf[..logits.len()]
    } else {
        heap = vec![0.0; logits.len()];
        &mut heap
    };
    for (o, &z) in w.iter_mut().zip(logits) {
        *o = (f64::from(z - max).exp()) as f32;
    }
    seed::categorical(rng, w)
}

/// The index of the largest logit (the first one on ties). `None` for an empty row or a NaN.
pub fn argmax(row: &[f32]) -> Option<usize> {
    if row.iter().any(|v| v.is_nan()) {
        return None;
    }
    let mut best: Option<(usize, f32)> = None;
    for (i, &v) in row.iter().enumerate() {
        if best.is_none_or(|(_, b)| v > b) {
            best = Some((i, v));
        }
    }
    best.map(|(i, _)| i)
}

/// Samples one action per row of `logits` (`rows × n_actions`) into `out`. Returns `false`
/// (leaving `out` partly written) if a row has a non-finite logit.
pub fn sample_rows(logits: &[f32], n_actions: usize, rng: &mut Pcg64, out: &mut [usize]) -> bool {
    for (row, o) in logits.chunks_exact(n_actions).zip(out.iter_mut()) {
        match sample(row, rng) {
            Some(a) => *o = a,
            None => return false,
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_softmax_entropy_and_argmax() {
        let z = [1.0f32, 2.0, 3.0, -1.0];
        let mut lp = [0.0; 4];
        log_softmax(&z, &mut lp);
        // torch.log_softmax(torch.tensor([1., 2., 3., -1.]), 0)
        let want = [-2.4197166, -1.4197166, -0.41971666, -4.419_717];
        for (a, b) in lp.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{lp:?}");
        }
        // torch.distributions.Categorical(logits=...).entropy() = 0.8875433
        assert!((entropy(&z) - 0.887_543_3).abs() < 1e-6, "{}", entropy(&z));
        assert_eq!(argmax(&z), Some(2));
        assert_eq!(argmax(&[1.0, 1.0]), Some(0));
        assert_eq!(argmax(&[f32::NAN, 1.0]), None);
        // Uniform logits: entropy ln 4.
        assert!((entropy(&[0.5; 4]) - 4f32.ln()).abs() < 1e-6);
    }

    #[test]
    fn sampling_follows_the_probabilities_and_the_seed() {
        let z = [0.0f32, (3.0f32).ln(), f32::NEG_INFINITY.max(-1e30), 0.0];
        let mut r = seed::rng(1, &[seed::streams::ACT]);
        let mut counts = [0usize; 4];
        for _ in 0..50_000 {
            counts[sample(&z, &mut r).unwrap()] += 1;
        }
        // p = [0.2, 0.6, 0, 0.2]
        assert_eq!(counts[2], 0);
        assert!((counts[1] as f64 / 50_000.0 - 0.6).abs() < 0.01, "{counts:?}");
        let a: Vec<usize> = {
            let mut r = seed::rng(9, &[]);
            (0..20).map(|_| sample(&z, &mut r).unwrap()).collect()
        };
        let b: Vec<usize> = {
            let mut r = seed::rng(9, &[]);
            (0..20).map(|_| sample(&z, &mut r).unwrap()).collect()
        };
        assert_eq!(a, b);
        assert_eq!(sample(&[f32::NAN, 0.0], &mut r), None);
    }
}
