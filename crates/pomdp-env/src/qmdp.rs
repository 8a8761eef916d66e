//! QMDP (Littman, Cassandra and Kaelbling, 1995) on a [`PomdpModel`]: the action values
//! `Q(s, a)` of the fully observable MDP of the model, by value iteration, and the policy that
//! takes at a belief `b` the action of largest `Σ_s b(s) Q(s, a)`.
//!
//! It is the classic baseline of the solver papers: it acts as if the state will be known
//! after one step, so it never takes an action only to learn, and `max_a Σ_s b(s) Q(s, a)` is
//! an upper bound of the optimal value at `b`. [`qmdp_returns`] plays the policy in
//! [`PomdpEnv`] on the exact belief, so its returns are measured as the agents' are.

use std::sync::Arc;

use rl_core::Env;

use crate::{PomdpEnv, PomdpEnvError, PomdpModel};

/// The solved action values of a model.
#[derive(Clone, Debug, PartialEq)]
pub struct Qmdp {
    n_actions: usize,
    /// `Q(s, a)` at `s * n_actions + a`.
    q: Vec<f64>,
    iterations: usize,
    residual: f64,
}

impl Qmdp {
    /// Value iteration from `Q = 0` until the largest change of a value is at most
    /// `tolerance`, or `max_iterations` sweeps. A state that ends an episode has value 0: its
    /// rewards are 0 and no action leaves it.
    pub fn solve(model: &PomdpModel, tolerance: f64, max_iterations: usize) -> Qmdp {
        let (n, na) = (model.n_states(), model.n_actions());
        let tables = model.tables();
        let gamma = model.discount();
        let mut q = vec![0.0; n * na];
        let mut v = vec![0.0; n];
        let (mut iterations, mut residual) = (0, f64::INFINITY);
        while iterations < max_iterations && residual > tolerance {
            residual = 0.0;
            for a in 0..na {
                let t = tables.transition(a);
                for s in 0..n {
                    let (cols, probs) = t.row(s);
                    let next: f64 = cols.iter().zip(probs).map(|(&c, &p)| p * v[c as usize]).sum();
                    let value = model.reward(s, a) + gamma * next;
                    residual = f64::max(residual, (value - q[s * na + a]).abs());
                    q[s * na + a] = value;
                }
            }
            for (s, vs) in v.iter_mut().enumerate() {
                *vs = q[s * na..(s + 1) * na].iter().copied().fold(f64::NEG_INFINITY, f64::max);
            }
            iterations += 1;
        }
        Qmdp { n_actions: na, q, iterations, residual }
    }

    /// Sweeps made.
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// The largest change of a value in the last sweep.
    pub fn residual(&self) -> f64 {
        self.residual
    }

    /// `Q(s, a)`.
    ///
    /// # Panics
    /// If `s` or `a` is out of range.
    pub fn q(&self, s: usize, a: usize) -> f64 {
        assert!(a < self.n_actions, "action {a} of {}", self.n_actions);
        self.q[s * self.n_actions + a]
    }

    /// `Σ_s b(s) Q(s, a)` for every action, over the belief's support (`states`, `probs`).
    fn belief_q(&self, states: &[u32], prob: impl Fn(usize) -> f64) -> Vec<f64> {
        let mut out = vec![0.0; self.n_actions];
        for &s in states {
            let (s, p) = (s as usize, prob(s as usize));
            for (o, q) in out.iter_mut().zip(&self.q[s * self.n_actions..(s + 1) * self.n_actions]) {
                *o += p * q;
            }
        }
        out
    }

    /// The QMDP action at the belief of `env` (the lowest index among ties).
    pub fn action(&self, env: &PomdpEnv) -> usize {
        let q = self.belief_q(env.belief_support(), |s| env.belief()[s]);
        let mut best = 0;
        for (a, &v) in q.iter().enumerate() {
            if v > q[best] {
                best = a;
            }
        }
        best
    }

    /// The upper bound `max_a Σ_s b₀(s) Q(s, a)` at the model's start distribution.
    pub fn start_bound(&self, model: &PomdpModel) -> f64 {
        let start = model.tables().start();
        let support: Vec<u32> = (0..start.len() as u32).filter(|&s| start[s as usize] > 0.0).collect();
        self.belief_q(&support, |s| start[s]).into_iter().fold(f64::NEG_INFINITY, f64::max)
    }
}

/// The discounted return of each of `episodes` episodes of the QMDP policy in [`PomdpEnv`]
/// (the exact belief, truncation after `horizon` steps), episode `i` seeded with `seed + i`.
pub fn qmdp_returns(
    model: &Arc<PomdpModel>,
    qmdp: &Qmdp,
    horizon: u32,
    episodes: u64,
    seed: u64,
) -> Result<Vec<f64>, PomdpEnvError> {
    let mut env = PomdpEnv::new(Arc::clone(model), horizon)?;
    let mut returns = Vec::with_capacity(episodes as usize);
    for i in 0..episodes {
        env.reset(Some(seed.wrapping_add(i)))?;
        loop {
            let step = env.step(qmdp.action(&env))?;
            if step.terminated || step.truncated {
                break;
            }
        }
        returns.push(env.discounted_return());
    }
    Ok(returns)
}
