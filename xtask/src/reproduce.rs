//! `cargo xtask reproduce-figures` and `cargo xtask merge-results`.
//!
//! The run list is every row of Fig. 2 for every seed; the rows, the agent that trains each
//! and the expert run it needs first are the `experiments` registry's, asked of the binary
//! (`experiments agents --json`) rather than listed here. Each run is one process of the
//! release `experiments` binary (`experiments train ... --cache`), which skips a run already
//! complete for the same config and seed by a binary of the same commit, and resumes an
//! interrupted one. Each run records the commit its binary was built from by itself (the
//! label `experiments build-info` prints); this module never asks the checkout. It
//! only schedules those processes (dependencies first, at most `--jobs` threads busy), shows
//! their progress and builds the figures at the end (`experiments figures`, `experiments fig4`).
//!
//! Domains: `--domain finger` (the default) runs the rows of Fig. 2 and builds Fig. 2, the
//! results table and Fig. 4; `--domain rocksample` runs the RockSample rows (configs
//! `crates/experiments/configs/rocksample`, output `results/rocksample`) and builds the same
//! figure and table on the discounted return (`experiments figures --domain rocksample`);
//! `--domain pomdp --files A.pomdp,B.pomdp` makes one such sweep per model file (output
//! `results/pomdp-file/<file stem>`), each run training with `--domain pomdp:FILE`. A domain,
//! its config set, its figure and its rows are the registry's (`experiments agents --json
//! --domain D`), never listed here.
//!
//! Sharding: `--shard I/N` keeps the seeds `s` with `s % N == I - 1`, all agents of a seed in
//! the same shard (a DAgger run needs the expert of its own seed). `merge-results` gathers the
//! run directories of several shards and builds the figures from their union.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail, ensure};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use crate::durable;
use crate::workspace::root;

/// A row of Fig. 2 as the `experiments` registry lists it: the row (`configs/<mode>/<row>.json`
/// is its config, `runs/<row>__seed<k>` its runs), the `experiments train --agent` that trains
/// it, and the agent whose run of the same seed it imitates, if any (that agent's own row).
#[derive(Clone, Debug, PartialEq, Eq, serde::Deserialize)]
pub struct Row {
    pub row: String,
    pub agent: String,
    pub expert: Option<String>,
}

/// A domain as the `experiments` registry lists it (`experiments agents --json --domain D`).
#[derive(Clone, Debug, PartialEq, Eq, serde::Deserialize)]
pub struct Domain {
    /// The name `experiments --domain` takes.
    pub name: String,
    /// Its config set (`crates/experiments/configs/<recipes>`), and the default output
    /// directory's name.
    pub recipes: String,
    /// The config set of `--quick`, if it has one.
    pub quick_recipes: Option<String>,
    /// Whether each run plays a model file (`--files`; `train --domain <name>:FILE`).
    pub model_files: bool,
    /// The stem of its figure's files.
    pub figure: String,
    /// The row whose seed-0 run Fig. 4 draws, for a domain with that figure (Finger's).
    pub belief_figure_expert: Option<String>,
}

/// A domain and its rows, from `experiments agents --json --domain D`.
pub fn parse_domain(listing: &[u8]) -> Result<(Domain, Vec<Row>)> {
    #[derive(serde::Deserialize)]
    struct Listing {
        domains: Vec<Domain>,
    }
    let l: Listing =
        serde_json::from_slice(listing).context("experiments agents --json printed no domains")?;
    let [domain] = <[Domain; 1]>::try_from(l.domains)
        .map_err(|d| anyhow::anyhow!("experiments listed {} domains for one name", d.len()))?;
    Ok((domain, parse_rows(listing)?))
}

/// The rows of `experiments agents --json`, in run order (an expert before its imitators).
pub fn parse_rows(listing: &[u8]) -> Result<Vec<Row>> {
    #[derive(serde::Deserialize)]
    struct Listing {
        rows: Vec<Row>,
    }
    let l: Listing = serde_json::from_slice(listing).context("experiments agents --json printed no rows")?;
    ensure!(!l.rows.is_empty(), "experiments lists no rows");
    Ok(l.rows)
}

/// Asks the `experiments` binary `exe` for the domain called `name` and its rows (Finger: those
/// of Fig. 2); an unknown name is its error.
pub fn domain_of(exe: &Path, name: &str) -> Result<(Domain, Vec<Row>)> {
    let out = Command::new(exe)
        .args(["agents", "--json", "--domain", name])
        .output()
        .with_context(|| format!("asking experiments ({}) for its agents", exe.display()))?;
    ensure!(
        out.status.success(),
        "experiments agents failed: {}",
        String::from_utf8_lossy(&out.stderr).trim()
    );
    parse_domain(&out.stdout)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    index: u64,
    count: u64,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Shard, String> {
        let (i, n) = s.split_once('/').ok_or_else(|| format!("shard {s:?} is not of the form I/N"))?;
        let index: u64 = i.parse().map_err(|_| format!("shard index {i:?} is not a number"))?;
        let count: u64 = n.parse().map_err(|_| format!("shard count {n:?} is not a number"))?;
        if count == 0 || index == 0 || index > count {
            return Err(format!("shard {s:?}: need 1 <= I <= N"));
        }
        Ok(Shard { index, count })
    }
}

#[derive(clap::Args, Debug)]
pub struct ReproduceArgs {
    /// Small budgets (the CI smoke test): every file is written, the numbers mean little.
    #[arg(long)]
    pub(crate) quick: bool,
    /// Seeds per agent (default: 3, the fewest that every claim is read from, or 2 with --quick).
    #[arg(long)]
    pub(crate) seeds: Option<u64>,
    /// Threads to keep busy (default: the machine's cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// Output directory (default: results/full or results/quick).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Run only one slice of the run list: `I/N` (1-based).
    #[arg(long)]
    pub(crate) shard: Option<Shard>,
    /// Only these agents (comma-separated; their experts are added when needed).
    #[arg(long, value_delimiter = ',')]
    pub(crate) agents: Vec<String>,
    /// Do not build the figures at the end (a shard that will be merged).
    #[arg(long)]
    pub(crate) no_figures: bool,
    /// The directory of `<agent>.json` configs (default: the domain's config set,
    /// crates/experiments/configs/full for Finger, or .../quick with --quick).
    #[arg(long)]
    pub(crate) configs: Option<PathBuf>,
    /// The domain whose rows to run: `finger` (Fig. 2), `rocksample` or `pomdp` (with
    /// `--files`), each with its own figure and table (output default results/<config set>).
    #[arg(long, default_value = DEFAULT_DOMAIN)]
    pub(crate) domain: String,
    /// The model files of a domain of files (`--domain pomdp`), comma-separated: one sweep,
    /// figure and table per file, in `<out>/<file stem>`; a row's config is
    /// `<configs>/<file stem>/<row>.json` where the file has its own.
    #[arg(long, value_delimiter = ',')]
    pub(crate) files: Vec<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The output directories of the shards.
    #[arg(required = true)]
    pub(crate) dirs: Vec<PathBuf>,
    /// Where to gather the runs and write the figures.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// The domain of the shards' runs.
    #[arg(long, default_value = DEFAULT_DOMAIN)]
    pub(crate) domain: String,
}

impl ReproduceArgs {
    /// The arguments of a sweep of `seeds` seeds with the configs in `configs`, into `out`,
    /// two jobs at a time (what `check-shards` runs).
    pub(crate) fn for_check(out: PathBuf, configs: PathBuf, seeds: u64) -> Self {
        Self {
            quick: false,
            seeds: Some(seeds),
            jobs: Some(2),
            out: Some(out),
            shard: None,
            agents: Vec::new(),
            no_figures: false,
            configs: Some(configs),
            domain: DEFAULT_DOMAIN.to_string(),
            files: Vec::new(),
        }
    }
}

impl RunSpec {
    /// The run's directory name, `<row>__seed<seed>`.
    fn name(&self) -> String {
        self.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    }
}

/// One training run of the list.
#[derive(Clone, Debug)]
struct RunSpec {
    /// The row of Fig. 2 (its config's and run directory's name).
    row: String,
    agent: String,
    seed: u64,
    config: PathBuf,
    dir: PathBuf,
    needs: Option<PathBuf>,
    threads: usize,
    /// The `--domain` of its `train` command, when it plays a model file (`pomdp:FILE`).
    model: Option<String>,
}

/// Builds the release `experiments` binary and returns its path; with `FINGER_EXPERIMENTS_BIN`
/// set, uses that binary as it is (a cluster's prebuilt one, or a sweep that must keep one
/// binary while the checkout changes under it). Either way the runs record the commit that
/// binary was built from, whatever the checkout holds by then.
pub fn build_experiments() -> Result<PathBuf> {
    if let Some(bin) = std::env::var_os("FINGER_EXPERIMENTS_BIN") {
        let bin = PathBuf::from(bin);
        ensure!(bin.is_file(), "FINGER_EXPERIMENTS_BIN={} is not a file", bin.display());
        return Ok(bin);
    }
    let status = Command::new(cargo())
        .current_dir(root())
        .args(["build", "--release", "--quiet", "--package", "experiments"])
        .status()
        .context("building experiments")?;
    ensure!(status.success(), "building experiments failed ({status})");
    let bin = experiments_bin(&target_directory(&[])?);
    ensure!(
        bin.is_file(),
        "cargo built experiments, but {} is not a file (the target directory is what `cargo metadata` reports)",
        bin.display()
    );
    Ok(bin)
}

fn cargo() -> std::ffi::OsString {
    std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into())
}

/// The release `experiments` binary under a target directory.
fn experiments_bin(target: &Path) -> PathBuf {
    target.join("release").join(format!("experiments{}", std::env::consts::EXE_SUFFIX))
}

/// Where cargo puts this workspace's build outputs: `cargo metadata`'s `target_directory`,
/// which follows `CARGO_TARGET_DIR` and `build.target-dir` (a cluster's scratch space), rather
/// than `<root>/target`. `env` is added to the environment of that `cargo` call (tests).
pub fn target_directory(env: &[(&str, &std::ffi::OsStr)]) -> Result<PathBuf> {
    let mut cmd = Command::new(cargo());
    cmd.current_dir(root()).args(["metadata", "--format-version", "1", "--no-deps", "--offline"]);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().context("running cargo metadata to find the target directory")?;
    ensure!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr).trim());
    parse_target_directory(&out.stdout)
}

fn parse_target_directory(metadata: &[u8]) -> Result<PathBuf> {
    #[derive(serde::Deserialize)]
    struct Metadata {
        target_directory: PathBuf,
    }
    let m: Metadata =
        serde_json::from_slice(metadata).context("cargo metadata printed no target_directory")?;
    Ok(m.target_directory)
}

fn threads_of(exe: &Path, spec: &RunSpec) -> Result<usize> {
    let mut cmd = Command::new(exe);
    cmd.args(["train", "--agent", &spec.agent, "--print-threads", "--config"]).arg(&spec.config);
    if let Some(m) = &spec.model {
        cmd.args(["--domain", m]);
    }
    let out = cmd.output().with_context(|| {
        format!("asking experiments ({}) how many threads {} uses", exe.display(), spec.agent)
    })?;
    ensure!(
        out.status.success(),
        "experiments refused the config {}: {}",
        spec.config.display(),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    String::from_utf8_lossy(&out.stdout).trim().parse().context("parsing the thread count")
}

/// The run list of one sweep of `domain` (its rows `rows`) into `out`; `model` is the model
/// file every run plays, for a domain of files.
fn plan(
    args: &ReproduceArgs,
    out: &Path,
    exe: &Path,
    (domain, rows): (&Domain, &[Row]),
    model: Option<&Path>,
) -> Result<Vec<RunSpec>> {
    let mode = config_set(args, domain)?;
    let n_seeds = args.seeds.unwrap_or(if args.quick { 2 } else { 3 });
    let names: Vec<&str> = rows.iter().map(|r| r.row.as_str()).collect();
    let mut wanted: Vec<&str> = if args.agents.is_empty() {
        names.clone()
    } else {
        for a in &args.agents {
            ensure!(names.contains(&a.as_str()), "unknown agent {a:?}; the agents are {names:?}");
        }
        names.iter().copied().filter(|n| args.agents.iter().any(|a| a == n)).collect()
    };
    // An imitation agent needs its expert: add it when not asked for.
    for r in rows {
        if let Some(n) = r.expert.as_deref()
            && wanted.contains(&r.row.as_str())
            && !wanted.contains(&n)
        {
            wanted.push(n);
        }
    }
    let configs = args
        .configs
        .clone()
        .unwrap_or_else(|| root().join("crates").join("experiments").join("configs").join(mode));
    let mut specs = Vec::new();
    for seed in 0..n_seeds {
        if let Some(sh) = args.shard
            && seed % sh.count != sh.index - 1
        {
            continue;
        }
        for r in rows {
            let row = r.row.as_str();
            if !wanted.contains(&row) {
                continue;
            }
            let config = row_config(&configs, row, model);
            ensure!(config.is_file(), "no config for {row}: {} is missing", config.display());
            let mut spec = RunSpec {
                row: row.to_string(),
                agent: r.agent.clone(),
                seed,
                config,
                dir: out.join("runs").join(format!("{row}__seed{seed}")),
                needs: r.expert.as_ref().map(|n| out.join("runs").join(format!("{n}__seed{seed}"))),
                threads: 1,
                model: model.map(|m| format!("{}:{}", domain.name, m.display())),
            };
            spec.threads = threads_of(exe, &spec)?;
            specs.push(spec);
        }
    }
    Ok(experts_first(specs, rows))
}

/// The config of `row` in the set `configs`: `<configs>/<row>.json`, or, for a sweep of a
/// model file whose recipe differs, `<configs>/<file stem>/<row>.json` where that exists.
fn row_config(configs: &Path, row: &str, model: Option<&Path>) -> PathBuf {
    let name = format!("{row}.json");
    model
        .and_then(|m| m.file_stem())
        .map(|stem| configs.join(stem).join(&name))
        .filter(|own| own.is_file())
        .unwrap_or_else(|| configs.join(name))
}

/// The config set a sweep of `domain` reads by default: the domain's, or its quick one.
fn config_set(args: &ReproduceArgs, domain: &Domain) -> Result<String> {
    if !args.quick {
        return Ok(domain.recipes.clone());
    }
    match (&domain.quick_recipes, &args.configs) {
        (Some(q), _) => Ok(q.clone()),
        (None, Some(_)) => Ok(domain.recipes.clone()),
        (None, None) => bail!(
            "there are no quick {} configs: pass --configs DIR (xtask/configs/tiny-{} is the tiny set)",
            domain.name,
            domain.name
        ),
    }
}

/// The runs in the order `execute` starts them: every expert's runs first, row by row, so that
/// the runs waiting on one are ready early, and a wide expert (two threads) starts while the
/// machine is still empty instead of waiting for two cores to free at once behind a queue of
/// one-thread runs (`execute` starts any later run that fits). The rest keep their order (seed
/// by seed, rows as the registry lists them). Only the order changes, not any run.
fn experts_first(specs: Vec<RunSpec>, rows: &[Row]) -> Vec<RunSpec> {
    let experts: Vec<&str> = rows.iter().filter_map(|r| r.expert.as_deref()).collect();
    let (mut first, rest): (Vec<RunSpec>, Vec<RunSpec>) =
        specs.into_iter().partition(|s| experts.contains(&s.row.as_str()));
    // Row by row: every seed of the two-thread POMDP expert goes before the one-thread MDP
    // expert, so that no one-thread run takes a core that a wide one is waiting for.
    first.sort_by_key(|s| rows.iter().position(|r| r.row == s.row));
    first.extend(rest);
    first
}

/// Whether `dir` is a run that `train --cache` moved aside (`DIR.stale-N`); such a run is part
/// of no result (the same rule as `experiments::results::is_stale`, on the other side of the
/// process boundary).
pub fn is_stale(dir: &Path) -> bool {
    dir.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.contains(".stale-"))
}

fn is_complete(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("manifest.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|m| m["status"] == "complete")
}

/// `(env_steps, budget)` from the progress file a running training writes.
fn progress_of(dir: &Path) -> Option<(u64, u64)> {
    let text = std::fs::read_to_string(dir.join("progress")).ok()?;
    let mut it = text.split_whitespace().map(|s| s.parse::<u64>().ok());
    Some((it.next()??, it.next()??))
}

fn spawn(exe: &Path, spec: &RunSpec) -> Result<Child> {
    std::fs::create_dir_all(&spec.dir)?;
    let log = std::fs::File::create(spec.dir.with_extension("log"))?;
    let mut cmd = Command::new(exe);
    cmd.args(["train", "--agent", &spec.agent, "--seed", &spec.seed.to_string(), "--cache", "--config"])
        .arg(&spec.config)
        .arg("--out")
        .arg(&spec.dir)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .env("FINGER_NO_PROGRESS", "1");
    if let Some(n) = &spec.needs {
        cmd.arg("--expert").arg(n);
    }
    if let Some(m) = &spec.model {
        cmd.args(["--domain", m]);
    }
    cmd.spawn().with_context(|| format!("starting {}", spec.dir.display()))
}

/// The commit label of the binary `exe` (`experiments build-info --json`): what every run it
/// makes records.
pub fn built_from(exe: &Path) -> Result<String> {
    let out = Command::new(exe)
        .args(["build-info", "--json"])
        .output()
        .with_context(|| format!("asking experiments ({}) what built it", exe.display()))?;
    ensure!(
        out.status.success(),
        "experiments build-info failed: {}",
        String::from_utf8_lossy(&out.stderr).trim()
    );
    parse_build_info(&out.stdout)
}

fn parse_build_info(json: &[u8]) -> Result<String> {
    #[derive(serde::Deserialize)]
    struct BuildInfo {
        commit: String,
    }
    let b: BuildInfo = serde_json::from_slice(json).context("experiments build-info printed no commit")?;
    Ok(b.commit)
}

/// Runs the list: dependencies first, at most `jobs` threads busy, progress shown.
fn execute(exe: &Path, specs: &[RunSpec], jobs: usize) -> Result<()> {
    let multi = MultiProgress::new();
    let style = ProgressStyle::with_template("{prefix:>32} [{bar:30}] {percent:>3}% {msg} eta {eta}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    let total = multi.add(ProgressBar::new(specs.len() as u64));
    total.set_style(
        ProgressStyle::with_template(
            "{prefix:>32} [{bar:30}] {pos}/{len} runs, elapsed {elapsed}, eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    total.set_prefix("all runs");
    let mut pending: Vec<&RunSpec> = specs.iter().collect();
    let mut running: Vec<(&RunSpec, Child, ProgressBar, Instant)> = Vec::new();
    let mut failures = Vec::new();
    while !pending.is_empty() || !running.is_empty() {
        // Reap finished runs.
        let mut i = 0;
        while i < running.len() {
            if let Some(status) = running[i].1.try_wait()? {
                let (spec, _, bar, started) = running.swap_remove(i);
                bar.finish_and_clear();
                total.inc(1);
                if status.success() && is_complete(&spec.dir) {
                    multi.println(format!(
                        "done {} in {:.0} s",
                        spec.name(),
                        started.elapsed().as_secs_f64()
                    ))?;
                } else {
                    failures.push(format!(
                        "{} ({status}; log: {})",
                        spec.dir.display(),
                        spec.dir.with_extension("log").display()
                    ));
                }
            } else {
                i += 1;
            }
        }
        // Start what is ready and fits.
        let busy: usize = running.iter().map(|r| r.0.threads).sum();
        let mut free = jobs.saturating_sub(busy);
        let mut j = 0;
        while j < pending.len() {
            let spec = pending[j];
            let dep_ready = spec.needs.as_ref().is_none_or(|n| is_complete(n));
            let dep_failed = spec
                .needs
                .as_ref()
                .is_some_and(|n| failures.iter().any(|f| f.starts_with(&n.display().to_string())));
            if dep_failed {
                failures.push(format!("{} (its expert failed)", spec.dir.display()));
                pending.remove(j);
                total.inc(1);
                continue;
            }
            // A run wider than the whole budget still runs, alone.
            let fits = spec.threads <= free || (running.is_empty() && free == jobs);
            if dep_ready && fits {
                let child = spawn(exe, spec)?;
                let bar = multi.insert_before(&total, ProgressBar::new(1));
                bar.set_style(style.clone());
                bar.set_prefix(spec.name());
                free = free.saturating_sub(spec.threads);
                running.push((spec, child, bar, Instant::now()));
                pending.remove(j);
            } else {
                j += 1;
            }
        }
        for (spec, _, bar, _) in &running {
            if let Some((done, budget)) = progress_of(&spec.dir) {
                bar.set_length(budget.max(1));
                bar.set_position(done.min(budget));
                bar.set_message(format!("{done} steps"));
            }
        }
        if running.is_empty() && !pending.is_empty() {
            // Nothing runs and nothing can start: a dependency is missing.
            let names: Vec<String> = pending.iter().map(|s| s.dir.display().to_string()).collect();
            bail!("cannot start {}: their experts are neither complete nor scheduled", names.join(", "));
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    total.finish();
    if !failures.is_empty() {
        bail!("{} run(s) failed:\n  {}", failures.len(), failures.join("\n  "));
    }
    Ok(())
}

fn build_figures(exe: &Path, out: &Path, preamble: &str, domain: &Domain) -> Result<()> {
    let status = Command::new(exe)
        .arg("figures")
        .args(["--domain", &domain.name])
        .arg("--runs")
        .arg(out.join("runs"))
        .arg("--out")
        .arg(out)
        .arg("--preamble")
        .arg(preamble)
        .status()
        .with_context(|| format!("running experiments figures ({})", exe.display()))?;
    ensure!(status.success(), "experiments figures failed ({status})");
    Ok(())
}

/// Fig. 4 from the seed-0 run of the row `expert` (the POMDP expert), when that run is in the
/// list and complete.
fn build_fig4(exe: &Path, out: &Path, expert: &str) -> Result<()> {
    let expert = out.join("runs").join(format!("{expert}__seed0"));
    if !is_complete(&expert) {
        println!("no complete {}: Fig. 4 skipped", expert.display());
        return Ok(());
    }
    let status = Command::new(exe)
        .arg("fig4")
        .arg("--expert")
        .arg(&expert)
        .arg("--out")
        .arg(out)
        .status()
        .with_context(|| format!("running experiments fig4 ({})", exe.display()))?;
    ensure!(status.success(), "experiments fig4 failed ({status})");
    Ok(())
}

/// The figures of a domain's sweep: its figure and table, and Fig. 4 for a domain that has it
/// (Finger's, from its POMDP expert).
fn build_domain_figures(exe: &Path, out: &Path, preamble: &str, domain: &Domain) -> Result<()> {
    build_figures(exe, out, preamble, domain)?;
    match &domain.belief_figure_expert {
        Some(expert) => build_fig4(exe, out, expert),
        None => Ok(()),
    }
}

/// The domain `reproduce-figures` and `merge-results` run without `--domain`.
pub(crate) const DEFAULT_DOMAIN: &str = "finger";

pub fn run(args: &ReproduceArgs) -> Result<()> {
    let started = Instant::now();
    let exe = build_experiments()?;
    let commit = built_from(&exe)?;
    let (domain, rows) = domain_of(&exe, &args.domain)?;
    let default_out = root().join("results").join(if args.quick {
        config_set(args, &domain)?
    } else {
        domain.recipes.clone()
    });
    let out = args.out.clone().unwrap_or(default_out);
    // One sweep per model file for a domain of files, one sweep otherwise.
    let sweeps: Vec<(PathBuf, Option<PathBuf>)> = if domain.model_files {
        ensure!(
            !args.files.is_empty(),
            "--domain {} makes one sweep per model file: pass --files A.pomdp,B.pomdp",
            domain.name
        );
        let mut sweeps = Vec::new();
        for f in &args.files {
            let file = std::path::absolute(f).with_context(|| format!("--files {}", f.display()))?;
            ensure!(file.is_file(), "--files: {} is not a file", f.display());
            let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            ensure!(
                !sweeps.iter().any(|(o, _): &(PathBuf, Option<PathBuf>)| o.ends_with(&stem)),
                "--files names two files called {stem}: their sweeps would share {}",
                out.join(&stem).display()
            );
            sweeps.push((out.join(stem), Some(file)));
        }
        sweeps
    } else {
        ensure!(args.files.is_empty(), "--files is for a domain of model files; {} has none", domain.name);
        vec![(out.clone(), None)]
    };
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    for (out, model) in &sweeps {
        std::fs::create_dir_all(out.join("runs"))?;
        let specs = plan(args, out, &exe, (&domain, &rows), model.as_deref())?;
        let what = model.as_ref().map_or(String::new(), |m| format!(" of {}", m.display()));
        println!(
            "{} runs{what}, {jobs} threads, into {}; experiments built from {commit}",
            specs.len(),
            out.display()
        );
        execute(&exe, &specs, jobs)?;
    }
    if !args.no_figures {
        for (out, model) in &sweeps {
            let preamble = format!(
                "Built by `cargo xtask reproduce-figures{}{}{}` ({} seeds, {jobs} threads) with an `experiments` binary built from commit `{commit}`; this invocation took {:.0} s of wall time (runs already complete were reused).",
                if args.domain == DEFAULT_DOMAIN {
                    String::new()
                } else {
                    format!(" --domain {}", args.domain)
                },
                model.as_ref().map_or(String::new(), |m| format!(" --files {}", m.display())),
                if args.quick { " --quick" } else { "" },
                args.seeds.unwrap_or(if args.quick { 2 } else { 3 }),
                started.elapsed().as_secs_f64()
            );
            build_domain_figures(&exe, out, &preamble, &domain)?;
            println!("figures and tables in {}", out.display());
        }
    }
    Ok(())
}

/// One run directory of a shard (or of the output, merged before), with its manifest.
#[derive(Clone)]
struct Found {
    dir: PathBuf,
    manifest_path: PathBuf,
    manifest: serde_json::Map<String, serde_json::Value>,
}

impl Found {
    fn read(dir: &Path) -> Result<Found> {
        let manifest_path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&manifest_path).with_context(|| {
            format!("reading {} (every run directory of a shard needs one)", manifest_path.display())
        })?;
        let manifest =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", manifest_path.display()))?;
        Ok(Found { dir: dir.to_path_buf(), manifest_path, manifest })
    }

    fn field(&self, name: &str) -> String {
        self.manifest.get(name).map_or_else(|| "absent".to_string(), |v| v.to_string())
    }

    /// The top-level fields of the two manifests that differ, in order.
    fn differing(&self, other: &Found) -> Vec<String> {
        let keys: std::collections::BTreeSet<&String> =
            self.manifest.keys().chain(other.manifest.keys()).collect();
        keys.into_iter().filter(|k| self.manifest.get(*k) != other.manifest.get(*k)).cloned().collect()
    }
}

/// The row of a run directory named `<row>__seed<k>`.
fn row_of(name: &str) -> &str {
    name.rsplit_once("__seed").map_or(name, |(row, _)| row)
}

/// Checks the runs a merge would gather, before anything is copied: a run in two places has
/// the same manifest in both, and the runs of one row share one config (`config_hash`).
/// Returns the runs to copy (those not in the output already), by name.
fn plan_merge(existing: Vec<Found>, shards: Vec<Found>) -> Result<Vec<(String, Found)>> {
    let name = |f: &Found| f.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut seen: BTreeMap<String, Found> = BTreeMap::new();
    let mut to_copy = Vec::new();
    for (is_new, f) in existing.into_iter().map(|f| (false, f)).chain(shards.into_iter().map(|f| (true, f))) {
        let n = name(&f);
        if let Some(first) = seen.get(&n) {
            let diff = first.differing(&f);
            ensure!(
                diff.is_empty(),
                "{n} is in two places with different manifests: {} and {} differ in the field{} {}",
                first.manifest_path.display(),
                f.manifest_path.display(),
                if diff.len() == 1 { "" } else { "s" },
                diff.join(", ")
            );
            continue;
        }
        if let Some(other) = seen.values().find(|o| row_of(&name(o)) == row_of(&n)) {
            ensure!(
                other.field("config_hash") == f.field("config_hash"),
                "the runs of {} come from different configs: {} has the field config_hash {} and {} has {}",
                row_of(&n),
                other.manifest_path.display(),
                other.field("config_hash"),
                f.manifest_path.display(),
                f.field("config_hash")
            );
        }
        if is_new {
            to_copy.push((n.clone(), f.clone()));
        }
        seen.insert(n, f);
    }
    Ok(to_copy)
}

/// The run directories under `runs`, stale ones left out, each with its manifest.
fn runs_in(runs: &Path) -> Result<Vec<Found>> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(runs)
        .with_context(|| format!("reading {}", runs.display()))?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()
        .with_context(|| format!("reading {}", runs.display()))?;
    dirs.retain(|p| p.is_dir() && !is_stale(p));
    dirs.sort();
    dirs.iter().map(|d| Found::read(d)).collect()
}

/// Gathers the runs of the shards `dirs` into `out/runs`: every shard's runs are read and
/// checked against each other and against the runs already in the output before the first is
/// copied, so that a refused merge changes nothing; each run is then copied whole or not at
/// all ([`durable::copy_dir`]). Returns how many runs were copied.
fn gather(dirs: &[PathBuf], out: &Path) -> Result<usize> {
    let runs_out = out.join("runs");
    let existing = if runs_out.is_dir() { runs_in(&runs_out)? } else { Vec::new() };
    let mut shards = Vec::new();
    for d in dirs {
        shards.extend(runs_in(&d.join("runs"))?);
    }
    let to_copy = plan_merge(existing, shards)?;
    std::fs::create_dir_all(&runs_out).with_context(|| format!("creating {}", runs_out.display()))?;
    let staging = out.join(".merge-staging");
    for (name, f) in &to_copy {
        durable::copy_dir(&f.dir, &runs_out.join(name), &staging)?;
    }
    let _ = std::fs::remove_dir(&staging);
    Ok(to_copy.len())
}

/// `cargo xtask merge-results`: [`gather`], then the figures of the union.
pub fn merge(args: &MergeArgs) -> Result<()> {
    let n_copied = gather(&args.dirs, &args.out)?;
    println!("copied {n_copied} runs into {}", args.out.join("runs").display());
    let exe = build_experiments()?;
    let (domain, _) = domain_of(&exe, &args.domain)?;
    let sources: Vec<String> = args.dirs.iter().map(|d| format!("`{}`", d.display())).collect();
    build_domain_figures(
        &exe,
        &args.out,
        &format!("Merged by `cargo xtask merge-results` from {}.", sources.join(", ")),
        &domain,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_read_from_the_registry_listing() {
        let listing = br#"{"agents": [], "rows": [
            {"row": "pomdp-expert", "agent": "pomdp-expert", "expert": null, "full_history": false, "legend": 0},
            {"row": "dagger-pomdp-full-history", "agent": "dagger-pomdp", "expert": "pomdp-expert", "full_history": true, "legend": 8}
        ]}"#;
        let rows = parse_rows(listing).unwrap();
        assert_eq!(rows[1].agent, "dagger-pomdp");
        assert_eq!(rows[1].expert.as_deref(), Some("pomdp-expert"));
        assert_eq!(rows[0].expert, None);
        assert!(parse_rows(br#"{"rows": []}"#).is_err());
        assert!(parse_rows(b"not json").is_err());
    }

    #[test]
    fn every_experts_runs_start_before_the_rest_which_keep_their_order() {
        let listing = br#"{"rows": [
            {"row": "pomdp-expert", "agent": "pomdp-expert", "expert": null},
            {"row": "mdp-expert", "agent": "mdp-expert", "expert": null},
            {"row": "dagger-pomdp", "agent": "dagger-pomdp", "expert": "pomdp-expert"},
            {"row": "drqn", "agent": "drqn", "expert": null},
            {"row": "dagger-mdp", "agent": "dagger-mdp", "expert": "mdp-expert"}
        ]}"#;
        let rows = parse_rows(listing).unwrap();
        let spec = |row: &str, seed: u64| RunSpec {
            row: row.into(),
            agent: row.into(),
            seed,
            config: PathBuf::new(),
            dir: PathBuf::from(format!("runs/{row}__seed{seed}")),
            needs: None,
            threads: 1,
            model: None,
        };
        let specs = (0..2).flat_map(|s| rows.iter().map(move |r| (r.row.clone(), s)));
        let order: Vec<String> = experts_first(specs.map(|(r, s)| spec(&r, s)).collect(), &rows)
            .iter()
            .map(RunSpec::name)
            .collect();
        let want = [
            "pomdp-expert__seed0",
            "pomdp-expert__seed1",
            "mdp-expert__seed0",
            "mdp-expert__seed1",
            "dagger-pomdp__seed0",
            "drqn__seed0",
            "dagger-mdp__seed0",
            "dagger-pomdp__seed1",
            "drqn__seed1",
            "dagger-mdp__seed1",
        ];
        assert_eq!(order, want);
    }

    fn shard_run(root: &Path, shard: &str, name: &str, config_hash: &str) -> PathBuf {
        let dir = root.join(shard).join("runs").join(name);
        std::fs::create_dir_all(&dir).unwrap();
        let m =
            format!(r#"{{"agent": "a", "seed": 0, "config_hash": "{config_hash}", "status": "complete"}}"#);
        std::fs::write(dir.join("manifest.json"), m).unwrap();
        std::fs::write(dir.join("curve.csv"), "env_steps\n").unwrap();
        dir
    }

    fn merge_of(root: &Path, shards: &[&str]) -> Result<usize> {
        gather(&shards.iter().map(|s| root.join(s)).collect::<Vec<_>>(), &root.join("out"))
    }

    #[test]
    fn a_merge_of_runs_from_different_configs_is_refused_naming_the_files_and_the_field() {
        let root = std::env::temp_dir().join(format!("xtask-merge-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        shard_run(&root, "s1", "drqn__seed0", "aaaa");
        shard_run(&root, "s2", "drqn__seed1", "bbbb");
        let err = format!("{:#}", merge_of(&root, &["s1", "s2"]).unwrap_err());
        assert!(
            err.contains("s1/runs/drqn__seed0/manifest.json has the field config_hash \"aaaa\"")
                && err.contains("s2/runs/drqn__seed1/manifest.json has \"bbbb\""),
            "{err}"
        );
        assert!(!root.join("out").exists(), "a refused merge wrote {}", root.join("out").display());
        // The same run in two shards with different manifests: the differing field is named.
        shard_run(&root, "s3", "drqn__seed0", "cccc");
        let err = format!("{:#}", merge_of(&root, &["s1", "s3"]).unwrap_err());
        assert!(
            err.contains("differ in the field config_hash")
                && err.contains("s3/runs/drqn__seed0/manifest.json"),
            "{err}"
        );
        // A run directory without its manifest is named, not skipped.
        std::fs::remove_file(root.join("s2/runs/drqn__seed1/manifest.json")).unwrap();
        let err = format!("{:#}", merge_of(&root, &["s2"]).unwrap_err());
        assert!(err.contains("s2/runs/drqn__seed1/manifest.json"), "{err}");
        // A good merge, then a second one that disagrees with what the output holds already:
        // refused, and the output is left as it was.
        merge_of(&root, &["s1"]).unwrap();
        let before = std::fs::read(root.join("out/runs/drqn__seed0/manifest.json")).unwrap();
        let err = format!("{:#}", merge_of(&root, &["s3"]).unwrap_err());
        assert!(err.contains("out/runs/drqn__seed0/manifest.json"), "{err}");
        assert_eq!(std::fs::read(root.join("out/runs/drqn__seed0/manifest.json")).unwrap(), before);
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn the_commit_is_read_from_the_binarys_build_info() {
        let json = br#"{"commit": "abc-dirty-0123456789abcdef", "sha": "abc", "dirty": true, "diff_hash": "0123456789abcdef", "origin": "git", "version": "0.1.0"}"#;
        assert_eq!(parse_build_info(json).unwrap(), "abc-dirty-0123456789abcdef");
        assert!(parse_build_info(br#"{"sha": "abc"}"#).is_err());
        assert!(parse_build_info(b"experiments 0.1.0").is_err());
    }

    #[test]
    fn a_model_file_may_have_its_own_recipe_for_a_row() {
        let d = std::env::temp_dir().join(format!("xtask-row-config-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("tag")).unwrap();
        for f in ["a.json", "b.json", "tag/a.json"] {
            std::fs::write(d.join(f), "{}").unwrap();
        }
        let tag = Path::new("/models/tag.pomdp");
        assert_eq!(row_config(&d, "a", Some(tag)), d.join("tag/a.json"));
        assert_eq!(row_config(&d, "b", Some(tag)), d.join("b.json"));
        assert_eq!(row_config(&d, "a", Some(Path::new("/models/maze.pomdp"))), d.join("a.json"));
        assert_eq!(row_config(&d, "a", None), d.join("a.json"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn shards_parse_and_refuse_nonsense() {
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { index: 2, count: 3 }));
        for bad in ["0/2", "3/2", "1/0", "x/2", "12"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn the_experiments_binary_is_looked_for_where_cargo_metadata_puts_the_target() {
        // A regression test: with CARGO_TARGET_DIR set, every task of a Slurm array looked for
        // <root>/target/release/experiments, which cargo had never written.
        let scratch = std::env::temp_dir().join("xtask-target-dir-test");
        let target = target_directory(&[("CARGO_TARGET_DIR", scratch.as_os_str())]).unwrap();
        assert_eq!(target, scratch);
        let bin = experiments_bin(&target);
        assert!(
            bin.starts_with(&scratch)
                && bin.ends_with(format!("release/experiments{}", std::env::consts::EXE_SUFFIX))
        );
        // Without it, the workspace's own target directory (whatever this test runs under).
        let default = target_directory(&[]).unwrap();
        assert!(default.is_absolute(), "{}", default.display());
    }

    #[test]
    fn a_metadata_without_a_target_directory_is_an_error_not_a_guess() {
        let p = parse_target_directory(br#"{"target_directory": "/scratch/t", "packages": []}"#).unwrap();
        assert_eq!(p, PathBuf::from("/scratch/t"));
        assert!(parse_target_directory(b"{}").is_err());
        assert!(parse_target_directory(b"not json").is_err());
    }
}
