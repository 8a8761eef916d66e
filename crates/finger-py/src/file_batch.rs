//! [`FileBatch`]: N episodes of a `.pomdp` model (`pomdp_env::PomdpEnv`), with their exact
//! beliefs, stepped in one call into caller-owned flat buffers: the engine of
//! `PomdpFileEnv` (a batch of one without automatic reset) and `PomdpFileVectorEnv`.
//!
//! The observation is one integer per environment: the index of the last observation, or
//! `n_observations` before the first action (the format emits an observation only after an
//! action). Nothing here knows about Python.

use std::sync::Arc;

use pomdp_env::{PomdpEnv, PomdpEnvError, PomdpModel};
use rl_core::Env;

use crate::batch::MAX_ENVS;

/// Errors of [`FileBatch`]. Every one but [`FileBatchError::Env`] is found before anything
/// changes, so a refused call leaves every episode as it was.
#[derive(Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FileBatchError {
    /// An action outside the model.
    #[error("environment {index}: action {action} is out of range: the model has actions 0..{count}")]
    InvalidAction {
        /// The environment.
        index: usize,
        /// The action.
        action: i64,
        /// How many actions the model has.
        count: usize,
    },
    /// A step of an episode that is over, in a batch without automatic reset.
    #[error(
        "environment {index}: the episode is over (after {steps} steps): call reset before stepping again"
    )]
    EpisodeOver {
        /// The environment.
        index: usize,
        /// Steps taken in the episode that ended.
        steps: u32,
    },
    /// A buffer of the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    Length {
        /// Which buffer.
        what: &'static str,
        /// The length it must have.
        expected: usize,
        /// Its length.
        got: usize,
    },
    /// An environment index outside the batch.
    #[error("environment {index} is out of range: the batch holds {len}")]
    Index {
        /// The index.
        index: usize,
        /// The batch's size.
        len: usize,
    },
    /// A batch of no environment, or of more than [`MAX_ENVS`].
    #[error("a batch holds 1 to {MAX_ENVS} environments, not {0}")]
    Size(usize),
    /// The model or the environment refused (a horizon of 0; an underflowing belief).
    #[error("{0}")]
    Env(#[from] PomdpEnvError),
}

/// The output buffers of one call: `N` values each, `N × n_states` for `belief` (empty when
/// no belief is tracked).
#[derive(Debug)]
pub struct FileOutputs<'a> {
    /// The observation index of each environment.
    pub obs: &'a mut [i64],
    /// The belief of each environment, row-major.
    pub belief: &'a mut [f32],
    /// The step's reward.
    pub reward: &'a mut [f64],
    /// The episode reached a terminal state.
    pub terminated: &'a mut [bool],
    /// The episode hit the horizon.
    pub truncated: &'a mut [bool],
    /// The true state (privileged).
    pub state: &'a mut [i64],
}

/// N environments over one model.
#[derive(Clone, Debug)]
pub struct FileBatch {
    envs: Vec<PomdpEnv>,
    ended: Vec<bool>,
    belief: bool,
    autoreset: bool,
}

impl FileBatch {
    /// `n` environments over `model`, episodes truncated after `horizon` steps; each must be
    /// reset before its first step. With `belief`, [`FileOutputs::belief`] holds each
    /// environment's exact belief.
    pub fn new(
        model: Arc<PomdpModel>,
        n: usize,
        horizon: u32,
        belief: bool,
        autoreset: bool,
    ) -> Result<FileBatch, FileBatchError> {
        if n == 0 || n > MAX_ENVS {
            return Err(FileBatchError::Size(n));
        }
        let env = PomdpEnv::new(model, horizon)?;
        Ok(FileBatch { envs: vec![env; n], ended: vec![true; n], belief, autoreset })
    }

    /// Environments in the batch.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether the batch is empty (never: a batch holds at least one).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The model.
    pub fn model(&self) -> &PomdpModel {
        self.envs[0].model()
    }

    /// Values per environment in the belief buffer.
    pub fn belief_dim(&self) -> usize {
        if self.belief { self.model().n_states() } else { 0 }
    }

    /// Environment `index`.
    pub fn env(&self, index: usize) -> Result<&PomdpEnv, FileBatchError> {
        self.envs.get(index).ok_or(FileBatchError::Index { index, len: self.len() })
    }

    fn check(&self, out: &FileOutputs<'_>) -> Result<(), FileBatchError> {
        let n = self.len();
        for (what, got) in [
            ("obs", out.obs.len()),
            ("reward", out.reward.len()),
            ("terminated", out.terminated.len()),
            ("truncated", out.truncated.len()),
            ("state", out.state.len()),
        ] {
            if got != n {
                return Err(FileBatchError::Length { what, expected: n, got });
            }
        }
        let want = n * self.belief_dim();
        if out.belief.len() != want {
            return Err(FileBatchError::Length { what: "belief", expected: want, got: out.belief.len() });
        }
        Ok(())
    }

    /// Starts a new episode in environment `index` (reseeding it when `seed` is given) and
    /// writes its row of every output.
    pub fn reset(
        &mut self,
        index: usize,
        seed: Option<u64>,
        out: &mut FileOutputs<'_>,
    ) -> Result<(), FileBatchError> {
        self.env(index)?;
        self.check(out)?;
        self.envs[index].reset(seed)?;
        self.ended[index] = false;
        self.write_fresh(index, out);
        Ok(())
    }

    /// Steps every environment with its action. An environment whose episode ended on the
    /// previous call starts its next episode instead when the batch resets automatically
    /// (its action is ignored and its reward is 0: Gymnasium's next-step autoreset).
    pub fn step(&mut self, actions: &[i64], out: &mut FileOutputs<'_>) -> Result<(), FileBatchError> {
        let n = self.len();
        if actions.len() != n {
            return Err(FileBatchError::Length { what: "actions", expected: n, got: actions.len() });
        }
        self.check(out)?;
        let count = self.model().n_actions();
        for (index, &action) in actions.iter().enumerate() {
            if usize::try_from(action).ok().is_none_or(|a| a >= count) {
                return Err(FileBatchError::InvalidAction { index, action, count });
            }
            if self.ended[index] && !self.autoreset {
                return Err(FileBatchError::EpisodeOver { index, steps: self.envs[index].steps() });
            }
        }
        for (index, &action) in actions.iter().enumerate() {
            if self.ended[index] {
                self.envs[index].reset(None)?;
                self.ended[index] = false;
                self.write_fresh(index, out);
                continue;
            }
            // In range: checked above.
            let step = self.envs[index].step(action as usize)?;
            self.ended[index] = step.done();
            out.obs[index] = i64::from(step.obs.0.unwrap_or(0));
            out.reward[index] = f64::from(step.reward);
            out.terminated[index] = step.terminated;
            out.truncated[index] = step.truncated;
            self.write_state(index, out);
        }
        Ok(())
    }

    fn write_fresh(&self, index: usize, out: &mut FileOutputs<'_>) {
        out.obs[index] = self.model().n_observations() as i64;
        out.reward[index] = 0.0;
        out.terminated[index] = false;
        out.truncated[index] = false;
        self.write_state(index, out);
    }

    fn write_state(&self, index: usize, out: &mut FileOutputs<'_>) {
        let env = &self.envs[index];
        out.state[index] = env.state() as i64;
        let d = self.belief_dim();
        if d > 0 {
            env.write_belief(&mut out.belief[d * index..d * (index + 1)]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CHAIN: &str = "discount: 0.9\nvalues: reward\nstates: 2\nactions: go stay\nobservations: 2\n\
        start: 1.0 0.0\nT: go : 0 : 0 0.5\nT: go : 0 : 1 0.5\nT: go : 1 : 1 1.0\nT: stay identity\n\
        O: * : 0 : 0 1.0\nO: * : 1 : 1 1.0\nR: go : 0 : 1 : * 2.0\nR: stay : 0 : * : * -1.0\n";

    struct Buffers {
        obs: Vec<i64>,
        belief: Vec<f32>,
        reward: Vec<f64>,
        terminated: Vec<bool>,
        truncated: Vec<bool>,
        state: Vec<i64>,
    }

    impl Buffers {
        fn new(n: usize, d: usize) -> Buffers {
            Buffers {
                obs: vec![-1; n],
                belief: vec![f32::NAN; n * d],
                reward: vec![f64::NAN; n],
                terminated: vec![true; n],
                truncated: vec![true; n],
                state: vec![-1; n],
            }
        }
        fn out(&mut self) -> FileOutputs<'_> {
            FileOutputs {
                obs: &mut self.obs,
                belief: &mut self.belief,
                reward: &mut self.reward,
                terminated: &mut self.terminated,
                truncated: &mut self.truncated,
                state: &mut self.state,
            }
        }
    }

    fn model() -> Arc<PomdpModel> {
        Arc::new(PomdpModel::parse(CHAIN).unwrap())
    }

    #[test]
    fn a_batch_plays_the_episodes_of_single_environments() {
        let mut batch = FileBatch::new(model(), 3, 4, true, true).unwrap();
        let mut b = Buffers::new(3, 2);
        let mut singles: Vec<PomdpEnv> = (0..3).map(|_| PomdpEnv::new(model(), 4).unwrap()).collect();
        for (i, env) in singles.iter_mut().enumerate() {
            batch.reset(i, Some(10 + i as u64), &mut b.out()).unwrap();
            env.reset(Some(10 + i as u64)).unwrap();
            assert_eq!(b.obs[i], 2, "no observation yet");
        }
        assert_eq!(b.belief, [1.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
        let mut ended = [false; 3];
        for _ in 0..12 {
            batch.step(&[0, 0, 0], &mut b.out()).unwrap();
            for (i, env) in singles.iter_mut().enumerate() {
                if ended[i] {
                    env.reset(None).unwrap();
                    ended[i] = false;
                    assert_eq!((b.obs[i], b.reward[i]), (2, 0.0));
                    continue;
                }
                let step = env.step(0).unwrap();
                assert_eq!(b.obs[i], i64::from(step.obs.0.unwrap()));
                assert_eq!(b.reward[i], f64::from(step.reward));
                assert_eq!((b.terminated[i], b.truncated[i]), (step.terminated, step.truncated));
                assert_eq!(b.state[i], env.state() as i64);
                ended[i] = step.done();
            }
        }
    }

    #[test]
    fn bad_calls_are_refused_before_anything_changes() {
        let mut batch = FileBatch::new(model(), 2, 4, false, false).unwrap();
        let mut b = Buffers::new(2, 0);
        assert_eq!(
            batch.step(&[0, 0], &mut b.out()),
            Err(FileBatchError::EpisodeOver { index: 0, steps: 0 })
        );
        batch.reset(0, Some(1), &mut b.out()).unwrap();
        batch.reset(1, Some(2), &mut b.out()).unwrap();
        assert_eq!(
            batch.step(&[0, 2], &mut b.out()),
            Err(FileBatchError::InvalidAction { index: 1, action: 2, count: 2 })
        );
        assert_eq!(
            batch.step(&[-1, 0], &mut b.out()),
            Err(FileBatchError::InvalidAction { index: 0, action: -1, count: 2 })
        );
        assert_eq!(batch.env(0).unwrap().steps(), 0, "a refused call steps nothing");
        assert_eq!(batch.reset(2, None, &mut b.out()), Err(FileBatchError::Index { index: 2, len: 2 }));
        let mut short = Buffers::new(1, 0);
        assert!(matches!(
            batch.step(&[0, 0], &mut short.out()),
            Err(FileBatchError::Length { what: "obs", .. })
        ));
        assert_eq!(FileBatch::new(model(), 0, 4, false, false).unwrap_err(), FileBatchError::Size(0));
    }
}
