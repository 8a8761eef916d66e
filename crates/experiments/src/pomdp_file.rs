//! The paper's agents on any discrete POMDP a user brings as a Cassandra `.pomdp` file
//! (crate `pomdp-env`), with no change to `agents`:
//! - `file-pomdp-expert`: A3C on the exact belief (one probability per state);
//! - `file-mdp-expert`: A3C on the true state, one-hot;
//! - `file-dagger-pomdp` / `file-dagger-mdp`: DAgger to an LSTM learner on observation-action
//!   histories (16 steps, or `"full"` for the `-full-history` rows), the expert queried on
//!   every step the learner visits, in the encoding it was trained on;
//! - `file-bc-pomdp`: behaviour cloning from the POMDP expert (DAgger with β = 1).
//!
//! The imitation agents are [`imitation`]'s, shared by every domain; this module gives them
//! the file's environment and experts ([`Imitation`] for [`FileDaggerConfig`]).
//!
//! The file is named by the config (`pomdp.file`) or on the command line
//! (`experiments train --agent file-pomdp-expert --domain pomdp:FILE`). Resolving a config
//! reads and checks it, so a bad file is refused before any run starts, with its line; the
//! resolved config records the file's FNV-1a hash, and a run refuses a file that changed since.
//! A3C's discount is the file's, so that the critic estimates the return that is measured.
//!
//! The measure is the file's own: the mean discounted return `Σ γ^t r_t` of the evaluation
//! episodes, which `agents`' evaluation reports for environments that name their discount
//! (`eval/discounted_return` on the curve and in the manifest). Episodes are `pomdp-env`'s:
//! the expected reward `R(s, a)`, an end at an absorbing zero-reward state, truncation after
//! `pomdp.horizon` steps.

use std::path::Path;
use std::sync::Arc;

use agents::MlpShape;
use agents::Trainer;
use agents::a3c::{A3c, A3cConfig};
use agents::actor_critic::ActorCriticConfig;
use agents::dagger::{Dagger, DaggerConfig, Expert, MlpExpert, NoExpert};
use agents::history::HistoryLen;
use agents::trainer::{EnvFactory, Features};
use anyhow::{Context, Result, bail, ensure};
use pomdp_env::{PomdpEnv, PomdpEnvError, PomdpModel, PomdpObs};
use rl_core::{Env, EnvSpec, Privileged, Step};
use serde::{Deserialize, Serialize};

use crate::contract::{
    Agent, AgentConfig, Domain, Entry, ExpertRun, Measure, PolicySpec, ReferenceValue, Row, RunConfig,
};
use crate::imitation::{self, Bc, Imitation};
use crate::run::{self, RunDir};

/// The largest model file read (1 GiB): far above the largest the reader accepts in content
/// (`belief::MAX_POMDP_ENTRIES` table entries), and a bound on what a bad path can cost.
const MAX_FILE_BYTES: u64 = 1 << 30;

/// Which `.pomdp` file a run plays, and its episodes' horizon (the `"pomdp"` object of a
/// config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PomdpFileConfig {
    /// The model file (`--domain pomdp:FILE` sets it, made absolute).
    pub file: String,
    /// FNV-1a of the file's bytes, recorded when the config is resolved; a run refuses a file
    /// whose hash differs (empty until then).
    pub file_fnv: String,
    /// Steps after which an episode is truncated.
    pub horizon: u32,
}

impl Default for PomdpFileConfig {
    fn default() -> Self {
        // 200 steps: with the classics' γ = 0.95, what a longer episode could add to a return
        // is at most γ^200 / (1 − γ) ≈ 0.0007 of the largest reward.
        Self { file: String::new(), file_fnv: String::new(), horizon: 200 }
    }
}

impl PomdpFileConfig {
    /// Reads and checks the file, records its hash and returns the model. A config that
    /// already records a hash (a run's, read back for evaluation) keeps it, and refuses a file
    /// whose hash differs.
    fn bind(&mut self) -> Result<Arc<PomdpModel>> {
        let (model, fnv) = self.read_checked()?;
        self.file_fnv = fnv;
        Ok(model)
    }

    /// Reads the file, refusing one whose hash is not the recorded one.
    fn load(&self) -> Result<Arc<PomdpModel>> {
        Ok(self.read_checked()?.0)
    }

    fn read_checked(&self) -> Result<(Arc<PomdpModel>, String)> {
        let (model, fnv) = self.read()?;
        ensure!(
            self.file_fnv.is_empty() || self.file_fnv == fnv,
            "{} changed since this config was resolved (FNV-1a {} then, {fnv} now)",
            self.file,
            self.file_fnv
        );
        Ok((model, fnv))
    }

    /// Sets the model file of a new run: its hash is recorded again when it is bound.
    fn set_file(&mut self, file: &str) {
        if self.file != file {
            self.file_fnv.clear();
        }
        self.file = file.to_string();
    }

    /// Refuses a horizon of 0 (the file is checked when it is read).
    fn validate(&self) -> Result<()> {
        ensure!(self.horizon > 0, "pomdp.horizon must be at least 1 step");
        Ok(())
    }

    fn read(&self) -> Result<(Arc<PomdpModel>, String)> {
        ensure!(!self.file.is_empty(), "no model file: set pomdp.file, or pass --domain pomdp:FILE");
        self.validate()?;
        let bytes = read_model_bytes(Path::new(&self.file))?;
        let text = std::str::from_utf8(&bytes).with_context(|| format!("{} is not UTF-8 text", self.file))?;
        let model = PomdpModel::parse(text).with_context(|| self.file.clone())?;
        Ok((Arc::new(model), run::fnv_hex(&bytes)))
    }

    fn factory(&self, model: Arc<PomdpModel>) -> Result<EnvFactory<PomdpEnv>> {
        let horizon = self.horizon;
        // Checked once here, so that the factory itself cannot fail.
        PomdpEnv::new(Arc::clone(&model), horizon)?;
        Ok(Box::new(move || {
            PomdpEnv::new(Arc::clone(&model), horizon).unwrap_or_else(|e| unreachable!("checked above: {e}"))
        }))
    }
}

/// The bytes of a model file, refusing anything but a file of at most [`MAX_FILE_BYTES`].
fn read_model_bytes(path: &Path) -> Result<Vec<u8>> {
    let meta = std::fs::metadata(path).with_context(|| format!("reading {}", path.display()))?;
    ensure!(meta.is_file(), "{} is not a file", path.display());
    ensure!(
        meta.len() <= MAX_FILE_BYTES,
        "{} holds {} bytes; a model file may hold at most {MAX_FILE_BYTES}",
        path.display(),
        meta.len()
    );
    std::fs::read(path).with_context(|| format!("reading {}", path.display()))
}

/// FNV-1a of a model file's bytes, as a run records it (`pomdp.file_fnv`).
fn file_hash(path: &Path) -> Result<String> {
    Ok(run::fnv_hex(&read_model_bytes(path)?))
}

/// How an expert's training rewards differ from the file's. The evaluation measures the
/// file's own rewards whatever these are ([`FileEnv`] reports the file's return); DAgger uses
/// no rewards.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Shaping {
    /// The factor on every training reward, applied after the floor (1: the file's).
    pub reward_scale: f32,
    /// Training rewards below this are raised to it before scaling (`null`: none).
    pub reward_floor: Option<f32>,
}

impl Default for Shaping {
    fn default() -> Self {
        // Deviation from the Finger recipe (measured on seed 0, 10 M steps, in
        // docs/results/pomdp-files.md): with the file's rewards the Tag expert never tags
        // (−20.00). A fresh policy tags in a wrong cell one step in five, at −10, and learns
        // never to tag before it has caught the opponent; the MDP expert, which sees the
        // opponent, does the same. With wrong tags at −1, the cost of a move, both learn to
        // tag, but the belief expert only after 3 M steps (−6.34), while the critic's loss on
        // returns near −20 fills the clipped gradient; a tenth of every reward as well gives
        // −5.99 (SARSOP: −6.04), learnt by 0.6 M steps. Hallway2 (rewards 0 and 1) has no
        // reward below the floor and reads 0.530 at the tenth.
        Self { reward_scale: 0.1, reward_floor: Some(-1.0) }
    }
}

impl Shaping {
    /// The file's own rewards.
    pub const NONE: Shaping = Shaping { reward_scale: 1.0, reward_floor: None };

    fn validate(&self) -> Result<()> {
        ensure!(
            self.reward_scale.is_finite() && self.reward_scale > 0.0,
            "shaping.reward_scale must be finite and > 0 (got {})",
            self.reward_scale
        );
        if let Some(floor) = self.reward_floor {
            ensure!(floor.is_finite(), "shaping.reward_floor must be finite or null (got {floor})");
        }
        Ok(())
    }

    fn apply(&self, reward: f32) -> f32 {
        self.reward_floor.map_or(reward, |floor| reward.max(floor)) * self.reward_scale
    }
}

/// The environment an expert runs on: the file's, its step rewards changed by `shaping`, its
/// discounted return the file's own (what evaluation reports).
#[derive(Debug)]
pub struct FileEnv {
    env: PomdpEnv,
    shaping: Shaping,
}

impl Env for FileEnv {
    type Obs = PomdpObs;
    type Error = PomdpEnvError;
    fn spec(&self) -> EnvSpec {
        self.env.spec()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<PomdpObs, PomdpEnvError> {
        self.env.reset(seed)
    }
    fn step(&mut self, action: usize) -> Result<Step<PomdpObs>, PomdpEnvError> {
        let mut step = self.env.step(action)?;
        step.reward = self.shaping.apply(step.reward);
        Ok(step)
    }
    fn discount(&self) -> Option<f64> {
        self.env.discount()
    }
    fn discounted_return(&self) -> Option<f64> {
        Some(self.env.discounted_return())
    }
}

/// What an expert reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileFeatures {
    /// The POMDP expert: the exact belief, one probability per state.
    Belief,
    /// The MDP expert: the true state, one-hot.
    State,
}

impl Features<PomdpEnv> for FileFeatures {
    fn dim(&self, env: &PomdpEnv) -> usize {
        env.model().n_states()
    }
    fn write(&self, env: &PomdpEnv, _obs: &PomdpObs, out: &mut [f32]) {
        match self {
            FileFeatures::Belief => env.write_belief(out),
            FileFeatures::State => env.write_privileged(out),
        }
    }
}

impl Features<FileEnv> for FileFeatures {
    fn dim(&self, env: &FileEnv) -> usize {
        Features::<PomdpEnv>::dim(self, &env.env)
    }
    fn write(&self, env: &FileEnv, obs: &PomdpObs, out: &mut [f32]) {
        Features::<PomdpEnv>::write(self, &env.env, obs, out);
    }
}

/// A3C for a file: the Finger experts' recipe (20-step rollouts, both schedules annealed)
/// with a smaller trunk; the discount is set from the file when the config is resolved.
fn file_a3c() -> A3cConfig {
    A3cConfig {
        ac: ActorCriticConfig {
            rollout_len: 20,
            lr_anneal: true,
            entropy_anneal: true,
            ..ActorCriticConfig::default()
        },
        hidden: vec![128, 128],
        ..A3cConfig::default()
    }
}

/// The config of `file-pomdp-expert` and `file-mdp-expert`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FileExpertConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// The model file and horizon.
    pub pomdp: PomdpFileConfig,
    /// The training rewards.
    pub shaping: Shaping,
    /// A3C's hyperparameters (`a3c.gamma` is the file's discount once resolved).
    pub a3c: A3cConfig,
}

impl Default for FileExpertConfig {
    fn default() -> Self {
        Self {
            // 10 M steps: on Tag at 2 M the belief expert reads −6.14 (seed 0), at 10 M
            // −5.99; on Hallway2 0.496 and 0.530 (a tenth of the reward slows its start).
            // Tag's own recipe (`configs/pomdp-file/tag/file-pomdp-expert.json`) sets the
            // entropy bonus to 0.05: 5 seeds read −5.89 there and −6.45 at 0.01, but Hallway2
            // reads 0.303 at 0.05 (seed 0), its policy kept near uniform.
            run: RunConfig::greedy_tenths(10_000_000),
            pomdp: PomdpFileConfig::default(),
            shaping: Shaping::default(),
            a3c: file_a3c(),
        }
    }
}

impl AgentConfig for FileExpertConfig {
    fn run(&self) -> &RunConfig {
        &self.run
    }
    fn run_mut(&mut self) -> &mut RunConfig {
        &mut self.run
    }
    fn validate(&self) -> Result<()> {
        self.pomdp.validate()?;
        self.shaping.validate()?;
        Ok(self.a3c.validate()?)
    }
    fn threads(&self) -> usize {
        self.a3c.workers
    }
    fn set_model_file(&mut self, file: &str) -> Result<()> {
        self.pomdp.set_file(file);
        Ok(())
    }
    fn bind_files(&mut self) -> Result<()> {
        if self.pomdp.file.is_empty() {
            return Ok(());
        }
        let model = self.pomdp.bind()?;
        self.a3c.ac.gamma = model.discount() as f32;
        Ok(())
    }
}

/// The config of `file-dagger-pomdp` and `file-dagger-mdp` (`-full-history`: `dagger.history`
/// set to `"full"`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FileDaggerConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// The model file and horizon (the file must be the expert's).
    pub pomdp: PomdpFileConfig,
    /// DAgger's hyperparameters.
    pub dagger: DaggerConfig,
    /// What the learner reads: the history (the paper's learner), or the exact belief (an
    /// ablation).
    #[serde(skip_serializing_if = "LearnerInput::is_history")]
    pub learner_input: LearnerInput,
}

/// What the file DAgger's learner reads at each step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LearnerInput {
    /// The observation and the previous action: the paper's learner.
    #[default]
    History,
    /// The exact belief, as its observation: what the POMDP expert reads. An ablation, not a
    /// POMDP policy of its own kind. The learner's gap to the expert is then imitation's
    /// alone, and the history learner's gap beyond it is what rebuilding the belief from
    /// the history costs.
    Belief,
}

impl LearnerInput {
    /// Whether this is the default, left out of a serialised config (so configs written
    /// before the field existed keep their hash).
    pub fn is_history(&self) -> bool {
        *self == LearnerInput::History
    }
}

impl Default for FileDaggerConfig {
    fn default() -> Self {
        // The RockSample recipe (greedy rollouts, the learning rate decayed to a tenth over the
        // budget), which carried over from Finger unchanged, but for the two fields below.
        Self {
            run: RunConfig::greedy_tenths(50_000),
            pomdp: PomdpFileConfig::default(),
            dagger: DaggerConfig {
                epochs_per_iter: 4.0,
                // Deviation from the RockSample recipe (200 updates at 1e-3): on Hallway2 the
                // learner fit the expert's labels to 81 % and read 0.360 from a 0.530 expert
                // (seed 0); with 500 updates at 3e-3 it fits 94 % and reads 0.479, and 1,000
                // at 1e-3 read 0.452 at two and a half times the cost.
                max_updates_per_iter: 500,
                lr: 3e-3,
                rollout_greedy: true,
                lr_decay_steps: 50_000,
                lr_final_frac: 0.1,
                ..DaggerConfig::default()
            },
            learner_input: LearnerInput::History,
        }
    }
}

impl AgentConfig for FileDaggerConfig {
    fn run(&self) -> &RunConfig {
        &self.run
    }
    fn run_mut(&mut self) -> &mut RunConfig {
        &mut self.run
    }
    fn validate(&self) -> Result<()> {
        self.pomdp.validate()?;
        Ok(self.dagger.validate()?)
    }
    fn threads(&self) -> usize {
        1
    }
    fn set_history(&mut self, history: HistoryLen) -> Result<()> {
        self.dagger.history = history;
        Ok(())
    }
    fn set_model_file(&mut self, file: &str) -> Result<()> {
        self.pomdp.set_file(file);
        Ok(())
    }
    fn bind_files(&mut self) -> Result<()> {
        if !self.pomdp.file.is_empty() {
            self.pomdp.bind()?;
        }
        Ok(())
    }
}

fn features_of(agent: &'static dyn Agent) -> Result<FileFeatures> {
    if agent == &POMDP_EXPERT as &dyn Agent {
        Ok(FileFeatures::Belief)
    } else if agent == &MDP_EXPERT as &dyn Agent {
        Ok(FileFeatures::State)
    } else {
        bail!("{} is not an expert of a .pomdp file", agent.name())
    }
}

fn expert(c: &FileExpertConfig, seed: u64, features: FileFeatures) -> Result<Box<dyn Trainer>> {
    let model = c.pomdp.load()?;
    ensure!(
        (f64::from(c.a3c.ac.gamma) - model.discount()).abs() < 1e-6,
        "a3c.gamma is {} but {} has discount {}: resolve the config again",
        c.a3c.ac.gamma,
        c.pomdp.file,
        model.discount()
    );
    let make = c.pomdp.factory(model)?;
    // Every environment is shaped; evaluation reads the file's own return from it
    // (`Env::discounted_return`), so the evaluation environments need no other factory.
    let shaping = c.shaping.clone();
    let make_file: EnvFactory<FileEnv> = Box::new(move || FileEnv { env: make(), shaping: shaping.clone() });
    Ok(Box::new(A3c::new(c.a3c.clone(), c.run.env_steps, seed, make_file, features)?))
}

/// Loads the expert of `expert` for DAgger over `model`, the file whose hash is `file_fnv`:
/// an expert trained on another file (its recorded hash differs) is refused before its
/// weights are read, so the model is parsed once, from DAgger's own file.
fn load_expert(
    expert: ExpertRun<'_>,
    model: &PomdpModel,
    file: &PomdpFileConfig,
) -> Result<MlpExpert<FileFeatures>> {
    let dir = expert.dir;
    let features = features_of(expert.agent)?;
    let run = RunDir::open(dir)?;
    let c: FileExpertConfig = run.config()?;
    ensure!(
        c.pomdp.file_fnv == file.file_fnv,
        "the expert in {} was trained on another file than {} (FNV-1a {} against {})",
        dir.display(),
        file.file,
        c.pomdp.file_fnv,
        file.file_fnv
    );
    let shape =
        MlpShape { d_in: model.n_states(), n_actions: model.n_actions(), trunk: c.a3c.hidden.clone() };
    Ok(MlpExpert::new(run::load_a3c_net(&run, &shape)?, features))
}

impl Imitation for FileDaggerConfig {
    type Env = PomdpEnv;
    type Expert = MlpExpert<FileFeatures>;
    fn dagger(&self) -> &DaggerConfig {
        &self.dagger
    }
    fn dagger_mut(&mut self) -> &mut DaggerConfig {
        &mut self.dagger
    }
    fn learner_env(&self) -> Result<EnvFactory<PomdpEnv>> {
        self.pomdp.factory(self.pomdp.load()?)
    }
    fn load_expert(&self, run: ExpertRun<'_>) -> Result<Self::Expert> {
        load_expert(run, &*self.pomdp.load()?, &self.pomdp)
    }
    fn trainer(&self, seed: u64, run: ExpertRun<'_>) -> Result<Box<dyn Trainer>> {
        // The model is parsed once, for the expert's shape and the environments.
        let model = self.pomdp.load()?;
        let expert = load_expert(run, &model, &self.pomdp)?;
        self.dagger_on(seed, self.pomdp.factory(model)?, expert)
    }
    fn evaluator(&self, seed: u64) -> Result<Box<dyn Trainer>> {
        self.dagger_on(seed, self.pomdp.factory(self.pomdp.load()?)?, NoExpert)
    }
}

impl FileDaggerConfig {
    /// DAgger from `expert` on the learner's input this config names: the history of the
    /// file's environments `make` builds, or their exact belief.
    fn dagger_on<X>(&self, seed: u64, make: EnvFactory<PomdpEnv>, expert: X) -> Result<Box<dyn Trainer>>
    where
        X: Expert<PomdpEnv> + Expert<BeliefView> + 'static,
    {
        Ok(match self.learner_input {
            LearnerInput::History => Box::new(Dagger::new(self.dagger.clone(), seed, make, expert)?),
            LearnerInput::Belief => {
                let make: EnvFactory<BeliefView> = Box::new(move || BeliefView(make()));
                Box::new(Dagger::new(self.dagger.clone(), seed, make, expert)?)
            }
        })
    }
}

/// The belief as an observation ([`LearnerInput::Belief`]).
#[derive(Clone, Debug, PartialEq)]
pub struct BeliefObs(Vec<f32>);

impl rl_core::Observation for BeliefObs {
    fn write_features(&self, out: &mut [f32]) {
        out.copy_from_slice(&self.0);
    }
}

/// A file's environment whose observation is its exact belief ([`LearnerInput::Belief`]);
/// its rewards, episodes and privileged state are the file's.
#[derive(Debug)]
pub struct BeliefView(PomdpEnv);

impl BeliefView {
    fn observe(&self) -> BeliefObs {
        let mut b = vec![0.0; self.0.model().n_states()];
        self.0.write_belief(&mut b);
        BeliefObs(b)
    }
}

impl Env for BeliefView {
    type Obs = BeliefObs;
    type Error = PomdpEnvError;
    fn spec(&self) -> EnvSpec {
        EnvSpec { obs_dim: self.0.model().n_states(), ..self.0.spec() }
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<BeliefObs, PomdpEnvError> {
        self.0.reset(seed)?;
        Ok(self.observe())
    }
    fn step(&mut self, action: usize) -> Result<Step<BeliefObs>, PomdpEnvError> {
        let step = self.0.step(action)?;
        Ok(Step {
            obs: self.observe(),
            reward: step.reward,
            terminated: step.terminated,
            truncated: step.truncated,
        })
    }
    fn discount(&self) -> Option<f64> {
        self.0.discount()
    }
    fn discounted_return(&self) -> Option<f64> {
        Some(self.0.discounted_return())
    }
}

impl Privileged for BeliefView {
    fn privileged_dim(&self) -> usize {
        self.0.privileged_dim()
    }
    fn write_privileged(&self, out: &mut [f32]) {
        self.0.write_privileged(out);
    }
}

impl Features<BeliefView> for FileFeatures {
    fn dim(&self, env: &BeliefView) -> usize {
        Features::<PomdpEnv>::dim(self, &env.0)
    }
    fn write(&self, env: &BeliefView, _obs: &BeliefObs, out: &mut [f32]) {
        // What an expert reads comes from the environment, not from the observation.
        Features::<PomdpEnv>::write(self, &env.0, &PomdpObs(None), out);
    }
}

const POMDP_FILE: PolicySpec = PolicySpec::OtherDomain {
    domain: "a .pomdp file",
    eval: "the run's curve.csv and manifest.json (eval/discounted_return)",
};

/// `file-pomdp-expert`: A3C on the exact belief of a `.pomdp` file.
pub static POMDP_EXPERT: Entry<FileExpertConfig> = Entry {
    name: "file-pomdp-expert",
    about: "a .pomdp file (--domain pomdp:FILE): A3C actor-critic on the exact belief (the POMDP expert)",
    domain: &POMDP_FILES,
    expert: None,
    defaults: FileExpertConfig::default,
    build: |c, seed, _| expert(c, seed, FileFeatures::Belief),
    policy: |_| POMDP_FILE,
    rows: &[Row {
        name: "file-pomdp-expert",
        full_history: false,
        claim: "target: within 5% of SARSOP's discounted return on the same file",
    }],
};

/// `file-mdp-expert`: A3C on the true state of a `.pomdp` file.
pub static MDP_EXPERT: Entry<FileExpertConfig> = Entry {
    name: "file-mdp-expert",
    about: "a .pomdp file (--domain pomdp:FILE): A3C actor-critic on the true state (the MDP expert)",
    domain: &POMDP_FILES,
    expert: None,
    defaults: FileExpertConfig::default,
    build: |c, seed, _| expert(c, seed, FileFeatures::State),
    policy: |_| POMDP_FILE,
    rows: &[Row {
        name: "file-mdp-expert",
        full_history: false,
        claim: "the full-state expert DAgger-MDP imitates (no target of its own)",
    }],
};

/// `file-dagger-pomdp`: DAgger from the POMDP expert of a `.pomdp` file.
pub static DAGGER_POMDP: Entry<FileDaggerConfig> = Entry {
    name: "file-dagger-pomdp",
    about: "a .pomdp file (--domain pomdp:FILE): DAgger, LSTM on histories imitating the belief expert (--expert a file-pomdp-expert run)",
    domain: &POMDP_FILES,
    expert: Some(&POMDP_EXPERT),
    defaults: FileDaggerConfig::default,
    build: imitation::build,
    policy: |_| POMDP_FILE,
    rows: &[
        Row {
            name: "file-dagger-pomdp",
            full_history: false,
            claim: "target: within 5% of the POMDP expert",
        },
        Row {
            name: "file-dagger-pomdp-full-history",
            full_history: true,
            claim: "not in the paper: DAgger from the POMDP expert with the LSTM state carried over the whole episode",
        },
    ],
};

/// `file-dagger-mdp`: DAgger from the MDP expert of a `.pomdp` file.
pub static DAGGER_MDP: Entry<FileDaggerConfig> = Entry {
    name: "file-dagger-mdp",
    about: "a .pomdp file (--domain pomdp:FILE): DAgger, LSTM on histories imitating the full-state expert (--expert a file-mdp-expert run)",
    domain: &POMDP_FILES,
    expert: Some(&MDP_EXPERT),
    defaults: FileDaggerConfig::default,
    build: imitation::build,
    policy: |_| POMDP_FILE,
    rows: &[
        Row {
            name: "file-dagger-mdp",
            full_history: false,
            claim: "target: measurably below DAgger from the POMDP expert",
        },
        Row {
            name: "file-dagger-mdp-full-history",
            full_history: true,
            claim: "not in the paper: DAgger from the MDP expert with the LSTM state carried over the whole episode",
        },
    ],
};

/// `file-bc-pomdp`: behaviour cloning from the POMDP expert of a `.pomdp` file
/// ([`imitation::Bc`]).
pub static BC_POMDP: Entry<Bc<FileDaggerConfig>> = Entry {
    name: "file-bc-pomdp",
    about: "a .pomdp file (--domain pomdp:FILE): behaviour cloning, LSTM on histories fitted to the belief expert's own rollouts, no DAgger (--expert a file-pomdp-expert run)",
    domain: &POMDP_FILES,
    expert: Some(&POMDP_EXPERT),
    defaults: Bc::default,
    build: imitation::build_bc,
    policy: |_| POMDP_FILE,
    rows: &[Row {
        name: "file-bc-pomdp",
        full_history: false,
        claim: "not in the paper: behaviour cloning from the POMDP expert, to measure what DAgger adds",
    }],
};

/// Any discrete POMDP from a Cassandra `.pomdp` file (`pomdp-env`), which each run's config
/// names: measured by the discounted return, against the values a user writes beside the file
/// ([`references_path`]).
#[derive(Debug)]
pub struct PomdpFiles;

/// The domain of `.pomdp` files, as its agents' entries name it.
pub static POMDP_FILES: PomdpFiles = PomdpFiles;

/// The largest references file read (1 MiB).
const MAX_REFERENCES_BYTES: u64 = 1 << 20;

/// Where the values a file's runs are compared with are written: beside the model, with the
/// extension `.references.json` in place of `.pomdp` (`hallway2.pomdp`:
/// `hallway2.references.json`). It holds a JSON array of `{"label", "level", "source"}`
/// ([`ReferenceValue`]); a file without one has no references.
pub fn references_path(model_file: &Path) -> std::path::PathBuf {
    model_file.with_extension("references.json")
}

/// Reads the references written beside `model_file`, if there are any.
pub fn read_references(model_file: &Path) -> Result<Vec<ReferenceValue>> {
    let path = references_path(model_file);
    let Ok(meta) = std::fs::metadata(&path) else { return Ok(Vec::new()) };
    ensure!(
        meta.is_file() && meta.len() <= MAX_REFERENCES_BYTES,
        "{} is not a file of at most {MAX_REFERENCES_BYTES} bytes",
        path.display()
    );
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let refs: Vec<ReferenceValue> = serde_json::from_str(&text)
        .with_context(|| format!("{}: an array of {{\"label\", \"level\", \"source\"}}", path.display()))?;
    for r in &refs {
        ensure!(r.level.is_finite(), "{}: {} is not a finite number", path.display(), r.label);
    }
    Ok(refs)
}

fn file_of(config: &serde_json::Value) -> Result<&str> {
    config
        .get("pomdp")
        .and_then(|p| p.get("file"))
        .and_then(|f| f.as_str())
        .filter(|f| !f.is_empty())
        .context("the config names no model file (pomdp.file)")
}

impl Domain for PomdpFiles {
    fn name(&self) -> &'static str {
        "pomdp"
    }
    fn about(&self) -> &'static str {
        "any discrete POMDP from a Cassandra .pomdp file (--domain pomdp:FILE); measured by the discounted return"
    }
    fn measure(&self) -> Measure {
        Measure::DiscountedReturn
    }
    fn recipes(&self) -> &'static str {
        "pomdp-file"
    }
    fn model_files(&self) -> bool {
        true
    }
    fn figure(&self) -> &'static str {
        "pomdp"
    }
    fn problem(&self, config: &serde_json::Value) -> Result<String> {
        let file = Path::new(file_of(config)?);
        Ok(file.file_name().map_or_else(|| file.display().to_string(), |n| n.to_string_lossy().into_owned()))
    }
    fn problem_key(&self, config: &serde_json::Value) -> Result<String> {
        // The file's contents: its name and the hash its runs recorded.
        let fnv = config.get("pomdp").and_then(|p| p.get("file_fnv")).and_then(|f| f.as_str()).unwrap_or("");
        Ok(format!("{} (FNV-1a {fnv})", self.problem(config)?))
    }
    fn references(&self, config: &serde_json::Value) -> Result<Vec<ReferenceValue>> {
        let file = Path::new(file_of(config)?);
        if !file.is_file() {
            tracing::warn!(
                "the model file {} is not there (runs from another machine or checkout?): no references; pass --domain pomdp:FILE to name where it is now",
                file.display()
            );
            return Ok(Vec::new());
        }
        let mut refs = read_references(file)?;
        refs.extend(qmdp_reference(config));
        Ok(refs)
    }
    fn relocate(&self, config: &mut serde_json::Value, file: &str) -> Result<()> {
        let was = file_of(config)?.to_string();
        let recorded = config.pointer("/pomdp/file_fnv").and_then(|f| f.as_str()).unwrap_or("").to_string();
        let fnv = file_hash(Path::new(file))?;
        ensure!(
            recorded.is_empty() || recorded == fnv,
            "{file} is not the model the run played ({was}): its FNV-1a is {fnv}, the run recorded {recorded}"
        );
        config["pomdp"]["file"] = file.into();
        Ok(())
    }
}

/// Episodes of the QMDP row of a file's table.
pub const QMDP_EPISODES: u64 = 1000;

/// The QMDP policy's mean discounted return on the file a run's config names, over
/// [`QMDP_EPISODES`] episodes of the run's horizon in our simulator (seeds 0, 1, ...): the
/// baseline every file gets without a solver. `None`, with a warning, when the file is no
/// longer where the run read it, or differs from it (runs moved to another machine).
fn qmdp_reference(config: &serde_json::Value) -> Option<ReferenceValue> {
    let read = || -> Result<ReferenceValue> {
        let pomdp: PomdpFileConfig = serde_json::from_value(config.get("pomdp").cloned().unwrap_or_default())
            .context("the config's pomdp section")?;
        let model = pomdp.load()?;
        let qmdp = pomdp_env::Qmdp::solve(&model, 1e-9, 100_000);
        let returns = pomdp_env::qmdp_returns(&model, &qmdp, pomdp.horizon, QMDP_EPISODES, 0)?;
        Ok(ReferenceValue {
            label: "QMDP policy".into(),
            level: returns.iter().sum::<f64>() / returns.len().max(1) as f64,
            source: format!(
                "the QMDP policy on the exact belief in our simulator, {QMDP_EPISODES} episodes of {} steps, seeds 0-{} (pomdp_env::qmdp_returns)",
                pomdp.horizon,
                QMDP_EPISODES - 1
            ),
        })
    };
    read().map_err(|e| tracing::warn!("no QMDP row: {e:#}")).ok()
}

/// The absolute form of `--domain pomdp:FILE`'s file, so that a run directory's config names
/// it wherever the run is resumed from.
pub fn model_file_arg(domain: &str) -> Result<String> {
    let file = domain
        .strip_prefix("pomdp:")
        .with_context(|| format!("--domain {domain:?}: expected pomdp:FILE (a Cassandra .pomdp file)"))?;
    ensure!(!file.is_empty(), "--domain pomdp:FILE needs a file");
    let path = Path::new(file);
    let abs = std::fs::canonicalize(path).with_context(|| format!("--domain pomdp:{file}: no such file"))?;
    abs.to_str().map(str::to_string).with_context(|| format!("{} is not a UTF-8 path", abs.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiger_text() -> String {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../pomdp-classics/models/tiger.pomdp");
        std::fs::read_to_string(p).unwrap()
    }

    fn tmp(name: &str) -> std::path::PathBuf {
        let d =
            std::env::temp_dir().join(format!("experiments-pomdp-file-unit-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn tiger_file(dir: &Path, text: &str) -> String {
        let p = dir.join("tiger.pomdp");
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    }

    #[test]
    fn resolving_reads_the_file_sets_the_discount_and_records_the_hash() {
        let dir = tmp("bind");
        let text = tiger_text();
        let file = tiger_file(&dir, &text);
        let mut c = FileExpertConfig::default();
        c.set_model_file(&file).unwrap();
        c.bind_files().unwrap();
        assert_eq!(c.a3c.ac.gamma, 0.95);
        assert_eq!(c.pomdp.file_fnv, run::fnv_hex(text.as_bytes()));
        // A file that changed after resolution is refused by name.
        std::fs::write(&file, text.replace("-100", "-90")).unwrap();
        let err = format!("{:#}", c.pomdp.load().unwrap_err());
        assert!(err.contains("changed since"), "{err}");
        // Resolving a run's config again (evaluation, resuming) keeps its hash and refuses too.
        let err = format!("{:#}", c.bind_files().unwrap_err());
        assert!(err.contains("changed since"), "{err}");
        // A new model file for a new run records its own hash.
        let other = dir.join("other.pomdp");
        std::fs::write(&other, text.replace("-100", "-90")).unwrap();
        c.set_model_file(other.to_str().unwrap()).unwrap();
        c.bind_files().unwrap();
        assert_eq!(c.pomdp.file_fnv, run::fnv_hex(text.replace("-100", "-90").as_bytes()));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_bad_file_is_refused_with_its_line() {
        let dir = tmp("bad");
        let text = tiger_text();
        // A row of O that sums to 1.1, the file's line 24 (the last entry of the row).
        let bad = text.replace("tiger-left : hear-left 0.85", "tiger-left : hear-left 0.95");
        let line =
            bad.lines().position(|l| l.starts_with("O: listen : tiger-left : hear-right")).unwrap() + 1;
        let file = tiger_file(&dir, &bad);
        let mut c = FileDaggerConfig::default();
        c.set_model_file(&file).unwrap();
        let err = format!("{:#}", c.bind_files().unwrap_err());
        assert!(err.contains(&format!("line {line}")) && err.contains("sums to"), "{err}");
        let mut none = FileDaggerConfig::default();
        assert!(format!("{:#}", none.pomdp.bind().unwrap_err()).contains("--domain pomdp:FILE"));
        assert!(model_file_arg("tiger.pomdp").is_err(), "a domain without the pomdp: prefix");
        assert!(model_file_arg("pomdp:/no/such/file.pomdp").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_belief_view_observes_the_belief_and_keeps_the_files_episode() {
        use rl_core::Observation;
        let model = Arc::new(PomdpModel::parse(&tiger_text()).unwrap());
        let mut plain = PomdpEnv::new(model.clone(), 10).unwrap();
        let mut view = BeliefView(PomdpEnv::new(model, 10).unwrap());
        assert_eq!(view.spec().obs_dim, 2);
        let (mut feats, mut belief) = (vec![f32::NAN; 2], vec![f32::NAN; 2]);
        plain.reset(Some(7)).unwrap();
        let mut obs = view.reset(Some(7)).unwrap();
        for (t, action) in [0usize, 0, 0, 1, 0, 0, 2].into_iter().enumerate() {
            obs.write_features(&mut feats);
            plain.write_belief(&mut belief);
            assert_eq!(feats, belief, "step {t}");
            let (a, b) = (plain.step(action).unwrap(), view.step(action).unwrap());
            assert_eq!((a.reward, a.terminated, a.truncated), (b.reward, b.terminated, b.truncated));
            obs = b.obs;
        }
        assert_eq!(plain.discounted_return(), view.discounted_return().unwrap());
    }

    #[test]
    fn the_experts_read_the_belief_and_the_state() {
        let model = Arc::new(PomdpModel::parse(&tiger_text()).unwrap());
        let mut env = PomdpEnv::new(model, 10).unwrap();
        let obs = env.reset(Some(3)).unwrap();
        let mut x = vec![f32::NAN; 2];
        FileFeatures::Belief.write(&env, &obs, &mut x);
        assert_eq!(x, [0.5, 0.5]);
        let obs = env.step(0).unwrap().obs;
        FileFeatures::Belief.write(&env, &obs, &mut x);
        // One listen: 0.85 on the side heard.
        let heard = obs.0.unwrap() as usize;
        assert!((x[heard] - 0.85).abs() < 1e-6, "{x:?}");
        FileFeatures::State.write(&env, &obs, &mut x);
        assert_eq!(x[env.state()], 1.0);
        assert_eq!(x.iter().sum::<f32>(), 1.0);
    }

    #[test]
    fn shaping_floors_then_scales_the_training_rewards() {
        let s = Shaping { reward_scale: 0.1, reward_floor: Some(-1.0) };
        for (r, shaped) in [(-10.0, -0.1), (-1.0, -0.1), (0.0, 0.0), (10.0, 1.0)] {
            assert!((s.apply(r) - shaped).abs() < 1e-6, "{r}: {}", s.apply(r));
        }
        assert_eq!(Shaping::NONE.apply(-100.0), -100.0);
        assert!(Shaping { reward_scale: 0.0, reward_floor: None }.validate().is_err());
        assert!(Shaping { reward_scale: 1.0, reward_floor: Some(f32::NAN) }.validate().is_err());
    }

    #[test]
    fn the_evaluation_measures_the_files_own_rewards() {
        // Two fresh experts of one seed have the same network, so their evaluations agree
        // exactly unless the shaped one evaluated on its shaped rewards.
        let dir = tmp("shaped-eval");
        let file = tiger_file(&dir, &tiger_text());
        let eval = |shaping: Shaping| {
            let mut c = FileExpertConfig {
                run: RunConfig::greedy_tenths(2_000),
                shaping,
                a3c: A3cConfig { workers: 1, envs_per_worker: 2, hidden: vec![8], ..file_a3c() },
                ..Default::default()
            };
            c.pomdp.horizon = 20;
            c.set_model_file(&file).unwrap();
            c.bind_files().unwrap();
            let mut t = expert(&c, 1, FileFeatures::Belief).unwrap();
            t.evaluate(16, 2, false).unwrap().mean_discounted_return.unwrap()
        };
        let own = eval(Shaping::NONE);
        assert_eq!(own, eval(Shaping { reward_scale: 0.01, reward_floor: Some(-1.0) }));
        // Tiger's listening alone costs 1 a step, so a return near 0 would be a shaped one.
        assert!(own < -5.0, "{own}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_expert_trains_on_a_file_and_its_evaluation_reports_the_discounted_return() {
        let dir = tmp("train");
        let file = tiger_file(&dir, &tiger_text());
        let mut c = FileExpertConfig {
            run: RunConfig::greedy_tenths(2_000),
            a3c: A3cConfig { workers: 1, envs_per_worker: 2, hidden: vec![8], ..file_a3c() },
            ..Default::default()
        };
        c.pomdp.horizon = 20;
        c.set_model_file(&file).unwrap();
        c.bind_files().unwrap();
        let mut t = expert(&c, 1, FileFeatures::Belief).unwrap();
        t.train_until(2_000, &mut |_| {}).unwrap();
        let e = t.evaluate(8, 2, true).unwrap();
        let r = e.mean_discounted_return.unwrap();
        // Every step of Tiger is worth between −100 and 10.
        let bound = (1.0 - 0.95f64.powi(20)) / 0.05;
        assert!(r >= -100.0 * bound && r <= 10.0 * bound, "{r}");
        assert_eq!(e.truncations, 8, "Tiger has no terminal state: every episode is truncated");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
