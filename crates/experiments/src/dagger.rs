//! The two DAgger agents of the paper, LSTM learners on observation-action histories that
//! imitate an expert run (`--expert DIR`):
//! - `dagger-pomdp`: the expert is a `pomdp-expert` run, queried with the exact belief of
//!   every visited step (the environment is a [`BeliefEnv`], the belief in the form the expert
//!   was trained on);
//! - `dagger-mdp`: the expert is an `mdp-expert` run, queried with the true state (the
//!   environment is a plain [`FingerEnv`]: no belief is tracked, none is needed).
//!
//! The learner itself is `agents::dagger`, which never sees either: it reads `History` only.

use std::path::Path;

use agents::Trainer;
use agents::dagger::{Dagger, DaggerConfig, MlpExpert};
use agents::history::HistoryLen;
use agents::trainer::PrivilegedFeatures;
use anyhow::{Context, Result, bail, ensure};
use belief::BeliefEnv;
use finger_sim::FingerEnv;
use serde::{Deserialize, Serialize};

use crate::experts::{CompactBelief, ExpertInput, FullBelief, LoadedExpert};
use crate::registry::{AgentConfig, RunConfig, Typed};

/// The config of `dagger-pomdp` and `dagger-mdp`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaggerRunConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// DAgger's hyperparameters.
    pub dagger: DaggerConfig,
}

impl AgentConfig for DaggerRunConfig {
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

fn load_expert(agent: &str, want: &str, dir: Option<&Path>) -> Result<LoadedExpert> {
    let dir = dir.with_context(|| format!("{agent} imitates a {want} run: pass --expert RUN_DIR"))?;
    let expert = LoadedExpert::load(dir)?;
    ensure!(
        expert.agent == want,
        "{agent} imitates a {want} run, but {} holds a {} run",
        dir.display(),
        expert.agent
    );
    Ok(expert)
}

fn build_pomdp(c: &DaggerRunConfig, seed: u64, expert: Option<&Path>) -> Result<Box<dyn Trainer>> {
    let e = load_expert("dagger-pomdp", "pomdp-expert", expert)?;
    let make = Box::new(BeliefEnv::new);
    let config = c.dagger.clone();
    Ok(match e.input {
        ExpertInput::CompactBelief => {
            Box::new(Dagger::new(config, seed, make, MlpExpert::new(e.net, CompactBelief))?)
        }
        ExpertInput::FullBelief => {
            Box::new(Dagger::new(config, seed, make, MlpExpert::new(e.net, FullBelief))?)
        }
        ExpertInput::State => bail!("a pomdp-expert run that reads the state is not a POMDP expert"),
    })
}

fn build_mdp(c: &DaggerRunConfig, seed: u64, expert: Option<&Path>) -> Result<Box<dyn Trainer>> {
    let e = load_expert("dagger-mdp", "mdp-expert", expert)?;
    ensure!(e.input == ExpertInput::State, "an mdp-expert run must read the state");
    let make = Box::new(FingerEnv::new);
    Ok(Box::new(Dagger::new(c.dagger.clone(), seed, make, MlpExpert::new(e.net, PrivilegedFeatures))?))
}

/// `dagger-pomdp`: DAgger from the POMDP expert.
pub static DAGGER_POMDP: Typed<DaggerRunConfig> = Typed {
    name: "dagger-pomdp",
    about: "DAgger: LSTM on 16-step histories imitating the belief expert (--expert a pomdp-expert run)",
    needs_expert: true,
    build: build_pomdp,
};

/// `dagger-mdp`: DAgger from the MDP expert.
pub static DAGGER_MDP: Typed<DaggerRunConfig> = Typed {
    name: "dagger-mdp",
    about: "DAgger: LSTM on 16-step histories imitating the full-state expert (--expert an mdp-expert run)",
    needs_expert: true,
    build: build_mdp,
};
