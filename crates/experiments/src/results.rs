//! The results table and the learning-curve figure of one domain's runs: per row the final
//! value of the domain's measure over seeds, next to the row's claim and the domain's
//! references. Finger's are the paper's Fig. 2 and `results.md`; RockSample's and a `.pomdp`
//! file's are the same table and figure on the discounted return, against SARSOP's value and
//! the bounds their domain supplies ([`Domain::references`]).
//!
//! Built from run directories only (their manifests, configs and curves), so the table can be
//! rebuilt at any time, and from the union of several shards' runs, without training again.
//! Its rows, their order and their claims are the registry's ([`contract::Row`]).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use serde::Serialize;

use agents::profile::PhaseTimes;

use crate::contract::{self, DISCOUNTED_RETURN, DISCOUNTED_RETURN_STDERR, Domain, Measure, ReferenceValue};
use crate::curve;
use crate::figures::{self, AgentCurves, LegendCorner, Reference, RowStyle, YAxis};
use crate::registry;
use crate::run::{RunDir, Status};
use crate::stats;

/// Mean, standard deviation and the per-seed values of one quantity.
#[derive(Clone, Debug, Serialize)]
pub struct Spread {
    /// Mean over seeds.
    pub mean: f64,
    /// Sample standard deviation over seeds.
    pub std: f64,
    /// One value per seed, in seed order.
    pub per_seed: Vec<f64>,
}

impl Spread {
    pub(crate) fn of(values: Vec<f64>) -> Spread {
        Spread { mean: stats::mean(&values), std: stats::std_dev(&values), per_seed: values }
    }
}

/// One row of the results table.
#[derive(Clone, Debug, Serialize)]
pub struct AgentResult {
    /// The agent's name.
    pub agent: String,
    /// The seeds of its complete runs.
    pub seeds: Vec<u64>,
    /// Final success over the final evaluation's episodes (RockSample: the exit rate).
    pub final_success: Spread,
    /// Final discounted return over the final evaluation's episodes, for a domain measured by
    /// it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_discounted_return: Option<Spread>,
    /// Mean episode length at the final evaluation.
    pub final_mean_length: Spread,
    /// The mean final measure as a percentage of the domain's POMDP expert's
    /// ([`registry::pomdp_expert`]).
    pub pct_of_pomdp_expert: Option<f64>,
    /// The mean final measure as a percentage of each reference value, by label.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub pct_of_reference: BTreeMap<String, f64>,
    /// Environment steps consumed per run.
    pub env_steps: Spread,
    /// Training wall time per run, seconds.
    pub wall_s: Spread,
    /// Where each run's success curve stopped rising ([`stats::plateau`]), by seed order;
    /// `None` for a run still rising at its end. Empty for a domain measured by the
    /// discounted return, whose scale the rule's tolerance (in success points) does not fit.
    pub plateau: Vec<Option<stats::Plateau>>,
    /// Episodes of each final evaluation.
    pub eval_episodes: u64,
    /// The widest 95 % half-width (1.96 standard errors) of a run's final discounted return
    /// among the row's runs: how finely its episodes resolve one seed's figure. `None` unless
    /// every run recorded [`DISCOUNTED_RETURN_STDERR`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_return_halfwidth: Option<f64>,
    /// Whether the final evaluation was greedy.
    pub eval_greedy: bool,
    /// What the paper reports for this row.
    pub paper_claim: String,
    /// The commits the runs were made at.
    pub commits: Vec<String>,
    /// The resolved config of each run, by seed.
    pub configs: BTreeMap<u64, serde_json::Value>,
    /// Where the runs' wall time went; `None` unless every run recorded its phases.
    pub profile: Option<Profile>,
}

/// Where a row's training wall time went: means over its runs.
#[derive(Clone, Debug, Serialize)]
pub struct Profile {
    /// Environment steps per second of training wall time.
    pub steps_per_s: f64,
    /// Each phase's share of the training wall time.
    pub share: PhaseTimes,
    /// The share no phase claimed (the loop around them, progress and logging between).
    pub other: f64,
    /// Seconds of the final evaluation, outside the training wall time.
    pub final_eval_s: f64,
}

impl Profile {
    fn of(runs: &[LoadedRun]) -> Option<Profile> {
        let mut shares = Vec::with_capacity(runs.len());
        for r in runs {
            let m = &r.manifest;
            let (p, f) = (m.profile?, m.final_eval_s?);
            if m.wall_s <= 0.0 {
                return None;
            }
            let w = m.wall_s;
            let share = PhaseTimes {
                env_s: p.env_s / w,
                act_s: p.act_s / w,
                update_s: p.update_s / w,
                optim_s: p.optim_s / w,
                eval_s: p.eval_s / w,
                io_s: p.io_s / w,
            };
            shares.push((m.env_steps as f64 / w, share, f));
        }
        let n = shares.len() as f64;
        if shares.is_empty() {
            return None;
        }
        let sum = shares.iter().fold(PhaseTimes::default(), |acc, (_, s, _)| acc.add(s));
        let share = PhaseTimes {
            env_s: sum.env_s / n,
            act_s: sum.act_s / n,
            update_s: sum.update_s / n,
            optim_s: sum.optim_s / n,
            eval_s: sum.eval_s / n,
            io_s: sum.io_s / n,
        };
        Some(Profile {
            steps_per_s: shares.iter().map(|s| s.0).sum::<f64>() / n,
            other: 1.0 - share.total(),
            share,
            final_eval_s: shares.iter().map(|s| s.2).sum::<f64>() / n,
        })
    }
}

/// The whole table.
#[derive(Clone, Debug, Serialize)]
pub struct Results {
    /// The domain's name (`finger`, `rocksample`, `pomdp`).
    pub domain: String,
    /// The problem its runs played ([`Domain::problem`]).
    pub problem: String,
    /// What the rows are measured by.
    pub measure: Measure,
    /// The values the rows are compared with ([`Domain::references`]).
    pub references: Vec<ReferenceValue>,
    /// The mean final measure of the domain's POMDP expert, if it has runs here.
    pub pomdp_expert_mean: Option<f64>,
    /// One row per row of the domain with at least one complete run, in the registry's legend
    /// order ([`registry::legend`]).
    pub agents: Vec<AgentResult>,
    /// Runs found but not complete (interrupted), by directory.
    pub incomplete: Vec<String>,
}

/// A complete run as the tables read it.
pub(crate) struct LoadedRun {
    pub(crate) seed: u64,
    pub(crate) dir: PathBuf,
    pub(crate) manifest: crate::run::Manifest,
    pub(crate) config: serde_json::Value,
}

/// Complete runs by row, and the directories of incomplete ones.
pub(crate) type Loaded = (BTreeMap<String, Vec<LoadedRun>>, Vec<String>);

/// Whether `dir` is a run that `train --cache` moved aside (`DIR.stale-N`: another config or
/// commit ran in its place); it belongs to no table.
pub fn is_stale(dir: &Path) -> bool {
    dir.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.contains(".stale-"))
}

/// The row of the table a run belongs to: its agent, or `<agent>-full-history` when its config
/// carries the recurrent state over the whole episode (`"history": "full"` in any section).
pub fn row_of(agent: &str, config: &serde_json::Value) -> String {
    let full = config.as_object().is_some_and(|o| {
        o.values().any(|section| section.get("history").and_then(|h| h.as_str()) == Some("full"))
    });
    if full { format!("{agent}{}", contract::FULL_HISTORY) } else { agent.to_string() }
}

pub(crate) fn load_runs(runs_dir: &Path) -> Result<Loaded> {
    let mut by_agent: BTreeMap<String, Vec<LoadedRun>> = BTreeMap::new();
    let mut incomplete = Vec::new();
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(runs_dir)
        .with_context(|| format!("reading the runs directory {}", runs_dir.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir() && !is_stale(p))
        .collect();
    dirs.sort();
    for dir in dirs {
        // A directory without a manifest is a run that never started or lost its manifest:
        // listed, so that a table never silently lacks a seed.
        if !dir.join("manifest.json").is_file() {
            incomplete.push(format!("{} (no manifest.json)", dir.display()));
            continue;
        }
        let run = RunDir::open(&dir)?;
        let manifest = run.manifest()?;
        if manifest.status != Status::Complete || manifest.final_eval.is_none() {
            incomplete.push(dir.display().to_string());
            continue;
        }
        let config = run.config::<serde_json::Value>()?;
        // An ablation whose learner reads what the agent's own does not (the exact belief in
        // place of the history) is no run of the agent's row.
        if let Some(input) = config.get("learner_input").and_then(|i| i.as_str()).filter(|i| *i != "history")
        {
            bail!(
                "{} is a {} run whose learner reads {input:?}, an ablation: a table holds the agents' own rows, so keep it in a directory of its own",
                dir.display(),
                manifest.agent
            );
        }
        by_agent.entry(row_of(&manifest.agent, &config)).or_default().push(LoadedRun {
            seed: manifest.seed,
            dir,
            manifest,
            config,
        });
    }
    for runs in by_agent.values_mut() {
        runs.sort_by_key(|r| r.seed);
    }
    Ok((by_agent, incomplete))
}

/// The complete runs of `domain`'s rows under `runs_dir`, by row, with the incomplete runs
/// of the directory and the one problem they all played (a table holds one problem: two
/// RockSample instances, or two model files, are two sweeps). With `model_file`, every run's
/// config is pointed at that file, checked to be the model the run recorded
/// ([`Domain::relocate`]): runs copied from where they were trained.
fn load_domain(runs_dir: &Path, domain: &dyn Domain, model_file: Option<&str>) -> Result<(Loaded, String)> {
    let (mut by_row, incomplete) = load_runs(runs_dir)?;
    by_row.retain(|row, _| registry::row(row).is_some_and(|(a, _)| a.domain() == domain));
    if let Some(file) = model_file {
        for r in by_row.values_mut().flatten() {
            domain.relocate(&mut r.config, file).with_context(|| r.dir.display().to_string())?;
        }
    }
    let mut problems = BTreeMap::new();
    for r in by_row.values().flatten() {
        let key = domain.problem_key(&r.config).with_context(|| r.dir.display().to_string())?;
        problems.entry(key).or_insert_with(|| (r.dir.display().to_string(), r.config.clone()));
    }
    let mut it = problems.into_iter();
    let Some((key, (_, config))) = it.next() else {
        bail!("{} holds no complete run of a {} row", runs_dir.display(), domain.name())
    };
    if let Some((other, (dir, _))) = it.next() {
        bail!("the runs played two problems, {key} and {other} ({dir}): one table, one problem");
    }
    Ok(((by_row, incomplete), domain.problem(&config)?))
}

/// The final value of `domain`'s measure in a run (its manifest's final evaluation).
fn final_value(domain: &dyn Domain, r: &LoadedRun) -> Result<f64> {
    let e = r
        .manifest
        .final_eval
        .as_ref()
        .with_context(|| format!("{}: no final evaluation", r.dir.display()))?;
    match domain.measure() {
        Measure::SuccessRate => Ok(e.success_rate),
        Measure::DiscountedReturn => e.metrics.get(DISCOUNTED_RETURN).copied().with_context(|| {
            format!(
                "{}: the final evaluation recorded no {DISCOUNTED_RETURN} (a run trained before it was recorded; train it again)",
                r.dir.display()
            )
        }),
    }
}

/// A run's curve of `domain`'s measure: `(env_steps, value)` per evaluation.
fn measure_curve(domain: &dyn Domain, dir: &Path) -> Result<Vec<(f64, f64)>> {
    let path = dir.join("curve.csv");
    let c = curve::read(&path)?;
    match domain.measure() {
        Measure::SuccessRate => Ok(c.rows.iter().map(|r| (r.env_steps as f64, r.eval_success)).collect()),
        Measure::DiscountedReturn => {
            let col = c.metric_names.iter().position(|n| n == DISCOUNTED_RETURN).with_context(|| {
                format!("{} has no {DISCOUNTED_RETURN} column (train the run again)", path.display())
            })?;
            Ok(c.rows.iter().filter_map(|r| r.metrics.get(col).map(|&v| (r.env_steps as f64, v))).collect())
        }
    }
}

/// Builds `domain`'s table from every run directory under `runs_dir`.
pub fn collect(runs_dir: &Path, domain: &dyn Domain) -> Result<Results> {
    let ((by_row, incomplete), problem) = load_domain(runs_dir, domain, None)?;
    table(&by_row, incomplete, problem, domain)
}

/// The table of `domain`'s runs `by_row`, as [`load_domain`] read them.
fn table(
    by_row: &BTreeMap<String, Vec<LoadedRun>>,
    incomplete: Vec<String>,
    problem: String,
    domain: &dyn Domain,
) -> Result<Results> {
    let first = by_row.values().flatten().next().map(|r| &r.config);
    let references = match first {
        Some(c) => domain.references(c)?,
        None => Vec::new(),
    };
    let expert_mean = registry::pomdp_expert(domain)
        .and_then(|e| by_row.get(e.name()))
        .map(|runs| runs.iter().map(|r| final_value(domain, r)).collect::<Result<Vec<f64>>>())
        .transpose()?
        .map(|v| stats::mean(&v));
    let discounted = domain.measure() == Measure::DiscountedReturn;
    let mut agents = Vec::new();
    for row in registry::legend(domain) {
        let Some(runs) = by_row.get(row.name) else { continue };
        let evals: Vec<_> = runs.iter().filter_map(|r| r.manifest.final_eval.clone()).collect();
        let values = Spread::of(runs.iter().map(|r| final_value(domain, r)).collect::<Result<_>>()?);
        // A percentage of a negative reference (Tag's returns) reads as "how many times as
        // much cost"; of zero, nothing.
        let pct = |of: f64| (of != 0.0).then(|| 100.0 * values.mean / of);
        agents.push(AgentResult {
            agent: row.name.to_string(),
            seeds: runs.iter().map(|r| r.seed).collect(),
            final_success: Spread::of(evals.iter().map(|e| e.success_rate).collect()),
            final_mean_length: Spread::of(evals.iter().map(|e| e.mean_length).collect()),
            pct_of_pomdp_expert: expert_mean.and_then(pct),
            pct_of_reference: references
                .iter()
                .filter_map(|r| Some((r.label.clone(), pct(r.level)?)))
                .collect(),
            final_discounted_return: discounted.then(|| values.clone()),
            env_steps: Spread::of(runs.iter().map(|r| r.manifest.env_steps as f64).collect()),
            wall_s: Spread::of(runs.iter().map(|r| r.manifest.wall_s).collect()),
            plateau: if discounted {
                Vec::new()
            } else {
                runs.iter().map(|r| run_plateau(&r.dir)).collect::<Result<_>>()?
            },
            eval_episodes: evals.first().map_or(0, |e| e.episodes),
            final_return_halfwidth: if discounted && evals.len() == runs.len() {
                evals
                    .iter()
                    .map(|e| e.metrics.get(DISCOUNTED_RETURN_STDERR).map(|se| 1.96 * se))
                    .collect::<Option<Vec<f64>>>()
                    .map(|h| h.into_iter().fold(0.0, f64::max))
            } else {
                None
            },
            eval_greedy: evals.first().is_some_and(|e| e.greedy),
            paper_claim: row.claim.to_string(),
            commits: {
                let mut c: Vec<String> = runs.iter().map(|r| r.manifest.commit.clone()).collect();
                c.dedup();
                c
            },
            configs: runs.iter().map(|r| (r.seed, r.config.clone())).collect(),
            profile: Profile::of(runs),
        });
    }
    Ok(Results {
        domain: domain.name().to_string(),
        problem,
        measure: domain.measure(),
        references,
        pomdp_expert_mean: expert_mean,
        agents,
        incomplete,
    })
}

/// The plateau of the run in `dir`, from its `curve.csv`.
fn run_plateau(dir: &Path) -> Result<Option<stats::Plateau>> {
    let c = curve::read(&dir.join("curve.csv"))?;
    Ok(stats::plateau(&c.rows.iter().map(|r| (r.env_steps as f64, r.eval_success)).collect::<Vec<_>>()))
}

/// `level @ steps` of a plateau, or `rising` for a curve without one.
fn plateau_cell(p: &Option<stats::Plateau>) -> String {
    match p {
        Some(p) if p.env_steps >= 1e6 => format!("{:.1} @ {:.1} M", 100.0 * p.level, p.env_steps / 1e6),
        Some(p) => format!("{:.1} @ {:.0} k", 100.0 * p.level, p.env_steps / 1e3),
        None => "rising".to_string(),
    }
}

/// Renders the table as Markdown: the columns of the domain's measure, then where the time
/// went.
pub fn markdown(results: &Results, preamble: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# {} results\n\n{preamble}\n", results.problem);
    match results.measure {
        Measure::SuccessRate => success_table(results, &mut s),
        Measure::DiscountedReturn => return_table(results, &mut s),
    }
    profile_markdown(results, &mut s);
    if !results.incomplete.is_empty() {
        let _ = writeln!(s, "\nIncomplete runs (not in the table): {}.", results.incomplete.join(", "));
    }
    let commits: std::collections::BTreeSet<&str> =
        results.agents.iter().flat_map(|a| a.commits.iter().map(String::as_str)).collect();
    let _ = writeln!(s, "\nCommits: {}.", commits.into_iter().collect::<Vec<_>>().join(", "));
    s
}

fn seeds_line(results: &Results) -> String {
    results.agents.iter().map(|a| format!("`{}` {:?}", a.agent, a.seeds)).collect::<Vec<_>>().join(", ")
}

fn mode(greedy: bool) -> &'static str {
    if greedy { "greedy" } else { "sampled" }
}

/// The table of a domain measured by the success rate (Finger's, the paper's).
fn success_table(results: &Results, s: &mut String) {
    let _ = writeln!(
        s,
        "| agent | final success (mean ± std) | per seed | % of POMDP expert | plateau per seed | mean length | env steps | wall time per run | eval episodes | paper |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for a in &results.agents {
        let per_seed = a
            .final_success
            .per_seed
            .iter()
            .map(|v| format!("{:.1}", 100.0 * v))
            .collect::<Vec<_>>()
            .join(", ");
        let pct = a.pct_of_pomdp_expert.map_or("–".to_string(), |p| format!("{p:.1}%"));
        let _ = writeln!(
            s,
            "| `{}` | {:.1}% ± {:.1} | {} | {} | {} | {:.1} | {:.0} | {:.0} s | {} {} | {} |",
            a.agent,
            100.0 * a.final_success.mean,
            100.0 * a.final_success.std,
            per_seed,
            pct,
            a.plateau.iter().map(plateau_cell).collect::<Vec<_>>().join(", "),
            a.final_mean_length.mean,
            a.env_steps.mean,
            a.wall_s.mean,
            a.eval_episodes,
            mode(a.eval_greedy),
            a.paper_claim
        );
    }
    let _ = writeln!(
        s,
        "\nPlateau: where the run's learning curve stopped rising, and the mean of its evaluations from there on: smoothed over {} evaluations, it stays within {:.0} points of its best to the end of the run, for at least {} evaluations (`stats::plateau`); `rising` means the run ended before that.\n\nFinal success is the last evaluation of each run: that many episodes per seed, from start states drawn with the run's seed (greedy: the most likely action; sampled: drawn from the policy). Seeds: {}.",
        stats::PLATEAU_WINDOW,
        100.0 * stats::PLATEAU_TOLERANCE,
        stats::PLATEAU_WINDOW,
        seeds_line(results)
    );
}

/// `x` with at most four decimals and no trailing zeros (`19.61`, `11.6878`).
fn short(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0');
    s.strip_suffix('.').unwrap_or(s).to_string()
}

/// The table of a domain measured by the discounted return (RockSample's, a `.pomdp` file's).
fn return_table(results: &Results, s: &mut String) {
    let refs: Vec<String> =
        results.references.iter().map(|r| format!("{} {} ({})", r.label, short(r.level), r.source)).collect();
    let refs = if refs.is_empty() { "none given".to_string() } else { refs.join("; ") };
    let _ = writeln!(
        s,
        "{}: the discounted return `Σ γ^t r_t` of each run's final evaluation, in the problem's own rewards. References: {refs}.\n",
        results.problem
    );
    let mut head =
        "| agent | final discounted return (mean ± std) | per seed | % of POMDP expert |".to_string();
    for r in &results.references {
        let _ = write!(head, " % of {} |", r.label);
    }
    head.push_str(" success rate | mean length | env steps | wall time per run | eval episodes | target |");
    let _ = writeln!(s, "{head}");
    let _ = writeln!(s, "|{}", "---|".repeat(10 + results.references.len()));
    let pct = |p: Option<f64>| p.map_or("–".to_string(), |p| format!("{p:.1}%"));
    for a in &results.agents {
        let Some(ret) = &a.final_discounted_return else { continue };
        let per_seed = ret.per_seed.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(", ");
        let mut row = format!(
            "| `{}` | {:.3} ± {:.3} | {per_seed} | {} |",
            a.agent,
            ret.mean,
            ret.std,
            pct(a.pct_of_pomdp_expert)
        );
        for r in &results.references {
            let _ = write!(row, " {} |", pct(a.pct_of_reference.get(&r.label).copied()));
        }
        let resolution = a.final_return_halfwidth.map_or(String::new(), |h| format!(", each seed ±{h:.3}"));
        let _ = write!(
            row,
            " {:.1}% | {:.1} | {:.0} | {:.0} s | {} {}{resolution} | {} |",
            100.0 * a.final_success.mean,
            a.final_mean_length.mean,
            a.env_steps.mean,
            a.wall_s.mean,
            a.eval_episodes,
            mode(a.eval_greedy),
            a.paper_claim
        );
        let _ = writeln!(s, "{row}");
    }
    // The references are rows too (the QMDP policy is the classic baseline), in the columns
    // they have.
    for r in &results.references {
        let of = |x: f64| (x != 0.0).then(|| 100.0 * r.level / x);
        let mut row = format!(
            "| {} (reference) | {:.3} | – | {} |",
            r.label,
            r.level,
            pct(results.pomdp_expert_mean.and_then(of))
        );
        for other in &results.references {
            let _ = write!(row, " {} |", pct(of(other.level)));
        }
        let _ = write!(row, " – | – | – | – | – | {} |", r.source);
        let _ = writeln!(s, "{row}");
    }
    let _ = writeln!(
        s,
        "\nThe final evaluation of each run: that many episodes per seed, from start states drawn with the run's evaluation seed, rewards as the problem defines them (no training shaping); \"each seed ±h\" is the widest 95% interval of one run's mean over those episodes (1.96 standard errors), where every run recorded it. Success rate: episodes that end with a positive return (RockSample: the exit east). Seeds: {}.",
        seeds_line(results)
    );
}

/// The table of where each row's wall time went, for the rows whose runs all timed it.
fn profile_markdown(results: &Results, s: &mut String) {
    let rows: Vec<(&str, &Profile, f64)> = results
        .agents
        .iter()
        .filter_map(|a| Some((a.agent.as_str(), a.profile.as_ref()?, a.wall_s.mean)))
        .collect();
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n## Where the time went\n\n| agent | env steps/s | wall time per run | environment and belief | acting passes | update passes | optimiser | evaluation and validation | checkpoints, curves, logs | other | final evaluation |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let pct = |x: f64| format!("{:.1}%", 100.0 * x);
    for (agent, p, wall) in rows {
        let _ = writeln!(
            s,
            "| `{agent}` | {:.0} | {wall:.0} s | {} | {} | {} | {} | {} | {} | {} | {:.1} s |",
            p.steps_per_s,
            pct(p.share.env_s),
            pct(p.share.act_s),
            pct(p.share.update_s),
            pct(p.share.optim_s),
            pct(p.share.eval_s),
            pct(p.share.io_s),
            pct(p.other),
            p.final_eval_s,
        );
    }
    let _ = writeln!(
        s,
        "\nShares of each run's training wall time (means over its seeds), timed by laps of one clock at the boundaries of each phase (`agents::profile`). Acting passes: the forward passes that choose actions (an expert's labels included). Update passes: the loss's forward and backward passes and the targets. A3C's shares are its workers' means. The final evaluation is outside the training wall time."
    );
}

/// The figure's caption: the problem, the measure, how many seeds each curve averages (when
/// all rows have the same count), and what the band and the dashed lines are.
fn title(results: &Results, agents: &[AgentCurves], experts_dashed: bool) -> String {
    let counts: std::collections::BTreeSet<usize> = agents.iter().map(|a| a.runs.len()).collect();
    let seeds = match (counts.len(), counts.first()) {
        (1, Some(n)) => format!("mean over {n} seeds"),
        _ => "mean over seeds".to_string(),
    };
    let dashed = if experts_dashed { "; dashed: experts" } else { "" };
    match results.measure {
        Measure::SuccessRate => {
            format!("{}: success rate ({seeds}, 95% bootstrap band{dashed})", results.problem)
        }
        Measure::DiscountedReturn => {
            let greedy = results.agents.iter().all(|a| a.eval_greedy);
            let how = if greedy { "greedy evaluation" } else { "evaluation" };
            // Short enough for the figure's width at the caption's size.
            format!("{}: discounted return, {how} ({seeds}, 95% band{dashed})", results.problem)
        }
    }
}

/// The styles of a domain's reference lines: thin dashed grey and black, then the palette's
/// greys, never a row's hue.
fn reference_style(i: usize) -> RowStyle {
    let rgb = [figures::GREY, figures::BLACK_RGB, (160, 160, 160)][i % 3];
    RowStyle { rgb, dash: figures::Dash::Dashed, marker: figures::Marker::Cross }
}

/// The curves of every row of `domain` (its runs `by_row`, as [`load_domain`] read them) and
/// the reference lines: the domain's references, and the experts' final levels where the
/// domain draws them (Fig. 2).
fn curves(
    by_row: &BTreeMap<String, Vec<LoadedRun>>,
    domain: &dyn Domain,
    results: &Results,
) -> Result<(Vec<AgentCurves>, Vec<Reference>)> {
    let mut out = Vec::new();
    let mut refs: Vec<Reference> = results
        .references
        .iter()
        .enumerate()
        .map(|(i, r)| Reference { label: r.label.clone(), style: reference_style(i), level: r.level })
        .collect();
    for row in registry::legend(domain) {
        let Some(runs) = by_row.get(row.name) else { continue };
        let curves = runs.iter().map(|r| measure_curve(domain, &r.dir)).collect::<Result<Vec<_>>>()?;
        let expert =
            !row.full_history && registry::row(row.name).is_some_and(|(a, _)| registry::is_expert(a));
        if expert && domain.experts_as_references() {
            let finals = runs.iter().map(|r| final_value(domain, r)).collect::<Result<Vec<f64>>>()?;
            refs.push(Reference {
                label: row.name.to_string(),
                style: figures::style_of(row.name),
                level: stats::mean(&finals),
            });
        }
        out.push(AgentCurves {
            label: row.name.to_string(),
            style: figures::style_of(row.name),
            runs: curves,
        });
    }
    Ok((out, refs))
}

/// The drawn range of a return axis: every evaluation after training began, and the
/// references, with a margin.
fn y_range(agents: &[AgentCurves], references: &[Reference]) -> (f64, f64) {
    let values = agents
        .iter()
        .flat_map(|a| a.runs.iter().flatten().filter(|p| p.0 > 0.0).map(|p| p.1))
        .chain(references.iter().map(|r| r.level))
        .filter(|v| v.is_finite());
    let (lo, hi) = values.fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let pad = 0.05 * (hi - lo).max(1e-3);
    (lo - if lo < 0.0 { pad } else { 0.0 }, hi + pad)
}

/// Writes `domain`'s figure (`<figure>.{png,svg}`: Fig. 2 for Finger), `results.json` and
/// `results.md` into `out_dir`. With `model_file`, the runs of a model file are read as if
/// it had been at that path when they ran (checked to be the same file): the table's
/// references are the ones written beside it.
///
/// Every run is read before the first file is written, so that a run that does not read (a
/// missing or damaged file) leaves the previous output as it was. Each file is then replaced
/// whole ([`crate::durable`]): a kill leaves every file either as it was or as it is now, never
/// half of one (the four files are four renames, so a kill between two can leave an old
/// `results.md` beside a new `results.json`, both whole).
pub fn write_all(
    runs_dir: &Path,
    out_dir: &Path,
    preamble: &str,
    domain: &dyn Domain,
    model_file: Option<&str>,
) -> Result<Results> {
    // Every run is read once, for the table and the curves alike.
    let ((by_row, incomplete), problem) = load_domain(runs_dir, domain, model_file)?;
    let results = table(&by_row, incomplete, problem, domain)?;
    let (agents, refs) = curves(&by_row, domain, &results)?;
    ensure!(!agents.is_empty(), "{} holds no {} row's runs", runs_dir.display(), domain.name());
    let json = serde_json::to_string_pretty(&results)?;
    let md = markdown(&results, preamble);
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let stem = out_dir.join(domain.figure());
    let title = title(&results, &agents, domain.experts_as_references());
    match domain.measure() {
        Measure::SuccessRate => figures::fig2(&stem, &title, &agents, &refs)?,
        Measure::DiscountedReturn => {
            let axis = YAxis {
                desc: "discounted return",
                range: y_range(&agents, &refs),
                reference_label: |r| format!("{} {:.2}", r.label, r.level),
                // Lower right: the imitation rows rise at the left within their first steps,
                // the experts' curves at the right start low and climb.
                legend: LegendCorner::LowerRight,
            };
            figures::learning_curves(&stem, &title, &axis, &agents, &refs)?;
        }
    }
    crate::durable::write(&out_dir.join("results.json"), json.as_bytes())?;
    crate::durable::write(&out_dir.join("results.md"), md.as_bytes())?;
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curve::{CurveRow, CurveWriter};
    use crate::finger::FINGER;
    use crate::pomdp_file::POMDP_FILES;
    use crate::rocksample::ROCKSAMPLE;
    use crate::run::EvalSummary;

    fn fake_run(root: &Path, agent: &str, seed: u64, success: f64) {
        fake_run_with(root, agent, seed, success, &serde_json::json!({"seed": seed}), None);
    }

    /// A complete run whose curve rises to `success` (and, with `ret`, whose evaluations
    /// record a discounted return rising to it).
    fn fake_run_with(
        root: &Path,
        agent: &str,
        seed: u64,
        success: f64,
        config: &serde_json::Value,
        ret: Option<f64>,
    ) {
        let dir = root.join(format!("{agent}__seed{seed}"));
        let run = RunDir::create(&dir, agent, seed, config).unwrap();
        let names: &[&str] = if ret.is_some() { &[DISCOUNTED_RETURN] } else { &[] };
        let mut w = CurveWriter::create(&run.curve_path(), names).unwrap();
        for (i, f) in [0.0, 0.5, 1.0].iter().enumerate() {
            let row = CurveRow {
                env_steps: 1000 * i as u64,
                wall_s: i as f64,
                eval_success: success * f,
                eval_mean_length: 50.0,
                eval_episodes: 100,
                metrics: ret.map(|r| vec![r * f]).unwrap_or_default(),
            };
            w.push(&row).unwrap();
        }
        let mut m = run.manifest().unwrap();
        m.status = Status::Complete;
        m.env_steps = 2000;
        m.wall_s = 2.0;
        m.final_eval = Some(EvalSummary {
            agent: agent.into(),
            success_rate: success,
            mean_length: 50.0,
            episodes: 1000,
            seed: 77,
            greedy: true,
            // A standard error of 0.01 per run, 0.02 at seed 1: the table shows the widest.
            metrics: ret
                .into_iter()
                .flat_map(|r| {
                    [
                        (DISCOUNTED_RETURN.to_string(), r),
                        (DISCOUNTED_RETURN_STDERR.to_string(), 0.01 * (1 + seed % 2) as f64),
                    ]
                })
                .collect(),
        });
        m.profile = Some(PhaseTimes { env_s: 0.5, act_s: 0.25, update_s: 0.25, ..PhaseTimes::default() });
        m.final_eval_s = Some(0.5);
        run.write_manifest(&m).unwrap();
    }

    #[test]
    fn the_table_is_built_from_run_directories() {
        let root = std::env::temp_dir().join(format!("results-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let runs = root.join("runs");
        std::fs::create_dir_all(&runs).unwrap();
        // A run that `train --cache` moved aside is not counted.
        fake_run(&runs, "pomdp-expert", 0, 0.2);
        std::fs::rename(runs.join("pomdp-expert__seed0"), runs.join("pomdp-expert__seed0.stale-1")).unwrap();
        fake_run(&runs, "pomdp-expert", 0, 1.0);
        fake_run(&runs, "pomdp-expert", 1, 0.98);
        fake_run(&runs, "dagger-pomdp", 0, 0.9);
        fake_run(&runs, "dagger-pomdp", 1, 0.99);
        RunDir::create(&runs.join("drqn__seed0"), "drqn", 0, &serde_json::json!({})).unwrap();
        // Another domain's run has its own table, not a row of this one.
        fake_run(&runs, "rocksample-pomdp-expert", 0, 1.0);
        let results = write_all(&runs, &root.join("out"), "test", &FINGER, None).unwrap();
        assert_eq!((results.domain.as_str(), results.problem.as_str()), ("finger", "Finger"));
        assert_eq!(results.agents.len(), 2);
        assert_eq!(results.agents[0].seeds, [0, 1]);
        let dagger = &results.agents[1];
        assert_eq!(dagger.agent, "dagger-pomdp");
        assert!((dagger.pct_of_pomdp_expert.unwrap() - 100.0 * 0.945 / 0.99).abs() < 1e-9);
        assert_eq!(results.incomplete.len(), 1);
        let md = std::fs::read_to_string(root.join("out/results.md")).unwrap();
        assert!(md.contains("| `dagger-pomdp` | 94.5% ± 6.4 | 90.0, 99.0 | 95.5% |"), "{md}");
        // Where the time went: 2,000 steps in 2 s; a quarter of it stepping the environments,
        // an eighth each acting and updating, half claimed by no phase.
        assert!(
            md.contains(
                "| `dagger-pomdp` | 1000 | 2 s | 25.0% | 12.5% | 12.5% | 0.0% | 0.0% | 0.0% | 50.0% | 0.5 s |"
            ),
            "{md}"
        );
        assert!(root.join("out/fig2.png").is_file() && root.join("out/fig2.svg").is_file());
        // A run directory without a manifest is listed, not skipped in silence.
        std::fs::create_dir_all(runs.join("drqn__seed1")).unwrap();
        let results = collect(&runs, &FINGER).unwrap();
        assert_eq!(results.incomplete.len(), 2);
        assert!(
            results.incomplete[1].ends_with("drqn__seed1 (no manifest.json)"),
            "{:?}",
            results.incomplete
        );
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_run_that_does_not_read_leaves_the_previous_output_as_it_was() {
        let root = std::env::temp_dir().join(format!("results-keep-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let runs = root.join("runs");
        std::fs::create_dir_all(&runs).unwrap();
        fake_run(&runs, "pomdp-expert", 0, 1.0);
        fake_run(&runs, "dagger-pomdp", 0, 0.9);
        let out = root.join("out");
        write_all(&runs, &out, "first", &FINGER, None).unwrap();
        let files = ["fig2.png", "fig2.svg", "results.json", "results.md"];
        let before: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(out.join(f)).unwrap()).collect();
        fake_run(&runs, "dagger-pomdp", 1, 0.95);
        std::fs::remove_file(runs.join("dagger-pomdp__seed1").join("curve.csv")).unwrap();
        let err = format!("{:#}", write_all(&runs, &out, "second", &FINGER, None).unwrap_err());
        assert!(err.contains("dagger-pomdp__seed1/curve.csv"), "{err}");
        for (f, b) in files.iter().zip(&before) {
            assert_eq!(&std::fs::read(out.join(f)).unwrap(), b, "{f} was rewritten");
        }
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), files.len(), "a temporary file was left");
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_file_domain_has_the_same_table_and_figure_on_the_discounted_return() {
        let root = std::env::temp_dir().join(format!("results-file-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let runs = root.join("runs");
        std::fs::create_dir_all(&runs).unwrap();
        // The model file is not read; the references written beside it are.
        let model = root.join("maze.pomdp");
        std::fs::write(&model, "").unwrap();
        std::fs::write(
            root.join("maze.references.json"),
            r#"[{"label": "SARSOP", "level": 0.5, "source": "a test"}, {"label": "QMDP policy", "level": 0.1, "source": "a test"}]"#,
        )
        .unwrap();
        let config = serde_json::json!({"pomdp": {"file": model.display().to_string()}});
        fake_run_with(&runs, "file-pomdp-expert", 0, 0.0, &config, Some(0.48));
        fake_run_with(&runs, "file-pomdp-expert", 1, 0.0, &config, Some(0.52));
        fake_run_with(&runs, "file-dagger-pomdp", 0, 0.0, &config, Some(0.45));
        // A Finger run beside them is not a row of this table.
        fake_run(&runs, "pomdp-expert", 0, 1.0);
        let out = root.join("out");
        let results = write_all(&runs, &out, "test", &POMDP_FILES, None).unwrap();
        assert_eq!(results.problem, "maze.pomdp");
        assert_eq!(results.measure, Measure::DiscountedReturn);
        assert_eq!(results.references.len(), 2);
        let rows: Vec<&str> = results.agents.iter().map(|a| a.agent.as_str()).collect();
        assert_eq!(rows, ["file-pomdp-expert", "file-dagger-pomdp"]);
        let dagger = &results.agents[1];
        assert_eq!(dagger.final_discounted_return.as_ref().unwrap().per_seed, [0.45]);
        assert!((dagger.pct_of_pomdp_expert.unwrap() - 90.0).abs() < 1e-9);
        assert!((dagger.pct_of_reference["SARSOP"] - 90.0).abs() < 1e-9);
        assert!(dagger.plateau.is_empty());
        assert!((dagger.final_return_halfwidth.unwrap() - 0.0196).abs() < 1e-12);
        assert!((results.agents[0].final_return_halfwidth.unwrap() - 0.0392).abs() < 1e-12);
        let md = std::fs::read_to_string(out.join("results.md")).unwrap();
        assert!(md.contains("| 1000 greedy, each seed ±0.039 |"), "{md}");
        assert!(md.starts_with("# maze.pomdp results"), "{md}");
        assert!(md.contains("| % of SARSOP | % of QMDP policy |"), "{md}");
        assert!(
            md.contains("| `file-dagger-pomdp` | 0.450 ± 0.000 | 0.450 | 90.0% | 90.0% | 450.0% |"),
            "{md}"
        );
        // The references are rows of their own, measured against the expert and each other.
        assert!(md.contains("| QMDP policy (reference) | 0.100 | – | 20.0% | 20.0% | 100.0% |"), "{md}");
        // A run from before the standard error was recorded leaves its row without one.
        let run = RunDir::open(&runs.join("file-dagger-pomdp__seed0")).unwrap();
        let mut m = run.manifest().unwrap();
        m.final_eval.as_mut().unwrap().metrics.remove(DISCOUNTED_RETURN_STDERR);
        run.write_manifest(&m).unwrap();
        assert_eq!(collect(&runs, &POMDP_FILES).unwrap().agents[1].final_return_halfwidth, None);
        assert!(out.join("pomdp.png").is_file());
        let svg = std::fs::read_to_string(out.join("pomdp.svg")).unwrap();
        assert!(svg.contains("discounted return") && svg.contains("SARSOP 0.50"), "no axis or reference");
        // Runs of two files are two tables.
        let other = root.join("other.pomdp");
        std::fs::write(&other, "").unwrap();
        let config = serde_json::json!({"pomdp": {"file": other.display().to_string()}});
        fake_run_with(&runs, "file-dagger-mdp", 0, 0.0, &config, Some(0.2));
        let err = format!("{:#}", collect(&runs, &POMDP_FILES).unwrap_err());
        assert!(err.contains("two problems"), "{err}");
        std::fs::remove_dir_all(runs.join("file-dagger-mdp__seed0")).unwrap();
        // So are runs of two files of one name whose contents differ (their recorded hashes).
        let config = serde_json::json!({"pomdp": {"file": model.display().to_string(), "file_fnv": "00ff"}});
        fake_run_with(&runs, "file-dagger-mdp", 0, 0.0, &config, Some(0.2));
        let err = format!("{:#}", collect(&runs, &POMDP_FILES).unwrap_err());
        assert!(err.contains("two problems") && err.contains("00ff"), "{err}");
        // A domain with no run of its rows has no table.
        let err = format!("{:#}", collect(&runs, &ROCKSAMPLE).unwrap_err());
        assert!(err.contains("no complete run"), "{err}");
        std::fs::remove_dir_all(runs.join("file-dagger-mdp__seed0")).unwrap();
        // A learner that reads the belief is an ablation, not a run of DAgger's row.
        let mut ablation = serde_json::json!({"pomdp": {"file": model.display().to_string()}});
        ablation["learner_input"] = "belief".into();
        fake_run_with(&runs, "file-dagger-pomdp", 1, 0.0, &ablation, Some(0.52));
        let err = format!("{:#}", collect(&runs, &POMDP_FILES).unwrap_err());
        assert!(err.contains("file-dagger-pomdp__seed1") && err.contains("ablation"), "{err}");
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn runs_copied_from_elsewhere_find_their_model_file_where_it_is_now() {
        let root = std::env::temp_dir().join(format!("results-moved-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let runs = root.join("runs");
        std::fs::create_dir_all(&runs).unwrap();
        // The runs recorded a file that is not here, with its hash; it is now in `moved/`.
        let text = "discount: 0.95\n";
        let moved = root.join("moved");
        std::fs::create_dir_all(&moved).unwrap();
        let model = moved.join("maze.pomdp");
        std::fs::write(&model, text).unwrap();
        std::fs::write(
            moved.join("maze.references.json"),
            r#"[{"label": "SARSOP", "level": 0.5, "source": "a test"}]"#,
        )
        .unwrap();
        let gone = root.join("trained-here").join("maze.pomdp");
        let fnv = crate::run::fnv_hex(text.as_bytes());
        let config = serde_json::json!({"pomdp": {"file": gone.display().to_string(), "file_fnv": fnv}});
        fake_run_with(&runs, "file-pomdp-expert", 0, 0.0, &config, Some(0.5));
        fake_run_with(&runs, "file-dagger-pomdp", 0, 0.0, &config, Some(0.45));
        let out = root.join("out");
        // Where they were trained, the references are not to be found.
        let results = write_all(&runs, &out, "test", &POMDP_FILES, None).unwrap();
        assert!(results.references.is_empty());
        // Pointed at the file where it is now, the table has them.
        let at = model.display().to_string();
        let results = write_all(&runs, &out, "test", &POMDP_FILES, Some(&at)).unwrap();
        assert_eq!(results.problem, "maze.pomdp");
        let labels: Vec<&str> = results.references.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(labels, ["SARSOP"]);
        assert!((results.agents[1].pct_of_reference["SARSOP"] - 90.0).abs() < 1e-9);
        // Another file of the same name is not theirs, and a Finger table reads no model file.
        std::fs::write(&model, "discount: 0.9\n").unwrap();
        let err = format!("{:#}", write_all(&runs, &out, "test", &POMDP_FILES, Some(&at)).unwrap_err());
        assert!(err.contains("is not the model the run played") && err.contains(&fnv), "{err}");
        fake_run(&runs, "pomdp-expert", 0, 1.0);
        let err = format!("{:#}", write_all(&runs, &out, "test", &FINGER, Some(&at)).unwrap_err());
        assert!(err.contains("reads no model file"), "{err}");
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn the_return_axis_holds_every_trained_point_and_the_references() {
        let a = AgentCurves {
            label: "x".into(),
            style: reference_style(0),
            // The untrained point at step 0 (-100: an illegal first move) is not drawn.
            runs: vec![vec![(0.0, -100.0), (10.0, -5.0), (20.0, 12.0)]],
        };
        let r = Reference { label: "QMDP".into(), style: reference_style(1), level: 27.7 };
        let (lo, hi) = y_range(std::slice::from_ref(&a), std::slice::from_ref(&r));
        assert!(lo < -5.0 && lo > -100.0 && hi > 27.7, "{lo} {hi}");
        let (lo, _) = y_range(&[AgentCurves { runs: vec![vec![(10.0, 3.0)]], ..a }], &[r]);
        assert_eq!(lo, 0.0);
    }
}
