//! n-step returns and GAE for rollouts of `T` steps over `B` environments (time-major
//! `[T, B]` buffers), with the one rule every algorithm of the workspace shares:
//!
//! - `terminated` (the task ended): no bootstrap, the return after the step is 0;
//! - `truncated` (the time limit cut a non-terminal episode): bootstrap from the value of the
//!   episode's final observation, which the auto-resetting `rl_core::VecEnv` hands over as
//!   `final_obs` (the next observation already belongs to a new episode);
//! - otherwise: continue with the return of the next step, and after the last step of the
//!   rollout bootstrap from the value of the current observation.
//!
//! This is Stable-Baselines3's treatment of time limits (its `on_policy_algorithm.py` adds
//! `γ·V(terminal_obs)` to the reward of a truncated step), written as one recursion.

/// What each step of a rollout was: the inputs of [`n_step_returns`] and [`gae`].
#[derive(Clone, Copy, Debug)]
pub struct Rollout<'a> {
    /// Steps `T`.
    pub steps: usize,
    /// Environments `B`.
    pub envs: usize,
    /// `[T, B]` rewards.
    pub rewards: &'a [f32],
    /// `[T, B]`: the step reached a terminal state.
    pub terminated: &'a [bool],
    /// `[T, B]`: the step hit the time limit in a non-terminal state.
    pub truncated: &'a [bool],
    /// `[T, B]`: the value of the final observation where `truncated` (ignored elsewhere).
    pub truncation_values: &'a [f32],
    /// `[B]`: the value of each environment's observation after the last step.
    pub bootstrap: &'a [f32],
}

impl Rollout<'_> {
    fn check(&self) {
        let n = self.steps * self.envs;
        assert_eq!(self.rewards.len(), n, "rewards are not {} x {}", self.steps, self.envs);
        assert_eq!(self.terminated.len(), n, "terminated flags are not {} x {}", self.steps, self.envs);
        assert_eq!(self.truncated.len(), n, "truncated flags are not {} x {}", self.steps, self.envs);
        assert_eq!(
            self.truncation_values.len(),
            n,
            "truncation values are not {} x {}",
            self.steps,
            self.envs
        );
        assert_eq!(self.bootstrap.len(), self.envs, "one bootstrap value per environment");
    }

    /// The value that follows step `idx` of environment `e`, given the value `next` that
    /// continues the same episode.
    #[inline]
    fn after(&self, idx: usize, next: f32) -> f32 {
        if self.terminated[idx] {
            0.0
        } else if self.truncated[idx] {
            self.truncation_values[idx]
        } else {
            next
        }
    }
}

/// Discounted n-step returns: `R_t = r_t + γ·(0 | V(final obs) | R_{t+1})` by the rule above,
/// `R_T = V(s_T)`. Writes `[T, B]` into `out`.
///
/// # Panics
/// If a buffer does not match `steps × envs`.
pub fn n_step_returns(r: &Rollout<'_>, gamma: f32, out: &mut [f32]) {
    r.check();
    assert_eq!(out.len(), r.steps * r.envs, "returns buffer is not {} x {}", r.steps, r.envs);
    for e in 0..r.envs {
        let mut next = r.bootstrap[e];
        for t in (0..r.steps).rev() {
            let idx = t * r.envs + e;
            let ret = r.rewards[idx] + gamma * r.after(idx, next);
            out[idx] = ret;
            next = ret;
        }
    }
}

/// Generalised advantage estimation (Schulman et al. 2016) with the same bootstrapping rule;
/// `values` are `V(s_t)` (`[T, B]`). Writes the advantages into `advantages` and
/// `advantages + values` (the λ-returns) into `returns`. With `λ = 1` the returns equal
/// [`n_step_returns`].
///
/// # Panics
/// If a buffer does not match `steps × envs`.
pub fn gae(
    r: &Rollout<'_>,
    values: &[f32],
    gamma: f32,
    lambda: f32,
    advantages: &mut [f32],
    returns: &mut [f32],
) {
    r.check();
    let n = r.steps * r.envs;
    assert_eq!(values.len(), n, "values are not {} x {}", r.steps, r.envs);
    assert_eq!(advantages.len(), n, "advantage buffer is not {} x {}", r.steps, r.envs);
    assert_eq!(returns.len(), n, "returns buffer is not {} x {}", r.steps, r.envs);
    for e in 0..r.envs {
        let mut next_value = r.bootstrap[e];
        let mut next_adv = 0.0f32;
        for t in (0..r.steps).rev() {
            let idx = t * r.envs + e;
            let continues = !(r.terminated[idx] || r.truncated[idx]);
            let delta = r.rewards[idx] + gamma * r.after(idx, next_value) - values[idx];
            let adv = delta + if continues { gamma * lambda * next_adv } else { 0.0 };
            advantages[idx] = adv;
            returns[idx] = adv + values[idx];
            next_value = values[idx];
            next_adv = adv;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One environment, three steps, rewards 1, 2, 3, bootstrap 10, γ = 0.5.
    fn one_env(terminated: [bool; 3], truncated: [bool; 3], trunc_v: [f32; 3]) -> Vec<f32> {
        let r = Rollout {
            steps: 3,
            envs: 1,
            rewards: &[1.0, 2.0, 3.0],
            terminated: &terminated,
            truncated: &truncated,
            truncation_values: &trunc_v,
            bootstrap: &[10.0],
        };
        let mut out = vec![0.0; 3];
        n_step_returns(&r, 0.5, &mut out);
        out
    }

    #[test]
    fn no_episode_end_bootstraps_from_the_last_observation() {
        // R2 = 3 + 0.5·10 = 8, R1 = 2 + 4 = 6, R0 = 1 + 3 = 4.
        assert_eq!(one_env([false; 3], [false; 3], [0.0; 3]), vec![4.0, 6.0, 8.0]);
    }

    #[test]
    fn termination_does_not_bootstrap() {
        // Terminal at step 1: R1 = 2, R0 = 1 + 1 = 2; step 2 is a new episode: R2 = 8.
        assert_eq!(one_env([false, true, false], [false; 3], [99.0; 3]), vec![2.0, 2.0, 8.0]);
        // Terminal at the last step: the rollout bootstrap is ignored. R2 = 3, R1 = 2 + 1.5,
        // R0 = 1 + 1.75.
        assert_eq!(one_env([false, false, true], [false; 3], [99.0; 3]), vec![2.75, 3.5, 3.0]);
    }

    #[test]
    fn truncation_bootstraps_from_the_final_observation() {
        // Truncated at step 1 with V(final obs) = 4: R1 = 2 + 2 = 4, R0 = 1 + 2 = 3; the next
        // observation's value (the new episode, bootstrap 10) reaches only step 2.
        assert_eq!(
            one_env([false, true, false].map(|_| false), [false, true, false], [0.0, 4.0, 0.0]),
            vec![3.0, 4.0, 8.0]
        );
        // Truncated at the last step: V(final obs) = 2 replaces the rollout bootstrap 10.
        // R2 = 3 + 1, R1 = 2 + 2, R0 = 1 + 2.
        assert_eq!(one_env([false; 3], [false, false, true], [0.0, 0.0, 2.0]), vec![3.0, 4.0, 4.0]);
    }

    #[test]
    fn environments_are_independent_and_gae_with_lambda_one_matches() {
        let r = Rollout {
            steps: 2,
            envs: 2,
            rewards: &[1.0, 0.0, 1.0, 5.0],
            terminated: &[false, true, false, false],
            truncated: &[false, false, true, false],
            truncation_values: &[0.0, 0.0, 3.0, 0.0],
            bootstrap: &[7.0, 2.0],
        };
        let mut ret = vec![0.0; 4];
        n_step_returns(&r, 0.9, &mut ret);
        // env 0: R1 = 1 + 0.9·3 = 3.7 (truncated), R0 = 1 + 0.9·3.7 = 4.33
        // env 1: R1 = 5 + 0.9·2 = 6.8, R0 = 0 (terminated)
        let want = [4.33f32, 0.0, 3.7, 6.8];
        for (a, b) in ret.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{ret:?}");
        }
        let values = [0.5f32, -1.0, 2.0, 0.25];
        let (mut adv, mut lam_ret) = (vec![0.0; 4], vec![0.0; 4]);
        gae(&r, &values, 0.9, 1.0, &mut adv, &mut lam_ret);
        for (a, b) in lam_ret.iter().zip(&ret) {
            assert!((a - b).abs() < 1e-5, "{lam_ret:?} vs {ret:?}");
        }
        // λ = 0: one-step TD errors.
        gae(&r, &values, 0.9, 0.0, &mut adv, &mut lam_ret);
        assert!((adv[0] - (1.0 + 0.9 * 2.0 - 0.5)).abs() < 1e-6);
        assert!((adv[2] - (1.0 + 0.9 * 3.0 - 2.0)).abs() < 1e-6);
    }
}
