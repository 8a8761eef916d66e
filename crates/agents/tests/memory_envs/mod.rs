//! Environments with known answers for the history agents (DRQN, asymmetric A2C), each with
//! privileged features for an asymmetric critic:
//! - [`CueRecall`]: a cue is shown at step 0, then blanks, then a query; the action taken at
//!   the query earns 1 if it names the cue. Only memory helps: a policy that sees the query
//!   step alone is at chance, `1 / n_cues`.
//! - [`Endless`]: reward 1 on every step, the observation a constant; the episode ends after
//!   `len` steps either by truncation (the right value is `1 / (1 − γ)` everywhere) or by
//!   termination (the value of step `t` is `(1 − γ^(len − t)) / (1 − γ)`).

#![allow(dead_code)]

use rl_core::{Env, EnvSpec, Observation, Privileged, Step, seed};

/// A feature row.
#[derive(Clone, Debug, PartialEq)]
pub struct Row(pub Vec<f32>);

impl Observation for Row {
    fn write_features(&self, out: &mut [f32]) {
        out.copy_from_slice(&self.0);
    }
}

/// Errors of these environments.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum MemError {
    #[error("action {0} is out of range")]
    BadAction(usize),
    #[error("the episode is over")]
    Over,
}

/// Cue at step 0 (one of `n_cues`, drawn from the reset seed), `delay` blank steps, then the
/// query; the episode terminates on the action taken at the query (reward 1 if it is the
/// cue). Observation: `[cue one-hot (step 0 only), query flag]`. Privileged: the cue one-hot
/// and the query flag (what a state critic needs to value the query step exactly).
#[derive(Clone, Debug)]
pub struct CueRecall {
    pub n_cues: usize,
    pub delay: usize,
    cue: usize,
    t: usize,
    done: bool,
    rng: rand_pcg::Pcg64,
}

impl CueRecall {
    pub fn new(n_cues: usize, delay: usize) -> Self {
        Self { n_cues, delay, cue: 0, t: 0, done: true, rng: seed::rng_from_seed(0) }
    }

    fn obs(&self) -> Row {
        let mut v = vec![0.0; self.n_cues + 1];
        if self.t == 0 {
            v[self.cue] = 1.0;
        }
        if self.t == self.delay + 1 {
            v[self.n_cues] = 1.0;
        }
        Row(v)
    }
}

impl Env for CueRecall {
    type Obs = Row;
    type Error = MemError;

    fn spec(&self) -> EnvSpec {
        EnvSpec { obs_dim: self.n_cues + 1, n_actions: self.n_cues, max_steps: self.delay + 2 }
    }

    fn reset(&mut self, s: Option<u64>) -> Result<Row, MemError> {
        if let Some(s) = s {
            self.rng = seed::rng_from_seed(s);
        }
        self.cue = seed::below(&mut self.rng, self.n_cues as u64) as usize;
        self.t = 0;
        self.done = false;
        Ok(self.obs())
    }

    fn step(&mut self, action: usize) -> Result<Step<Row>, MemError> {
        if self.done {
            return Err(MemError::Over);
        }
        if action >= self.n_cues {
            return Err(MemError::BadAction(action));
        }
        let query = self.t == self.delay + 1;
        self.t += 1;
        self.done = query;
        let reward = if query && action == self.cue { 1.0 } else { 0.0 };
        Ok(Step { obs: self.obs(), reward, terminated: query, truncated: false })
    }
}

impl Privileged for CueRecall {
    fn privileged_dim(&self) -> usize {
        self.n_cues + 1
    }

    fn write_privileged(&self, out: &mut [f32]) {
        out.fill(0.0);
        out[self.cue] = 1.0;
        out[self.n_cues] = f32::from(u8::from(self.t == self.delay + 1));
    }
}

/// Reward 1 on every step of `len`, a constant observation, two actions that change
/// nothing; the last step truncates (`terminates == false`) or terminates.
#[derive(Clone, Debug)]
pub struct Endless {
    pub len: usize,
    pub terminates: bool,
    t: usize,
    done: bool,
}

impl Endless {
    pub fn new(len: usize, terminates: bool) -> Self {
        Self { len, terminates, t: 0, done: true }
    }
}

impl Env for Endless {
    type Obs = Row;
    type Error = MemError;

    fn spec(&self) -> EnvSpec {
        EnvSpec { obs_dim: 1, n_actions: 2, max_steps: self.len }
    }

    fn reset(&mut self, _seed: Option<u64>) -> Result<Row, MemError> {
        self.t = 0;
        self.done = false;
        Ok(Row(vec![1.0]))
    }

    fn step(&mut self, action: usize) -> Result<Step<Row>, MemError> {
        if self.done {
            return Err(MemError::Over);
        }
        if action >= 2 {
            return Err(MemError::BadAction(action));
        }
        self.t += 1;
        let end = self.t >= self.len;
        self.done = end;
        Ok(Step {
            obs: Row(vec![1.0]),
            reward: 1.0,
            terminated: end && self.terminates,
            truncated: end && !self.terminates,
        })
    }
}

impl Privileged for Endless {
    fn privileged_dim(&self) -> usize {
        1
    }

    fn write_privileged(&self, out: &mut [f32]) {
        out[0] = 1.0;
    }
}
