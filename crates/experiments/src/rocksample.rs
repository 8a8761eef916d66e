//! The paper's agents on the second domain, RockSample(n, k) (crate `rock-sample`), with no
//! change to `agents`:
//! - `rocksample-pomdp-expert`: A3C on the exact belief (the rover's cell one-hot and the
//!   belief, as the `k` per-rock marginals or the `2^k` configuration probabilities);
//! - `rocksample-mdp-expert`: A3C on the full state (cell and rocks);
//! - `rocksample-dagger-pomdp` / `rocksample-dagger-mdp`: DAgger to an LSTM learner on
//!   observation-action histories (`dagger.history`: 16 steps or `"full"`), the expert queried
//!   on every step the learner visits, in the encoding it was trained on;
//! - `rocksample-bc-pomdp`: behaviour cloning from the POMDP expert (DAgger with β = 1).
//!
//! The imitation agents are [`imitation`]'s, shared by every domain; this module gives them
//! RockSample's environment and experts ([`Imitation`] for [`RockDaggerConfig`]).
//!
//! Every agent runs on a [`RockRunEnv`]: a [`RockBeliefEnv`] (the simulator and its exact
//! belief, tracked at every step; about 100 ns) whose training rewards the experts' recipe
//! may shape. The RockSample literature reports the discounted return `Σ γ^t r_t` in the
//! problem's own rewards, so the environment names its discount and reports that return
//! (`rl_core::Env::discounted_return`), and `agents`' evaluation puts it on the curve and in
//! the manifest (`eval/discounted_return`) whatever the shaping. The trainers' own success
//! count is the exit rate: an episode that ends by exiting east, the only terminal step with
//! a positive reward.
//!
//! The defaults are the recipe of `configs/rocksample/<agent>.json` (the tests check they are
//! the same). A3C's discount is the problem's 0.95, so that the critic estimates exactly the
//! return that is measured.

use agents::Trainer;
use agents::a3c::{A3c, A3cConfig};
use agents::actor_critic::ActorCriticConfig;
use agents::dagger::{DaggerConfig, MlpExpert};
use agents::history::HistoryLen;
use agents::trainer::{EnvFactory, Features};
use agents::{MlpActorCritic, MlpShape};
use anyhow::{Context, Result, bail, ensure};
use rl_core::{Env, EnvSpec, Privileged, Step};
use rock_sample::{BeliefInput, ILLEGAL_PENALTY, Qmdp, RockBeliefEnv, RockObs, RockSample, RockSampleError};
use serde::{Deserialize, Serialize};

use crate::contract::{
    Agent, AgentConfig, Domain, Entry, ExpertRun, Measure, PolicySpec, ReferenceValue, Row, RunConfig,
};
use crate::imitation::{self, Bc, Imitation};
use crate::run::RunDir;

/// A standard instance, by the name its configs use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Instance {
    /// RockSample(4, 4).
    #[serde(rename = "4_4")]
    R4x4,
    /// RockSample(5, 5).
    #[serde(rename = "5_5")]
    R5x5,
    /// RockSample(7, 8), the instance the targets are stated on.
    #[default]
    #[serde(rename = "7_8")]
    R7x8,
}

impl Instance {
    /// The model.
    pub fn model(self) -> RockSample {
        match self {
            Instance::R4x4 => RockSample::instance_4_4(),
            Instance::R5x5 => RockSample::instance_5_5(),
            Instance::R7x8 => RockSample::instance_7_8(),
        }
    }
}

impl Instance {
    /// `RockSample(7,8)`.
    pub fn title(self) -> String {
        let m = self.model();
        format!("RockSample({},{})", m.n(), m.k())
    }
}

/// The discounted return of a SARSOP policy on RockSample(7,8), measured for this project
/// (`docs/results/rocksample.md`, "SARSOP on the same instance"): the solver of Kurniawati,
/// Hsu and Lee built from its public source, run for 300 s on the `RockSample_7_8.pomdpx` it
/// ships (whose start bound `V_MDP(b₀)` = 28.5048 is this crate's to every digit), its policy
/// simulated 10,000 times for 100 steps: 21.40, 95% interval 21.29–21.51. The literature's
/// "about 21.3" is that value.
pub const SARSOP_7_8: f64 = 21.40;

/// SARSOP's discounted return on `instance`, measured for this project, with how it was
/// measured (`docs/results/rocksample.md`). (4,4) and (5,5) have no instance file of the
/// solver's, and their sensors (the authors' generator scripts) need not be those of the
/// published figures, so SARSOP was run on this crate's own model of each.
pub fn sarsop(instance: Instance) -> (f64, &'static str) {
    match instance {
        Instance::R7x8 => {
            (SARSOP_7_8, "its 300 s policy on the solver's own RockSample_7_8.pomdpx, 10,000 simulations")
        }
        // Bounds 17.9245 and 17.9249 when it stopped at its target precision (0.44 s).
        Instance::R4x4 => (17.90, "its converged policy on this crate's model, 10,000 simulations"),
        // Bounds 19.2369 and 20.4191 after 120 s.
        Instance::R5x5 => (19.15, "its 120 s policy on this crate's model, 10,000 simulations"),
    }
}

/// The reference values of an instance: SARSOP's measured value ([`sarsop`]) and the QMDP
/// upper bound `V_QMDP(b₀)` at the start belief, computed by `rock_sample::Qmdp` (value
/// iteration to the exact fixed point; well under a second on (7,8)).
pub fn references(instance: Instance) -> Vec<ReferenceValue> {
    let qmdp = Qmdp::solve(&instance.model(), 0.0, 10_000);
    let (sarsop, source) = sarsop(instance);
    vec![
        ReferenceValue { label: "SARSOP".into(), level: sarsop, source: source.into() },
        ReferenceValue {
            label: "QMDP bound".into(),
            level: qmdp.start_bound(),
            source: "V_QMDP(b₀), computed by rock_sample::Qmdp".into(),
        },
    ]
}

/// RockSample(n, k) (crate `rock-sample`): measured by the discounted return, against SARSOP's
/// value and the QMDP bound on the runs' instance.
#[derive(Debug)]
pub struct RockSampleDomain;

/// The RockSample domain, as its agents' entries name it.
pub static ROCKSAMPLE: RockSampleDomain = RockSampleDomain;

fn instance_of(config: &serde_json::Value) -> Result<Instance> {
    let i = config.get("instance").context("the config names no RockSample instance")?;
    serde_json::from_value(i.clone()).context("the config's RockSample instance")
}

impl Domain for RockSampleDomain {
    fn name(&self) -> &'static str {
        "rocksample"
    }
    fn about(&self) -> &'static str {
        "RockSample(n, k) (Smith and Simmons, 2004); measured by the discounted return against SARSOP and QMDP"
    }
    fn measure(&self) -> Measure {
        Measure::DiscountedReturn
    }
    fn recipes(&self) -> &'static str {
        "rocksample"
    }
    fn figure(&self) -> &'static str {
        "rocksample"
    }
    fn problem(&self, config: &serde_json::Value) -> Result<String> {
        Ok(instance_of(config)?.title())
    }
    fn references(&self, config: &serde_json::Value) -> Result<Vec<ReferenceValue>> {
        Ok(references(instance_of(config)?))
    }
}

/// The form of the belief in the POMDP expert's input (after the one-hot cell).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RockBeliefForm {
    /// `P(rock i good)` per rock: lossless from the uniform prior (the belief is a product).
    #[default]
    Marginals,
    /// The probability of each of the `2^k` configurations.
    Configurations,
}

impl RockBeliefForm {
    fn input(self) -> BeliefInput {
        match self {
            RockBeliefForm::Marginals => BeliefInput::Marginals,
            RockBeliefForm::Configurations => BeliefInput::Configurations,
        }
    }
}

/// The environment every RockSample agent runs on: the simulator with its exact belief
/// ([`RockBeliefEnv`]; its privileged features are the belief), its step rewards changed by
/// the experts' training shaping, its discounted return the problem's own.
#[derive(Clone, Debug)]
pub struct RockRunEnv {
    env: RockBeliefEnv,
    shaping: Shaping,
}

impl RockRunEnv {
    /// An environment over `model` whose privileged features are the belief in `form`, its
    /// training rewards changed by `shaping` (its discounted return is not).
    pub fn new(model: RockSample, form: RockBeliefForm, shaping: Shaping) -> RockRunEnv {
        RockRunEnv { env: RockBeliefEnv::from_model(model, form.input()), shaping }
    }

    /// The simulator and its belief.
    pub fn inner(&self) -> &RockBeliefEnv {
        &self.env
    }
}

impl Env for RockRunEnv {
    type Obs = RockObs;
    type Error = RockSampleError;
    fn spec(&self) -> EnvSpec {
        self.env.spec()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<RockObs, RockSampleError> {
        self.env.reset(seed)
    }
    fn step(&mut self, action: usize) -> Result<Step<RockObs>, RockSampleError> {
        let mut step = self.env.step(action)?;
        if step.terminated && f64::from(step.reward) == ILLEGAL_PENALTY {
            step.reward = self.shaping.illegal_reward;
        }
        step.reward *= self.shaping.reward_scale;
        Ok(step)
    }
    fn discount(&self) -> Option<f64> {
        Some(self.env.sim().model().discount())
    }
    fn discounted_return(&self) -> Option<f64> {
        Some(self.env.discounted_return())
    }
}

impl Privileged for RockRunEnv {
    fn privileged_dim(&self) -> usize {
        self.env.privileged_dim()
    }
    fn write_privileged(&self, out: &mut [f32]) {
        self.env.write_privileged(out);
    }
}

/// How the experts' training rewards differ from the problem's (evaluation always measures
/// the problem's own discounted return).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Shaping {
    /// The factor on every reward (1: the problem's ±10).
    // Deviation from the Finger recipe: with rewards of ±10 the critic's loss dominates the
    // clipped gradient (value loss ≈ 40 at the start); a tenth keeps its targets near 1.
    pub reward_scale: f32,
    /// The reward of an illegal action (a move off the west, north or south edge, a sample
    /// where there is no rock) before scaling; the problem's is −100, and the episode ends
    /// either way.
    // Deviation from the problem: with −100, a freshly initialised policy (which samples on
    // an empty cell once in 13 steps) learns only to walk east at once, the one sure way to
    // avoid it, and never finds the rocks. Any value below 0 keeps illegal actions dominated
    // (exiting east from any cell is worth more than 0), so the optimal policy is the same.
    pub illegal_reward: f32,
}

impl Default for Shaping {
    fn default() -> Self {
        Self { reward_scale: 0.1, illegal_reward: -10.0 }
    }
}

impl Shaping {
    /// The problem's own rewards (DAgger, which uses none).
    pub const NONE: Shaping = Shaping { reward_scale: 1.0, illegal_reward: ILLEGAL_PENALTY as f32 };

    fn validate(&self) -> Result<()> {
        ensure!(
            self.reward_scale.is_finite() && self.reward_scale > 0.0,
            "shaping.reward_scale must be finite and > 0 (got {})",
            self.reward_scale
        );
        ensure!(
            self.illegal_reward.is_finite() && self.illegal_reward < 0.0,
            "shaping.illegal_reward must be finite and < 0 (got {})",
            self.illegal_reward
        );
        Ok(())
    }
}

/// What an expert reads: the belief in a form, or the full state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RockFeatures {
    /// The POMDP expert: one-hot cell and the belief.
    Belief(RockBeliefForm),
    /// The MDP expert: the cell one-hot, then each rock 1 if good, 0 if bad.
    // One-hot as the POMDP expert's cell: with `[x/(n-1), y/(n-1), rocks]` (the simulator's
    // privileged features) the MDP expert settled on exiting at once on RockSample(7,8)
    // (7.35 after 5M steps, one seed).
    State,
}

impl RockFeatures {
    /// Length of the input over `model`.
    pub fn len(self, model: &RockSample) -> usize {
        match self {
            RockFeatures::Belief(f) => RockBeliefEnv::input_dim(model, f.input()),
            RockFeatures::State => model.n_cells() + model.k(),
        }
    }
}

impl Features<RockRunEnv> for RockFeatures {
    fn dim(&self, env: &RockRunEnv) -> usize {
        self.len(env.env.sim().model())
    }
    fn write(&self, env: &RockRunEnv, _obs: &RockObs, out: &mut [f32]) {
        match *self {
            RockFeatures::Belief(f) => RockBeliefEnv::write_belief_input(env.env.belief(), f.input(), out),
            RockFeatures::State => {
                let sim = env.env.sim();
                let model = sim.model();
                let state = sim.state();
                let (cells, rocks) = out.split_at_mut(model.n_cells());
                cells.fill(0.0);
                cells[model.cell(state.pos)] = 1.0;
                for (i, v) in rocks.iter_mut().enumerate() {
                    *v = (state.rocks >> i & 1) as f32;
                }
            }
        }
    }
}

/// A3C for RockSample: 20-step rollouts, both schedules annealed (the Finger experts'
/// recipe), the problem's discount 0.95, a smaller trunk (the inputs are 10 to 305 values)
/// and a strong entropy bonus.
fn rock_a3c() -> A3cConfig {
    A3cConfig {
        ac: ActorCriticConfig {
            rollout_len: 20,
            gamma: rock_sample::DISCOUNT as f32,
            // Measured on RockSample(7,8), one seed each (docs/results/rocksample.md): with
            // 0.01 (Finger's) the policy settles on exiting at once (7.35); with 0.1, 11.7
            // after 20M steps; with 0.3 (on rewards scaled by 0.1), 18.6 after 10M.
            // Over 5 seeds with 0.3: 18.22 after 10M, 21.23 (99% of SARSOP) after 40M.
            entropy_coef: 0.3,
            lr_anneal: true,
            entropy_anneal: true,
            ..ActorCriticConfig::default()
        },
        hidden: vec![128, 128],
        ..A3cConfig::default()
    }
}

/// The config of `rocksample-pomdp-expert` (`configs/rocksample/rocksample-pomdp-expert.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RockPomdpExpertConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// The instance.
    pub instance: Instance,
    /// The form of the belief in the input.
    pub belief: RockBeliefForm,
    /// How the training rewards differ from the problem's.
    pub shaping: Shaping,
    /// A3C's hyperparameters.
    pub a3c: A3cConfig,
}

impl Default for RockPomdpExpertConfig {
    fn default() -> Self {
        Self {
            // Measured on RockSample(7,8) over 5 seeds: 18.22 after 10M steps, 21.23 after 40M
            // (the sweep of docs/results/rocksample.md).
            run: RunConfig::greedy_tenths(40_000_000),
            instance: Instance::R7x8,
            belief: RockBeliefForm::Marginals,
            shaping: Shaping::default(),
            a3c: rock_a3c(),
        }
    }
}

/// The config of `rocksample-mdp-expert` (`configs/rocksample/rocksample-mdp-expert.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RockMdpExpertConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// The instance.
    pub instance: Instance,
    /// How the training rewards differ from the problem's.
    pub shaping: Shaping,
    /// A3C's hyperparameters.
    pub a3c: A3cConfig,
}

impl Default for RockMdpExpertConfig {
    fn default() -> Self {
        Self {
            run: RunConfig::greedy_tenths(5_000_000),
            instance: Instance::R7x8,
            shaping: Shaping::default(),
            a3c: rock_a3c(),
        }
    }
}

/// The config of `rocksample-dagger-pomdp` and `rocksample-dagger-mdp`
/// (`configs/rocksample/rocksample-dagger-*.json`; `-full-history` sets `dagger.history`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RockDaggerConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// The instance (must be the expert run's).
    pub instance: Instance,
    /// DAgger's hyperparameters.
    pub dagger: DaggerConfig,
}

impl Default for RockDaggerConfig {
    fn default() -> Self {
        // The Finger DAgger recipe's schedule options (`dagger.rs`): greedy rollouts and the
        // learning rate decayed to a tenth over the budget. 30 k steps: at that budget the
        // 16-step learner played its expert's return on every seed measured, on (7,8) and (4,4)
        // (docs/results/rocksample.md).
        Self {
            run: RunConfig::greedy_tenths(30_000),
            instance: Instance::R7x8,
            dagger: DaggerConfig {
                epochs_per_iter: 4.0,
                max_updates_per_iter: 200,
                rollout_greedy: true,
                lr_decay_steps: 30_000,
                lr_final_frac: 0.1,
                ..DaggerConfig::default()
            },
        }
    }
}

macro_rules! a3c_config {
    ($t:ty) => {
        impl AgentConfig for $t {
            fn run(&self) -> &RunConfig {
                &self.run
            }
            fn run_mut(&mut self) -> &mut RunConfig {
                &mut self.run
            }
            fn validate(&self) -> Result<()> {
                self.shaping.validate()?;
                Ok(self.a3c.validate()?)
            }
            fn threads(&self) -> usize {
                self.a3c.workers
            }
        }
    };
}
a3c_config!(RockPomdpExpertConfig);
a3c_config!(RockMdpExpertConfig);

impl AgentConfig for RockDaggerConfig {
    fn run(&self) -> &RunConfig {
        &self.run
    }
    fn run_mut(&mut self) -> &mut RunConfig {
        &mut self.run
    }
    fn validate(&self) -> Result<()> {
        Ok(self.dagger.validate()?)
    }
    fn threads(&self) -> usize {
        1
    }
    fn set_history(&mut self, history: HistoryLen) -> Result<()> {
        self.dagger.history = history;
        Ok(())
    }
}

fn factory(instance: Instance, form: RockBeliefForm, shaping: Shaping) -> EnvFactory<RockRunEnv> {
    let model = instance.model();
    Box::new(move || RockRunEnv::new(model.clone(), form, shaping))
}

fn pomdp_expert(c: &RockPomdpExpertConfig, seed: u64, _: Option<ExpertRun<'_>>) -> Result<Box<dyn Trainer>> {
    let make = factory(c.instance, c.belief, c.shaping);
    Ok(Box::new(A3c::new(c.a3c.clone(), c.run.env_steps, seed, make, RockFeatures::Belief(c.belief))?))
}

fn mdp_expert(c: &RockMdpExpertConfig, seed: u64, _: Option<ExpertRun<'_>>) -> Result<Box<dyn Trainer>> {
    let make = factory(c.instance, RockBeliefForm::Marginals, c.shaping);
    Ok(Box::new(A3c::new(c.a3c.clone(), c.run.env_steps, seed, make, RockFeatures::State)?))
}

/// A trained RockSample expert: its network, what it reads, and its instance.
#[derive(Clone, Debug)]
pub struct LoadedRockExpert {
    /// The agent that trained it.
    pub agent: String,
    /// Its instance.
    pub instance: Instance,
    /// What it reads.
    pub features: RockFeatures,
    /// Its actor-critic.
    pub net: MlpActorCritic,
}

impl LoadedRockExpert {
    /// Loads the expert of `expert` (its latest checkpoint): a run of one of the two
    /// RockSample experts.
    pub fn load(expert: ExpertRun<'_>) -> Result<LoadedRockExpert> {
        let dir = expert.dir;
        let run = RunDir::open(dir)?;
        let agent = run.manifest()?.agent;
        let (instance, features, a3c) = if expert.agent == &POMDP_EXPERT as &dyn Agent {
            let c: RockPomdpExpertConfig = run.config()?;
            (c.instance, RockFeatures::Belief(c.belief), c.a3c)
        } else if expert.agent == &MDP_EXPERT as &dyn Agent {
            let c: RockMdpExpertConfig = run.config()?;
            (c.instance, RockFeatures::State, c.a3c)
        } else {
            bail!("{} holds a {agent} run, not a RockSample expert", dir.display())
        };
        let model = instance.model();
        let shape =
            MlpShape { d_in: features.len(&model), n_actions: model.n_actions(), trunk: a3c.hidden.clone() };
        let net = crate::run::load_a3c_net(&run, &shape)?;
        Ok(LoadedRockExpert { agent, instance, features, net })
    }
}

impl Imitation for RockDaggerConfig {
    type Env = RockRunEnv;
    type Expert = MlpExpert<RockFeatures>;
    fn dagger(&self) -> &DaggerConfig {
        &self.dagger
    }
    fn dagger_mut(&mut self) -> &mut DaggerConfig {
        &mut self.dagger
    }
    fn learner_env(&self) -> Result<EnvFactory<RockRunEnv>> {
        Ok(factory(self.instance, RockBeliefForm::Marginals, Shaping::NONE))
    }
    fn load_expert(&self, run: ExpertRun<'_>) -> Result<Self::Expert> {
        let e = LoadedRockExpert::load(run)?;
        ensure!(
            e.instance == self.instance,
            "the imitation run is configured for instance {:?}, but the expert in {} was trained on {:?}",
            self.instance,
            run.dir.display(),
            e.instance
        );
        Ok(MlpExpert::new(e.net, e.features))
    }
}

// The same agents on a second domain. Their runs are not Finger policies; their rows are
// RockSample's (its own figure and table, never Fig. 2), and `experiments eval RUN --greedy`
// evaluates them. Their claims are targets of ours (against SARSOP and QMDP), not the paper's.

const OTHER_DOMAIN: PolicySpec =
    PolicySpec::OtherDomain { domain: "RockSample", eval: "experiments eval RUN --greedy" };

/// `rocksample-pomdp-expert`: A3C on the exact belief.
pub static POMDP_EXPERT: Entry<RockPomdpExpertConfig> = Entry {
    name: "rocksample-pomdp-expert",
    about: "RockSample: A3C actor-critic on the exact belief (the POMDP expert)",
    domain: &ROCKSAMPLE,
    expert: None,
    defaults: RockPomdpExpertConfig::default,
    build: pomdp_expert,
    policy: |_| OTHER_DOMAIN,
    rows: &[Row {
        name: "rocksample-pomdp-expert",
        full_history: false,
        claim: "target: within 5% of SARSOP's discounted return on the same instance (measured)",
    }],
};

/// `rocksample-mdp-expert`: A3C on the full state.
pub static MDP_EXPERT: Entry<RockMdpExpertConfig> = Entry {
    name: "rocksample-mdp-expert",
    about: "RockSample: A3C actor-critic on the full state (the MDP expert)",
    domain: &ROCKSAMPLE,
    expert: None,
    defaults: RockMdpExpertConfig::default,
    build: mdp_expert,
    policy: |_| OTHER_DOMAIN,
    rows: &[Row {
        name: "rocksample-mdp-expert",
        full_history: false,
        claim: "the full-state expert DAgger-MDP imitates (no target of its own)",
    }],
};

/// `rocksample-dagger-pomdp`: DAgger from the POMDP expert.
pub static DAGGER_POMDP: Entry<RockDaggerConfig> = Entry {
    name: "rocksample-dagger-pomdp",
    about: "RockSample: DAgger, LSTM on histories imitating the belief expert (--expert a rocksample-pomdp-expert run)",
    domain: &ROCKSAMPLE,
    expert: Some(&POMDP_EXPERT),
    defaults: RockDaggerConfig::default,
    build: imitation::build,
    policy: |_| OTHER_DOMAIN,
    rows: &[
        Row {
            name: "rocksample-dagger-pomdp",
            full_history: false,
            claim: "target: within 5% of the POMDP expert",
        },
        Row {
            name: "rocksample-dagger-pomdp-full-history",
            full_history: true,
            claim: "not in the paper: DAgger from the POMDP expert with the LSTM state carried over the whole episode",
        },
    ],
};

/// `rocksample-dagger-mdp`: DAgger from the MDP expert.
pub static DAGGER_MDP: Entry<RockDaggerConfig> = Entry {
    name: "rocksample-dagger-mdp",
    about: "RockSample: DAgger, LSTM on histories imitating the full-state expert (--expert a rocksample-mdp-expert run)",
    domain: &ROCKSAMPLE,
    expert: Some(&MDP_EXPERT),
    defaults: RockDaggerConfig::default,
    build: imitation::build,
    policy: |_| OTHER_DOMAIN,
    rows: &[
        Row {
            name: "rocksample-dagger-mdp",
            full_history: false,
            claim: "target: measurably below DAgger from the POMDP expert",
        },
        Row {
            name: "rocksample-dagger-mdp-full-history",
            full_history: true,
            claim: "not in the paper: DAgger from the MDP expert with the LSTM state carried over the whole episode",
        },
    ],
};

/// `rocksample-bc-pomdp`: behaviour cloning from the POMDP expert ([`imitation::Bc`]).
pub static BC_POMDP: Entry<Bc<RockDaggerConfig>> = Entry {
    name: "rocksample-bc-pomdp",
    about: "RockSample: behaviour cloning, LSTM on histories fitted to the belief expert's own rollouts, no DAgger (--expert a rocksample-pomdp-expert run)",
    domain: &ROCKSAMPLE,
    expert: Some(&POMDP_EXPERT),
    defaults: Bc::default,
    build: imitation::build_bc,
    policy: |_| OTHER_DOMAIN,
    rows: &[Row {
        name: "rocksample-bc-pomdp",
        full_history: false,
        claim: "not in the paper: behaviour cloning from the POMDP expert, to measure what DAgger adds",
    }],
};

#[cfg(test)]
mod tests {
    use super::*;
    use rock_sample::{Action, DISCOUNT};

    #[test]
    fn shaping_changes_the_training_rewards_and_not_the_discounted_return() {
        let model = RockSample::instance_4_4();
        let mut env = RockRunEnv::new(model.clone(), RockBeliefForm::Marginals, Shaping::default());
        assert_eq!(env.discount(), Some(DISCOUNT));
        let k = model.k();
        // East three times, then exit: +10 at step 4, scaled to +1 in training.
        env.reset(Some(0)).unwrap();
        for t in 0..4 {
            let step = env.step(Action::East.index(k)).unwrap();
            assert_eq!(step.reward, if t == 3 { 1.0 } else { 0.0 });
            assert_eq!(step.terminated, t == 3);
        }
        let exited = env.discounted_return().unwrap();
        assert!((exited - 10.0 * DISCOUNT.powi(3)).abs() < 1e-12, "{exited}");
        // An illegal first action: −100 in the problem, −10 × 0.1 in training.
        env.reset(Some(1)).unwrap();
        assert_eq!(env.discounted_return(), Some(0.0));
        assert_eq!(env.step(Action::West.index(k)).unwrap().reward, -1.0);
        assert_eq!(env.discounted_return(), Some(ILLEGAL_PENALTY));
    }

    #[test]
    fn the_state_features_are_the_cell_one_hot_and_the_rocks() {
        let model = RockSample::instance_4_4();
        let mut env = RockRunEnv::new(model.clone(), RockBeliefForm::Marginals, Shaping::NONE);
        env.reset(Some(4)).unwrap();
        let obs = env.step(Action::North.index(model.k())).unwrap().obs;
        let f = RockFeatures::State;
        let mut x = vec![f32::NAN; f.len(&model)];
        f.write(&env, &obs, &mut x);
        assert_eq!(x.len(), 16 + 4);
        assert_eq!(x[..16].iter().sum::<f32>(), 1.0);
        assert_eq!(x[model.cell(obs.pos)], 1.0);
        let rocks = env.inner().sim().state().rocks;
        for i in 0..4 {
            assert_eq!(x[16 + i], (rocks >> i & 1) as f32);
        }
        let b = RockFeatures::Belief(RockBeliefForm::Configurations);
        assert_eq!(b.len(&model), 16 + 16);
    }

    #[test]
    fn evaluation_reports_the_problems_return_not_the_shaped_one() {
        let c = RockPomdpExpertConfig {
            instance: Instance::R4x4,
            a3c: A3cConfig { workers: 1, envs_per_worker: 2, hidden: vec![8], ..rock_a3c() },
            ..Default::default()
        };
        let mut t = pomdp_expert(&c, 5, None).unwrap();
        let e = t.evaluate(7, 3, true).unwrap();
        // The same episodes on unshaped environments: the same actions (the policy reads the
        // belief, not the rewards), so the same discounted return.
        let plain = RockPomdpExpertConfig { shaping: Shaping::NONE, ..c };
        let want = pomdp_expert(&plain, 5, None).unwrap().evaluate(7, 3, true).unwrap();
        let got = e.mean_discounted_return.unwrap();
        assert_eq!(Some(got), want.mean_discounted_return);
        // The shaped step rewards are a tenth of the problem's (an illegal action's, −10 × 0.1
        // against −100), so their sum differs wherever it is not 0.
        assert!(e.mean_return == 0.0 || e.mean_return != want.mean_return, "{e:?} {want:?}");
    }

    #[test]
    fn the_references_are_computed_and_each_instance_has_its_own_sarsop_value() {
        let level = |i, label: &str| references(i).into_iter().find(|r| r.label == label).unwrap().level;
        // docs/results/rocksample.md: V_QMDP(b0) = 27.70 on RockSample(7,8).
        assert!((level(Instance::R7x8, "QMDP bound") - 27.70).abs() < 0.01);
        assert_eq!(level(Instance::R7x8, "SARSOP"), 21.40);
        assert!((level(Instance::R4x4, "QMDP bound") - 22.4101).abs() < 1e-3);
        assert_eq!(level(Instance::R4x4, "SARSOP"), 17.90);
        assert_eq!(level(Instance::R5x5, "SARSOP"), 19.15);
        // A policy's value never exceeds the QMDP upper bound.
        for i in [Instance::R4x4, Instance::R5x5, Instance::R7x8] {
            assert!(level(i, "SARSOP") < level(i, "QMDP bound"), "{i:?}");
        }
        // The domain reads the instance from a run's config.
        let config =
            serde_json::to_value(RockDaggerConfig { instance: Instance::R4x4, ..Default::default() });
        let config = config.unwrap();
        assert_eq!(ROCKSAMPLE.problem(&config).unwrap(), "RockSample(4,4)");
        assert_eq!(ROCKSAMPLE.references(&config).unwrap(), references(Instance::R4x4));
        assert!(ROCKSAMPLE.problem(&serde_json::json!({})).is_err());
    }

    #[test]
    fn bad_shaping_is_refused_by_name() {
        let bad = RockPomdpExpertConfig {
            shaping: Shaping { reward_scale: 1.0, illegal_reward: 0.0 },
            ..Default::default()
        };
        assert!(format!("{:#}", bad.validate().unwrap_err()).contains("shaping.illegal_reward"));
    }
}
