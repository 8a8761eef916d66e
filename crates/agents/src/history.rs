//! Observation-action histories: the only input of the history agents (the DAgger learner,
//! DRQN, the asymmetric actors).
//!
//! The per-step input is the observation's features followed by the previous action one-hot
//! (all zeros before the first action), as in the paper's agents (`[θ/2, x_c/40]` and the
//! action; the authors' code scales the action index to `a/3` with `-1/3` before the first
//! action, a one-hot is the equally faithful choice the reference benchmark uses).
//!
//! An agent reads either the last `n` steps from a zero recurrent state ([`HistoryLen::Window`],
//! the paper's n = 16) or carries its recurrent state over the whole episode
//! ([`HistoryLen::Full`], an extension). A [`History`] is built from observation features and
//! actions only: nothing that holds a belief or a state can be pushed into it, which is what
//! keeps the learners honest (the type of what they read is `&History`, not `&E`).
//!
//! Batches of windows are time-major `[T, B, width]` for [`crate::SeqInput`]. Windows shorter
//! than `T` (the first steps of an episode) are left-padded; the mask is 0 at each row's first
//! real step, so the state is zero when its first real input arrives and the padding never
//! reaches the output.

use serde::{Deserialize, Serialize};

/// How much of the episode an agent reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HistoryLen {
    /// The last `n` steps, from a zero recurrent state at every decision (the paper, n = 16).
    Window(usize),
    /// The whole episode, with the recurrent state carried from step to step.
    Full,
}

impl Default for HistoryLen {
    /// The paper's 16-step observation-action histories (§IV).
    fn default() -> Self {
        HistoryLen::Window(16)
    }
}

impl HistoryLen {
    /// The window length, `None` for [`HistoryLen::Full`].
    pub fn window(self) -> Option<usize> {
        match self {
            HistoryLen::Window(n) => Some(n),
            HistoryLen::Full => None,
        }
    }

    /// Parses `"full"` or a positive window length (the command line's `--history`).
    pub fn parse(s: &str) -> Option<HistoryLen> {
        match s {
            "full" => Some(HistoryLen::Full),
            n => n.parse().ok().filter(|&n| n > 0).map(HistoryLen::Window),
        }
    }
}

/// Width of one step input: the observation features and the previous-action one-hot.
pub fn step_width(obs_dim: usize, n_actions: usize) -> usize {
    obs_dim + n_actions
}

/// The step inputs of one episode so far, oldest first.
#[derive(Clone, Debug, PartialEq)]
pub struct History {
    obs_dim: usize,
    n_actions: usize,
    steps: Vec<f32>,
}

impl History {
    /// An empty history for observations of `obs_dim` features and `n_actions` actions; it
    /// keeps room for `capacity` steps without reallocating.
    pub fn new(obs_dim: usize, n_actions: usize, capacity: usize) -> History {
        History { obs_dim, n_actions, steps: Vec::with_capacity(capacity * step_width(obs_dim, n_actions)) }
    }

    /// Width of one step input.
    pub fn width(&self) -> usize {
        step_width(self.obs_dim, self.n_actions)
    }

    /// Steps held.
    pub fn len(&self) -> usize {
        self.steps.len() / self.width()
    }

    /// Whether no step is held (before [`History::reset`]).
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Starts an episode with its first observation (no previous action).
    ///
    /// # Panics
    /// If `obs` does not have `obs_dim` features.
    pub fn reset(&mut self, obs: &[f32]) {
        self.steps.clear();
        self.push_step(None, obs);
    }

    /// Records that `action` was taken and `obs` observed after it.
    ///
    /// # Panics
    /// If `obs` does not have `obs_dim` features or `action >= n_actions`.
    pub fn push(&mut self, action: usize, obs: &[f32]) {
        self.push_step(Some(action), obs);
    }

    fn push_step(&mut self, action: Option<usize>, obs: &[f32]) {
        assert_eq!(obs.len(), self.obs_dim, "observation has {} features, not {}", obs.len(), self.obs_dim);
        self.steps.extend_from_slice(obs);
        let start = self.steps.len();
        self.steps.resize(start + self.n_actions, 0.0);
        if let Some(a) = action {
            assert!(a < self.n_actions, "action {a} out of range");
            self.steps[start + a] = 1.0;
        }
    }

    /// All step inputs, `[len, width]`, oldest first.
    pub fn steps(&self) -> &[f32] {
        &self.steps
    }

    /// The newest step input (what a carried recurrent state reads next).
    ///
    /// # Panics
    /// If the history is empty.
    pub fn latest(&self) -> &[f32] {
        let w = self.width();
        &self.steps[self.steps.len() - w..]
    }

    /// The last `min(n, len)` step inputs, `None` meaning all of them.
    pub fn window(&self, n: Option<usize>) -> &[f32] {
        let w = self.width();
        let keep = n.map_or(self.len(), |n| n.min(self.len()));
        &self.steps[self.steps.len() - keep * w..]
    }
}

/// The window of a stored episode's step inputs (`[len, width]`) that ends at step `end`
/// (inclusive) and holds at most `n` steps (`None`: from the episode's start). Replay buffers
/// use it to cut the same windows an agent saw while acting.
///
/// # Panics
/// If `end` is not a step of `steps`.
pub fn window_ending_at(steps: &[f32], width: usize, end: usize, n: Option<usize>) -> &[f32] {
    assert!((end + 1) * width <= steps.len(), "step {end} is past the episode");
    let start = n.map_or(0, |n| (end + 1).saturating_sub(n));
    &steps[start * width..(end + 1) * width]
}

/// Writes windows (each `[len_b, width]`, oldest first, `len_b <= steps`) as one time-major
/// batch `x: [steps, B, width]` with masks `[steps, B]`, left-padding the shorter ones.
///
/// Row `b`'s mask is 0 at its first real step and 1 elsewhere, so a state multiplied by the
/// mask before each step is zero when the first real input arrives. Returns whether any row
/// was padded (if none was, the masks may be omitted: the initial state is zero anyway).
///
/// # Panics
/// If a window is longer than `steps`, not a whole number of steps, or the buffers have the
/// wrong lengths.
pub fn write_batch(windows: &[&[f32]], width: usize, steps: usize, x: &mut [f32], masks: &mut [f32]) -> bool {
    let batch = windows.len();
    assert_eq!(x.len(), steps * batch * width, "x has the wrong length");
    assert_eq!(masks.len(), steps * batch, "masks have the wrong length");
    let mut padded = false;
    for (b, w) in windows.iter().enumerate() {
        assert_eq!(w.len() % width, 0, "window {b} is not a whole number of steps");
        let len = w.len() / width;
        assert!(len <= steps, "window {b} has {len} steps, more than {steps}");
        let first = steps - len;
        padded |= first > 0;
        for t in 0..steps {
            let row = &mut x[(t * batch + b) * width..(t * batch + b + 1) * width];
            if t < first {
                row.fill(0.0);
            } else {
                row.copy_from_slice(&w[(t - first) * width..(t - first + 1) * width]);
            }
            masks[t * batch + b] = if t == first { 0.0 } else { 1.0 };
        }
    }
    padded
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_history_holds_observations_and_previous_actions() {
        let mut h = History::new(2, 4, 8);
        h.reset(&[0.5, 0.25]);
        h.push(2, &[0.0, 0.5]);
        h.push(3, &[1.0, 0.75]);
        assert_eq!(h.len(), 3);
        assert_eq!(h.window(Some(2)), &[0.0, 0.5, 0.0, 0.0, 1.0, 0.0, 1.0, 0.75, 0.0, 0.0, 0.0, 1.0]);
        assert_eq!(h.window(Some(16)).len(), 3 * 6);
        assert_eq!(h.window(None), h.steps());
        assert_eq!(&h.steps()[..6], &[0.5, 0.25, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(h.latest(), &[1.0, 0.75, 0.0, 0.0, 0.0, 1.0]);
        assert_eq!(window_ending_at(h.steps(), 6, 1, Some(1)), &h.steps()[6..12]);
        assert_eq!(window_ending_at(h.steps(), 6, 2, None), h.steps());
    }

    #[test]
    fn batches_are_left_padded_and_masked_at_the_first_real_step() {
        let a = [1.0, 2.0, 3.0, 4.0]; // 2 steps of width 2
        let b = [5.0, 6.0]; // 1 step
        let mut x = vec![f32::NAN; 2 * 2 * 2];
        let mut m = vec![f32::NAN; 4];
        assert!(write_batch(&[&a, &b], 2, 2, &mut x, &mut m));
        // Time-major: t0 = [a0, pad], t1 = [a1, b0].
        assert_eq!(x, vec![1.0, 2.0, 0.0, 0.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(m, vec![0.0, 1.0, 1.0, 0.0]);
        assert!(!write_batch(&[&a, &a], 2, 2, &mut x, &mut m));
    }

    #[test]
    fn history_lengths_parse_and_default_to_the_paper() {
        assert_eq!(HistoryLen::default(), HistoryLen::Window(16));
        assert_eq!(HistoryLen::parse("full"), Some(HistoryLen::Full));
        assert_eq!(HistoryLen::parse("8"), Some(HistoryLen::Window(8)));
        assert_eq!(HistoryLen::parse("0"), None);
        assert_eq!(HistoryLen::parse("x"), None);
        let json = serde_json::to_string(&HistoryLen::Window(16)).unwrap();
        assert_eq!(serde_json::from_str::<HistoryLen>(&json).unwrap(), HistoryLen::Window(16));
    }
}
