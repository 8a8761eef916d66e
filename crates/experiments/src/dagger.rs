//! The two DAgger agents of the paper, LSTM learners on observation-action histories that
//! imitate an expert run (`--expert DIR`), and behaviour cloning, the baseline that shows what
//! DAgger's aggregation of the learner's own states adds:
//! - `dagger-pomdp`: the expert is a `pomdp-expert` run, queried with the exact belief of
//!   every visited step (the environment is a [`BeliefEnv`], the belief in the form the expert
//!   was trained on);
//! - `dagger-mdp`: the expert is an `mdp-expert` run, queried with the true state;
//! - `bc-pomdp`: the `dagger-pomdp` learner and schedule with `β = 1` at every iteration
//!   ([`imitation::Bc`]), so the expert drives every rollout and the
//!   learner is fitted to the expert's own state distribution only (behaviour cloning, the only
//!   learner of the authors' public code).
//!
//! Both run on a [`BeliefEnv`], and the expert's input is written by
//! [`LoadedExpert::write_features`], the function that defines what each kind of expert run
//! reads, so that the expert sees at every visited step exactly the encoding it was trained
//! on. (For `dagger-mdp` the belief is tracked and never read: a few microseconds a step.)
//!
//! The learner itself is `agents::dagger`, which never sees either: it reads `History` only.
//! The trainers are [`imitation`]'s, which every domain's imitation agents share; this module
//! gives them Finger's environment and experts ([`Imitation`] for [`DaggerRunConfig`]).

use agents::dagger::{DaggerConfig, MlpExpert};
use agents::history::HistoryLen;
use agents::history_policy::Choice;
use agents::trainer::{EnvFactory, Features};
use anyhow::Result;
use belief::BeliefEnv;
use finger_sim::{FingerObs, N_ACTIONS, OBS_DIM};
use serde::{Deserialize, Serialize};

use crate::contract::{AgentConfig, Entry, ExpertRun, PolicySpec, Row, RunConfig};
use crate::experts::{self, LoadedExpert};
use crate::finger::FINGER;
use crate::imitation::{self, Bc, Imitation};

/// The config of `dagger-pomdp` and `dagger-mdp`. The defaults are the recipe of
/// `configs/full/dagger-mdp.json`; `dagger-pomdp`'s differs only in its budget
/// ([`DaggerRunConfig::pomdp`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaggerRunConfig {
    /// Budget and evaluation schedule.
    pub run: RunConfig,
    /// DAgger's hyperparameters.
    pub dagger: DaggerConfig,
}

impl Default for DaggerRunConfig {
    fn default() -> Self {
        Self {
            run: RunConfig {
                env_steps: 100_000,
                eval_every: 10_000,
                eval_episodes: 200,
                final_eval_episodes: 1000,
                eval_greedy: true,
            },
            // The 16-step row's schedule (measured in docs/results/dagger.md): its
            // own sampled rollouts and a constant learning rate, which did better for the
            // window than the full-history row's greedy rollouts and decay (0.91 against 0.82
            // mean greedy success at 20 k steps, 0.91 against 0.85 at 30 k, seeds 0 and 1);
            // the run returns its best iterate on 100 validation episodes (Ross et al. 2011).
            dagger: DaggerConfig {
                epochs_per_iter: 4.0,
                max_updates_per_iter: 200,
                rollout_greedy: false,
                lr_decay_steps: 0,
                validation_episodes: 100,
                ..DaggerConfig::default()
            },
        }
    }
}

impl DaggerRunConfig {
    /// The recipe of `dagger-pomdp` (`configs/full/dagger-pomdp.json`): the defaults with a
    /// 70 k-step budget, the smallest at which every committed curve of the POMDP expert's
    /// imitators has reached its plateau by `stats::plateau` (it starts at 10–31 k; the rule
    /// wants four more evaluations after that). `dagger-mdp` is still rising at 100 k on some
    /// seeds, so it keeps the longer budget.
    pub fn pomdp() -> Self {
        let mut c = Self::default();
        c.run.env_steps = 70_000;
        c
    }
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

/// The config of `bc-pomdp`: `dagger-pomdp`'s, with `β = 1` at every iteration
/// ([`imitation::Bc`]). The defaults are the recipe of `configs/full/bc-pomdp.json`:
/// `dagger-pomdp`'s ([`DaggerRunConfig::pomdp`]), but for β.
pub type BcRunConfig = Bc<DaggerRunConfig>;

/// A loaded expert's own input encoding, as a feature source of the environment DAgger runs.
#[derive(Clone, Debug)]
pub struct ExpertFeatures(LoadedExpert);

impl Features<BeliefEnv> for ExpertFeatures {
    fn dim(&self, _env: &BeliefEnv) -> usize {
        self.0.input.dim()
    }
    fn write(&self, env: &BeliefEnv, _obs: &FingerObs, out: &mut [f32]) {
        self.0.write_features(env, out);
    }
}

impl Imitation for DaggerRunConfig {
    type Env = BeliefEnv;
    type Expert = MlpExpert<ExpertFeatures>;
    fn dagger(&self) -> &DaggerConfig {
        &self.dagger
    }
    fn dagger_mut(&mut self) -> &mut DaggerConfig {
        &mut self.dagger
    }
    fn learner_env(&self) -> Result<EnvFactory<BeliefEnv>> {
        Ok(Box::new(BeliefEnv::new))
    }
    /// The expert of `run` (the entry checked that it holds a run of the agent this one
    /// imitates; what the expert reads comes from that agent's own policy).
    fn load_expert(&self, run: ExpertRun<'_>) -> Result<Self::Expert> {
        let e = LoadedExpert::load(run.dir, run.agent)?;
        Ok(MlpExpert::new(e.net.clone(), ExpertFeatures(e)))
    }
}

fn policy(c: &DaggerRunConfig) -> PolicySpec {
    PolicySpec::History {
        net: c.dagger.shape(OBS_DIM, N_ACTIONS).policy_net(),
        params: format!("{}/learner", agents::dagger::PREFIX),
        len: c.dagger.history,
        choice: Choice::Logits,
    }
}

/// `dagger-pomdp`: DAgger from the POMDP expert.
pub static DAGGER_POMDP: Entry<DaggerRunConfig> = Entry {
    name: "dagger-pomdp",
    about: "DAgger: LSTM on 16-step histories imitating the belief expert (--expert a pomdp-expert run)",
    domain: &FINGER,
    expert: Some(&experts::POMDP_EXPERT),
    defaults: DaggerRunConfig::pomdp,
    build: imitation::build,
    policy,
    rows: &[
        Row {
            name: "dagger-pomdp",
            full_history: false,
            claim: "about 95% of the POMDP expert, reliably across seeds",
        },
        Row {
            name: "dagger-pomdp-full-history",
            full_history: true,
            claim: "not in the paper: DAgger from the POMDP expert with the LSTM state carried over the whole episode (our extension)",
        },
    ],
};

/// `bc-pomdp`: behaviour cloning from the POMDP expert.
pub static BC_POMDP: Entry<BcRunConfig> = Entry {
    name: "bc-pomdp",
    about: "behaviour cloning: LSTM on 16-step histories fitted to the belief expert's own rollouts, no DAgger (--expert a pomdp-expert run)",
    domain: &FINGER,
    expert: Some(&experts::POMDP_EXPERT),
    defaults: || Bc::of(DaggerRunConfig::pomdp()),
    build: imitation::build_bc,
    policy: |c| policy(&c.0),
    rows: &[Row {
        name: "bc-pomdp",
        full_history: false,
        claim: "not in the paper: behaviour cloning from the POMDP expert, the learner of the authors' public code (to measure against DAgger from the same expert)",
    }],
};

/// `dagger-mdp`: DAgger from the MDP expert.
pub static DAGGER_MDP: Entry<DaggerRunConfig> = Entry {
    name: "dagger-mdp",
    about: "DAgger: LSTM on 16-step histories imitating the full-state expert (--expert an mdp-expert run)",
    domain: &FINGER,
    expert: Some(&experts::MDP_EXPERT),
    defaults: DaggerRunConfig::default,
    build: imitation::build,
    policy,
    rows: &[
        Row {
            name: "dagger-mdp",
            full_history: false,
            claim: "the worst: plateaus below the others (never learns to explore)",
        },
        Row {
            name: "dagger-mdp-full-history",
            full_history: true,
            claim: "not in the paper: DAgger from the MDP expert with the LSTM state carried over the whole episode (our extension)",
        },
    ],
};
