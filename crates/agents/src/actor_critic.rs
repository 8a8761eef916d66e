//! The actor-critic core that A3C ([`crate::a3c`]) and asymmetric A2C ([`crate::asym_a2c`])
//! share: the n-step advantage hyperparameters, their validation, and the learning-rate and
//! entropy schedules, written once so that the two algorithms cannot drift apart.
//!
//! Not a trainer: the two algorithms keep their own networks, rollouts and update loops. What
//! they take from here is [`ActorCriticConfig`] (embedded in their configs with
//! `#[serde(flatten)]`, so a config file still lists these fields beside the algorithm's own)
//! and [`ActorCriticConfig::at`], the one call that gives an update its learning rate and loss
//! coefficients. The reason: asymmetric A2C once computed the annealed entropy bonus and
//! passed the raw one to its gradient; an update that reads every coefficient from one
//! [`UpdateCoefs`] has no raw value at hand to pass.

use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};
use crate::loss::A2cCoefs;
use crate::optim::RmsPropConfig;
use crate::schedule::Linear;

/// The hyperparameters every n-step advantage actor-critic here has. Defaults are those of
/// the authors' code (ikostrikov's `pytorch-a2c-ppo-acktr`, which the authors' experts were
/// trained with) unless a field says otherwise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ActorCriticConfig {
    /// Steps per environment between updates, `t_max`. Source: the authors' code
    /// (`num_steps` 5) and Mnih et al. (`t_max` 5).
    pub rollout_len: usize,
    /// Discount γ. Source: the authors' code, Mnih et al. (0.99).
    pub gamma: f32,
    /// RMSprop learning rate. Source: the authors' code (7e-4).
    pub lr: f32,
    /// Anneal the learning rate linearly to 0 over the run's step budget. Mnih et al. anneal
    /// to 0; the authors' code leaves it off by default (false).
    pub lr_anneal: bool,
    /// RMSprop smoothing α. Source: the authors' code and Mnih et al. (0.99).
    pub rmsprop_alpha: f32,
    /// RMSprop ε. Source: the authors' code (1e-5).
    pub rmsprop_eps: f32,
    /// Entropy bonus coefficient. Source: the authors' code, Mnih et al. (0.01).
    pub entropy_coef: f32,
    /// Anneal the entropy coefficient linearly to 0 over the run's step budget (false: the
    /// authors' code and Mnih et al. keep it constant).
    pub entropy_anneal: bool,
    /// Value-loss coefficient. Source: the authors' code (0.5).
    pub value_coef: f32,
    /// Gradient-norm clip (over every network the update trains). Source: the authors' code
    /// (0.5).
    pub max_grad_norm: f32,
}

impl Default for ActorCriticConfig {
    fn default() -> Self {
        Self {
            rollout_len: 5,
            gamma: 0.99,
            lr: 7e-4,
            lr_anneal: false,
            rmsprop_alpha: 0.99,
            rmsprop_eps: 1e-5,
            entropy_coef: 0.01,
            entropy_anneal: false,
            value_coef: 0.5,
            max_grad_norm: 0.5,
        }
    }
}

/// What one update uses: its learning rate and its loss coefficients.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateCoefs {
    /// The learning rate of the optimiser step.
    pub lr: f32,
    /// The value and entropy coefficients of the loss and its gradient.
    pub loss: A2cCoefs,
}

impl ActorCriticConfig {
    /// Checks every field, naming the first impossible one as `{section}.{field}`.
    pub fn validate(&self, section: &str) -> Result<()> {
        if self.rollout_len == 0 {
            return Err(invalid(format!("{section}.rollout_len must be at least 1 (got 0)")));
        }
        if !(self.gamma.is_finite() && (0.0..=1.0).contains(&self.gamma)) {
            return Err(invalid(format!("{section}.gamma must be in [0, 1] (got {})", self.gamma)));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(invalid(format!("{section}.lr must be positive and finite (got {})", self.lr)));
        }
        if !(0.0..1.0).contains(&self.rmsprop_alpha) {
            return Err(invalid(format!(
                "{section}.rmsprop_alpha must be in [0, 1) (got {})",
                self.rmsprop_alpha
            )));
        }
        if !(self.rmsprop_eps.is_finite() && self.rmsprop_eps > 0.0) {
            return Err(invalid(format!(
                "{section}.rmsprop_eps must be positive (got {})",
                self.rmsprop_eps
            )));
        }
        for (name, v) in [("entropy_coef", self.entropy_coef), ("value_coef", self.value_coef)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(format!("{section}.{name} must be finite and non-negative (got {v})")));
            }
        }
        if !(self.max_grad_norm.is_finite() && self.max_grad_norm > 0.0) {
            return Err(invalid(format!(
                "{section}.max_grad_norm must be positive (got {})",
                self.max_grad_norm
            )));
        }
        Ok(())
    }

    /// The optimiser's settings (the learning rate is the schedule's start).
    pub fn rmsprop(&self) -> RmsPropConfig {
        RmsPropConfig { lr: self.lr, alpha: self.rmsprop_alpha, eps: self.rmsprop_eps }
    }

    /// The learning rate over a run of `budget` steps.
    pub fn lr_schedule(&self, budget: u64) -> Linear {
        Linear::annealed_if(self.lr_anneal, self.lr, budget)
    }

    /// The entropy coefficient over a run of `budget` steps.
    pub fn entropy_schedule(&self, budget: u64) -> Linear {
        Linear::annealed_if(self.entropy_anneal, self.entropy_coef, budget)
    }

    /// What the update that brings a run of `budget` steps to `steps` uses. Both
    /// actor-critics ask at the step count *after* the rollout the update learns from, so the
    /// last update of a run has the schedules' final values.
    pub fn at(&self, steps: u64, budget: u64) -> UpdateCoefs {
        UpdateCoefs {
            lr: self.lr_schedule(budget).at(steps),
            loss: A2cCoefs { value: self.value_coef, entropy: self.entropy_schedule(budget).at(steps) },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_schedules_are_constant_unless_annealed() {
        let c = ActorCriticConfig::default();
        for t in [0, 50, 100, 1_000] {
            assert_eq!(c.at(t, 100), UpdateCoefs { lr: 7e-4, loss: A2cCoefs { value: 0.5, entropy: 0.01 } });
        }
        let a = ActorCriticConfig { lr_anneal: true, entropy_anneal: true, ..c };
        let mid = a.at(50, 100);
        assert!((mid.lr - 3.5e-4).abs() < 1e-10 && (mid.loss.entropy - 0.005).abs() < 1e-10, "{mid:?}");
        assert_eq!(a.at(100, 100).lr, 0.0);
        assert_eq!(a.at(100, 100).loss.entropy, 0.0);
        assert_eq!(a.at(100, 100).loss.value, 0.5);
    }

    #[test]
    fn impossible_fields_are_named_with_their_section() {
        let bad = |c: ActorCriticConfig| c.validate("sec").unwrap_err().to_string();
        let d = ActorCriticConfig::default;
        assert!(bad(ActorCriticConfig { rollout_len: 0, ..d() }).contains("sec.rollout_len"));
        assert!(bad(ActorCriticConfig { gamma: 1.5, ..d() }).contains("sec.gamma"));
        assert!(bad(ActorCriticConfig { lr: 0.0, ..d() }).contains("sec.lr"));
        assert!(bad(ActorCriticConfig { rmsprop_alpha: 1.0, ..d() }).contains("sec.rmsprop_alpha"));
        assert!(bad(ActorCriticConfig { rmsprop_eps: f32::NAN, ..d() }).contains("sec.rmsprop_eps"));
        assert!(bad(ActorCriticConfig { entropy_coef: -1.0, ..d() }).contains("sec.entropy_coef"));
        assert!(bad(ActorCriticConfig { value_coef: f32::INFINITY, ..d() }).contains("sec.value_coef"));
        assert!(bad(ActorCriticConfig { max_grad_norm: 0.0, ..d() }).contains("sec.max_grad_norm"));
        assert!(d().validate("sec").is_ok());
    }
}
