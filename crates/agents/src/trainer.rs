//! The interface every algorithm of the workspace implements, so that the command line that
//! trains, evaluates, checkpoints and resumes is written once ([`Trainer`]), and the pieces
//! an algorithm needs to read its inputs from any [`rl_core::Env`] ([`Features`]).
//!
//! Conventions every implementation keeps:
//! - [`Trainer::train_until`] runs until the environment steps consumed by training (all
//!   workers, all rollouts) reach a target, then returns with every worker stopped: the only
//!   synchronisation point of an asynchronous algorithm is this return, where the caller
//!   evaluates and checkpoints;
//! - [`Trainer::evaluate`] plays episode `i` from `reset(Some(eval_episode_seed(seed, i)))`
//!   and samples its actions from `seed::rng(seed, &[streams::ACT, i])`, so the result of an
//!   evaluation depends on the parameters and the seed only, not on batching or threads, and
//!   other code can replay the same start states (a scripted baseline on the same episodes);
//! - [`Trainer::checkpoint`] after `train_until` returned captures everything the next
//!   `train_until` reads, so that [`Trainer::restore`] into a freshly built trainer continues
//!   the same run (bit for bit where the algorithm is deterministic, e.g. one A3C worker).

use rand_pcg::Pcg64;
use rl_core::{Env, Observation, Privileged, seed};
use serde::{Deserialize, Serialize};

use crate::checkpoint::Checkpoint;
use crate::error::{AgentsError, Result};
use crate::profile::PhaseTimes;

/// Builds one environment; a trainer calls it once per environment it runs.
pub type EnvFactory<E> = Box<dyn Fn() -> E + Send + Sync>;

/// What a network reads from an environment: the features of its current state.
///
/// The caller picks the source (the observation, the privileged state, a compact belief), so
/// the algorithm stays generic over `E`.
pub trait Features<E: Env>: Send + Sync {
    /// Length of the feature vector for environments like `env`.
    fn dim(&self, env: &E) -> usize;
    /// Writes the features of the state `env` is in, whose observation is `obs`.
    ///
    /// # Panics
    /// May panic if `out.len() != self.dim(env)`.
    fn write(&self, env: &E, obs: &E::Obs, out: &mut [f32]);
}

/// The observation's own features ([`Observation::write_features`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct ObsFeatures;

impl<E: Env> Features<E> for ObsFeatures {
    fn dim(&self, env: &E) -> usize {
        env.spec().obs_dim
    }
    fn write(&self, _env: &E, obs: &E::Obs, out: &mut [f32]) {
        obs.write_features(out);
    }
}

/// The privileged features ([`Privileged::write_privileged`]): what a full-state expert or
/// an asymmetric critic reads.
#[derive(Clone, Copy, Debug, Default)]
pub struct PrivilegedFeatures;

impl<E: Privileged> Features<E> for PrivilegedFeatures {
    fn dim(&self, env: &E) -> usize {
        env.privileged_dim()
    }
    fn write(&self, env: &E, _obs: &E::Obs, out: &mut [f32]) {
        env.write_privileged(out);
    }
}

/// The result of [`Trainer::evaluate`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalStats {
    /// Episodes played.
    pub episodes: u64,
    /// Episodes that ended by termination with a positive return (in the Finger domain: the
    /// right bump was pushed right).
    pub successes: u64,
    /// `successes / episodes`.
    pub success_rate: f64,
    /// Episodes cut off by the time limit.
    pub truncations: u64,
    /// Mean episode length in steps.
    pub mean_length: f64,
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Mean discounted return `Σ γ^t r_t`, for a domain measured by it (its environments
    /// name `γ`: [`rl_core::Env::discount`]); `None` otherwise.
    pub mean_discounted_return: Option<f64>,
    /// The standard error of [`EvalStats::mean_discounted_return`]: the standard deviation
    /// of the episodes' discounted returns over `√episodes`; `None` without that mean or with
    /// fewer than two episodes.
    #[serde(default)]
    pub discounted_return_stderr: Option<f64>,
}

/// One trainable agent, as the command line drives it.
pub trait Trainer: Send {
    /// OS threads `train_until` keeps busy (A3C: its workers).
    fn threads(&self) -> usize;

    /// Environment steps consumed by training so far (all workers, all rollouts).
    fn env_steps(&self) -> u64;

    /// Trains until [`Trainer::env_steps`] reaches `target` (it may overshoot by less than
    /// one rollout per worker). `progress` is called on the calling thread, a few times a
    /// second, with the current step count.
    fn train_until(&mut self, target: u64, progress: &mut dyn FnMut(u64)) -> Result<()>;

    /// Plays `episodes` evaluation episodes with the current parameters (see the module docs
    /// for the seeding rule); `greedy` takes the most likely action instead of sampling.
    fn evaluate(&mut self, episodes: u64, seed: u64, greedy: bool) -> Result<EvalStats>;

    /// The names of the metrics [`Trainer::take_metrics`] returns, CleanRL-style
    /// (`losses/value`, `charts/entropy`, ...), fixed for the trainer's lifetime.
    fn metric_names(&self) -> Vec<String>;

    /// The metrics since the last call (means over the updates and episodes in between).
    fn take_metrics(&mut self) -> Vec<f64>;

    /// Everything needed to continue this run (parameters, optimiser statistics, RNG
    /// positions, environment positions, counters).
    fn checkpoint(&self) -> Result<Checkpoint>;

    /// Continues the run a [`Trainer::checkpoint`] captured; refuses one of another shape.
    fn restore(&mut self, checkpoint: &Checkpoint) -> Result<()>;

    /// The wall time `train_until` has spent so far in each [`Phase`](crate::profile::Phase) (validation episodes
    /// inside training count as `Phase::Eval`); zero where a trainer does not time itself.
    /// Not checkpointed: a restored trainer starts again from zero.
    fn phase_times(&self) -> PhaseTimes {
        PhaseTimes::default()
    }
}

/// The seed of evaluation episode `i` under evaluation seed `seed`.
pub fn eval_episode_seed(seed: u64, i: u64) -> u64 {
    seed::derive(seed, &[seed::streams::EVAL, i])
}

/// The seed a run with root seed `root` validates on (to keep its best iterate), under
/// [`Trainer::evaluate`]'s seeding rule: `derive(root, [EVAL, u64::MAX])`. An evaluation with
/// seed `s` plays `derive(s, [EVAL, i])` for its first indices `i`, which never reach
/// `u64::MAX`; the validation episodes are `derive(derive(root, [EVAL, u64::MAX]), [EVAL, k])`,
/// another path of the hash, so they are not the start states of an evaluation with the run's
/// seed (the experiments crate's evaluation seed) or any other seed.
pub fn validation_seed(root: u64) -> u64 {
    seed::derive(root, &[seed::streams::EVAL, u64::MAX])
}

/// The best network on validation so far, DAgger's and DRQN's model selection: its
/// parameters, when it was kept (in the trainer's own count: iterations, environment steps),
/// and how many validation episodes it solved.
#[derive(Clone, Debug)]
pub(crate) struct Kept<N> {
    pub(crate) net: N,
    pub(crate) at: u64,
    pub(crate) successes: u64,
}

impl<N: Clone> Kept<N> {
    /// Keeps `candidate` in `best` if it solved at least as many validation episodes as the
    /// network kept there (ties go to the newer one, trained on more data); `copy` overwrites
    /// the kept network's parameters with the candidate's, so that only the first one
    /// allocates.
    pub(crate) fn offer(
        best: &mut Option<Self>,
        candidate: &N,
        at: u64,
        successes: u64,
        copy: impl FnOnce(&mut N, &N),
    ) {
        match best {
            Some(b) if successes < b.successes => {}
            Some(b) => {
                copy(&mut b.net, candidate);
                b.at = at;
                b.successes = successes;
            }
            None => *best = Some(Kept { net: candidate.clone(), at, successes }),
        }
    }
}

/// The action stream of evaluation episode `i`.
pub fn eval_action_rng(seed: u64, i: u64) -> Pcg64 {
    seed::rng(seed, &[seed::streams::ACT, i])
}

/// The episodes in flight during [`evaluate_batched`]: row `j` of each slice is one episode.
#[derive(Debug)]
pub struct EvalBatch<'a, E: Env> {
    /// The environments.
    pub envs: &'a [E],
    /// Their current observations.
    pub obs: &'a [E::Obs],
    /// Each row's evaluation episode index (a recurrent policy keys its state on it).
    pub episode: &'a [u64],
    /// Whether each row is at the first step of its episode.
    pub first_step: &'a [bool],
    /// Each row's action stream.
    pub rngs: &'a mut [Pcg64],
}

/// Plays `episodes` evaluation episodes, `width` at a time, asking `act` for one action per
/// row of each [`EvalBatch`]; episode `i` follows the seeding rule of the module docs.
///
/// Rows of finished episodes are refilled with the next episode; once none is left they are
/// dropped, so the batch shrinks at the end. The statistics are sums of integers and of each
/// episode's own return, so they do not depend on `width` (the mean return up to the order
/// of a floating-point sum).
pub fn evaluate_batched<E: Env>(
    make_env: &dyn Fn() -> E,
    episodes: u64,
    seed: u64,
    width: usize,
    mut act: impl FnMut(&mut EvalBatch<'_, E>, &mut [usize]) -> Result<()>,
) -> Result<EvalStats> {
    let width = width.max(1).min(episodes.max(1) as usize);
    let mut envs = Vec::with_capacity(width);
    let mut obs = Vec::with_capacity(width);
    let mut ids = Vec::with_capacity(width);
    let mut first = Vec::with_capacity(width);
    let mut rngs = Vec::with_capacity(width);
    let mut returns = Vec::with_capacity(width);
    let mut lengths = Vec::with_capacity(width);
    // The discounted return of each episode and its current `γ^t`.
    let mut discounted = Vec::with_capacity(width);
    let mut next = 0u64;
    while next < episodes && envs.len() < width {
        let mut env = make_env();
        obs.push(env.reset(Some(eval_episode_seed(seed, next))).map_err(AgentsError::env)?);
        envs.push(env);
        ids.push(next);
        first.push(true);
        rngs.push(eval_action_rng(seed, next));
        returns.push(0.0f64);
        lengths.push(0u64);
        discounted.push((0.0f64, 1.0f64));
        next += 1;
    }
    let gamma = envs.first().and_then(|e| e.discount());
    let (mut successes, mut truncations, mut total_len, mut total_ret) = (0u64, 0u64, 0u64, 0.0f64);
    let (mut total_discounted, mut total_discounted_sq) = (0.0f64, 0.0f64);
    let mut actions = vec![0usize; envs.len()];
    while !envs.is_empty() {
        let rows = envs.len();
        actions.resize(rows, 0);
        act(
            &mut EvalBatch { envs: &envs, obs: &obs, episode: &ids, first_step: &first, rngs: &mut rngs },
            &mut actions[..rows],
        )?;
        let mut j = 0;
        while j < envs.len() {
            let step = envs[j].step(actions[j]).map_err(AgentsError::env)?;
            first[j] = false;
            returns[j] += f64::from(step.reward);
            lengths[j] += 1;
            if let Some(g) = gamma {
                let (sum, weight) = &mut discounted[j];
                *sum += *weight * f64::from(step.reward);
                *weight *= g;
            }
            if !step.done() {
                obs[j] = step.obs;
                j += 1;
                continue;
            }
            successes += u64::from(step.terminated && returns[j] > 0.0);
            truncations += u64::from(step.truncated);
            total_len += lengths[j];
            total_ret += returns[j];
            // An environment that shapes its step rewards knows the problem's own return.
            let d = envs[j].discounted_return().unwrap_or(discounted[j].0);
            total_discounted += d;
            total_discounted_sq += d * d;
            if next < episodes {
                obs[j] = envs[j].reset(Some(eval_episode_seed(seed, next))).map_err(AgentsError::env)?;
                ids[j] = next;
                first[j] = true;
                rngs[j] = eval_action_rng(seed, next);
                returns[j] = 0.0;
                lengths[j] = 0;
                discounted[j] = (0.0, 1.0);
                next += 1;
                j += 1;
            } else {
                envs.swap_remove(j);
                obs.swap_remove(j);
                ids.swap_remove(j);
                first.swap_remove(j);
                rngs.swap_remove(j);
                returns.swap_remove(j);
                lengths.swap_remove(j);
                discounted.swap_remove(j);
                actions.swap_remove(j);
            }
        }
    }
    let n = episodes.max(1) as f64;
    let stderr = (episodes > 1).then(|| {
        let variance = (total_discounted_sq - total_discounted * total_discounted / n) / (n - 1.0);
        (variance.max(0.0) / n).sqrt()
    });
    Ok(EvalStats {
        episodes,
        successes,
        success_rate: successes as f64 / n,
        truncations,
        mean_length: total_len as f64 / n,
        mean_return: total_ret / n,
        mean_discounted_return: gamma.map(|_| total_discounted / n),
        discounted_return_stderr: gamma.and(stderr),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One step whose reward, 0 to 3, is drawn from the reset seed; γ = 0.5.
    struct Draw {
        reward: f32,
    }

    #[derive(Clone, Debug)]
    struct Nothing;

    impl rl_core::Observation for Nothing {
        fn write_features(&self, _out: &mut [f32]) {}
    }

    impl Env for Draw {
        type Obs = Nothing;
        type Error = std::convert::Infallible;
        fn spec(&self) -> rl_core::EnvSpec {
            rl_core::EnvSpec { obs_dim: 0, n_actions: 1, max_steps: 1 }
        }
        fn reset(&mut self, seed: Option<u64>) -> Result<Nothing, Self::Error> {
            self.reward = (seed.unwrap_or(0) % 4) as f32;
            Ok(Nothing)
        }
        fn step(&mut self, _action: usize) -> Result<rl_core::Step<Nothing>, Self::Error> {
            Ok(rl_core::Step { obs: Nothing, reward: self.reward, terminated: true, truncated: false })
        }
        fn discount(&self) -> Option<f64> {
            Some(0.5)
        }
    }

    #[test]
    fn the_evaluation_reports_the_mean_discounted_return_and_its_standard_error() {
        let (episodes, seed) = (50u64, 9u64);
        let returns: Vec<f64> = (0..episodes).map(|i| (eval_episode_seed(seed, i) % 4) as f64).collect();
        let n = episodes as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let sd = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!(sd > 0.5, "the seeds draw different rewards: {returns:?}");
        for width in [1, 7, 64] {
            let e = evaluate_batched(&|| Draw { reward: 0.0 }, episodes, seed, width, |b, out| {
                assert_eq!(b.envs.len(), out.len());
                out.fill(0);
                Ok(())
            })
            .unwrap();
            assert!((e.mean_discounted_return.unwrap() - mean).abs() < 1e-12);
            assert!((e.discounted_return_stderr.unwrap() - sd / n.sqrt()).abs() < 1e-12);
        }
        let one = evaluate_batched(&|| Draw { reward: 0.0 }, 1, seed, 1, |_, out| {
            out.fill(0);
            Ok(())
        })
        .unwrap();
        assert_eq!(one.discounted_return_stderr, None, "one episode has no spread");
    }
}
