//! [`EpisodeEnvs`]: environments whose every episode has its own derived seed, so that the
//! state of a run can be checkpointed as `(episode index, actions so far)` per environment and
//! restored exactly by replaying, for any deterministic [`rl_core::Env`].
//!
//! `rl_core::VecEnv` continues each environment's episode stream with `reset(None)`, whose
//! position lives inside the environment where a generic trainer cannot save it. Here episode
//! `k` of environment `i` always starts from `reset(Some(seed::derive(base, &[i, k])))`: a
//! snapshot is a few integers and at most `max_steps` actions per environment, and restoring
//! replays them. This is what makes an A3C run with one worker resume bit for bit.

use rl_core::{Env, Step, seed};

use crate::error::{AgentsError, Result};

/// What one step of one environment gave.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeStep<O> {
    /// The reward of the transition.
    pub reward: f32,
    /// The episode reached a terminal state (and the environment was reset).
    pub terminated: bool,
    /// The episode hit its time limit (and the environment was reset).
    pub truncated: bool,
    /// The last observation of the episode, when it ended on this step.
    pub final_obs: Option<O>,
    /// The episode's return and length, when it ended on this step.
    pub finished: Option<(f32, u32)>,
}

#[derive(Debug)]
struct Slot<E: Env> {
    env: E,
    obs: E::Obs,
    episode: u64,
    actions: Vec<u32>,
    ret: f32,
}

/// The position of one environment: which episode it is in and what it did in it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SlotSnapshot {
    /// The episode index (the `k` of the episode seed).
    pub episode: u64,
    /// The actions taken so far in that episode.
    pub actions: Vec<u32>,
}

/// N environments with per-episode seeds and automatic reset.
#[derive(Debug)]
pub struct EpisodeEnvs<E: Env> {
    base: u64,
    slots: Vec<Slot<E>>,
}

impl<E: Env> EpisodeEnvs<E> {
    /// Builds `n` environments with `make` and starts episode 0 of each; episode seeds are
    /// derived from `base`.
    pub fn new(n: usize, base: u64, make: &dyn Fn() -> E) -> Result<Self> {
        let mut slots = Vec::with_capacity(n);
        for i in 0..n {
            let mut env = make();
            let obs = env.reset(Some(Self::episode_seed(base, i, 0))).map_err(AgentsError::env)?;
            slots.push(Slot { env, obs, episode: 0, actions: Vec::new(), ret: 0.0 });
        }
        Ok(Self { base, slots })
    }

    /// The seed of episode `episode` of environment `index`.
    pub fn episode_seed(base: u64, index: usize, episode: u64) -> u64 {
        seed::derive(base, &[index as u64, episode])
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Environment `i` (for privileged features of its current state).
    pub fn env(&self, i: usize) -> &E {
        &self.slots[i].env
    }

    /// The current observation of environment `i`.
    pub fn obs(&self, i: usize) -> &E::Obs {
        &self.slots[i].obs
    }

    /// Steps environment `i`. `after_step(env, step)` sees the state the step reached before
    /// an automatic reset (the final state of an episode included), so that the caller can
    /// write the features a truncation bootstrap needs.
    pub fn step(
        &mut self,
        i: usize,
        action: usize,
        after_step: impl FnOnce(&E, &Step<E::Obs>),
    ) -> Result<EpisodeStep<E::Obs>> {
        let base = self.base;
        let slot = &mut self.slots[i];
        let step = slot.env.step(action).map_err(AgentsError::env)?;
        after_step(&slot.env, &step);
        slot.actions.push(action as u32);
        slot.ret += step.reward;
        let mut out = EpisodeStep {
            reward: step.reward,
            terminated: step.terminated,
            truncated: step.truncated,
            final_obs: None,
            finished: None,
        };
        if step.done() {
            out.finished = Some((slot.ret, slot.actions.len() as u32));
            out.final_obs = Some(step.obs);
            slot.episode += 1;
            slot.actions.clear();
            slot.ret = 0.0;
            slot.obs =
                slot.env.reset(Some(Self::episode_seed(base, i, slot.episode))).map_err(AgentsError::env)?;
        } else {
            slot.obs = step.obs;
        }
        Ok(out)
    }

    /// Where every environment is.
    pub fn snapshot(&self) -> Vec<SlotSnapshot> {
        self.slots.iter().map(|s| SlotSnapshot { episode: s.episode, actions: s.actions.clone() }).collect()
    }

    /// Puts every environment back where `snapshot` says, by resetting to the episode's seed
    /// and replaying its actions. Refuses a snapshot of another size, or one whose replay
    /// ends the episode (it was not taken from this kind of environment).
    pub fn restore(&mut self, snapshot: &[SlotSnapshot]) -> Result<()> {
        if snapshot.len() != self.slots.len() {
            return Err(AgentsError::IncompatibleCheckpoint {
                what: format!("{} environments saved, {} here", snapshot.len(), self.slots.len()),
            });
        }
        for (i, (slot, snap)) in self.slots.iter_mut().zip(snapshot).enumerate() {
            let seed = Self::episode_seed(self.base, i, snap.episode);
            slot.obs = slot.env.reset(Some(seed)).map_err(AgentsError::env)?;
            slot.ret = 0.0;
            for (t, &a) in snap.actions.iter().enumerate() {
                let step = slot.env.step(a as usize).map_err(AgentsError::env)?;
                if step.done() {
                    return Err(AgentsError::IncompatibleCheckpoint {
                        what: format!(
                            "replaying environment {i}, episode {}: the episode ended at step {}",
                            snap.episode,
                            t + 1
                        ),
                    });
                }
                slot.ret += step.reward;
                slot.obs = step.obs;
            }
            slot.episode = snap.episode;
            slot.actions.clone_from(&snap.actions);
        }
        Ok(())
    }
}

/// Encodes snapshots as one flat list of `f32` (a checkpoint tensor): per environment the
/// number of actions, then the actions. Episode indices go to integer counters instead,
/// because they may exceed `f32`'s exact range.
pub fn encode_actions(snapshot: &[SlotSnapshot]) -> Vec<f32> {
    let mut out = Vec::new();
    for s in snapshot {
        out.push(s.actions.len() as f32);
        out.extend(s.actions.iter().map(|&a| a as f32));
    }
    out
}

/// The inverse of [`encode_actions`]; `episodes` are the episode indices, in order.
pub fn decode_actions(values: &[f32], episodes: &[u64]) -> Result<Vec<SlotSnapshot>> {
    let bad = |what: String| AgentsError::IncompatibleCheckpoint { what };
    let as_int = |v: f32| -> Result<u32> {
        if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v < 16_777_216.0 {
            Ok(v as u32)
        } else {
            Err(bad(format!("{v} is not a valid action or count")))
        }
    };
    let mut out = Vec::with_capacity(episodes.len());
    let mut pos = 0usize;
    for &episode in episodes {
        let n = as_int(*values.get(pos).ok_or_else(|| bad("action list is truncated".into()))?)? as usize;
        pos += 1;
        let acts = values.get(pos..pos + n).ok_or_else(|| bad("action list is truncated".into()))?;
        out.push(SlotSnapshot { episode, actions: acts.iter().map(|&v| as_int(v)).collect::<Result<_>>()? });
        pos += n;
    }
    if pos != values.len() {
        return Err(bad(format!("action list has {} values, {pos} were read", values.len())));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_lists_round_trip_and_refuse_garbage() {
        let snaps = vec![
            SlotSnapshot { episode: 3, actions: vec![0, 2, 1] },
            SlotSnapshot { episode: u64::MAX, actions: vec![] },
        ];
        let enc = encode_actions(&snaps);
        assert_eq!(decode_actions(&enc, &[3, u64::MAX]).unwrap(), snaps);
        assert!(decode_actions(&enc[..3], &[3, u64::MAX]).is_err());
        assert!(decode_actions(&[1.0, 0.5], &[0]).is_err());
        assert!(decode_actions(&[f32::NAN], &[0]).is_err());
        assert!(decode_actions(&[0.0, 7.0], &[0]).is_err());
    }
}
