//! Linear schedules of a coefficient over environment steps: the one rule behind A3C's and
//! asymmetric A2C's learning-rate and entropy annealing, DAgger's learning-rate decay and
//! DRQN's ε.
//!
//! Not an optimiser and not a trainer: a [`Linear`] is a value of the step count only, so a
//! resumed run (which knows its step count) sets exactly the value the uninterrupted run set.
//! Which step count a trainer asks about is its own rule, written where it asks (the
//! actor-critics: the count an update brings the run to; DAgger: the count its rollouts
//! reached; DRQN: the count before an acting step).

/// A value that moves linearly from `start` to `end` over the first `steps` environment steps
/// and stays at `end` after; `steps == 0` is the constant `end`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linear {
    /// The value at step 0.
    pub start: f32,
    /// The value from step `steps` on.
    pub end: f32,
    /// The length of the ramp in environment steps.
    pub steps: u64,
}

impl Linear {
    /// The same value at every step.
    pub fn constant(value: f32) -> Self {
        Self { start: value, end: value, steps: 0 }
    }

    /// `start` decaying to 0 over `steps` (Mnih et al.'s annealing over the step budget).
    pub fn to_zero(start: f32, steps: u64) -> Self {
        Self { start, end: 0.0, steps }
    }

    /// `start` decaying linearly to `start · final_frac` over `steps`, or the constant `start`
    /// when `steps == 0` (DAgger's and DRQN's `lr_decay_steps` / `lr_final_frac`).
    pub fn to_fraction(start: f32, final_frac: f32, steps: u64) -> Self {
        if steps == 0 { Self::constant(start) } else { Self { start, end: start * final_frac, steps } }
    }

    /// `value` decaying to 0 over `steps` if `anneal`, else constant (the two actor-critics'
    /// `*_anneal` switches).
    pub fn annealed_if(anneal: bool, value: f32, steps: u64) -> Self {
        if anneal { Self::to_zero(value, steps) } else { Self::constant(value) }
    }

    /// The fraction of the ramp done after `t` steps, in `[0, 1]`.
    pub fn progress(&self, t: u64) -> f64 {
        if self.steps == 0 { 1.0 } else { t.min(self.steps) as f64 / self.steps as f64 }
    }

    /// The value after `t` steps. Computed in `f64` and rounded once, so that values exact
    /// in binary (powers of two, ramps of whole updates) come out exact.
    pub fn at(&self, t: u64) -> f32 {
        let done = self.progress(t);
        (f64::from(self.start) * (1.0 - done) + f64::from(self.end) * done) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_goes_from_start_to_end_then_stays() {
        let s = Linear { start: 1.0, end: 0.1, steps: 100 };
        assert_eq!(s.at(0), 1.0);
        assert!((s.at(50) - 0.55).abs() < 1e-7, "{}", s.at(50));
        assert_eq!(s.at(100), 0.1);
        assert_eq!(s.at(10_000), 0.1);
        // Monotone in between.
        assert!((0..100).all(|t| s.at(t + 1) <= s.at(t)));
    }

    #[test]
    fn constants_and_empty_ramps_never_move() {
        for s in [Linear::constant(0.25), Linear { start: 9.0, end: 0.25, steps: 0 }] {
            assert!([0, 1, 77, u64::MAX].iter().all(|&t| s.at(t) == 0.25), "{s:?}");
        }
        assert_eq!(Linear::annealed_if(false, 0.5, 10), Linear::constant(0.5));
    }

    #[test]
    fn a_decay_to_a_fraction_ends_there_or_is_constant_without_steps() {
        let s = Linear::to_fraction(1e-3, 0.1, 100);
        assert_eq!(s.at(0), 1e-3);
        assert!((s.at(50) - 5.5e-4).abs() < 1e-9, "{}", s.at(50));
        assert!((s.at(100) - 1e-4).abs() < 1e-9 && (s.at(10_000) - 1e-4).abs() < 1e-9);
        assert_eq!(Linear::to_fraction(1e-3, 0.1, 0), Linear::constant(1e-3));
    }

    #[test]
    fn annealing_reaches_zero_at_the_budget_exactly() {
        let s = Linear::annealed_if(true, 7e-4, 400);
        assert_eq!(s.at(0), 7e-4);
        assert_eq!(s.at(400), 0.0);
        assert_eq!(s.at(100), (7e-4f64 * 0.75) as f32);
        // Binary-exact inputs give exact outputs.
        assert_eq!(Linear::to_zero(0.5, 160).at(40), 0.375);
    }
}
