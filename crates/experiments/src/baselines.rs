//! The reinforcement-learning baselines of Fig. 2 that act on observation-action histories:
//! - `drqn`: DRQN on the Finger observations only ([`FingerEnv`]);
//! - `asym-a2c-belief`: asymmetric A2C whose critic reads the exact belief ([`BeliefEnv`],
//!   compact by default like the POMDP expert's input);
//! - `asym-a2c-state`: the same with a critic on the true state ([`FingerEnv`]'s privileged
//!   features);
//! - `asym-a2c-history-state`: the unbiased history-state critic `V(h, s)` of Baisero & Amato
//!   (2022), not in the paper.
//!
//! Each agent fixes what defines it (the critic, the environment); its config file may tune
//! everything else. A config that names another critic is refused rather than silently
//! changed. Each agent's defaults are its validated recipe, what `configs/full/<agent>.json`
//! spells out (a test keeps the two equal).

use agents::Trainer;
use agents::actor_critic::ActorCriticConfig;
use agents::asym_a2c::{self, AsymA2c, AsymA2cConfig, CriticKind};
use agents::drqn::{Drqn, DrqnConfig};
use agents::history::step_width;
use agents::history_policy::Choice;
use agents::trainer::PrivilegedFeatures;
use anyhow::{Result, ensure};
use belief::BeliefEnv;
use finger_sim::{FingerEnv, N_ACTIONS, OBS_DIM};
use serde::{Deserialize, Serialize};

use crate::contract::{AgentConfig, Entry, ExpertRun, PolicySpec, Row, RunConfig};
use crate::features::{BeliefFeatures, BeliefInput, BeliefScale, ObsEncoding};
use crate::finger::FINGER;

/// The config of `drqn`. The defaults are the recipe of `configs/full/drqn.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DrqnAgentConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// DRQN's hyperparameters.
    pub drqn: DrqnConfig,
}

impl Default for DrqnAgentConfig {
    fn default() -> Self {
        Self {
            // 2 M steps: every seed of the committed 5-seed measurement reached its plateau
            // by 1.5 M (`docs/results/results.md`, "Fig. 2").
            run: RunConfig {
                env_steps: 2_000_000,
                eval_every: 50_000,
                eval_episodes: 200,
                final_eval_episodes: 1000,
                eval_greedy: true,
            },
            drqn: DrqnConfig {
                epsilon_decay_steps: 100_000,
                learning_starts: 5_000,
                // The run returns its best iterate on validation, checked at every evaluation
                // of the curve (`docs/results/baselines.md`, "DRQN's best iterate").
                validation_every: 50_000,
                validation_episodes: 500,
                ..DrqnConfig::default()
            },
        }
    }
}

/// The budget and evaluation schedule of the three asymmetric A2C agents: 4 M steps, where
/// the belief and history-state critics reached their plateau on 9 of 10 seeds of the
/// committed 5-seed measurement, from 1.2 to 3.4 M (`docs/results/results.md`, "Fig. 2"). The
/// schedules anneal over the budget, so a shorter one is another run, not a truncated one.
fn asym_run() -> RunConfig {
    RunConfig {
        env_steps: 4_000_000,
        eval_every: 100_000,
        eval_episodes: 200,
        final_eval_episodes: 1000,
        eval_greedy: true,
    }
}

/// Asymmetric A2C with `critic` as the recipe trains it: both schedules annealed to 0 over the
/// budget, as for the experts.
fn asym_recipe(critic: CriticKind) -> AsymA2cConfig {
    AsymA2cConfig {
        critic,
        ac: ActorCriticConfig { lr_anneal: true, entropy_anneal: true, ..ActorCriticConfig::default() },
        ..AsymA2cConfig::default()
    }
}

impl AgentConfig for DrqnAgentConfig {
    fn run(&self) -> &RunConfig {
        &self.run
    }
    fn run_mut(&mut self) -> &mut RunConfig {
        &mut self.run
    }
    fn validate(&self) -> Result<()> {
        Ok(self.drqn.validate()?)
    }
    fn threads(&self) -> usize {
        1
    }
}

fn build_drqn(c: &DrqnAgentConfig, seed: u64, _expert: Option<ExpertRun<'_>>) -> Result<Box<dyn Trainer>> {
    Ok(Box::new(Drqn::new(c.drqn.clone(), seed, Box::new(FingerEnv::new))?))
}

/// `drqn`: DRQN on 16-step observation-action histories.
pub static DRQN: Entry<DrqnAgentConfig> = Entry {
    name: "drqn",
    about: "DRQN on observation-action histories (double-Q, target network, episode replay)",
    domain: &FINGER,
    expert: None,
    defaults: DrqnAgentConfig::default,
    build: build_drqn,
    policy: |c| PolicySpec::History {
        net: c.drqn.q_shape(OBS_DIM, N_ACTIONS).q_net(),
        params: format!("{}/policy", agents::drqn::PREFIX),
        len: c.drqn.history,
        choice: Choice::Q { epsilon: c.drqn.eval_epsilon },
    },
    rows: &[Row { name: "drqn", full_history: false, claim: "about 82% of the maximum" }],
};

/// Refuses a config whose critic is not the agent's.
fn check_critic(agent: &str, c: &AsymA2cConfig, want: CriticKind) -> Result<()> {
    ensure!(
        c.critic == want,
        "{agent} has the critic {want:?}: asym_a2c.critic cannot be {:?} (pick the agent with that critic instead)",
        c.critic
    );
    Ok(c.validate()?)
}

/// The config of `asym-a2c-belief`. The critic's input has the POMDP expert's options
/// ([`BeliefFeatures`]); the defaults give the critic exactly the input of the validated
/// POMDP expert (`configs/full/asym-a2c-belief.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AsymBeliefConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// Which form of the belief the critic reads.
    pub belief_input: BeliefInput,
    /// How the belief's values are scaled.
    pub belief_scale: BeliefScale,
    /// How the observed `(θ, x_c)` is encoded in the critic's input.
    pub obs_encoding: ObsEncoding,
    /// Append the belief's marginals of each bump's offset from the cart.
    pub cart_offsets: bool,
    /// The actor-critic's hyperparameters (`critic` must be `privileged`).
    pub asym_a2c: AsymA2cConfig,
}

impl Default for AsymBeliefConfig {
    fn default() -> Self {
        Self {
            run: asym_run(),
            belief_input: BeliefInput::Compact,
            belief_scale: BeliefScale::Relative,
            obs_encoding: ObsEncoding::OneHot,
            cart_offsets: true,
            asym_a2c: asym_recipe(CriticKind::Privileged),
        }
    }
}

impl AsymBeliefConfig {
    /// The critic's input features.
    pub fn features(&self) -> BeliefFeatures {
        BeliefFeatures {
            input: self.belief_input,
            scale: self.belief_scale,
            obs: self.obs_encoding,
            cart_offsets: self.cart_offsets,
        }
    }
}

/// The config of `asym-a2c-state`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AsymStateConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// The actor-critic's hyperparameters (`critic` must be `privileged`).
    pub asym_a2c: AsymA2cConfig,
}

impl Default for AsymStateConfig {
    fn default() -> Self {
        Self { run: asym_run(), asym_a2c: asym_recipe(CriticKind::Privileged) }
    }
}

/// The config of `asym-a2c-history-state`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AsymHistoryStateConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// The actor-critic's hyperparameters (`critic` must be `history_privileged`).
    pub asym_a2c: AsymA2cConfig,
}

impl Default for AsymHistoryStateConfig {
    fn default() -> Self {
        Self { run: asym_run(), asym_a2c: asym_recipe(CriticKind::HistoryPrivileged) }
    }
}

macro_rules! asym_agent_config {
    ($ty:ty, $name:literal, $kind:expr) => {
        impl AgentConfig for $ty {
            fn run(&self) -> &RunConfig {
                &self.run
            }
            fn run_mut(&mut self) -> &mut RunConfig {
                &mut self.run
            }
            fn validate(&self) -> Result<()> {
                check_critic($name, &self.asym_a2c, $kind)
            }
            fn threads(&self) -> usize {
                self.asym_a2c.threads
            }
        }
    };
}

asym_agent_config!(AsymBeliefConfig, "asym-a2c-belief", CriticKind::Privileged);
asym_agent_config!(AsymStateConfig, "asym-a2c-state", CriticKind::Privileged);
asym_agent_config!(AsymHistoryStateConfig, "asym-a2c-history-state", CriticKind::HistoryPrivileged);

fn build_belief(c: &AsymBeliefConfig, seed: u64, _expert: Option<ExpertRun<'_>>) -> Result<Box<dyn Trainer>> {
    let make = Box::new(BeliefEnv::new);
    Ok(Box::new(AsymA2c::new(c.asym_a2c.clone(), c.run.env_steps, seed, make, c.features())?))
}

fn build_state(c: &AsymStateConfig, seed: u64, _expert: Option<ExpertRun<'_>>) -> Result<Box<dyn Trainer>> {
    Ok(Box::new(AsymA2c::new(
        c.asym_a2c.clone(),
        c.run.env_steps,
        seed,
        Box::new(FingerEnv::new),
        PrivilegedFeatures,
    )?))
}

fn build_history_state(
    c: &AsymHistoryStateConfig,
    seed: u64,
    _expert: Option<ExpertRun<'_>>,
) -> Result<Box<dyn Trainer>> {
    Ok(Box::new(AsymA2c::new(
        c.asym_a2c.clone(),
        c.run.env_steps,
        seed,
        Box::new(FingerEnv::new),
        PrivilegedFeatures,
    )?))
}

fn asym_policy(c: &AsymA2cConfig) -> PolicySpec {
    PolicySpec::History {
        net: asym_a2c::actor_config(step_width(OBS_DIM, N_ACTIONS), N_ACTIONS, c),
        params: format!("{}/actor", asym_a2c::PREFIX),
        len: c.history,
        choice: Choice::Logits,
    }
}

/// `asym-a2c-belief`: history actor, exact-belief critic.
pub static ASYM_BELIEF: Entry<AsymBeliefConfig> = Entry {
    name: "asym-a2c-belief",
    about: "asymmetric A2C: LSTM actor on histories, MLP critic on the exact belief",
    domain: &FINGER,
    expert: None,
    defaults: AsymBeliefConfig::default,
    build: build_belief,
    policy: |c| asym_policy(&c.asym_a2c),
    rows: &[Row {
        name: "asym-a2c-belief",
        full_history: false,
        claim: "comparable to DAgger from the POMDP expert, more varied across seeds, less sample-efficient",
    }],
};

/// `asym-a2c-state`: history actor, true-state critic.
pub static ASYM_STATE: Entry<AsymStateConfig> = Entry {
    name: "asym-a2c-state",
    about: "asymmetric A2C: LSTM actor on histories, MLP critic on the true state",
    domain: &FINGER,
    expert: None,
    defaults: AsymStateConfig::default,
    build: build_state,
    policy: |c| asym_policy(&c.asym_a2c),
    rows: &[Row {
        name: "asym-a2c-state",
        full_history: false,
        claim: "slightly worse than the belief critic",
    }],
};

/// `asym-a2c-history-state`: history actor, history-state critic.
pub static ASYM_HISTORY_STATE: Entry<AsymHistoryStateConfig> = Entry {
    name: "asym-a2c-history-state",
    about: "asymmetric A2C: LSTM actor on histories, LSTM critic on the history and the true state (Baisero & Amato 2022)",
    domain: &FINGER,
    expert: None,
    defaults: AsymHistoryStateConfig::default,
    build: build_history_state,
    policy: |c| asym_policy(&c.asym_a2c),
    rows: &[Row {
        name: "asym-a2c-history-state",
        full_history: false,
        claim: "not in the paper: the unbiased history-state critic of Baisero & Amato (2022)",
    }],
};

#[cfg(test)]
mod tests {
    use crate::registry;

    #[test]
    fn the_four_agents_are_registered_and_build() {
        for name in ["drqn", "asym-a2c-belief", "asym-a2c-state", "asym-a2c-history-state"] {
            let agent = registry::find(name).unwrap();
            let resolved = agent.resolve(None, "defaults", Some(1000)).unwrap();
            assert_eq!(resolved.threads, 1);
            let mut t = agent.build(&resolved.json, 3, None).unwrap();
            let e = t.evaluate(2, 1, true).unwrap();
            assert_eq!(e.episodes, 2);
        }
    }

    /// The sweep's scheduler counts a run as this many jobs: a two-thread actor-critic
    /// keeps both cores busy.
    #[test]
    fn a_two_thread_actor_critic_reports_two_threads() {
        for name in ["asym-a2c-belief", "asym-a2c-state", "asym-a2c-history-state"] {
            let agent = registry::find(name).unwrap();
            let r = agent.resolve(Some(r#"{"asym_a2c": {"threads": 2}}"#), "t.json", None).unwrap();
            assert_eq!(r.threads, 2, "{name}");
        }
    }

    #[test]
    fn a_partial_section_keeps_the_agents_own_defaults() {
        let agent = registry::find("asym-a2c-history-state").unwrap();
        let r = agent.resolve(Some(r#"{"asym_a2c": {"lr": 0.001}}"#), "test.json", None).unwrap();
        assert_eq!(r.json["asym_a2c"]["critic"], "history_privileged");
        assert_eq!(r.json["asym_a2c"]["lr"].as_f64().map(|v| v as f32), Some(0.001));
        let err = agent.resolve(Some(r#"{"asym_a2c": {"lr_typo": 1}}"#), "test.json", None).unwrap_err();
        assert!(format!("{err:#}").contains("lr_typo"), "{err:#}");
    }

    #[test]
    fn an_agent_refuses_another_critic_by_name() {
        let agent = registry::find("asym-a2c-state").unwrap();
        let err = agent
            .resolve(Some(r#"{"asym_a2c": {"critic": "history_privileged"}}"#), "test.json", None)
            .unwrap_err();
        assert!(format!("{err:#}").contains("asym_a2c.critic"), "{err:#}");
        let agent = registry::find("asym-a2c-history-state").unwrap();
        let r = agent.resolve(None, "defaults", None).unwrap();
        assert_eq!(r.json["asym_a2c"]["critic"], "history_privileged");
        let err = registry::find("drqn")
            .unwrap()
            .resolve(Some(r#"{"drqn": {"gamma": 2}}"#), "t.json", None)
            .unwrap_err();
        assert!(format!("{err:#}").contains("drqn.gamma"), "{err:#}");
    }
}
