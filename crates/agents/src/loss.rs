//! Losses and their gradients with respect to the network outputs, written out by hand:
//! - [`a2c`]: policy gradient + value regression − entropy bonus (A3C/A2C, the asymmetric
//!   actor-critic through [`policy_gradient`] and [`value_mse`] separately);
//! - [`cross_entropy`]: behaviour cloning / DAgger;
//! - [`huber_td`] and [`double_q_targets`]: DRQN.
//!
//! Every loss is a mean over rows (a weighted mean where weights are given), accumulated in
//! `f64` in row order, and writes `d loss / d output` into a caller buffer of the output's
//! shape. The formulas are those of PyTorch's `F.log_softmax`, `F.cross_entropy` and
//! `F.huber_loss`, so a loss built here has the gradient autograd would give.

use serde::{Deserialize, Serialize};

use crate::policy::log_softmax;

/// Coefficients of the A2C loss `pg + value · mse − entropy · H`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct A2cCoefs {
    /// Weight of the value loss (0.5 in the authors' code, ikostrikov's `value_loss_coef`).
    pub value: f32,
    /// Weight of the entropy bonus (0.01, ikostrikov's `entropy_coef`).
    pub entropy: f32,
}

impl Default for A2cCoefs {
    fn default() -> Self {
        Self { value: 0.5, entropy: 0.01 }
    }
}

/// What one A2C loss evaluation measured (means over the rows).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct A2cStats {
    /// The total loss.
    pub loss: f32,
    /// The policy-gradient term `−mean(A · log π(a))`.
    pub policy: f32,
    /// The value term `mean((R − V)²)` (before its coefficient).
    pub value: f32,
    /// The mean entropy of the policy.
    pub entropy: f32,
}

/// Cross-entropy statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CeStats {
    /// The (weighted) mean cross-entropy.
    pub loss: f32,
    /// The (weighted) fraction of rows whose argmax is the target.
    pub accuracy: f32,
}

/// TD statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TdStats {
    /// The (weighted) mean Huber loss.
    pub loss: f32,
    /// The (weighted) mean `|Q(s, a) − target|`.
    pub mean_abs_td: f32,
}

/// Row scratch for log-probabilities: on the stack for up to 64 classes (every head of this
/// workspace), so that a loss evaluation allocates nothing.
struct RowScratch {
    stack: [f32; 64],
    heap: Vec<f32>,
    len: usize,
}

impl RowScratch {
    fn new(len: usize) -> Self {
        Self { stack: [0.0; 64], heap: if len > 64 { vec![0.0; len] } else { Vec::new() }, len }
    }

    fn get(&mut self) -> &mut [f32] {
        if self.len > 64 { &mut self.heap } else { &mut self.stack[..self.len] }
    }
}

fn check_rows(what: &str, part: &str, len: usize, rows: usize, width: usize) {
    // The message is formatted only when the check fails: this runs on every minibatch.
    assert_eq!(len, rows * width, "{what} {part}: expected {rows} x {width} values, got {len}");
}

/// The policy part of the actor-critic loss: `−mean(A_i · log π(a_i | s_i)) − c_H · mean H_i`
/// with the advantages `A` treated as constants. Writes `d loss / d logits` into `dlogits`
/// and returns `(policy term, mean entropy)`.
///
/// # Panics
/// On mismatched lengths or an action out of range.
pub fn policy_gradient(
    logits: &[f32],
    n_actions: usize,
    actions: &[usize],
    advantages: &[f32],
    entropy_coef: f32,
    dlogits: &mut [f32],
) -> (f32, f32) {
    assert_eq!(advantages.len(), actions.len(), "one advantage per row");
    policy_gradient_with(logits, n_actions, actions, |i| advantages[i], entropy_coef, dlogits)
}

/// [`policy_gradient`] with the advantage of row `i` given by `advantage(i)`.
fn policy_gradient_with(
    logits: &[f32],
    n_actions: usize,
    actions: &[usize],
    advantage: impl Fn(usize) -> f32,
    entropy_coef: f32,
    dlogits: &mut [f32],
) -> (f32, f32) {
    let rows = actions.len();
    check_rows("policy_gradient", "logits", logits.len(), rows, n_actions);
    check_rows("policy_gradient", "dlogits", dlogits.len(), rows, n_actions);
    if rows == 0 {
        return (0.0, 0.0);
    }
    let inv_n = 1.0 / rows as f64;
    let mut scratch = RowScratch::new(n_actions);
    let lp = scratch.get();
    let (mut pg, mut ent) = (0.0f64, 0.0f64);
    for i in 0..rows {
        let z = &logits[i * n_actions..(i + 1) * n_actions];
        log_softmax(z, lp);
        let a = actions[i];
        assert!(a < n_actions, "action {a} is out of range 0..{n_actions}");
        let h: f64 = -lp.iter().map(|&l| f64::from(l).exp() * f64::from(l)).sum::<f64>();
        let adv = f64::from(advantage(i));
        pg -= adv * f64::from(lp[a]);
        ent += h;
        let d = &mut dlogits[i * n_actions..(i + 1) * n_actions];
        for (j, dj) in d.iter_mut().enumerate() {
            let l = f64::from(lp[j]);
            let p = l.exp();
            let onehot = if j == a { 1.0 } else { 0.0 };
            let g = -adv * (onehot - p) + f64::from(entropy_coef) * p * (l + h);
            *dj = (g * inv_n) as f32;
        }
    }
    ((pg * inv_n) as f32, (ent * inv_n) as f32)
}

/// `coef · mean((R − V)²)`; writes `d/dV` into `dvalues` and returns the mean squared error
/// (before the coefficient).
///
/// # Panics
/// On mismatched lengths.
pub fn value_mse(values: &[f32], returns: &[f32], coef: f32, dvalues: &mut [f32]) -> f32 {
    assert_eq!(values.len(), returns.len(), "one return per value");
    assert_eq!(dvalues.len(), values.len(), "dvalues has the wrong length");
    if values.is_empty() {
        return 0.0;
    }
    let inv_n = 1.0 / values.len() as f64;
    let mut mse = 0.0f64;
    for ((d, &v), &r) in dvalues.iter_mut().zip(values).zip(returns) {
        let adv = f64::from(r) - f64::from(v);
        mse += adv * adv;
        *d = (-2.0 * f64::from(coef) * adv * inv_n) as f32;
    }
    (mse * inv_n) as f32
}

/// The A2C loss of the authors' code (ikostrikov's `a2c_acktr.py`): advantages
/// `A = R − V`, loss `−mean(A.detach() · log π(a)) + c_V · mean(A²) − c_H · mean H`.
///
/// # Panics
/// On mismatched lengths or an action out of range.
#[allow(clippy::too_many_arguments)]
pub fn a2c(
    logits: &[f32],
    values: &[f32],
    n_actions: usize,
    actions: &[usize],
    returns: &[f32],
    coefs: A2cCoefs,
    dlogits: &mut [f32],
    dvalues: &mut [f32],
) -> A2cStats {
    assert_eq!(returns.len(), actions.len(), "one return per row");
    assert_eq!(values.len(), actions.len(), "one value per row");
    let (policy, entropy) =
        policy_gradient_with(logits, n_actions, actions, |i| returns[i] - values[i], coefs.entropy, dlogits);
    let value = value_mse(values, returns, coefs.value, dvalues);
    let loss = f64::from(policy) + f64::from(coefs.value) * f64::from(value)
        - f64::from(coefs.entropy) * f64::from(entropy);
    A2cStats { loss: loss as f32, policy, value, entropy }
}

/// Cross-entropy of `logits` (`rows × n_classes`) against `targets`, weighted by `weights`
/// (`None`: all 1; a weight 0 drops a row), `F.cross_entropy` semantics. Writes
/// `d loss / d logits`.
///
/// # Panics
/// On mismatched lengths, a target out of range, or weights that sum to zero or less.
pub fn cross_entropy(
    logits: &[f32],
    n_classes: usize,
    targets: &[usize],
    weights: Option<&[f32]>,
    dlogits: &mut [f32],
) -> CeStats {
    cross_entropy_rows("cross_entropy", logits, n_classes, targets, None, weights, dlogits)
}

/// Cross-entropy of `logits` (`rows × n_classes`) against target distributions `probs`
/// (`rows × n_classes`, each row a distribution): `−Σ_j q_j log p_j` per row, weighted by
/// `weights` as in [`cross_entropy`]. `labels` only score the accuracy (the fraction of rows
/// whose largest logit is the label). Writes `d loss / d logits = w (p − q) / Σw`; with
/// one-hot `probs` on the labels it is [`cross_entropy`].
///
/// # Panics
/// On mismatched lengths, a label out of range, or weights that sum to zero or less.
pub fn soft_cross_entropy(
    logits: &[f32],
    n_classes: usize,
    probs: &[f32],
    labels: &[usize],
    weights: Option<&[f32]>,
    dlogits: &mut [f32],
) -> CeStats {
    check_rows("soft_cross_entropy", "probs", probs.len(), labels.len(), n_classes);
    cross_entropy_rows("soft_cross_entropy", logits, n_classes, labels, Some(probs), weights, dlogits)
}

/// The row loop of [`cross_entropy`] and [`soft_cross_entropy`]: each row is trained towards
/// its row of `probs` (`q`), or without `probs` towards all probability on its label. The
/// weighted mean of `−Σ q_j log p_j` (for a label, `−log p_y`, read directly) is the loss; the
/// gradient is `w (p − q) / Σw`; the accuracy counts rows whose largest logit is the label.
#[allow(clippy::too_many_arguments)]
fn cross_entropy_rows(
    what: &str,
    logits: &[f32],
    n_classes: usize,
    labels: &[usize],
    probs: Option<&[f32]>,
    weights: Option<&[f32]>,
    dlogits: &mut [f32],
) -> CeStats {
    let rows = labels.len();
    check_rows(what, "logits", logits.len(), rows, n_classes);
    check_rows(what, "dlogits", dlogits.len(), rows, n_classes);
    if let Some(w) = weights {
        assert_eq!(w.len(), rows, "one weight per row");
    }
    let total: f64 = weights.map_or(rows as f64, |w| w.iter().map(|&x| f64::from(x)).sum());
    if rows == 0 {
        return CeStats::default();
    }
    assert!(total > 0.0, "{what}: the weights sum to {total}");
    let mut scratch = RowScratch::new(n_classes);
    let lp = scratch.get();
    let (mut loss, mut correct) = (0.0f64, 0.0f64);
    for i in 0..rows {
        let w = weights.map_or(1.0, |w| f64::from(w[i]));
        let z = &logits[i * n_classes..(i + 1) * n_classes];
        let y = labels[i];
        assert!(y < n_classes, "target {y} is out of range 0..{n_classes}");
        log_softmax(z, lp);
        let q = probs.map(|p| &p[i * n_classes..(i + 1) * n_classes]);
        loss -= w * match q {
            None => f64::from(lp[y]),
            Some(q) => q.iter().zip(lp.iter()).map(|(&qj, &lj)| f64::from(qj) * f64::from(lj)).sum::<f64>(),
        };
        if crate::policy::argmax(z) == Some(y) {
            correct += w;
        }
        let d = &mut dlogits[i * n_classes..(i + 1) * n_classes];
        for (j, dj) in d.iter_mut().enumerate() {
            let p = f64::from(lp[j]).exp();
            let qj = match q {
                None => f64::from(u8::from(j == y)),
                Some(q) => f64::from(q[j]),
            };
            *dj = (w * (p - qj) / total) as f32;
        }
    }
    CeStats { loss: (loss / total) as f32, accuracy: (correct / total) as f32 }
}

/// The squared error of `pred` against `targets` (both `rows × width`), summed over a row's
/// features and averaged over rows with `weights` (`None`: all 1). Writes
/// `coef · d loss / d pred = coef · 2 w (p − t) / Σw` and returns the loss (without `coef`).
/// Its minimiser over any distribution of targets for one input is their mean: for a one-hot
/// hidden state, the belief.
///
/// # Panics
/// On mismatched lengths or weights that sum to zero or less.
pub fn squared_error(
    pred: &[f32],
    targets: &[f32],
    width: usize,
    weights: Option<&[f32]>,
    coef: f32,
    dpred: &mut [f32],
) -> f32 {
    let rows = pred.len().checked_div(width).unwrap_or(0);
    check_rows("squared_error", "pred", pred.len(), rows, width);
    check_rows("squared_error", "targets", targets.len(), rows, width);
    check_rows("squared_error", "dpred", dpred.len(), rows, width);
    if let Some(w) = weights {
        assert_eq!(w.len(), rows, "one weight per row");
    }
    if rows == 0 {
        return 0.0;
    }
    let total: f64 = weights.map_or(rows as f64, |w| w.iter().map(|&x| f64::from(x)).sum());
    assert!(total > 0.0, "squared_error: the weights sum to {total}");
    let mut loss = 0.0f64;
    for i in 0..rows {
        let w = weights.map_or(1.0, |w| f64::from(w[i]));
        let range = i * width..(i + 1) * width;
        for ((d, &p), &t) in dpred[range.clone()].iter_mut().zip(&pred[range.clone()]).zip(&targets[range]) {
            let e = f64::from(p) - f64::from(t);
            loss += w * e * e;
            *d = (f64::from(coef) * 2.0 * w * e / total) as f32;
        }
    }
    (loss / total) as f32
}

/// Huber loss of `Q(s_i, a_i)` against `targets` (constants), threshold `delta`
/// (`F.huber_loss`: `½x²` inside `|x| ≤ δ`, `δ(|x| − ½δ)` outside), weighted mean over rows.
/// Writes `d loss / d Q` into `dq` (non-zero only at the taken actions).
///
/// # Panics
/// On mismatched lengths, an action out of range, or weights that sum to zero or less.
#[allow(clippy::too_many_arguments)]
pub fn huber_td(
    q: &[f32],
    n_actions: usize,
    actions: &[usize],
    targets: &[f32],
    delta: f32,
    weights: Option<&[f32]>,
    dq: &mut [f32],
) -> TdStats {
    let rows = actions.len();
    check_rows("huber_td", "q", q.len(), rows, n_actions);
    check_rows("huber_td", "dq", dq.len(), rows, n_actions);
    assert_eq!(targets.len(), rows, "one target per row");
    if let Some(w) = weights {
        assert_eq!(w.len(), rows, "one weight per row");
    }
    dq.fill(0.0);
    if rows == 0 {
        return TdStats::default();
    }
    let total: f64 = weights.map_or(rows as f64, |w| w.iter().map(|&x| f64::from(x)).sum());
    assert!(total > 0.0, "huber_td: the weights sum to {total}");
    let d = f64::from(delta);
    let (mut loss, mut abs) = (0.0f64, 0.0f64);
    for i in 0..rows {
        let w = weights.map_or(1.0, |w| f64::from(w[i]));
        let a = actions[i];
        assert!(a < n_actions, "action {a} is out of range 0..{n_actions}");
        let x = f64::from(q[i * n_actions + a]) - f64::from(targets[i]);
        let ax = x.abs();
        loss += w * if ax <= d { 0.5 * x * x } else { d * (ax - 0.5 * d) };
        abs += w * ax;
        dq[i * n_actions + a] = (w * x.clamp(-d, d) / total) as f32;
    }
    TdStats { loss: (loss / total) as f32, mean_abs_td: (abs / total) as f32 }
}

/// Double-Q targets (van Hasselt et al. 2016): `r + γ · Q_target(s', argmax_a Q_online(s', a))`,
/// with no bootstrap where the transition `terminated` (a truncated transition bootstraps).
///
/// # Panics
/// On mismatched lengths.
pub fn double_q_targets(
    rewards: &[f32],
    terminated: &[bool],
    q_online_next: &[f32],
    q_target_next: &[f32],
    n_actions: usize,
    gamma: f32,
    out: &mut [f32],
) {
    let rows = rewards.len();
    assert_eq!(terminated.len(), rows, "one flag per reward");
    check_rows("double_q", "online", q_online_next.len(), rows, n_actions);
    check_rows("double_q", "target", q_target_next.len(), rows, n_actions);
    assert_eq!(out.len(), rows, "one target per reward");
    for i in 0..rows {
        out[i] = if terminated[i] {
            rewards[i]
        } else {
            let row = &q_online_next[i * n_actions..(i + 1) * n_actions];
            let a = crate::policy::argmax(row).unwrap_or(0);
            rewards[i] + gamma * q_target_next[i * n_actions + a]
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_q_reads_the_target_net_at_the_online_argmax() {
        // Row 0: the online net prefers action 2, where the target net says 1.0 (its own
        // maximum, 5.0 at action 0, must not be used). Row 1 terminated: no bootstrap.
        // Row 2: truncated transitions bootstrap like any non-terminal one.
        let online = [0.0, 1.0, 3.0, /* row 1 */ 9.0, 0.0, 0.0, /* row 2 */ 0.0, 2.0, 1.0];
        let target = [5.0, 0.0, 1.0, /* row 1 */ 9.0, 9.0, 9.0, /* row 2 */ 0.0, -4.0, 0.0];
        let mut out = [0.0; 3];
        double_q_targets(&[1.0, 2.0, 0.5], &[false, true, false], &online, &target, 3, 0.9, &mut out);
        assert_eq!(out, [1.0 + 0.9 * 1.0, 2.0, 0.5 + 0.9 * -4.0]);
    }

    #[test]
    fn huber_is_quadratic_inside_delta_and_linear_outside() {
        let q = [0.0, 0.5, /* row 1 */ 3.0, 0.0];
        let mut dq = [9.0; 4];
        let s = huber_td(&q, 2, &[1, 0], &[0.0, 0.0], 1.0, None, &mut dq);
        // Row 0: x = 0.5 → ½·0.25; row 1: x = 3 → 1·(3 − ½). Mean of the two.
        assert!((s.loss - (0.125 + 2.5) / 2.0).abs() < 1e-7);
        assert_eq!(dq, [0.0, 0.25, 0.5, 0.0]);
        // A zero weight drops a row.
        let s = huber_td(&q, 2, &[1, 0], &[0.0, 0.0], 1.0, Some(&[1.0, 0.0]), &mut dq);
        assert!((s.loss - 0.125).abs() < 1e-7);
        assert_eq!(dq, [0.0, 0.5, 0.0, 0.0]);
    }

    #[test]
    fn squared_error_is_the_weighted_mean_row_error_and_its_gradient() {
        let pred = [0.5f32, 0.5, 0.0, 1.0];
        let t = [1.0f32, 0.0, 0.0, 1.0];
        let mut d = [0.0f32; 4];
        let l = squared_error(&pred, &t, 2, Some(&[1.0, 3.0]), 0.5, &mut d);
        // Row 0 errs by 0.25 + 0.25, row 1 not at all: (1 · 0.5 + 3 · 0) / 4.
        assert!((l - 0.125).abs() < 1e-7);
        let want = [0.5 * 2.0 * -0.5 / 4.0, 0.5 * 2.0 * 0.5 / 4.0, 0.0, 0.0];
        for (a, b) in d.iter().zip(want) {
            assert!((a - b).abs() < 1e-7, "{d:?}");
        }
    }

    #[test]
    fn soft_cross_entropy_is_cross_entropy_on_one_hot_targets_and_its_gradient_is_p_minus_q() {
        let logits = [0.3f32, -1.2, 0.8, 2.0, 0.1, -0.4];
        let labels = [2usize, 0];
        let w = [0.5f32, 2.0];
        let one_hot = [0.0f32, 0.0, 1.0, 1.0, 0.0, 0.0];
        let (mut d_hard, mut d_soft) = ([0.0f32; 6], [0.0f32; 6]);
        let hard = cross_entropy(&logits, 3, &labels, Some(&w), &mut d_hard);
        let soft = soft_cross_entropy(&logits, 3, &one_hot, &labels, Some(&w), &mut d_soft);
        assert!((hard.loss - soft.loss).abs() < 1e-6 && hard.accuracy == soft.accuracy);
        for (a, b) in d_hard.iter().zip(&d_soft) {
            assert!((a - b).abs() < 1e-7, "{d_hard:?} {d_soft:?}");
        }
        // A soft target: the loss is the weighted mean of −Σ q log p and its gradient matches
        // central differences.
        let q = [0.2f32, 0.3, 0.5, 0.6, 0.1, 0.3];
        let mut d = [0.0f32; 6];
        let s = soft_cross_entropy(&logits, 3, &q, &labels, Some(&w), &mut d);
        let f = |z: &[f32]| -> f64 {
            let mut total = 0.0;
            for i in 0..2 {
                let row = &z[i * 3..i * 3 + 3];
                let m = row.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b));
                let lse = f64::from(m) + row.iter().map(|&v| f64::from(v - m).exp()).sum::<f64>().ln();
                total -= f64::from(w[i])
                    * (0..3).map(|j| f64::from(q[i * 3 + j]) * (f64::from(row[j]) - lse)).sum::<f64>();
            }
            total / 2.5
        };
        assert!((f64::from(s.loss) - f(&logits)).abs() < 1e-5);
        for k in 0..6 {
            let (mut up, mut down) = (logits, logits);
            up[k] += 1e-3;
            down[k] -= 1e-3;
            let numeric = (f(&up) - f(&down)) / 2e-3;
            assert!((numeric - f64::from(d[k])).abs() < 1e-4, "logit {k}: {numeric} against {}", d[k]);
        }
        assert_eq!(s.accuracy, hard.accuracy);
    }

    #[test]
    fn cross_entropy_weights_and_accuracy() {
        let logits = [2.0, 0.0, /* row 1 */ 0.0, 2.0];
        let mut d = [0.0; 4];
        let s = cross_entropy(&logits, 2, &[0, 0], Some(&[3.0, 1.0]), &mut d);
        let (good, bad) = ((1.0f64 + (-2.0f64).exp()).ln(), (1.0f64 + 2.0f64.exp()).ln());
        assert!((f64::from(s.loss) - (3.0 * good + bad) / 4.0).abs() < 1e-6);
        assert!((s.accuracy - 0.75).abs() < 1e-7);
    }
}
