//! `experiments train` and `experiments eval`: one loop for every agent of the registry.
//!
//! A run alternates `train_until(next evaluation point)`, an evaluation (a row of the
//! learning curve), a checkpoint and a manifest update, until the step budget; then a final
//! evaluation marks it complete. Resumption (`--resume DIR`, or `--cache` on an unfinished
//! run) restores the latest checkpoint and drops the curve rows written after it, so that a
//! run killed at any point (kill -9 included) ends with the same rows as one never
//! interrupted: none lost, none twice. Row `S` is written before the checkpoint at `S`,
//! so a kill between the two only means redoing that interval.
//!
//! What a kill can leave, and why each is safe: the checkpoint is one file
//! (`checkpoint/latest.safetensors`: weights, optimiser statistics, RNG positions and counters
//! together), replaced whole by [`durable::write`], so it is always the previous checkpoint
//! or the new one; the manifest and config are replaced the same way; the curve is appended
//! one flushed row at a time, and its torn last line and rows past the checkpoint are dropped
//! on resumption. Bad input never costs a file: a fresh run's trainer is built (its config
//! checked, its expert loaded) before its directory is created, and a resumed run's
//! checkpoint is read and restored before its config or manifest is rewritten.
//!
//! `--cache` is the contract `cargo xtask reproduce-figures` relies on: a directory holding
//! a complete run of the same config hash and seed, made by a binary of the same commit label
//! as this one ([`crate::provenance::BUILD`]), is reused as is; an unfinished one is resumed;
//! anything else is moved aside to `DIR.stale-N` (never deleted), with a warning naming what
//! differs, both commit labels included, and a fresh run starts.
//!
//! While training, `DIR/progress` holds `"ENV_STEPS BUDGET"`, rewritten about once a second,
//! and an indicatif bar with ETA is drawn on stderr unless `FINGER_NO_PROGRESS=1`.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use agents::Trainer;
use agents::history::HistoryLen;
use agents::profile::{Phase, PhaseClock, PhaseTimes};
use anyhow::{Context, Result, bail, ensure};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;
use tracing::{info, warn};

use crate::contract::{Agent, Overrides, Resolved, RunConfig};
use crate::curve::{CurveRow, CurveWriter};
use crate::durable;
use crate::provenance::BUILD;
use crate::registry;
use crate::run::{EvalSummary, Manifest, RunDir, Status};
use crate::run::{checkpoint_path, read_checkpoint};
use crate::scripted::{self, Scripted};

/// `experiments train`.
#[derive(clap::Args, Debug, Default)]
pub struct TrainArgs {
    /// The agent to train (`pomdp-expert`, `mdp-expert`, ...).
    #[arg(long)]
    pub agent: Option<String>,
    /// A JSON config read over the agent's defaults (unknown fields are refused).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The run's root seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override the step budget (`run.env_steps`).
    #[arg(long)]
    pub steps: Option<u64>,
    /// The run directory to create.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in this directory from its latest checkpoint.
    #[arg(long, conflicts_with_all = ["agent", "config", "out", "cache", "print_threads"])]
    pub resume: Option<PathBuf>,
    /// Reuse `--out` if it holds this run complete, resume it if unfinished, move anything
    /// else aside to `DIR.stale-N`.
    #[arg(long)]
    pub cache: bool,
    /// The expert run an imitation agent learns from.
    #[arg(long)]
    pub expert: Option<PathBuf>,
    /// Print the number of OS threads the run would keep busy, and exit.
    #[arg(long)]
    pub print_threads: bool,
    /// The observation-action history a history agent reads: the last N steps, or `full`
    /// (the whole episode, with the recurrent state carried).
    #[arg(long, value_parser = parse_history)]
    pub history: Option<HistoryLen>,
    /// The model a `file-*` agent plays: `pomdp:FILE`, a Cassandra `.pomdp` file (recorded
    /// in the run's config as an absolute path, with its hash).
    #[arg(long, value_name = "pomdp:FILE")]
    pub domain: Option<String>,
}

fn parse_history(s: &str) -> std::result::Result<HistoryLen, String> {
    HistoryLen::parse(s).ok_or_else(|| format!("{s:?} is neither a positive number of steps nor `full`"))
}

/// `experiments eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The run directory.
    pub dir: PathBuf,
    /// Evaluation episodes.
    #[arg(long, default_value_t = 1000)]
    pub episodes: u64,
    /// Take the most likely action instead of sampling.
    #[arg(long)]
    pub greedy: bool,
    /// Evaluation seed (default: the run's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Also play the scripted sweep and the straight full-information solution on the same
    /// episodes, and print their figures beside the agent's (Finger runs only).
    #[arg(long)]
    pub compare: bool,
    /// Where the model file of a `file-*` run is now (`pomdp:FILE`), for a run copied from
    /// where it was trained; it must be the file the run recorded (its hash).
    #[arg(long, value_name = "pomdp:FILE")]
    pub domain: Option<String>,
}

use crate::contract::eval_seed;

use crate::contract::{DISCOUNTED_RETURN, DISCOUNTED_RETURN_STDERR};

fn read_config(path: Option<&Path>) -> Result<Option<String>> {
    path.map(|p| std::fs::read_to_string(p).with_context(|| format!("reading config {}", p.display())))
        .transpose()
}

/// Runs `experiments train`.
pub fn train(args: &TrainArgs) -> Result<()> {
    if let Some(dir) = &args.resume {
        ensure!(
            args.history.is_none() && args.domain.is_none(),
            "--history and --domain cannot change a run being resumed (they are in its config.json)"
        );
        let run = RunDir::open(dir)?;
        return resume(&run, args.steps, args.expert.as_deref());
    }
    let name = args.agent.as_deref().context("--agent is required (or --resume DIR)")?;
    let agent = registry::find(name)?;
    let text = read_config(args.config.as_deref())?;
    let origin = args.config.as_ref().map_or("(defaults)".to_string(), |p| p.display().to_string());
    let model_file = args.domain.as_deref().map(crate::pomdp_file::model_file_arg).transpose()?;
    let overrides = Overrides { steps: args.steps, history: args.history, model_file };
    let resolved = agent.resolve_with(text.as_deref(), &origin, &overrides)?;
    if args.print_threads {
        println!("{}", resolved.threads);
        return Ok(());
    }
    let out = args.out.as_deref().context("--out DIR is required")?;
    let expert = args.expert.as_deref().map(absolute).transpose()?;
    if args.cache {
        match cached(out, agent, args.seed, &resolved)? {
            Cache::Complete(m) => {
                let e = m.final_eval.as_ref();
                println!(
                    "{} is complete for this config, seed and commit {} (success {}); nothing to do",
                    out.display(),
                    m.commit,
                    e.map_or("?".to_string(), |e| format!("{:.3}", e.success_rate))
                );
                return Ok(());
            }
            Cache::Unfinished => {
                info!(dir = %out.display(), "resuming the unfinished run");
                return resume(&RunDir::open(out)?, None, expert.as_deref());
            }
            Cache::Fresh => {}
        }
    }
    // Built before anything is written, so that a config or an expert run the trainer refuses
    // leaves no run directory behind.
    let ready = prepare(None, agent, &resolved, args.seed, expert.as_deref())?;
    let run = RunDir::create(out, agent.name(), args.seed, &resolved.json)?;
    if let Some(e) = &expert {
        let mut m = run.manifest()?;
        m.expert = Some(e.display().to_string());
        run.write_manifest(&m)?;
    }
    execute(&run, agent, &resolved, args.seed, ready)
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::fs::canonicalize(p).with_context(|| format!("expert directory {}", p.display()))
}

enum Cache {
    Complete(Box<Manifest>),
    Unfinished,
    Fresh,
}

/// What `--cache` finds in `out`; moves anything that is not this run aside (never deletes it).
fn cached(out: &Path, agent: &dyn Agent, seed: u64, resolved: &Resolved) -> Result<Cache> {
    let occupied = out.is_dir() && std::fs::read_dir(out)?.next().is_some();
    if !occupied {
        return Ok(Cache::Fresh);
    }
    let why = match RunDir::open(out).and_then(|run| run.manifest()) {
        Ok(m) => {
            let differences = differences(&m, agent.name(), seed, &resolved.hash()?, BUILD.commit);
            if differences.is_empty() {
                return Ok(match m.status {
                    Status::Complete => Cache::Complete(Box::new(m)),
                    Status::Running => Cache::Unfinished,
                });
            }
            differences.join("; ")
        }
        Err(e) => format!("no readable run there ({e:#})"),
    };
    let mut n = 1;
    let aside = loop {
        let candidate = PathBuf::from(format!("{}.stale-{n}", out.display()));
        if !candidate.exists() {
            break candidate;
        }
        n += 1;
    };
    std::fs::rename(out, &aside).with_context(|| format!("moving {} aside", out.display()))?;
    warn!(from = %out.display(), to = %aside.display(), why = %why, "not this run: moved aside");
    Ok(Cache::Fresh)
}

/// How the run a manifest records differs from the run asked for (agent, seed, config hash and
/// the label of the binary), one phrase per field that differs; empty when it is this run.
fn differences(m: &Manifest, agent: &str, seed: u64, config_hash: &str, commit: &str) -> Vec<String> {
    let mut out = Vec::new();
    let fields: [(&str, String, String); 4] = [
        ("agent", m.agent.clone(), agent.to_string()),
        ("seed", m.seed.to_string(), seed.to_string()),
        ("config hash", m.config_hash.clone(), config_hash.to_string()),
        ("commit", m.commit.clone(), commit.to_string()),
    ];
    for (what, theirs, ours) in fields {
        if theirs != ours {
            out.push(format!("{what}: the run's is {theirs}, this binary's {ours}"));
        }
    }
    out
}

fn resume(run: &RunDir, steps: Option<u64>, expert: Option<&Path>) -> Result<()> {
    let mut m = run.manifest()?;
    if m.status == Status::Complete && steps.is_none() {
        println!("{} is complete; pass --steps N to train it further", run.path().display());
        return Ok(());
    }
    let agent = registry::find(&m.agent)?;
    let text = std::fs::read_to_string(run.path().join("config.json"))
        .with_context(|| format!("reading {}/config.json", run.path().display()))?;
    let origin = format!("{}/config.json", run.path().display());
    let resolved = agent.resolve(Some(&text), &origin, steps)?;
    if m.commit != BUILD.commit {
        warn!(started = %m.commit, now = %BUILD.commit, "resuming a run started by a binary of another commit");
    }
    let hash = resolved.hash()?;
    let expert = match (expert, &m.expert) {
        (Some(e), _) => Some(absolute(e)?),
        (None, Some(e)) => Some(PathBuf::from(e)),
        (None, None) => None,
    };
    // The checkpoint is read and restored before the config or the manifest is rewritten: a
    // checkpoint that does not load leaves the run directory exactly as it was.
    let ready = prepare(Some(run), agent, &resolved, m.seed, expert.as_deref())?;
    // A killed writer's temporary files: this process is now the run's only writer.
    for dir in [run.path().to_path_buf(), run.checkpoint_dir()] {
        let n = durable::remove_temps(&dir)?;
        if n > 0 {
            info!(dir = %dir.display(), n, "removed the temporary files of a killed writer");
        }
    }
    if hash != m.config_hash || m.status == Status::Complete {
        // A new budget: record it, and the run is unfinished again.
        durable::write(
            &run.path().join("config.json"),
            serde_json::to_string_pretty(&resolved.json)?.as_bytes(),
        )?;
        m.config_hash = hash;
        m.status = Status::Running;
        m.final_eval = None;
    }
    m.expert = expert.as_ref().map(|e| e.display().to_string());
    run.write_manifest(&m)?;
    execute(run, agent, &resolved, m.seed, ready)
}

/// The progress file and bar.
struct Progress {
    bar: ProgressBar,
    file: PathBuf,
    budget: u64,
    last_write: Option<Instant>,
}

impl Progress {
    fn new(run: &RunDir, budget: u64, agent: &str) -> Progress {
        let bar = if std::env::var("FINGER_NO_PROGRESS").is_ok_and(|v| v == "1") {
            ProgressBar::hidden()
        } else {
            ProgressBar::with_draw_target(Some(budget), ProgressDrawTarget::stderr())
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:40}] {human_pos}/{human_len} steps, {per_sec}, elapsed {elapsed}, eta {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        bar.set_prefix(agent.to_string());
        Progress { bar, file: run.path().join("progress"), budget, last_write: None }
    }

    fn update(&mut self, steps: u64) {
        self.bar.set_position(steps.min(self.budget));
        if self.last_write.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
            self.write(steps);
        }
    }

    fn write(&mut self, steps: u64) {
        // The progress file is a display aid: failing to write it must not stop training.
        if let Err(e) = durable::write_volatile(&self.file, format!("{steps} {}\n", self.budget).as_bytes()) {
            warn!("cannot write {}: {e:#}", self.file.display());
        }
        self.last_write = Some(Instant::now());
    }
}

/// Counter in a checkpoint: training wall time so far, in milliseconds.
const WALL_MS: &str = "run/wall_ms";

/// Writes the trainer's checkpoint. It is one file, so [`durable::write`] makes it one atomic
/// unit: after a kill, `latest.safetensors` is the previous checkpoint or this one, whole, and
/// there is no set of files that could disagree with each other. (A corrupted file, which no
/// kill produces, is refused by its content digest, [`agents::checkpoint`].)
fn save_checkpoint(run: &RunDir, trainer: &dyn Trainer, wall_s: f64, commit: &str) -> Result<()> {
    let mut ck = trainer.checkpoint()?;
    ck.manifest.commit = Some(commit.to_string());
    ck.manifest.counters.insert(WALL_MS.into(), (wall_s * 1000.0) as u64);
    let dir = run.checkpoint_dir();
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    durable::write(&checkpoint_path(run), &ck.to_bytes()?)
}

/// A trainer about to run: built from the resolved config, and restored from the run's
/// checkpoint when there is one to resume from.
struct Ready {
    trainer: Box<dyn Trainer>,
    /// Whether it was restored (the curve is then kept up to its step, not started again).
    restored: bool,
    /// Training wall time before this session (from the checkpoint).
    wall_before: f64,
}

/// Builds the trainer and, for a run being resumed (`resume_from`) that has a checkpoint,
/// restores it. Writes nothing.
fn prepare(
    resume_from: Option<&RunDir>,
    agent: &dyn Agent,
    resolved: &Resolved,
    seed: u64,
    expert: Option<&Path>,
) -> Result<Ready> {
    let mut trainer = agent.build(&resolved.json, seed, expert)?;
    let Some(run) = resume_from.filter(|r| checkpoint_path(r).is_file()) else {
        return Ok(Ready { trainer, restored: false, wall_before: 0.0 });
    };
    let ck = read_checkpoint(run)?;
    trainer.restore(&ck).with_context(|| format!("restoring {}", checkpoint_path(run).display()))?;
    let wall_before = ck.manifest.counters.get(WALL_MS).copied().unwrap_or(0) as f64 / 1000.0;
    info!(env_steps = trainer.env_steps(), "resumed from the checkpoint");
    Ok(Ready { trainer, restored: true, wall_before })
}

/// What the evaluation points of one training session share.
struct Session<'a> {
    run: &'a RunDir,
    commit: String,
    names: Vec<String>,
    /// Whether each row ends with the evaluation's mean discounted return
    /// ([`DISCOUNTED_RETURN`]), the measure of the agent's domain.
    discounted: bool,
    started: Instant,
    wall_before: f64,
    eval_seed: u64,
    progress: Progress,
    /// The phases of earlier sessions (from the manifest) and this session's own: its
    /// evaluations and its files ([`Phase::Eval`], [`Phase::Io`]).
    profile_before: PhaseTimes,
    clock: PhaseClock,
}

impl Session<'_> {
    fn wall(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }

    /// Every phase so far: the earlier sessions', the trainer's and this session's own.
    fn profile(&self, trainer: &dyn Trainer) -> PhaseTimes {
        self.profile_before.add(&trainer.phase_times()).add(&self.clock.times())
    }

    /// Evaluates, appends the curve row, checkpoints and updates the manifest, in that order.
    fn eval_row(
        &mut self,
        trainer: &mut dyn Trainer,
        curve: &mut CurveWriter,
        cfg: &RunConfig,
    ) -> Result<()> {
        let w = self.wall();
        self.clock.start();
        let e = trainer.evaluate(cfg.eval_episodes, self.eval_seed, cfg.eval_greedy)?;
        self.clock.lap(Phase::Eval);
        let mut metrics = trainer.take_metrics();
        if self.discounted {
            metrics.push(e.mean_discounted_return.unwrap_or(f64::NAN));
        }
        let steps = trainer.env_steps();
        curve.push(&CurveRow {
            env_steps: steps,
            wall_s: w,
            eval_success: e.success_rate,
            eval_mean_length: e.mean_length,
            eval_episodes: e.episodes,
            metrics: metrics.clone(),
        })?;
        let detail: Vec<String> =
            self.names.iter().zip(&metrics).map(|(n, v)| format!("{n}={v:.4}")).collect();
        self.progress.bar.suspend(|| {
            info!(
                env_steps = steps,
                wall_s = format!("{w:.1}"),
                success = e.success_rate,
                mean_length = e.mean_length,
                truncations = e.truncations,
                "eval {}",
                detail.join(" ")
            )
        });
        save_checkpoint(self.run, trainer, w, &self.commit)?;
        self.progress.write(steps);
        self.clock.lap(Phase::Io);
        let mut m = self.run.manifest()?;
        m.env_steps = steps;
        m.wall_s = w;
        m.profile = Some(self.profile(trainer));
        self.run.write_manifest(&m)?;
        Ok(())
    }
}

fn execute(run: &RunDir, agent: &dyn Agent, resolved: &Resolved, seed: u64, ready: Ready) -> Result<()> {
    let cfg = &resolved.run;
    let Ready { mut trainer, restored, wall_before } = ready;
    let discounted = agent.domain().measure() == crate::contract::Measure::DiscountedReturn;
    let mut names = trainer.metric_names();
    if discounted {
        names.push(DISCOUNTED_RETURN.to_string());
    }
    let name_refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let commit = BUILD.commit.to_string();
    let mut curve = if restored {
        CurveWriter::resume(&run.curve_path(), &name_refs, trainer.env_steps())?
    } else {
        CurveWriter::create(&run.curve_path(), &name_refs)?
    };
    info!(
        agent = agent.name(),
        seed,
        threads = resolved.threads,
        budget = cfg.env_steps,
        dir = %run.path().display(),
        "training"
    );
    // A resumed run's earlier phases; the manifest was written with the checkpoint.
    let profile_before =
        if restored { run.manifest()?.profile.unwrap_or_default() } else { PhaseTimes::default() };
    let mut session = Session {
        run,
        commit,
        names,
        discounted,
        started: Instant::now(),
        wall_before,
        eval_seed: eval_seed(seed),
        progress: Progress::new(run, cfg.env_steps, agent.name()),
        profile_before,
        clock: PhaseClock::default(),
    };
    if !restored {
        // The row at step 0: the untrained policy, where every curve starts.
        session.eval_row(trainer.as_mut(), &mut curve, cfg)?;
    }
    while trainer.env_steps() < cfg.env_steps {
        let next =
            (trainer.env_steps() / cfg.eval_every + 1).saturating_mul(cfg.eval_every).min(cfg.env_steps);
        let t0 = Instant::now();
        let s0 = trainer.env_steps();
        let progress = &mut session.progress;
        trainer.train_until(next, &mut |s| progress.update(s))?;
        let rate = (trainer.env_steps() - s0) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
        let steps = trainer.env_steps();
        progress.bar.suspend(|| info!(env_steps = steps, steps_per_s = format!("{rate:.0}"), "trained"));
        session.eval_row(trainer.as_mut(), &mut curve, cfg)?;
    }
    session.clock.start();
    session.progress.write(trainer.env_steps());
    session.progress.bar.finish_and_clear();
    session.clock.lap(Phase::Io);
    let w = session.wall();
    let profile = session.profile(trainer.as_ref());
    // The final evaluation is outside the training wall time `w`: timed apart.
    let t_final = Instant::now();
    let e = trainer.evaluate(cfg.final_eval_episodes, session.eval_seed, cfg.eval_greedy)?;
    let final_eval_s = t_final.elapsed().as_secs_f64();
    // The metrics of the final evaluation itself (`eval/...`); the training metrics taken
    // with them belong to no row and are dropped.
    let mut metrics: std::collections::BTreeMap<String, f64> = trainer
        .metric_names()
        .into_iter()
        .zip(trainer.take_metrics())
        .filter(|(n, v)| n.starts_with("eval/") && v.is_finite())
        .collect();
    if let (true, Some(r)) = (discounted, e.mean_discounted_return) {
        metrics.insert(DISCOUNTED_RETURN.to_string(), r);
        if let Some(se) = e.discounted_return_stderr {
            metrics.insert(DISCOUNTED_RETURN_STDERR.to_string(), se);
        }
    }
    let summary = EvalSummary {
        agent: agent.name().to_string(),
        success_rate: e.success_rate,
        mean_length: e.mean_length,
        episodes: e.episodes,
        seed: session.eval_seed,
        greedy: cfg.eval_greedy,
        metrics,
    };
    let mut m = run.manifest()?;
    m.status = Status::Complete;
    m.env_steps = trainer.env_steps();
    m.wall_s = w;
    m.final_eval = Some(summary.clone());
    m.profile = Some(profile);
    m.final_eval_s = Some(final_eval_s);
    run.write_manifest(&m)?;
    info!(
        env_steps = m.env_steps,
        wall_s = format!("{w:.1}"),
        success = summary.success_rate,
        mean_length = summary.mean_length,
        "complete"
    );
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}

/// A scripted baseline's figures on the same episodes.
#[derive(Clone, Debug, Serialize)]
pub struct Baseline {
    /// Success rate.
    pub success_rate: f64,
    /// Mean episode length.
    pub mean_length: f64,
}

#[derive(Serialize)]
struct EvalLine<'a> {
    #[serde(flatten)]
    summary: &'a EvalSummary,
    /// Episodes cut off by the time limit (the other failures pushed a wrong bump).
    truncations: u64,
    /// The standard error of the mean discounted return, where the domain measures one.
    #[serde(skip_serializing_if = "Option::is_none")]
    discounted_return_stderr: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    scripted_sweep: Option<Baseline>,
    #[serde(skip_serializing_if = "Option::is_none")]
    straight_full_information: Option<Baseline>,
}

/// Where a run's files are now, for a run copied from where it was trained: its model file
/// (`pomdp:FILE`, checked to be the file it recorded).
#[derive(Clone, Copy, Debug, Default)]
pub struct Moved<'a> {
    /// The model file of a run of a `.pomdp` file (`--domain pomdp:FILE`).
    pub model_file: Option<&'a str>,
}

/// Loads a run's trainer at its latest checkpoint to evaluate it, with its files where
/// `moved` says they are now (by default where its config recorded them). An imitation run's
/// trainer is built without its expert ([`crate::contract::Agent::build_learner`]): the
/// evaluation plays the learner alone, so the expert's run need not be at hand, and the
/// trainer refuses to train.
pub fn load_trainer(dir: &Path, moved: Moved<'_>) -> Result<(RunDir, Manifest, Box<dyn Trainer>)> {
    let run = RunDir::open(dir)?;
    let m = run.manifest()?;
    let agent = registry::find(&m.agent)?;
    let mut text = std::fs::read_to_string(run.path().join("config.json"))
        .with_context(|| format!("reading {}/config.json", run.path().display()))?;
    if let Some(domain) = moved.model_file {
        let file = crate::pomdp_file::model_file_arg(domain)?;
        let mut config: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("reading {}/config.json", run.path().display()))?;
        agent.domain().relocate(&mut config, &file).with_context(|| format!("--domain {domain}"))?;
        text = config.to_string();
    }
    let resolved = agent.resolve(Some(&text), &format!("{}/config.json", dir.display()), None)?;
    let mut trainer = agent.build_learner(&resolved.json, m.seed)?;
    if !checkpoint_path(&run).is_file() {
        bail!("{} has no checkpoint yet", dir.display());
    }
    trainer
        .restore(&read_checkpoint(&run)?)
        .with_context(|| format!("restoring {}", checkpoint_path(&run).display()))?;
    Ok((run, m, trainer))
}

/// Runs `experiments eval`: one JSON line on stdout.
pub fn eval(args: &EvalArgs) -> Result<()> {
    ensure!(args.episodes > 0, "--episodes must be at least 1");
    if args.compare {
        // Refused before the checkpoint is read: the scripted policies exist for Finger only.
        let agent = RunDir::open(&args.dir)?.manifest()?.agent;
        let domain = registry::find(&agent)?.domain();
        ensure!(
            domain == &crate::finger::FINGER as &dyn crate::contract::Domain,
            "--compare plays Finger's scripted policies, and {agent} plays {}",
            domain.name()
        );
    }
    let moved = Moved { model_file: args.domain.as_deref() };
    let (_, m, mut trainer) = load_trainer(&args.dir, moved)?;
    let seed = args.seed.unwrap_or(eval_seed(m.seed));
    let e = trainer.evaluate(args.episodes, seed, args.greedy)?;
    let summary = EvalSummary {
        agent: m.agent.clone(),
        success_rate: e.success_rate,
        mean_length: e.mean_length,
        episodes: e.episodes,
        seed,
        greedy: args.greedy,
        // The domain's own return, where it is measured by one (RockSample, a `.pomdp` file).
        metrics: e.mean_discounted_return.map(|r| (DISCOUNTED_RETURN.to_string(), r)).into_iter().collect(),
    };
    let baseline = |p| -> Result<Baseline> {
        let s = scripted::evaluate(p, args.episodes, seed)?;
        Ok(Baseline { success_rate: s.success_rate, mean_length: s.mean_length })
    };
    let line = EvalLine {
        summary: &summary,
        truncations: e.truncations,
        discounted_return_stderr: e.discounted_return_stderr,
        scripted_sweep: args.compare.then(|| baseline(Scripted::Sweep)).transpose()?,
        straight_full_information: args.compare.then(|| baseline(Scripted::Straight)).transpose()?,
    };
    println!("{}", serde_json::to_string(&line)?);
    Ok(())
}
