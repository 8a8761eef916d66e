//! The RockSample sweep's figure and results table (`experiments figures --domain rocksample`,
//! built by `cargo xtask reproduce-figures --domain rocksample`): like Fig. 2 and
//! `results.md`, from run directories only, for the registry's RockSample rows
//! ([`registry::legend`] of [`Domain::RockSample`]).
//!
//! The RockSample literature measures the discounted return `Σ γ^t r_t` (γ = 0.95), so the
//! figure plots the curve column [`DISCOUNTED_RETURN`] (the mean over each evaluation's
//! greedy episodes, which `agents`' evaluation reports for every domain measured by it) against
//! environment steps, mean over seeds with a 95% bootstrap band, and the table reports the
//! same quantity at each run's final evaluation (`final_eval.metrics` of its manifest). Two
//! horizontal references: the QMDP upper bound at the start belief, computed here by
//! `rock_sample::Qmdp`, and the discounted return of a SARSOP policy measured for this project
//! on the same instance ([`sarsop`]: on the solver's own file for (7,8), on this crate's model
//! written in Cassandra's format for (4,4) and (5,5)). `experiments eval RUN --greedy`
//! measures one run the same way.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail, ensure};
use rock_sample::Qmdp;
use serde::Serialize;

use crate::contract::Domain;
use crate::curve;
use crate::figures::{self, AgentCurves, LegendCorner, Reference, RowStyle, YAxis};
use crate::registry;
use crate::results::{self, LoadedRun, Spread};
use crate::contract::DISCOUNTED_RETURN;
use crate::rocksample::Instance;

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

/// The reference values of an instance.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct References {
    /// The instance, as configs name it (`"7_8"`).
    pub instance: Instance,
    /// SARSOP's measured value on the instance ([`sarsop`]).
    pub sarsop: f64,
    /// How SARSOP's value was measured.
    pub sarsop_source: &'static str,
    /// The QMDP upper bound `V_QMDP(b₀)` at the start belief (computed, `rock_sample::Qmdp`).
    pub qmdp_bound: f64,
}

impl References {
    /// Computes the QMDP bound of `instance` (value iteration to the exact fixed point; well
    /// under a second on (7,8)).
    pub fn of(instance: Instance) -> References {
        let qmdp = Qmdp::solve(&instance.model(), 0.0, 10_000);
        let (sarsop, sarsop_source) = sarsop(instance);
        References { instance, sarsop, sarsop_source, qmdp_bound: qmdp.start_bound() }
    }
}

/// One row of the RockSample table.
#[derive(Clone, Debug, Serialize)]
pub struct RockRow {
    /// The row's name (the agent's, or with `-full-history`).
    pub agent: String,
    /// The seeds of its complete runs.
    pub seeds: Vec<u64>,
    /// The discounted return at the final evaluation (mean over its episodes), over seeds.
    pub final_discounted_return: Spread,
    /// The fraction of the final evaluation's episodes that exit east, over seeds.
    pub exit_rate: Spread,
    /// Mean episode length at the final evaluation.
    pub final_mean_length: Spread,
    /// The mean final discounted return as a percentage of SARSOP's (measured) value.
    pub pct_of_sarsop: f64,
    /// The same, of the QMDP upper bound.
    pub pct_of_qmdp_bound: f64,
    /// Environment steps consumed per run.
    pub env_steps: Spread,
    /// Training wall time per run, seconds.
    pub wall_s: Spread,
    /// Episodes of each final evaluation.
    pub eval_episodes: u64,
    /// Whether the final evaluation was greedy.
    pub eval_greedy: bool,
    /// The target this row is measured against.
    pub target: String,
    /// The commits the runs were made at.
    pub commits: Vec<String>,
    /// The resolved config of each run, by seed.
    pub configs: BTreeMap<u64, serde_json::Value>,
}

/// The whole RockSample table (`results.json` of a RockSample sweep).
#[derive(Clone, Debug, Serialize)]
pub struct RockResults {
    /// Always `"rocksample"` (how `cargo xtask check-results` tells the sweeps apart).
    pub domain: Domain,
    /// The reference values of the runs' instance.
    pub references: References,
    /// One row per RockSample row with at least one complete run, in legend order.
    pub agents: Vec<RockRow>,
    /// Runs found but not complete (interrupted), by directory.
    pub incomplete: Vec<String>,
}

/// The RockSample runs of `runs_dir` by row (complete runs of RockSample agents only) with the
/// incomplete ones, and the one instance they were all trained on.
fn load(runs_dir: &Path) -> Result<(results::Loaded, Instance)> {
    let (mut by_row, incomplete) = results::load_runs(runs_dir)?;
    by_row.retain(|row, _| registry::row(row).is_some_and(|(a, _)| a.domain() == Domain::RockSample));
    let mut instances = BTreeMap::new();
    for r in by_row.values().flatten() {
        let i: Instance = serde_json::from_value(r.config["instance"].clone())
            .with_context(|| format!("{}: its config names no RockSample instance", r.dir.display()))?;
        instances.insert(format!("{i:?}"), (i, r.dir.display().to_string()));
    }
    let mut it = instances.into_values();
    let Some((instance, _)) = it.next() else {
        bail!("{} holds no complete RockSample run", runs_dir.display())
    };
    if let Some((other, dir)) = it.next() {
        bail!("the runs are on two instances, {instance:?} and {other:?} ({dir}): one sweep, one instance");
    }
    Ok(((by_row, incomplete), instance))
}

/// The final evaluation's discounted return of a run (its manifest's `final_eval.metrics`).
fn final_return(r: &LoadedRun) -> Result<f64> {
    r.manifest.final_eval.as_ref().and_then(|e| e.metrics.get(DISCOUNTED_RETURN)).copied().with_context(
        || {
            format!(
                "{}: the final evaluation recorded no {DISCOUNTED_RETURN} (a run trained before it was recorded; train it again)",
                r.dir.display()
            )
        },
    )
}

/// Builds the table from every RockSample run directory under `runs_dir`.
pub fn collect(runs_dir: &Path) -> Result<RockResults> {
    let ((by_row, incomplete), instance) = load(runs_dir)?;
    let references = References::of(instance);
    let mut agents = Vec::new();
    for row in registry::legend(Domain::RockSample) {
        let Some(runs) = by_row.get(row.name) else { continue };
        let evals: Vec<_> = runs.iter().filter_map(|r| r.manifest.final_eval.clone()).collect();
        let ret = Spread::of(runs.iter().map(final_return).collect::<Result<_>>()?);
        agents.push(RockRow {
            agent: row.name.to_string(),
            seeds: runs.iter().map(|r| r.seed).collect(),
            pct_of_sarsop: 100.0 * ret.mean / references.sarsop,
            pct_of_qmdp_bound: 100.0 * ret.mean / references.qmdp_bound,
            final_discounted_return: ret,
            exit_rate: Spread::of(evals.iter().map(|e| e.success_rate).collect()),
            final_mean_length: Spread::of(evals.iter().map(|e| e.mean_length).collect()),
            env_steps: Spread::of(runs.iter().map(|r| r.manifest.env_steps as f64).collect()),
            wall_s: Spread::of(runs.iter().map(|r| r.manifest.wall_s).collect()),
            eval_episodes: evals.first().map_or(0, |e| e.episodes),
            eval_greedy: evals.first().is_some_and(|e| e.greedy),
            target: row.claim.to_string(),
            commits: {
                let mut c: Vec<String> = runs.iter().map(|r| r.manifest.commit.clone()).collect();
                c.dedup();
                c
            },
            configs: runs.iter().map(|r| (r.seed, r.config.clone())).collect(),
        });
    }
    Ok(RockResults { domain: Domain::RockSample, references, agents, incomplete })
}

/// `RockSample(7,8)`.
fn instance_name(i: Instance) -> String {
    let m = i.model();
    format!("RockSample({},{})", m.n(), m.k())
}

/// Renders the table as Markdown.
pub fn markdown(results: &RockResults, preamble: &str) -> String {
    let refs = &results.references;
    let mut s = String::new();
    let _ = writeln!(s, "# RockSample results\n\n{preamble}\n");
    let sarsop = format!("SARSOP {:.2} ({}; docs/results/rocksample.md)", refs.sarsop, refs.sarsop_source);
    let _ = writeln!(
        s,
        "{}, discounted return `Σ γ^t r_t` (γ = {}) of the greedy final evaluation. References: {sarsop}; the QMDP upper bound `V_QMDP(b₀)` = {:.2} (computed by `rock_sample::Qmdp`).\n",
        instance_name(refs.instance),
        rock_sample::DISCOUNT,
        refs.qmdp_bound
    );
    let _ = writeln!(
        s,
        "| agent | final discounted return (mean ± std over seeds) | per seed | % of SARSOP | % of QMDP bound | exit rate | mean length | env steps | wall time per run | eval episodes | target |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for a in &results.agents {
        let per_seed = a
            .final_discounted_return
            .per_seed
            .iter()
            .map(|v| format!("{v:.2}"))
            .collect::<Vec<_>>()
            .join(", ");
        let _ = writeln!(
            s,
            "| `{}` | {:.2} ± {:.2} | {} | {:.1}% | {:.1}% | {:.1}% | {:.1} | {:.0} | {:.0} s | {} {} | {} |",
            a.agent,
            a.final_discounted_return.mean,
            a.final_discounted_return.std,
            per_seed,
            a.pct_of_sarsop,
            a.pct_of_qmdp_bound,
            100.0 * a.exit_rate.mean,
            a.final_mean_length.mean,
            a.env_steps.mean,
            a.wall_s.mean,
            a.eval_episodes,
            if a.eval_greedy { "greedy" } else { "sampled" },
            a.target
        );
    }
    let _ = writeln!(
        s,
        "\nThe final evaluation of each run: that many episodes per seed, from start states drawn with the run's evaluation seed, rewards as the problem defines them (no training shaping), 100-step limit; exit rate: episodes that left by the east edge. Seeds: {}.",
        results.agents.iter().map(|a| format!("`{}` {:?}", a.agent, a.seeds)).collect::<Vec<_>>().join(", ")
    );
    if !results.incomplete.is_empty() {
        let _ = writeln!(s, "\nIncomplete runs (not in the table): {}.", results.incomplete.join(", "));
    }
    let commits: std::collections::BTreeSet<&str> =
        results.agents.iter().flat_map(|a| a.commits.iter().map(String::as_str)).collect();
    let _ = writeln!(s, "\nCommits: {}.", commits.into_iter().collect::<Vec<_>>().join(", "));
    s
}

/// A run's discounted-return curve: `(env_steps, eval/discounted_return)` per evaluation.
fn return_curve(dir: &Path) -> Result<Vec<(f64, f64)>> {
    let path = dir.join("curve.csv");
    let c = curve::read(&path)?;
    let col = c.metric_names.iter().position(|n| n == DISCOUNTED_RETURN).with_context(|| {
        format!("{} has no {DISCOUNTED_RETURN} column (train the run again)", path.display())
    })?;
    Ok(c.rows.iter().filter_map(|r| r.metrics.get(col).map(|&v| (r.env_steps as f64, v))).collect())
}

/// The drawn range of the return axis: every evaluation after training began, and the
/// references, with a margin.
fn y_range(agents: &[AgentCurves], references: &[Reference]) -> (f64, f64) {
    let values = agents
        .iter()
        .flat_map(|a| a.runs.iter().flatten().filter(|p| p.0 > 0.0).map(|p| p.1))
        .chain(references.iter().map(|r| r.level))
        .filter(|v| v.is_finite());
    let (lo, hi) = values.fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let pad = 0.05 * (hi - lo).max(1.0);
    (lo - if lo < 0.0 { pad } else { 0.0 }, hi + pad)
}

/// The reference lines' style: thin grey (SARSOP) and black (QMDP), not a row's hue.
const REFERENCE_STYLE: [RowStyle; 2] = [
    RowStyle { rgb: figures::GREY, dash: figures::Dash::Dashed, marker: figures::Marker::Cross },
    RowStyle { rgb: figures::BLACK_RGB, dash: figures::Dash::Dashed, marker: figures::Marker::Cross },
];

/// The curves of every RockSample row and the reference lines.
pub fn curves(runs_dir: &Path) -> Result<(Vec<AgentCurves>, Vec<Reference>, References)> {
    let ((by_row, _), instance) = load(runs_dir)?;
    let refs = References::of(instance);
    let mut out = Vec::new();
    for row in registry::legend(Domain::RockSample) {
        let Some(runs) = by_row.get(row.name) else { continue };
        let curves = runs.iter().map(|r| return_curve(&r.dir)).collect::<Result<Vec<_>>>()?;
        out.push(AgentCurves {
            label: row.name.to_string(),
            style: figures::style_of(row.name),
            runs: curves,
        });
    }
    let lines = vec![
        Reference { label: "SARSOP".into(), style: REFERENCE_STYLE[0], level: refs.sarsop },
        Reference { label: "QMDP upper bound".into(), style: REFERENCE_STYLE[1], level: refs.qmdp_bound },
    ];
    Ok((out, lines, refs))
}

/// The figure's title.
fn title(agents: &[AgentCurves], refs: &References) -> String {
    let counts: std::collections::BTreeSet<usize> = agents.iter().map(|a| a.runs.len()).collect();
    let seeds = match (counts.len(), counts.first()) {
        (1, Some(n)) => format!("mean of {n} seeds"),
        _ => "mean of the seeds".to_string(),
    };
    // Short enough for the figure's width at the caption's size.
    format!("{}: discounted return, greedy evaluation ({seeds}, 95% band)", instance_name(refs.instance))
}

/// Writes `rocksample.{png,svg}`, `results.json` and `results.md` into `out_dir`.
///
/// Every run is read before the first file is written, so that a run that does not read leaves
/// the previous output as it was; each file is then replaced whole ([`crate::durable`]).
pub fn write_all(runs_dir: &Path, out_dir: &Path, preamble: &str) -> Result<RockResults> {
    let (agents, lines, refs) = curves(runs_dir)?;
    ensure!(!agents.is_empty(), "{} holds no RockSample row's runs", runs_dir.display());
    let axis = YAxis {
        desc: "discounted return",
        range: y_range(&agents, &lines),
        reference_label: |r| format!("{} {:.2}", r.label, r.level),
        // Lower right: the imitation rows rise at the left within their first 10 k steps, the
        // experts' curves at the right start near the exit-at-once return and climb.
        legend: LegendCorner::LowerRight,
    };
    let results = collect(runs_dir)?;
    let json = serde_json::to_string_pretty(&results)?;
    let md = markdown(&results, preamble);
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    figures::learning_curves(&out_dir.join("rocksample"), &title(&agents, &refs), &axis, &agents, &lines)?;
    crate::durable::write(&out_dir.join("results.json"), json.as_bytes())?;
    crate::durable::write(&out_dir.join("results.md"), md.as_bytes())?;
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_references_are_computed_and_each_instance_has_its_own_sarsop_value() {
        let r = References::of(Instance::R7x8);
        // docs/results/rocksample.md: V_QMDP(b0) = 27.70 on RockSample(7,8).
        assert!((r.qmdp_bound - 27.70).abs() < 0.01, "{}", r.qmdp_bound);
        assert_eq!(r.sarsop, 21.40);
        let small = References::of(Instance::R4x4);
        assert!((small.qmdp_bound - 22.4101).abs() < 1e-3, "{}", small.qmdp_bound);
        assert_eq!(small.sarsop, 17.90);
        assert_eq!(References::of(Instance::R5x5).sarsop, 19.15);
        // A policy's value never exceeds the QMDP upper bound.
        for i in [Instance::R4x4, Instance::R5x5, Instance::R7x8] {
            let r = References::of(i);
            assert!(r.sarsop < r.qmdp_bound, "{i:?}");
        }
    }

    #[test]
    fn the_return_axis_holds_every_trained_point_and_the_references() {
        let a = AgentCurves {
            label: "x".into(),
            style: REFERENCE_STYLE[0],
            // The untrained point at step 0 (-100: an illegal first move) is not drawn.
            runs: vec![vec![(0.0, -100.0), (10.0, -5.0), (20.0, 12.0)]],
        };
        let r = Reference { label: "QMDP".into(), style: REFERENCE_STYLE[1], level: 27.7 };
        let (lo, hi) = y_range(std::slice::from_ref(&a), std::slice::from_ref(&r));
        assert!(lo < -5.0 && lo > -100.0 && hi > 27.7, "{lo} {hi}");
        let (lo, _) = y_range(&[AgentCurves { runs: vec![vec![(10.0, 3.0)]], ..a }], &[r]);
        assert_eq!(lo, 0.0);
    }
}
