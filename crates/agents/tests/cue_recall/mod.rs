//! A task where only memory helps, with ground truth for an expert: a cue (one of `n_cues`)
//! is shown on the first step, then `delay` blank steps, then a query step where the action
//! must name the cue (reward 1 and termination if it does, termination with 0 otherwise).
//! Actions before the query do nothing. A policy without memory is at chance (`1 / n_cues`)
//! at the query; the expert reads the cue from the privileged state and is always right.

#![allow(dead_code)]

use agents::Result;
use agents::dagger::Expert;
use rl_core::{Env, EnvSpec, Observation, Privileged, Step, seed};

/// The observation: the cue one-hot on the first step (zeros after), and the query flag.
#[derive(Clone, Debug, PartialEq)]
pub struct CueObs(pub Vec<f32>);

impl Observation for CueObs {
    fn write_features(&self, out: &mut [f32]) {
        out.copy_from_slice(&self.0);
    }
}

/// Errors of [`CueRecall`].
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum CueError {
    #[error("action {0} is out of range")]
    BadAction(usize),
    #[error("the episode is over")]
    Over,
}

/// The cue-recall environment.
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

    /// The cue of the current episode (ground truth).
    pub fn cue(&self) -> usize {
        self.cue
    }

    /// Whether the current step is the query.
    pub fn is_query(&self) -> bool {
        self.t == self.delay + 1
    }

    fn obs(&self) -> CueObs {
        let mut v = vec![0.0; self.n_cues + 1];
        if self.t == 0 {
            v[self.cue] = 1.0;
        }
        if self.is_query() {
            v[self.n_cues] = 1.0;
        }
        CueObs(v)
    }
}

impl Env for CueRecall {
    type Obs = CueObs;
    type Error = CueError;

    fn spec(&self) -> EnvSpec {
        EnvSpec { obs_dim: self.n_cues + 1, n_actions: self.n_cues, max_steps: self.delay + 2 }
    }

    fn reset(&mut self, s: Option<u64>) -> Result<CueObs, CueError> {
        if let Some(s) = s {
            self.rng = seed::rng_from_seed(s);
        }
        self.cue = seed::below(&mut self.rng, self.n_cues as u64) as usize;
        self.t = 0;
        self.done = false;
        Ok(self.obs())
    }

    fn step(&mut self, action: usize) -> Result<Step<CueObs>, CueError> {
        if self.done {
            return Err(CueError::Over);
        }
        if action >= self.n_cues {
            return Err(CueError::BadAction(action));
        }
        let query = self.is_query();
        self.t += 1;
        let reward = f32::from(u8::from(query && action == self.cue));
        self.done = query;
        Ok(Step { obs: self.obs(), reward, terminated: query, truncated: false })
    }
}

impl Privileged for CueRecall {
    fn privileged_dim(&self) -> usize {
        self.n_cues + 1
    }

    /// `[cue one-hot, query flag]`: the cue at every step, which the observation shows once.
    fn write_privileged(&self, out: &mut [f32]) {
        out.fill(0.0);
        out[self.cue] = 1.0;
        out[self.n_cues] = f32::from(u8::from(self.is_query()));
    }
}

/// The expert's rule on the privileged features: the cue at the query, action 0 before.
pub fn expert_action(privileged: &[f32]) -> usize {
    let n_cues = privileged.len() - 1;
    if privileged[n_cues] == 1.0 {
        privileged[..n_cues].iter().position(|&v| v == 1.0).unwrap_or(0)
    } else {
        0
    }
}

/// The expert, reading only [`Privileged::write_privileged`]; it records every privileged
/// vector it was asked about, in order.
#[derive(Debug, Default)]
pub struct CueExpert {
    pub queries: Vec<Vec<f32>>,
    pub record: bool,
    /// If set, the probability its distribution gives its action (the rest is spread evenly
    /// over the other cues); unset, the distribution is one-hot (the trait's default).
    pub confidence: Option<f32>,
}

impl Expert<CueRecall> for CueExpert {
    fn label(&mut self, states: &[(&CueRecall, &CueObs)], out: &mut [usize]) -> Result<()> {
        for ((env, _), o) in states.iter().zip(out.iter_mut()) {
            let mut p = vec![0.0; env.privileged_dim()];
            env.write_privileged(&mut p);
            *o = expert_action(&p);
            if self.record {
                self.queries.push(p);
            }
        }
        Ok(())
    }

    fn label_distribution(
        &mut self,
        states: &[(&CueRecall, &CueObs)],
        out: &mut [usize],
        n_actions: usize,
        probs: &mut [f32],
    ) -> Result<()> {
        self.label(states, out)?;
        let Some(c) = self.confidence else {
            // The default: one-hot on the label.
            probs.fill(0.0);
            for (row, &a) in probs.chunks_exact_mut(n_actions).zip(out.iter()) {
                row[a] = 1.0;
            }
            return Ok(());
        };
        for (row, &a) in probs.chunks_exact_mut(n_actions).zip(out.iter()) {
            row.fill((1.0 - c) / (n_actions - 1) as f32);
            row[a] = c;
        }
        Ok(())
    }
}

#[test]
fn the_cue_recall_env_keeps_the_env_contract() {
    rl_core::check_env(&mut CueRecall::new(4, 5), 10).unwrap();
}
