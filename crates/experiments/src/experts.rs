//! The two experts of the paper, A3C actor-critics that see what the learner never sees:
//! - `pomdp-expert` on the exact belief, `[θ/2, x_c/40, b]` ([`BeliefEnv`]);
//! - `mdp-expert` on the full state, `[θ/2, x_c/40, x_l/40, x_r/40]` ([`FingerEnv`]).
//!
//! The config defaults are the validated recipe (what `configs/full/pomdp-expert.json` and
//! `configs/full/mdp-expert.json` spell out, measured in `docs/results/experts.md`), so that
//! `experiments train --agent pomdp-expert` without `--config` trains an expert that solves
//! the task. The recipe changes how the authors' information is presented, each change a
//! `Deviation from paper` below: the belief relative to its largest value ([`BeliefScale`]),
//! one-hot `θ` and `x_c` ([`ObsEncoding`]), the belief's marginals of each bump's offset from
//! the cart ([`BeliefFeatures::cart_offsets`]), 20-step rollouts and both A3C schedules
//! annealed. The authors' expert (the belief's probabilities after `θ/2, x_c/40`, 5-step
//! rollouts, constant schedules; a fresh run of it reached 21% greedy success) is the ablation
//! `configs/ablations/pomdp-expert-authors.json`. Both read the belief in the lossless compact
//! form (496 values: the 494 bump pairs that can ever carry mass, instead of the 1,681 cells
//! of the grid, which only makes the first layer 3.4 times smaller; `"belief_input": "full"`
//! gives the 1,683-value input).
//!
//! [`LoadedExpert`] is the way back from a finished run to a policy (Fig. 4, DAgger).

use std::path::Path;

use agents::a3c::{A3c, A3cConfig};
use agents::actor_critic::ActorCriticConfig;
use agents::trainer::{PrivilegedFeatures, Trainer};
use agents::{MlpActorCritic, MlpShape, policy};
use anyhow::{Context, Result, bail};
use belief::BeliefEnv;
use finger_sim::{FingerEnv, N_ACTIONS};
use rand_pcg::Pcg64;
use rl_core::Privileged;
use serde::{Deserialize, Serialize};

use crate::contract::{Agent, AgentConfig, Entry, ExpertRun, PolicySpec, Row, RunConfig};
use crate::features::{BeliefFeatures, BeliefInput, BeliefScale, ExpertInput, ObsEncoding};
use crate::finger::FINGER;
use crate::run::RunDir;

/// The config of `pomdp-expert`. The defaults are the validated recipe
/// (`configs/full/pomdp-expert.json`); `configs/ablations/pomdp-expert-authors.json` is the
/// authors' input and schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PomdpExpertConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// Which form of the belief the expert reads.
    pub belief_input: BeliefInput,
    /// How the belief's values are scaled.
    pub belief_scale: BeliefScale,
    /// How the observed `(θ, x_c)` is encoded.
    pub obs_encoding: ObsEncoding,
    /// Append the belief's marginals of each bump's offset from the cart.
    pub cart_offsets: bool,
    /// A3C's hyperparameters.
    pub a3c: A3cConfig,
}

impl Default for PomdpExpertConfig {
    fn default() -> Self {
        Self {
            run: RunConfig {
                env_steps: 8_000_000,
                eval_every: 400_000,
                eval_episodes: 500,
                final_eval_episodes: 1000,
                eval_greedy: true,
            },
            belief_input: BeliefInput::Compact,
            belief_scale: BeliefScale::Relative,
            obs_encoding: ObsEncoding::OneHot,
            cart_offsets: true,
            a3c: recipe_a3c(20),
        }
    }
}

/// A3C as both experts' recipe trains it: the authors' values with `t_max = rollout_len` and
/// both schedules annealed to 0 over the budget (Mnih et al.'s annealing; measured in
/// `docs/results/experts.md`).
fn recipe_a3c(rollout_len: usize) -> A3cConfig {
    A3cConfig {
        ac: ActorCriticConfig {
            rollout_len,
            lr_anneal: true,
            entropy_anneal: true,
            ..ActorCriticConfig::default()
        },
        ..A3cConfig::default()
    }
}

/// The config of `mdp-expert`. The defaults are the validated recipe
/// (`configs/full/mdp-expert.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MdpExpertConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// A3C's hyperparameters.
    pub a3c: A3cConfig,
}

impl Default for MdpExpertConfig {
    fn default() -> Self {
        Self {
            run: RunConfig {
                env_steps: 2_000_000,
                eval_every: 100_000,
                eval_episodes: 500,
                final_eval_episodes: 1000,
                eval_greedy: true,
            },
            a3c: recipe_a3c(5),
        }
    }
}

impl AgentConfig for PomdpExpertConfig {
    fn run(&self) -> &RunConfig {
        &self.run
    }
    fn run_mut(&mut self) -> &mut RunConfig {
        &mut self.run
    }
    fn validate(&self) -> Result<()> {
        Ok(self.a3c.validate()?)
    }
    fn threads(&self) -> usize {
        self.a3c.workers
    }
}

impl AgentConfig for MdpExpertConfig {
    fn run(&self) -> &RunConfig {
        &self.run
    }
    fn run_mut(&mut self) -> &mut RunConfig {
        &mut self.run
    }
    fn validate(&self) -> Result<()> {
        Ok(self.a3c.validate()?)
    }
    fn threads(&self) -> usize {
        self.a3c.workers
    }
}

impl PomdpExpertConfig {
    /// The expert's input features.
    pub fn features(&self) -> BeliefFeatures {
        BeliefFeatures {
            input: self.belief_input,
            scale: self.belief_scale,
            obs: self.obs_encoding,
            cart_offsets: self.cart_offsets,
        }
    }
}

fn build_pomdp(c: &PomdpExpertConfig, seed: u64, _expert: Option<ExpertRun<'_>>) -> Result<Box<dyn Trainer>> {
    let make = Box::new(BeliefEnv::new);
    Ok(Box::new(A3c::new(c.a3c.clone(), c.run.env_steps, seed, make, c.features())?))
}

fn build_mdp(c: &MdpExpertConfig, seed: u64, _expert: Option<ExpertRun<'_>>) -> Result<Box<dyn Trainer>> {
    let make = Box::new(FingerEnv::new);
    Ok(Box::new(A3c::new(c.a3c.clone(), c.run.env_steps, seed, make, PrivilegedFeatures)?))
}

fn expert_policy(input: ExpertInput, a3c: &A3cConfig) -> PolicySpec {
    PolicySpec::Expert { input, hidden: a3c.hidden.clone() }
}

/// `pomdp-expert`: A3C on the exact belief.
pub static POMDP_EXPERT: Entry<PomdpExpertConfig> = Entry {
    name: "pomdp-expert",
    about: "A3C actor-critic on the exact belief (the paper's POMDP expert)",
    domain: &FINGER,
    expert: None,
    defaults: PomdpExpertConfig::default,
    build: build_pomdp,
    policy: |c| expert_policy(ExpertInput::Belief(c.features()), &c.a3c),
    rows: &[Row {
        name: "pomdp-expert",
        full_history: false,
        claim: "A3C on the exact belief: solves the task nearly 100% of the time",
    }],
};

/// `mdp-expert`: A3C on the full state.
pub static MDP_EXPERT: Entry<MdpExpertConfig> = Entry {
    name: "mdp-expert",
    about: "A3C actor-critic on the full state (the paper's MDP expert)",
    domain: &FINGER,
    expert: None,
    defaults: MdpExpertConfig::default,
    build: build_mdp,
    policy: |c| expert_policy(ExpertInput::State, &c.a3c),
    rows: &[Row {
        name: "mdp-expert",
        full_history: false,
        claim: "A3C on the full state: solves the task nearly 100% of the time (but never explores)",
    }],
};

/// A trained expert, loaded from its run directory: the network and what it reads.
#[derive(Clone, Debug)]
pub struct LoadedExpert {
    /// The agent that trained it (`pomdp-expert` or `mdp-expert`).
    pub agent: String,
    /// What it reads.
    pub input: ExpertInput,
    /// Its actor-critic.
    pub net: MlpActorCritic,
    features: Vec<f32>,
}

impl LoadedExpert {
    /// Loads the expert that `agent` trained in `dir` (its latest checkpoint; a complete run's
    /// is its final one): any agent whose entry has an expert policy ([`PolicySpec::Expert`]).
    /// The caller has found `agent` from the run's manifest (`registry::find`) or checked it
    /// ([`ExpertRun`]).
    pub fn load(dir: &Path, agent: &dyn Agent) -> Result<LoadedExpert> {
        let run = RunDir::open(dir)?;
        let manifest = run.manifest()?;
        let config: serde_json::Value = run.config()?;
        let spec = agent.policy(&config).with_context(|| format!("the config of {}", dir.display()))?;
        let PolicySpec::Expert { input, hidden } = spec else {
            bail!("{} holds a {} run, not an expert", dir.display(), manifest.agent);
        };
        let shape = MlpShape { d_in: input.dim(), n_actions: N_ACTIONS, trunk: hidden };
        let net = crate::run::load_a3c_net(&run, &shape)?;
        Ok(LoadedExpert { agent: manifest.agent, input, net, features: vec![0.0; input.dim()] })
    }

    /// Writes the expert's input for the state `env` is in (the belief, or the true state of
    /// its simulator).
    pub fn write_features(&self, env: &BeliefEnv, out: &mut [f32]) {
        match self.input {
            ExpertInput::Belief(f) => f.write_into(env, out),
            ExpertInput::State => env.sim().write_privileged(out),
        }
    }

    /// The expert's logits in the state `env` is in.
    pub fn logits(&mut self, env: &BeliefEnv) -> [f32; N_ACTIONS] {
        let mut x = std::mem::take(&mut self.features);
        self.write_features(env, &mut x);
        let (logits, _) = self.net.act(&x, 1);
        let mut out = [0.0; N_ACTIONS];
        out.copy_from_slice(&logits[..N_ACTIONS]);
        self.features = x;
        out
    }

    /// The expert's action in the state `env` is in: the most likely one, or one sampled
    /// from `rng`.
    pub fn act(&mut self, env: &BeliefEnv, greedy: bool, rng: &mut Pcg64) -> Result<usize> {
        let logits = self.logits(env);
        let a = if greedy { policy::argmax(&logits) } else { policy::sample(&logits, rng) };
        a.context("the expert's logits are not finite")
    }
}
