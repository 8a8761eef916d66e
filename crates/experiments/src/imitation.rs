//! The imitation agents, written once for every domain: DAgger from an expert run (the
//! paper's learner, §IV) and behaviour cloning (BC: the same learner fitted to the expert's
//! own rollouts, with no aggregation of the learner's visits).
//!
//! A domain hands them what they read through [`Imitation`], which its DAgger config
//! implements: the learner's environment (its observations, privileged state and episodes)
//! and the expert of a run of one of its experts, checked to have played the same problem.
//! [`build`] trains DAgger on any such config, and [`Bc`] turns any such config into BC's,
//! so a domain gets both rows from one implementation. An imitation agent added here, in
//! terms of [`Imitation`], plays every domain that implements it.
//!
//! BC is DAgger with β fixed at 1: every rollout is the expert's, so the dataset holds the
//! expert's own state distribution and never the learner's mistakes. That is what DAgger's
//! aggregation adds, and the gap between the two rows measures it.

use agents::Trainer;
use agents::dagger::{BetaSchedule, Dagger, DaggerConfig, Expert, NoExpert};
use agents::history::HistoryLen;
use agents::trainer::EnvFactory;
use anyhow::{Result, ensure};
use rl_core::Privileged;
use serde::{Deserialize, Serialize};

use crate::contract::{AgentConfig, ExpertRun, RunConfig};

/// What a domain's imitation config gives the imitation agents.
pub trait Imitation: AgentConfig {
    /// The environment the learner plays (imitation reads no rewards, so none is shaped).
    type Env: Privileged<Obs: Send> + Send + 'static;
    /// The expert it imitates, as loaded from an expert run.
    type Expert: Expert<Self::Env> + 'static;

    /// DAgger's hyperparameters.
    fn dagger(&self) -> &DaggerConfig;
    /// The same, mutably.
    fn dagger_mut(&mut self) -> &mut DaggerConfig;
    /// The learner's environments, from the problem this config names (checked here, so the
    /// factory itself cannot fail).
    fn learner_env(&self) -> Result<EnvFactory<Self::Env>>;
    /// The expert of `run`, refusing one that was trained on another problem than this
    /// config names.
    fn load_expert(&self, run: ExpertRun<'_>) -> Result<Self::Expert>;

    /// The trainer of a run with this config: DAgger from `run`'s expert on the learner's
    /// environment. A config whose learner can read something else (an ablation) builds
    /// that here.
    fn trainer(&self, seed: u64, run: ExpertRun<'_>) -> Result<Box<dyn Trainer>> {
        let expert = self.load_expert(run)?;
        Ok(Box::new(Dagger::new(self.dagger().clone(), seed, self.learner_env()?, expert)?))
    }

    /// The same trainer without its expert ([`NoExpert`]): it restores a run's checkpoint
    /// and evaluates the learner, and refuses to train. A config that overrides
    /// [`Imitation::trainer`] overrides this to build the same learner.
    fn evaluator(&self, seed: u64) -> Result<Box<dyn Trainer>> {
        Ok(Box::new(Dagger::new(self.dagger().clone(), seed, self.learner_env()?, NoExpert)?))
    }
}

/// Builds DAgger's trainer on any domain's imitation config (an entry's `build`); without an
/// expert run, the trainer that only evaluates ([`Imitation::evaluator`]: the registry asks
/// for it by [`crate::contract::Agent::build_learner`] only).
pub fn build<C: Imitation>(c: &C, seed: u64, run: Option<ExpertRun<'_>>) -> Result<Box<dyn Trainer>> {
    match run {
        Some(run) => c.trainer(seed, run),
        None => c.evaluator(seed),
    }
}

/// The β of behaviour cloning: the expert plays every rollout.
pub const EXPERT_ALWAYS: BetaSchedule = BetaSchedule::Exponential { p: 1.0 };

/// The config of behaviour cloning on any domain: that domain's imitation config with
/// `dagger.beta` fixed at [`EXPERT_ALWAYS`] (a config file is the same JSON as DAgger's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Bc<C>(pub C);

impl<C: Imitation> Bc<C> {
    /// BC over `config`: its β set to [`EXPERT_ALWAYS`], everything else kept.
    pub fn of(mut config: C) -> Bc<C> {
        config.dagger_mut().beta = EXPERT_ALWAYS;
        Bc(config)
    }
}

impl<C: Imitation> Default for Bc<C> {
    fn default() -> Self {
        Bc::of(C::default())
    }
}

impl<C: Imitation> AgentConfig for Bc<C> {
    fn run(&self) -> &RunConfig {
        self.0.run()
    }
    fn run_mut(&mut self) -> &mut RunConfig {
        self.0.run_mut()
    }
    fn validate(&self) -> Result<()> {
        let beta = self.0.dagger().beta;
        ensure!(
            beta == EXPERT_ALWAYS,
            "behaviour cloning is DAgger with β = 1: dagger.beta cannot be {beta:?} (DAgger's rows take a β schedule)"
        );
        self.0.validate()
    }
    fn threads(&self) -> usize {
        self.0.threads()
    }
    fn set_history(&mut self, history: HistoryLen) -> Result<()> {
        self.0.set_history(history)
    }
    fn set_model_file(&mut self, file: &str) -> Result<()> {
        self.0.set_model_file(file)
    }
    fn bind_files(&mut self) -> Result<()> {
        self.0.bind_files()
    }
}

/// Builds behaviour cloning's trainer on any domain's imitation config (an entry's `build`).
pub fn build_bc<C: Imitation>(c: &Bc<C>, seed: u64, run: Option<ExpertRun<'_>>) -> Result<Box<dyn Trainer>> {
    build(&c.0, seed, run)
}
