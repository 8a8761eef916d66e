//! Summary statistics for results over seeds: mean, standard deviation, bootstrap intervals.

use rl_core::seed;

/// The arithmetic mean (NaN for an empty slice).
pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// The sample standard deviation (0 for fewer than two values).
pub fn std_dev(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return 0.0;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

/// A percentile-bootstrap confidence interval of the mean at level `1 - alpha` (0.05: 95%),
/// from `n_resamples` resamples drawn from a stream seeded with `seed`. With one value the
/// interval is that value.
pub fn bootstrap_mean_ci(xs: &[f64], alpha: f64, n_resamples: usize, seed: u64) -> (f64, f64) {
    if xs.len() < 2 {
        let m = mean(xs);
        return (m, m);
    }
    let mut rng = seed::rng_from_seed(seed);
    let mut means: Vec<f64> = (0..n_resamples)
        .map(|_| {
            let s: f64 = (0..xs.len()).map(|_| xs[seed::below(&mut rng, xs.len() as u64) as usize]).sum();
            s / xs.len() as f64
        })
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * (n_resamples - 1) as f64).round() as usize).min(n_resamples - 1)];
    (at(alpha / 2.0), at(1.0 - alpha / 2.0))
}

/// The value of a curve `(x, y)` (sorted by x) at `x`, linear between its points; `None`
/// outside `[first x, last x]` (a curve is not extrapolated).
pub fn interp_at(points: &[(f64, f64)], x: f64) -> Option<f64> {
    let (first, last) = (points.first()?, points.last()?);
    if x < first.0 || x > last.0 {
        return None;
    }
    let idx = points.partition_point(|p| p.0 <= x);
    if idx == points.len() {
        return Some(last.1);
    }
    let (a, b) = (points[idx - 1], points[idx]);
    let t = if b.0 > a.0 { (x - a.0) / (b.0 - a.0) } else { 1.0 };
    Some(a.1 + t * (b.1 - a.1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_linear_inside_and_none_outside() {
        let c = [(0.0, 0.0), (10.0, 1.0), (20.0, 1.0)];
        assert_eq!(interp_at(&c, 5.0), Some(0.5));
        assert_eq!(interp_at(&c, 10.0), Some(1.0));
        assert_eq!(interp_at(&c, 20.0), Some(1.0));
        assert_eq!(interp_at(&c, 20.5), None);
        assert_eq!(interp_at(&c, -1.0), None);
        assert_eq!(interp_at(&[], 0.0), None);
    }

    #[test]
    fn summary_statistics() {
        assert_eq!(mean(&[1.0, 2.0, 3.0]), 2.0);
        assert!((std_dev(&[1.0, 2.0, 3.0]) - 1.0).abs() < 1e-12);
        let (lo, hi) = bootstrap_mean_ci(&[0.9, 0.95, 1.0, 0.97, 0.93], 0.05, 2000, 1);
        assert!(lo < 0.95 && hi > 0.95 && lo >= 0.9 && hi <= 1.0, "{lo} {hi}");
        assert_eq!(bootstrap_mean_ci(&[0.5], 0.05, 100, 1), (0.5, 0.5));
    }
}
