//! Scripted policies of the Finger domain, the baselines the experts are compared with:
//! - [`Sweep`]: the classic solution without any memory but two bits: sweep left with a soft
//!   finger to the wall, sweep right, push (stiff, rightwards) on the second bump met;
//! - [`straight_action`]: the full-information shortest solution, soft to the cell left of
//!   the right bump, then one stiff push right (what the MDP expert should learn).
//!
//! [`evaluate`] plays either on the evaluation episodes of `agents::trainer` (the same start
//! states an agent's `evaluate` uses for the same seed), so mean lengths compare directly.

use agents::EvalStats;
use agents::trainer::evaluate_batched;
use finger_sim::{Action, FingerEnv, State, Theta};

/// The scripted sweep: soft left to the wall, then soft right, stiff right on the second bump.
#[derive(Clone, Debug, Default)]
pub struct Sweep {
    reached_wall: bool,
    bumps_met: u32,
}

impl Sweep {
    /// The action after observing `(theta, cart)`.
    pub fn act(&mut self, theta: Theta, cart: u8) -> Action {
        if !self.reached_wall {
            if cart == 0 {
                self.reached_wall = true;
            } else {
                return Action::LeftSoft;
            }
        }
        if theta == Theta::Neg {
            self.bumps_met += 1;
            if self.bumps_met == 2 {
                return Action::RightHard;
            }
        }
        Action::RightSoft
    }
}

/// The shortest full-information solution from `s`: soft moves to `x_r − 1` (a soft move
/// never pushes, so passing the left bump is harmless), then `RightHard`, which pushes a bump
/// right of a straight finger. From cart `c` it takes `|c − (x_r − 1)| + 1` steps.
pub fn straight_action(s: State) -> Action {
    let target = s.bumps.right - 1;
    match s.cart.cmp(&target) {
        std::cmp::Ordering::Less => Action::RightSoft,
        std::cmp::Ordering::Greater => Action::LeftSoft,
        std::cmp::Ordering::Equal => Action::RightHard,
    }
}

/// Which scripted policy to play.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scripted {
    /// [`Sweep`].
    Sweep,
    /// [`straight_action`] (reads the true state).
    Straight,
}

/// Plays `episodes` evaluation episodes of `policy` under evaluation seed `seed`.
pub fn evaluate(policy: Scripted, episodes: u64, seed: u64) -> agents::Result<EvalStats> {
    // Keyed by episode, not by row: rows are reordered when the batch shrinks at the end
    // (a few bytes per episode).
    let mut sweeps: std::collections::HashMap<u64, Sweep> = std::collections::HashMap::new();
    evaluate_batched(&FingerEnv::new, episodes, seed, 64, |batch, out| {
        for (j, o) in out.iter_mut().enumerate() {
            let a = match policy {
                Scripted::Straight => straight_action(batch.envs[j].state()),
                Scripted::Sweep => {
                    let sweep = sweeps.entry(batch.episode[j]).or_default();
                    sweep.act(batch.obs[j].theta, batch.obs[j].cart)
                }
            };
            *o = a.index();
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_scripts_always_succeed_and_straight_is_shortest() {
        let sweep = evaluate(Scripted::Sweep, 300, 4).unwrap();
        let straight = evaluate(Scripted::Straight, 300, 4).unwrap();
        assert_eq!(sweep.success_rate, 1.0, "{sweep:?}");
        assert_eq!(straight.success_rate, 1.0, "{straight:?}");
        assert!(straight.mean_length < sweep.mean_length, "{straight:?} vs {sweep:?}");
        // The same start states: each straight episode is |c − (x_r − 1)| + 1 long.
        let mut total = 0u64;
        for i in 0..300 {
            let mut env = FingerEnv::new();
            rl_core::Env::reset(&mut env, Some(agents::trainer::eval_episode_seed(4, i))).unwrap();
            let s = env.state();
            total += u64::from(s.cart.abs_diff(s.bumps.right - 1)) + 1;
        }
        assert!((straight.mean_length - total as f64 / 300.0).abs() < 1e-12);
    }
}
