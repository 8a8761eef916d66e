//! The contract between the command line and its agents: what a run is configured with
//! ([`RunConfig`], [`AgentConfig`]), what an agent is ([`Agent`], implemented once by
//! [`Entry`]), what its runs become ([`PolicySpec`], [`PolicyKind`]) and where they are
//! reported ([`Domain`], [`Measure`], [`Row`]).
//!
//! This is the bottom of the agent layers. It names no agent: the agent modules (`experts`,
//! `dagger`, `baselines`, `rocksample`) define their [`Entry`]s on it, the registry lists
//! those entries, and everything that reads the list (training, policies, results, figures)
//! sits above. Presentation (colours, legend order) is not here either: `figures` derives it
//! from the registry.
//!
//! A config file is JSON read over the config type's `Default` with unknown fields refused;
//! the resolved config (every field) is what a run records and what its cache key hashes.

use std::path::Path;

use agents::Trainer;
use agents::history::HistoryLen;
use agents::history_policy::Choice;
use agents::nn::RecurrentNetConfig;
use anyhow::{Context, Result, bail, ensure};
use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::features::ExpertInput;
use crate::run::{self, RunDir};

/// The budget and evaluation schedule of a run, common to every agent (the `"run"` object
/// of a config file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Training budget in environment steps (all workers, all rollouts).
    pub env_steps: u64,
    /// Environment steps between two evaluations (and checkpoints).
    pub eval_every: u64,
    /// Episodes of each evaluation on the learning curve.
    pub eval_episodes: u64,
    /// Episodes of the final evaluation recorded in the manifest.
    pub final_eval_episodes: u64,
    /// Whether evaluations take the most likely action (true) or sample the policy (false).
    pub eval_greedy: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            env_steps: 1_000_000,
            eval_every: 50_000,
            eval_episodes: 200,
            final_eval_episodes: 1000,
            eval_greedy: false,
        }
    }
}

impl RunConfig {
    /// A budget of `env_steps` evaluated ten times, on 200 greedy episodes, with a final
    /// evaluation of 1,000: the schedule of the RockSample and file agents.
    pub fn greedy_tenths(env_steps: u64) -> RunConfig {
        RunConfig {
            env_steps,
            eval_every: env_steps / 10,
            eval_episodes: 200,
            final_eval_episodes: 1000,
            eval_greedy: true,
        }
    }

    /// Refuses impossible values, naming the field.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("env_steps", self.env_steps),
            ("eval_every", self.eval_every),
            ("eval_episodes", self.eval_episodes),
            ("final_eval_episodes", self.final_eval_episodes),
        ] {
            ensure!(v > 0, "run.{name} must be at least 1 (got 0)");
        }
        Ok(())
    }
}

/// What every agent's config type provides.
pub trait AgentConfig: Serialize + DeserializeOwned + Default + Clone + Send + Sync + 'static {
    /// The run's budget and schedule.
    fn run(&self) -> &RunConfig;
    /// The same, mutably (command-line overrides such as `--steps`).
    fn run_mut(&mut self) -> &mut RunConfig;
    /// Refuses impossible values, naming the field (`a3c.lr`, `run.eval_every`, ...).
    fn validate(&self) -> Result<()>;
    /// OS threads a run with this config keeps busy.
    fn threads(&self) -> usize;
    /// Sets the observation-action history the agent reads (`--history`); agents that read
    /// none refuse.
    fn set_history(&mut self, history: HistoryLen) -> Result<()> {
        bail!("this agent reads no observation-action history, so --history {history:?} does not apply")
    }
    /// Sets the model file the agent plays (`--domain pomdp:FILE`); agents of a built-in
    /// domain refuse.
    fn set_model_file(&mut self, file: &str) -> Result<()> {
        bail!("this agent plays a built-in domain, so --domain pomdp:{file} does not apply")
    }
    /// Reads the files the config names and records what a run must find again (a model
    /// file's hash), refusing a bad file; called once the overrides are applied. Agents that
    /// read no file have nothing to do.
    fn bind_files(&mut self) -> Result<()> {
        Ok(())
    }
}

/// The curve column and manifest metric of an evaluation's mean discounted return
/// `Σ γ^t r_t`, for the domains measured by it.
pub const DISCOUNTED_RETURN: &str = "eval/discounted_return";

/// The manifest metric of the standard error of a final evaluation's [`DISCOUNTED_RETURN`]
/// (the episodes' standard deviation over the square root of their number): how finely that
/// run's episodes resolve its mean.
pub const DISCOUNTED_RETURN_STDERR: &str = "eval/discounted_return_stderr";

/// Command-line overrides applied over a config file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// `--steps`: the step budget.
    pub steps: Option<u64>,
    /// `--history`: the history the agent reads.
    pub history: Option<HistoryLen>,
    /// `--domain pomdp:FILE`: the model file, absolute.
    pub model_file: Option<String>,
}

/// A config after parsing, overriding and validation.
#[derive(Clone, Debug)]
pub struct Resolved {
    /// Every field, as the run records it.
    pub json: serde_json::Value,
    /// The run's budget and schedule.
    pub run: RunConfig,
    /// OS threads the run keeps busy.
    pub threads: usize,
}

impl Resolved {
    /// The cache key of the config: FNV-1a of its pretty JSON (what `config.json` holds).
    pub fn hash(&self) -> Result<String> {
        Ok(run::fnv_hex(serde_json::to_string_pretty(&self.json)?.as_bytes()))
    }
}

/// What a domain's runs are measured by: the quantity of its table, its figure and its
/// curves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Measure {
    /// The fraction of evaluation episodes that succeed (Finger: the right bump pushed right;
    /// `agents`' evaluation counts an episode that terminates with a positive return).
    SuccessRate,
    /// The mean discounted return `Σ γ^t r_t` in the problem's own rewards, which the POMDP
    /// solvers report ([`DISCOUNTED_RETURN`] on the curve and in the manifest).
    DiscountedReturn,
}

/// A value a domain's runs are compared with: a solver's value on the same problem, a bound.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceValue {
    /// Its name in the figure's legend and the table's columns (`SARSOP`, `QMDP bound`).
    pub label: String,
    /// The value, in the domain's measure.
    pub level: f64,
    /// How it was obtained.
    pub source: String,
}

/// One domain: the problem a set of agents plays, how their runs are measured and what they
/// are compared with. Its environment, privileged state and belief features are its agents'
/// (each agent module builds them for its own config type); everything the command line does
/// with a domain's runs (training, evaluation, the table, the figure) is written once against
/// this trait.
///
/// A domain is its own identity: two are the same when they have the same name (unique; the
/// registry's tests check), so code compares domains with `==`, never names.
pub trait Domain: Sync {
    /// The `--domain` name.
    fn name(&self) -> &'static str;
    /// One line about it.
    fn about(&self) -> &'static str;
    /// What its runs are measured by.
    fn measure(&self) -> Measure;
    /// The config set of its validated recipes (`crates/experiments/configs/<set>`).
    fn recipes(&self) -> &'static str;
    /// The config set of its small first look (`cargo xtask reproduce-figures --quick`), if it
    /// has one.
    fn quick_recipes(&self) -> Option<&'static str> {
        None
    }
    /// Whether each run plays a model file that the command line names
    /// (`--domain <name>:FILE`), so that one sweep is made per file.
    fn model_files(&self) -> bool {
        false
    }
    /// The stem of its figure's files (`fig2` for Finger: `fig2.png`, `fig2.svg`).
    fn figure(&self) -> &'static str;
    /// The problem a run with this resolved config played, as the figure and the table name
    /// it (`Finger`, `RockSample(7,8)`, `hallway2.pomdp`); one table holds one problem.
    fn problem(&self, config: &serde_json::Value) -> Result<String>;
    /// What makes two runs' problems the same: by default their names; a domain whose
    /// problems can share a name (two model files called `maze.pomdp`) says more.
    fn problem_key(&self, config: &serde_json::Value) -> Result<String> {
        self.problem(config)
    }
    /// The values runs of this problem are compared with (a run's resolved config names it).
    fn references(&self, config: &serde_json::Value) -> Result<Vec<ReferenceValue>>;
    /// Whether the figure draws the experts' final levels as reference lines (Fig. 2's dashed
    /// lines) rather than the domain's references alone.
    fn experts_as_references(&self) -> bool {
        false
    }
    /// Points a run's resolved config at `file`: the model the run played, found at another
    /// path (runs copied from another machine or checkout). Refuses a file that is not the one
    /// the run recorded. A domain whose runs read no model file refuses every file.
    fn relocate(&self, config: &mut serde_json::Value, file: &str) -> Result<()> {
        let _ = config;
        bail!("the {} domain reads no model file, so pomdp:{file} does not apply", self.name())
    }
}

impl PartialEq for dyn Domain + '_ {
    fn eq(&self, other: &Self) -> bool {
        self.name() == other.name()
    }
}

impl Eq for dyn Domain + '_ {}

impl std::fmt::Debug for dyn Domain + '_ {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Serialize for dyn Domain + '_ {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// One agent of the command line, object-safe so that the registry is a list.
///
/// An agent is its own identity: two are the same agent when they are the same entry (their
/// names are unique, which the registry's tests check), so code compares agents with `==`,
/// never names.
pub trait Agent: Sync {
    /// The `--agent` name.
    fn name(&self) -> &'static str;
    /// One line for `--help`-like listings.
    fn about(&self) -> &'static str;
    /// The agent whose run this one imitates (`--expert DIR` required), if any.
    fn expert(&self) -> Option<&'static dyn Agent>;
    /// The domain it plays.
    fn domain(&self) -> &'static dyn Domain;
    /// Whether the agent imitates an expert run (`--expert DIR` required).
    fn needs_expert(&self) -> bool {
        self.expert().is_some()
    }
    /// Its rows of its domain's figure and results table.
    fn rows(&self) -> &'static [Row];
    /// What its policy reads, known without a run's config (that of its default config).
    fn policy_kind(&self) -> PolicyKind;
    /// Parses `text` (a config file's contents; `None`: the defaults), applies `steps`
    /// (`--steps`) and validates. `origin` names the source in error messages.
    fn resolve(&self, text: Option<&str>, origin: &str, steps: Option<u64>) -> Result<Resolved> {
        self.resolve_with(text, origin, &Overrides { steps, ..Overrides::default() })
    }
    /// [`Agent::resolve`] with every command-line override.
    fn resolve_with(&self, text: Option<&str>, origin: &str, overrides: &Overrides) -> Result<Resolved>;
    /// Builds a fresh trainer from a resolved config; `expert` is the run directory of the
    /// expert it imitates, checked to hold a run of [`Agent::expert`].
    fn build(&self, config: &serde_json::Value, seed: u64, expert: Option<&Path>)
    -> Result<Box<dyn Trainer>>;
    /// The trainer that evaluates a run's checkpoint when the expert's run is not at hand:
    /// an imitation agent's without its expert (it restores and evaluates its learner, and
    /// refuses to train); any other agent's is its [`Agent::build`].
    fn build_learner(&self, config: &serde_json::Value, seed: u64) -> Result<Box<dyn Trainer>>;
    /// What the policy of a run with this (resolved) config is: the network to build, where
    /// its parameters are in the checkpoint, what it reads.
    fn policy(&self, config: &serde_json::Value) -> Result<PolicySpec>;
}

impl PartialEq for dyn Agent + '_ {
    fn eq(&self, other: &Self) -> bool {
        self.name() == other.name()
    }
}

impl Eq for dyn Agent + '_ {}

impl std::fmt::Debug for dyn Agent + '_ {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The expert run an imitating agent's builder receives: its directory, and the agent that
/// trained it (its entry's [`Agent::expert`], which the directory was checked to hold).
#[derive(Clone, Copy, Debug)]
pub struct ExpertRun<'a> {
    /// The run directory.
    pub dir: &'a Path,
    /// The agent whose run it is.
    pub agent: &'static dyn Agent,
}

/// Builds a trainer from a typed config, the run's seed and the expert run (if any).
pub type BuildFn<C> = fn(&C, u64, Option<ExpertRun<'_>>) -> Result<Box<dyn Trainer>>;

impl<C: AgentConfig> Entry<C> {
    fn parse(&self, text: Option<&str>, origin: &str) -> Result<C> {
        match text {
            None => Ok((self.defaults)()),
            Some(t) => {
                let what = || format!("config {origin} for {}", self.name);
                // The file is read over the defaults field by field, nested objects included, so
                // that `{"asym_a2c": {"lr": 1e-3}}` keeps the agent's own default for every other
                // field of `asym_a2c` (the agent's defaults can differ from the section type's).
                let user: serde_json::Value = serde_json::from_str(t).with_context(what)?;
                let defaults = serde_json::to_value((self.defaults)()).with_context(what)?;
                let mut merged = defaults.clone();
                merge_over(&mut merged, user.clone());
                serde_json::from_value(merged).map_err(|e| match bad_field::<C>(&defaults, &user) {
                    // A value of the wrong type: serde's message does not say where it is.
                    Some(field) => anyhow::Error::new(e).context(format!("{}: field {field}", what())),
                    None => anyhow::Error::new(e).context(what()),
                })
            }
        }
    }
}

/// The first field of `user` (as a dotted path) that the config type refuses on its own over
/// `defaults`, if one does: the field a type error is about.
fn bad_field<C: serde::de::DeserializeOwned>(
    defaults: &serde_json::Value,
    user: &serde_json::Value,
) -> Option<String> {
    fn leaves(v: &serde_json::Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
        match v.as_object() {
            Some(o) if !o.is_empty() => {
                for (k, child) in o {
                    path.push(k.clone());
                    leaves(child, path, out);
                    path.pop();
                }
            }
            _ => out.push(path.clone()),
        }
    }
    let mut paths = Vec::new();
    leaves(user, &mut Vec::new(), &mut paths);
    paths.into_iter().find_map(|path| {
        let leaf = path.iter().try_fold(user, |v, k| v.get(k))?.clone();
        let single = path.iter().rev().fold(leaf, |v, k| serde_json::json!({ k.as_str(): v }));
        let mut merged = defaults.clone();
        merge_over(&mut merged, single);
        serde_json::from_value::<C>(merged).is_err().then(|| path.join("."))
    })
}

/// Writes `top` over `base`: objects are merged key by key, anything else replaces.
fn merge_over(base: &mut serde_json::Value, top: serde_json::Value) {
    match (base, top) {
        (serde_json::Value::Object(b), serde_json::Value::Object(t)) => {
            for (k, v) in t {
                match b.get_mut(&k) {
                    Some(slot) => merge_over(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, t) => *b = t,
    }
}

/// How a finished run of an agent becomes a policy (the same for evaluation, figures and the
/// robot runner).
#[derive(Clone, Debug, PartialEq)]
pub enum PolicySpec {
    /// An A3C expert: its MLP actor-critic (trunk widths `hidden`) reads `input` — the belief
    /// (which a policy can track from observations) or the true state (which only a
    /// simulator has).
    Expert {
        /// What it reads.
        input: ExpertInput,
        /// Hidden widths of its shared trunk.
        hidden: Vec<usize>,
    },
    /// A recurrent network on the observation-action history (`agents::history_policy`).
    History {
        /// The network.
        net: RecurrentNetConfig,
        /// The checkpoint prefix of its parameters (`dagger/learner`, `drqn/policy`, ...).
        params: String,
        /// How much of the history it reads.
        len: HistoryLen,
        /// How its head's outputs become actions.
        choice: Choice,
    },
    /// A policy of another domain than Finger: never loaded as a Finger policy.
    OtherDomain {
        /// The domain.
        domain: &'static str,
        /// The command that evaluates its runs.
        eval: &'static str,
    },
}

impl PolicySpec {
    /// What the policy reads.
    pub fn kind(&self) -> PolicyKind {
        match self {
            PolicySpec::Expert { input: ExpertInput::Belief(_), .. } => PolicyKind::Belief,
            PolicySpec::Expert { input: ExpertInput::State, .. } => PolicyKind::State,
            PolicySpec::History { .. } => PolicyKind::History,
            PolicySpec::OtherDomain { .. } => PolicyKind::OtherDomain,
        }
    }
}

/// What an agent's policy reads, whatever its config: the loader a run of it goes through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyKind {
    /// The exact belief, which a policy can track from its observations
    /// (`policy::load_belief`).
    Belief,
    /// The true state, which only a simulator has: an expert for DAgger, never a robot's
    /// policy (`experts::LoadedExpert`).
    State,
    /// The observation-action history (`policy::load_history`).
    History,
    /// Another domain's observations (RockSample): not a Finger policy.
    OtherDomain,
}

/// The policy of a run from its typed config.
pub type PolicyFn<C> = fn(&C) -> PolicySpec;

/// One row of a domain's figure and results table (Fig. 2 for Finger): an agent's runs, or
/// (`full_history`) those of its runs that carry the recurrent state over the whole episode.
///
/// A row holds no presentation: its place in the legend follows from the registry's order and
/// its style from that place (`figures::style_of`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// The row's name: the agent's, or the agent's followed by [`FULL_HISTORY`].
    pub name: &'static str,
    /// Whether the row's runs read the whole history (`"history": "full"`).
    pub full_history: bool,
    /// What the paper reports for this row.
    pub claim: &'static str,
}

/// The suffix of a row that carries the recurrent state over the whole episode: our
/// extension of the paper's agents.
pub const FULL_HISTORY: &str = "-full-history";

/// An agent, whole: its name, its config type `C` and the builder of its trainer, the expert
/// it imitates, how its runs become policies and its rows of the results. Each agent's module
/// defines its entries beside its config type; the registry lists them.
#[derive(Debug)]
pub struct Entry<C: 'static> {
    /// The `--agent` name.
    pub name: &'static str,
    /// One line about it.
    pub about: &'static str,
    /// The domain it plays.
    pub domain: &'static dyn Domain,
    /// The agent whose run it imitates (`--expert`), if any: the only place that says whether
    /// it needs `--expert`.
    pub expert: Option<&'static dyn Agent>,
    /// Its defaults: the config a run gets without `--config`, and the one a config file is
    /// read over. Agents that share a config type may differ here (their budgets, say).
    pub defaults: fn() -> C,
    /// Builds its trainer.
    pub build: BuildFn<C>,
    /// Its runs' policy.
    pub policy: PolicyFn<C>,
    /// Its rows of its domain's figure and results table: one named after it, and one more
    /// ([`FULL_HISTORY`]) if it can carry its recurrent state over the whole episode.
    pub rows: &'static [Row],
}

impl<C: AgentConfig> Entry<C> {
    fn typed(&self, config: &serde_json::Value) -> Result<C> {
        serde_json::from_value(config.clone())
            .with_context(|| format!("the resolved config of {} does not parse", self.name))
    }
}

impl<C: AgentConfig> Agent for Entry<C> {
    fn name(&self) -> &'static str {
        self.name
    }
    fn about(&self) -> &'static str {
        self.about
    }
    fn expert(&self) -> Option<&'static dyn Agent> {
        self.expert
    }
    fn domain(&self) -> &'static dyn Domain {
        self.domain
    }
    fn rows(&self) -> &'static [Row] {
        self.rows
    }
    fn policy_kind(&self) -> PolicyKind {
        (self.policy)(&(self.defaults)()).kind()
    }
    fn resolve_with(&self, text: Option<&str>, origin: &str, overrides: &Overrides) -> Result<Resolved> {
        let name = self.name;
        let mut c = self.parse(text, origin)?;
        if let Some(s) = overrides.steps {
            c.run_mut().env_steps = s;
        }
        if let Some(h) = overrides.history {
            c.set_history(h).with_context(|| format!("--history for {name}"))?;
        }
        if let Some(f) = &overrides.model_file {
            c.set_model_file(f).with_context(|| format!("--domain for {name}"))?;
        }
        c.bind_files().with_context(|| format!("config {origin}"))?;
        c.run().validate().with_context(|| format!("config {origin}"))?;
        c.validate().with_context(|| format!("config {origin}"))?;
        Ok(Resolved { json: serde_json::to_value(&c)?, run: c.run().clone(), threads: c.threads() })
    }
    fn build(
        &self,
        config: &serde_json::Value,
        seed: u64,
        expert: Option<&Path>,
    ) -> Result<Box<dyn Trainer>> {
        let c = self.typed(config)?;
        c.validate()?;
        let name = self.name;
        let run = match (self.expert, expert) {
            (Some(_), None) => bail!("{name} imitates an expert: pass --expert RUN_DIR"),
            (None, Some(p)) => bail!("{name} takes no expert (got --expert {})", p.display()),
            (None, None) => None,
            (Some(want), Some(dir)) => {
                // The one place where a run's recorded agent meets the table's: the name in
                // the manifest is outside input, parsed here into the entry it must be.
                let got = RunDir::open(dir)?.manifest()?.agent;
                ensure!(
                    got == want.name(),
                    "{name} imitates a {} run, but {} holds a {got} run",
                    want.name(),
                    dir.display()
                );
                Some(ExpertRun { dir, agent: want })
            }
        };
        (self.build)(&c, seed, run)
    }
    fn build_learner(&self, config: &serde_json::Value, seed: u64) -> Result<Box<dyn Trainer>> {
        let c = self.typed(config)?;
        c.validate()?;
        // An imitation entry's build without an expert run is its evaluator; every other
        // entry's is its trainer.
        (self.build)(&c, seed, None)
    }
    fn policy(&self, config: &serde_json::Value) -> Result<PolicySpec> {
        Ok((self.policy)(&self.typed(config)?))
    }
}

/// The evaluation seed of a run: its root seed (evaluation episodes are derived from it in
/// their own stream, apart from the training environments').
pub fn eval_seed(run_seed: u64) -> u64 {
    run_seed
}
