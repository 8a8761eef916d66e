//! The two experts of the paper, A3C actor-critics that see what the learner never sees:
//! - `pomdp-expert` on the exact belief, `[θ/2, x_c/40, b]` ([`BeliefEnv`]);
//! - `mdp-expert` on the full state, `[θ/2, x_c/40, x_l/40, x_r/40]` ([`FingerEnv`]).
//!
//! The POMDP expert reads the belief in its lossless compact form by default (496 values:
//! the 494 bump pairs that can ever carry mass, instead of the 1,681 cells of the grid);
//! `"belief_input": "full"` gives it the authors' 1,683-value input. The two carry the same
//! information at every step the expert acts on, so the choice changes speed (the first
//! layer is 3.4 times smaller) and the initialisation, not what the expert can learn.
//!
//! [`LoadedExpert`] is the way back from a finished run to a policy (Fig. 4, DAgger).

use std::path::Path;

use agents::a3c::{A3c, A3cConfig};
use agents::kernels::Backend;
use agents::trainer::{Features, PrivilegedFeatures, Trainer};
use agents::{Checkpoint, MlpActorCritic, MlpShape, policy};
use anyhow::{Context, Result, bail};
use belief::{BeliefEnv, COMPACT_INPUT_DIM, EXPERT_INPUT_DIM};
use finger_sim::{FingerEnv, FingerObs, N_ACTIONS, STATE_DIM};
use rand_pcg::Pcg64;
use rl_core::Privileged;
use serde::{Deserialize, Serialize};

use crate::registry::{AgentConfig, RunConfig, Typed};
use crate::run::RunDir;

/// Which form of the belief the POMDP expert reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BeliefInput {
    /// `[θ/2, x_c/40, b over the 494 legal pairs]`, 496 values.
    #[default]
    Compact,
    /// `[θ/2, x_c/40, b over the 41 × 41 grid]`, 1,683 values (the authors' input).
    Full,
}

/// The compact belief features of a [`BeliefEnv`].
#[derive(Clone, Copy, Debug, Default)]
pub struct CompactBelief;

impl Features<BeliefEnv> for CompactBelief {
    fn dim(&self, _env: &BeliefEnv) -> usize {
        COMPACT_INPUT_DIM
    }
    fn write(&self, env: &BeliefEnv, _obs: &FingerObs, out: &mut [f32]) {
        env.write_compact_input(out);
    }
}

/// The authors' belief features (the [`Privileged`] features of a [`BeliefEnv`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct FullBelief;

impl Features<BeliefEnv> for FullBelief {
    fn dim(&self, _env: &BeliefEnv) -> usize {
        EXPERT_INPUT_DIM
    }
    fn write(&self, env: &BeliefEnv, _obs: &FingerObs, out: &mut [f32]) {
        env.write_privileged(out);
    }
}

/// The config of `pomdp-expert`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PomdpExpertConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// Which form of the belief the expert reads.
    pub belief_input: BeliefInput,
    /// A3C's hyperparameters.
    pub a3c: A3cConfig,
}

impl Default for PomdpExpertConfig {
    fn default() -> Self {
        Self { run: RunConfig::default(), belief_input: BeliefInput::Compact, a3c: A3cConfig::default() }
    }
}

/// The config of `mdp-expert`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MdpExpertConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// A3C's hyperparameters.
    pub a3c: A3cConfig,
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

fn build_pomdp(c: &PomdpExpertConfig, seed: u64, _expert: Option<&Path>) -> Result<Box<dyn Trainer>> {
    let make = Box::new(BeliefEnv::new);
    Ok(match c.belief_input {
        BeliefInput::Compact => {
            Box::new(A3c::new(c.a3c.clone(), c.run.env_steps, seed, make, CompactBelief)?)
        }
        BeliefInput::Full => Box::new(A3c::new(c.a3c.clone(), c.run.env_steps, seed, make, FullBelief)?),
    })
}

fn build_mdp(c: &MdpExpertConfig, seed: u64, _expert: Option<&Path>) -> Result<Box<dyn Trainer>> {
    let make = Box::new(FingerEnv::new);
    Ok(Box::new(A3c::new(c.a3c.clone(), c.run.env_steps, seed, make, PrivilegedFeatures)?))
}

/// `pomdp-expert`: A3C on the exact belief.
pub static POMDP_EXPERT: Typed<PomdpExpertConfig> = Typed {
    name: "pomdp-expert",
    about: "A3C actor-critic on the exact belief (the paper's POMDP expert)",
    needs_expert: false,
    build: build_pomdp,
};

/// `mdp-expert`: A3C on the full state.
pub static MDP_EXPERT: Typed<MdpExpertConfig> = Typed {
    name: "mdp-expert",
    about: "A3C actor-critic on the full state (the paper's MDP expert)",
    needs_expert: false,
    build: build_mdp,
};

/// What a loaded expert reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExpertInput {
    /// The compact belief (496 values).
    CompactBelief,
    /// The authors' belief input (1,683 values).
    FullBelief,
    /// The full state (4 values).
    State,
}

impl ExpertInput {
    /// Length of the features.
    pub fn dim(self) -> usize {
        match self {
            ExpertInput::CompactBelief => COMPACT_INPUT_DIM,
            ExpertInput::FullBelief => EXPERT_INPUT_DIM,
            ExpertInput::State => STATE_DIM,
        }
    }
}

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

/// The checkpoint file of a run.
pub fn checkpoint_path(run: &RunDir) -> std::path::PathBuf {
    run.checkpoint_dir().join("latest.safetensors")
}

/// Reads a run's checkpoint.
pub fn read_checkpoint(run: &RunDir) -> Result<Checkpoint> {
    let path = checkpoint_path(run);
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    Checkpoint::from_bytes(&bytes).with_context(|| format!("reading {}", path.display()))
}

impl LoadedExpert {
    /// Loads the expert trained in `dir` (its latest checkpoint; a complete run's is its
    /// final one).
    pub fn load(dir: &Path) -> Result<LoadedExpert> {
        let run = RunDir::open(dir)?;
        let manifest = run.manifest()?;
        let (input, a3c) = match manifest.agent.as_str() {
            "pomdp-expert" => {
                let c: PomdpExpertConfig = run.config()?;
                let input = match c.belief_input {
                    BeliefInput::Compact => ExpertInput::CompactBelief,
                    BeliefInput::Full => ExpertInput::FullBelief,
                };
                (input, c.a3c)
            }
            "mdp-expert" => (ExpertInput::State, run.config::<MdpExpertConfig>()?.a3c),
            other => bail!("{} holds a {other} run, not an expert", dir.display()),
        };
        let shape = MlpShape { d_in: input.dim(), n_actions: N_ACTIONS, trunk: a3c.hidden.clone() };
        // The initial values are overwritten by the checkpoint; any stream will do.
        let mut rng = rl_core::seed::rng(0, &[]);
        let mut net = MlpActorCritic::new(&shape, &mut rng, Backend::Auto)?;
        let ck = read_checkpoint(&run)?;
        ck.load_params(&format!("{}/shared", agents::a3c::PREFIX), net.net_mut().params_mut())
            .with_context(|| format!("loading the expert's weights from {}", dir.display()))?;
        Ok(LoadedExpert { agent: manifest.agent, input, net, features: vec![0.0; input.dim()] })
    }

    /// Writes the expert's input for the state `env` is in (the belief, or the true state of
    /// its simulator).
    pub fn write_features(&self, env: &BeliefEnv, out: &mut [f32]) {
        match self.input {
            ExpertInput::CompactBelief => env.write_compact_input(out),
            ExpertInput::FullBelief => env.write_privileged(out),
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
