//! Tiny environments with known answers, for the algorithm tests: a corridor whose optimal
//! policy and values are known in closed form, and an endless reward stream that only a
//! correct truncation bootstrap values right.

#![allow(dead_code)]

use rl_core::{Env, EnvSpec, Observation, Step, seed};

/// A one-hot position (or any small feature row).
#[derive(Clone, Debug, PartialEq)]
pub struct OneHot(pub Vec<f32>);

impl Observation for OneHot {
    fn write_features(&self, out: &mut [f32]) {
        out.copy_from_slice(&self.0);
    }
}

/// Errors of the tiny environments.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum TinyError {
    #[error("action {0} is out of range")]
    BadAction(usize),
    #[error("the episode is over")]
    Over,
}

/// Cells `0..len`; the episode starts at a random cell of `0..len - 1` (drawn from the reset
/// seed), actions are `0` left, `1` stay, `2` right; reaching cell `len - 1` gives reward 1
/// and terminates; `max_steps` truncates. The optimal policy is "always right"; from cell
/// `c` it needs `len - 1 - c` steps and `V*(c) = γ^(len - 2 - c)`.
#[derive(Clone, Debug)]
pub struct Corridor {
    pub len: usize,
    pub max_steps: usize,
    pos: usize,
    t: usize,
    done: bool,
    rng: rand_pcg::Pcg64,
}

impl Corridor {
    pub fn new(len: usize, max_steps: usize) -> Self {
        Self { len, max_steps, pos: 0, t: 0, done: true, rng: seed::rng_from_seed(0) }
    }

    pub fn obs_at(&self, pos: usize) -> OneHot {
        let mut v = vec![0.0; self.len];
        v[pos] = 1.0;
        OneHot(v)
    }

    pub fn pos(&self) -> usize {
        self.pos
    }
}

impl Env for Corridor {
    type Obs = OneHot;
    type Error = TinyError;

    fn spec(&self) -> EnvSpec {
        EnvSpec { obs_dim: self.len, n_actions: 3, max_steps: self.max_steps }
    }

    fn reset(&mut self, s: Option<u64>) -> Result<OneHot, TinyError> {
        if let Some(s) = s {
            self.rng = seed::rng_from_seed(s);
        }
        self.pos = seed::below(&mut self.rng, (self.len - 1) as u64) as usize;
        self.t = 0;
        self.done = false;
        Ok(self.obs_at(self.pos))
    }

    fn step(&mut self, action: usize) -> Result<Step<OneHot>, TinyError> {
        if self.done {
            return Err(TinyError::Over);
        }
        match action {
            0 => self.pos = self.pos.saturating_sub(1),
            1 => {}
            2 => self.pos += 1,
            a => return Err(TinyError::BadAction(a)),
        }
        self.t += 1;
        let terminated = self.pos == self.len - 1;
        let truncated = !terminated && self.t >= self.max_steps;
        self.done = terminated || truncated;
        Ok(Step {
            obs: self.obs_at(self.pos),
            reward: f32::from(u8::from(terminated)),
            terminated,
            truncated,
        })
    }
}

/// Reward 1 on every step, never a terminal state, truncated after `max_steps`; the
/// observation is a constant. With a correct truncation bootstrap `V = 1 / (1 − γ)`; if the
/// time limit were treated as termination, the value of the (time-blind) observation would be
/// the average over the episode of `(1 − γ^(max_steps − t)) / (1 − γ)`, far lower.
#[derive(Clone, Debug)]
pub struct EndlessReward {
    pub max_steps: usize,
    t: usize,
    done: bool,
}

impl EndlessReward {
    pub fn new(max_steps: usize) -> Self {
        Self { max_steps, t: 0, done: true }
    }
}

impl Env for EndlessReward {
    type Obs = OneHot;
    type Error = TinyError;

    fn spec(&self) -> EnvSpec {
        EnvSpec { obs_dim: 1, n_actions: 2, max_steps: self.max_steps }
    }

    fn reset(&mut self, _seed: Option<u64>) -> Result<OneHot, TinyError> {
        self.t = 0;
        self.done = false;
        Ok(OneHot(vec![1.0]))
    }

    fn step(&mut self, action: usize) -> Result<Step<OneHot>, TinyError> {
        if self.done {
            return Err(TinyError::Over);
        }
        if action >= 2 {
            return Err(TinyError::BadAction(action));
        }
        self.t += 1;
        let truncated = self.t >= self.max_steps;
        self.done = truncated;
        Ok(Step { obs: OneHot(vec![1.0]), reward: 1.0, terminated: false, truncated })
    }
}
