//! `cargo xtask check-results` and `cargo xtask check-shards`: the checks CI runs on the output
//! of `reproduce-figures`.
//!
//! - `check-results DIR`: every file a reader opens is well-formed — both PNGs decode, both SVGs
//!   parse as XML with an `<svg>` root, `results.json` has the schema the table is built from
//!   (every row of the domain the `experiments` registry lists, one value per seed, rates in
//!   [0, 1], a discounted return for a domain measured by one, its references) and
//!   `results.md` holds the table. The domain is the one `results.json` names (`"domain"`;
//!   a table without the field is Finger's), its figure's files those the registry names
//!   (Finger: `fig2.{png,svg}` and Fig. 4; RockSample: `rocksample.{png,svg}`).
//!   With `--expect-commit SHA` it also requires every run's manifest to record exactly that
//!   commit: CI passes `git rev-parse HEAD` of its clean clone, so a run that records `-dirty`
//!   or another commit has a wrong provenance.
//! - `check-shards`: the sweep spread over two shards and merged gives the same runs, curves and
//!   table as the sweep run at once. It uses the deterministic tiny configs of
//!   `xtask/configs/tiny` (one worker per expert: a multi-worker A3C run is not bit-reproducible)
//!   and compares everything but wall times.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use serde::Deserialize;

use crate::reproduce::{self, MergeArgs, ReproduceArgs};
use crate::workspace::root;

#[derive(clap::Args, Debug)]
pub struct CheckResultsArgs {
    /// The output directory of `reproduce-figures` or `merge-results`.
    dir: PathBuf,
    /// Also require every run's manifest to record exactly this commit (a clean build of it
    /// records the bare sha).
    #[arg(long, value_name = "SHA")]
    expect_commit: Option<String>,
}

#[derive(clap::Args, Debug)]
pub struct CheckShardsArgs {
    /// Working directory (default: target/check-shards); emptied first.
    #[arg(long)]
    work: Option<PathBuf>,
}

/// The part of `results.json` a reader relies on (`experiments::results::Results`).
#[derive(Deserialize, Debug)]
struct Results {
    /// Absent from tables written before every domain had one: the default domain's.
    #[serde(default = "default_domain")]
    domain: String,
    #[serde(default)]
    measure: Option<String>,
    #[serde(default)]
    references: Vec<ReferenceValue>,
    agents: Vec<AgentRow>,
    incomplete: Vec<String>,
}

fn default_domain() -> String {
    reproduce::DEFAULT_DOMAIN.to_string()
}

#[derive(Deserialize, Debug)]
struct ReferenceValue {
    label: String,
    level: f64,
    source: String,
}

#[derive(Deserialize, Debug)]
struct Spread {
    mean: f64,
    std: f64,
    per_seed: Vec<f64>,
}

/// A spread of one value per seed: `n` of them, with a finite mean and standard deviation.
fn check_spread(agent: &str, what: &str, s: &Spread, n: usize) -> Result<()> {
    ensure!(s.per_seed.len() == n, "{agent}: {what} has {} values for {n} seeds", s.per_seed.len());
    ensure!(s.mean.is_finite() && s.std.is_finite() && s.std >= 0.0, "{agent}: {what} is not finite");
    ensure!(s.per_seed.iter().all(|v| v.is_finite()), "{agent}: {what} has a value that is not finite");
    Ok(())
}

#[derive(Deserialize, Debug)]
struct AgentRow {
    agent: String,
    seeds: Vec<u64>,
    final_success: Spread,
    final_discounted_return: Option<Spread>,
    final_mean_length: Spread,
    pct_of_pomdp_expert: Option<f64>,
    #[serde(default)]
    pct_of_reference: std::collections::BTreeMap<String, f64>,
    env_steps: Spread,
    wall_s: Spread,
    eval_episodes: u64,
    final_return_halfwidth: Option<f64>,
    #[allow(dead_code, reason = "checked by its type only")]
    eval_greedy: bool,
    paper_claim: String,
    commits: Vec<String>,
    configs: serde_json::Map<String, serde_json::Value>,
}

fn check_png(path: &Path) -> Result<(u32, u32)> {
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .with_context(|| format!("{} is not a PNG", path.display()))?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).with_context(|| format!("decoding {}", path.display()))?;
    ensure!(
        info.width >= 200 && info.height >= 200,
        "{} is only {}x{}",
        path.display(),
        info.width,
        info.height
    );
    // A figure is not one flat colour.
    let first = buf.get(..4).unwrap_or_default().to_vec();
    ensure!(buf.chunks(4).any(|px| px != first.as_slice()), "{} is blank", path.display());
    Ok((info.width, info.height))
}

fn check_svg(path: &Path, must_contain: &[&str]) -> Result<()> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let doc = roxmltree::Document::parse(&text).with_context(|| format!("{} is not XML", path.display()))?;
    let svg = doc.root_element();
    ensure!(
        svg.tag_name().name() == "svg",
        "{}: the root element is <{}>",
        path.display(),
        svg.tag_name().name()
    );
    let texts: String = doc.descendants().filter_map(|n| n.text()).collect();
    for want in must_contain {
        ensure!(texts.contains(want), "{}: no text {want:?}", path.display());
    }
    Ok(())
}

fn check_rate(what: &str, v: f64) -> Result<()> {
    ensure!((0.0..=1.0).contains(&v), "{what} = {v} is not a rate in [0, 1]");
    Ok(())
}

/// A domain and its rows (Finger: those of Fig. 2), asked of the `experiments` binary (built
/// if needed).
fn domain_rows(name: &str) -> Result<(reproduce::Domain, Vec<String>)> {
    let exe = reproduce::build_experiments()?;
    let (domain, rows) = reproduce::domain_of(&exe, name)?;
    Ok((domain, rows.into_iter().map(|r| r.row).collect()))
}

fn read_results(path: &Path) -> Result<Results> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} does not have the schema", path.display()))
}

/// Checks a table against the rows `rows` its domain lists.
fn check_json(path: &Path, rows: &[String]) -> Result<Results> {
    let r = read_results(path)?;
    let names: BTreeSet<&str> = r.agents.iter().map(|a| a.agent.as_str()).collect();
    for agent in rows {
        ensure!(names.contains(agent.as_str()), "{}: no row for {agent}", path.display());
    }
    ensure!(r.incomplete.is_empty(), "{}: incomplete runs {:?}", path.display(), r.incomplete);
    let discounted = r.measure.as_deref() == Some("discounted_return");
    for v in &r.references {
        ensure!(
            v.level.is_finite() && !v.label.is_empty() && !v.source.is_empty(),
            "{}: the reference {:?} has no finite level, label and source",
            path.display(),
            v.label
        );
    }
    for a in &r.agents {
        let n = a.seeds.len();
        ensure!(n > 0, "{}: no seeds", a.agent);
        for (what, s) in [
            ("final_success", &a.final_success),
            ("final_mean_length", &a.final_mean_length),
            ("env_steps", &a.env_steps),
            ("wall_s", &a.wall_s),
        ] {
            check_spread(&a.agent, what, s, n)?;
        }
        for v in &a.final_success.per_seed {
            check_rate(&format!("{} final_success", a.agent), *v)?;
        }
        match (&a.final_discounted_return, discounted) {
            (Some(s), true) => check_spread(&a.agent, "final_discounted_return", s, n)?,
            (None, false) => {}
            (Some(_), false) => bail!("{}: a discounted return in a table of success rates", a.agent),
            (None, true) => bail!("{}: no discounted return in a table measured by it", a.agent),
        }
        for r in &r.references {
            let pct = a.pct_of_reference.get(&r.label);
            ensure!(
                pct.is_some_and(|p| p.is_finite()) || r.level == 0.0,
                "{}: no % of the reference {}",
                a.agent,
                r.label
            );
        }
        ensure!(a.env_steps.mean > 0.0 && a.eval_episodes > 0, "{}: no steps or no evaluation", a.agent);
        ensure!(a.configs.len() == n, "{}: {} configs for {n} seeds", a.agent, a.configs.len());
        ensure!(!a.commits.is_empty() && !a.paper_claim.is_empty(), "{}: no commit or no claim", a.agent);
        if let Some(p) = a.pct_of_pomdp_expert {
            ensure!(p.is_finite() && (discounted || p >= 0.0), "{}: % of expert {p}", a.agent);
        }
        if let Some(h) = a.final_return_halfwidth {
            ensure!(
                discounted && h.is_finite() && h >= 0.0,
                "{}: each seed's ±{h} in a table of success",
                a.agent
            );
        }
    }
    Ok(r)
}

/// The domain an output directory's `results.json` names.
fn domain_in(dir: &Path) -> Result<String> {
    Ok(read_results(&dir.join("results.json"))?.domain)
}

/// Checks one output directory (of any domain); returns what it found, for the log.
pub fn check_results_dir(dir: &Path) -> Result<String> {
    let (domain, rows) = domain_rows(&domain_in(dir)?)?;
    let results = check_json(&dir.join("results.json"), &rows)?;
    let fig = &domain.figure;
    let (w, h) = check_png(&dir.join(format!("{fig}.png")))?;
    let axis = if results.measure.as_deref() == Some("discounted_return") {
        "discounted return"
    } else {
        "success rate"
    };
    let mut want: Vec<&str> = vec![axis];
    want.extend(results.agents.iter().map(|a| a.agent.as_str()));
    want.extend(results.references.iter().map(|r| r.label.as_str()));
    check_svg(&dir.join(format!("{fig}.svg")), &want)?;
    let md = std::fs::read_to_string(dir.join("results.md"))?;
    ensure!(md.contains("| agent |"), "results.md has no table");
    for row in &rows {
        ensure!(md.contains(&format!("`{row}`")), "results.md has no row for {row}");
    }
    for r in &results.references {
        ensure!(md.contains(&format!("% of {}", r.label)), "results.md has no column for {}", r.label);
    }
    let mut found = format!(
        "{fig}.png {w}x{h}, {fig}.svg, results.json ({} rows, {} references), results.md",
        results.agents.len(),
        results.references.len()
    );
    // Fig. 4 is drawn for a domain that has it (Finger's).
    if domain.belief_figure_expert.is_some() {
        let (w4, h4) = check_png(&dir.join("fig4.png"))?;
        check_svg(&dir.join("fig4.svg"), &["right bump", "left bump"])?;
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(dir.join("fig4.json"))?)
            .context("fig4.json is not JSON")?;
        found.push_str(&format!(", fig4.png {w4}x{h4}, fig4.svg, fig4.json"));
    }
    Ok(found)
}

pub fn check_results(args: &CheckResultsArgs) -> Result<()> {
    let found = check_results_dir(&args.dir)?;
    println!("{}: well-formed: {found}", args.dir.display());
    if let Some(commit) = &args.expect_commit {
        let n = check_commits(&args.dir, commit)?;
        println!("{}: all {n} manifests record commit {commit}", args.dir.display());
    }
    Ok(())
}

/// Every run of `dir/runs` (runs moved aside excepted) records exactly the commit `expected`;
/// returns how many runs there are.
fn check_commits(dir: &Path, expected: &str) -> Result<usize> {
    let names = run_names(dir)?;
    ensure!(!names.is_empty(), "{}: no runs", dir.display());
    let mut wrong = Vec::new();
    for name in &names {
        let m = read_json(&dir.join("runs").join(name).join("manifest.json"))?;
        let commit = m.get("commit").and_then(|c| c.as_str()).unwrap_or("(none)");
        if commit != expected {
            wrong.push(format!("{name}: {commit}"));
        }
    }
    ensure!(wrong.is_empty(), "runs that do not record commit {expected}:\n  {}", wrong.join("\n  "));
    Ok(names.len())
}

/// A curve without its wall-time column (the only column two identical runs may differ in).
fn curve_sans_wall(path: &Path) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let wall = header.iter().position(|h| *h == "wall_s");
    let keep = |l: &str| -> String {
        l.split(',')
            .enumerate()
            .filter(|(i, _)| Some(*i) != wall)
            .map(|(_, f)| f)
            .collect::<Vec<_>>()
            .join(",")
    };
    Ok(std::iter::once(header.join(",")).map(|h| keep(&h)).chain(lines.map(keep)).collect())
}

/// The fields that hold timings (a run's wall time, its final evaluation's, its phase times):
/// the only ones two equal sweeps may differ in.
const TIMING_FIELDS: [&str; 3] = ["wall_s", "final_eval_s", "profile"];

/// A JSON value without any timing field ([`TIMING_FIELDS`]), at any depth.
fn sans_wall(v: &serde_json::Value) -> serde_json::Value {
    match v {
        serde_json::Value::Object(m) => serde_json::Value::Object(
            m.iter()
                .filter(|(k, _)| !TIMING_FIELDS.contains(&k.as_str()))
                .map(|(k, v)| (k.clone(), sans_wall(v)))
                .collect(),
        ),
        serde_json::Value::Array(a) => serde_json::Value::Array(a.iter().map(sans_wall).collect()),
        other => other.clone(),
    }
}

fn read_json(path: &Path) -> Result<serde_json::Value> {
    serde_json::from_str(
        &std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?,
    )
    .with_context(|| format!("parsing {}", path.display()))
}

/// A run's manifest without wall times, its expert named by run rather than by path (the
/// shards' experts live in other directories).
fn manifest(run: &Path) -> Result<serde_json::Value> {
    let mut m = sans_wall(&read_json(&run.join("manifest.json"))?);
    if let Some(e) = m.get_mut("expert")
        && let Some(path) = e.as_str()
    {
        let name = Path::new(path).file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        *e = serde_json::Value::String(name);
    }
    Ok(m)
}

fn run_names(dir: &Path) -> Result<BTreeSet<String>> {
    let mut names = BTreeSet::new();
    for e in std::fs::read_dir(dir.join("runs"))? {
        let p = e?.path();
        if p.join("manifest.json").is_file()
            && !reproduce::is_stale(&p)
            && let Some(n) = p.file_name().and_then(|n| n.to_str())
        {
            names.insert(n.to_string());
        }
    }
    Ok(names)
}

/// Compares two sweep outputs run for run; `Ok` when they hold the same results.
pub fn compare_outputs(a: &Path, b: &Path) -> Result<usize> {
    let (na, nb) = (run_names(a)?, run_names(b)?);
    ensure!(na == nb, "different runs: {na:?} and {nb:?}");
    for name in &na {
        let (ra, rb) = (a.join("runs").join(name), b.join("runs").join(name));
        let (ma, mb) = (manifest(&ra)?, manifest(&rb)?);
        ensure!(ma == mb, "{name}: manifests differ:\n{ma}\n{mb}");
        ensure!(
            read_json(&ra.join("config.json"))? == read_json(&rb.join("config.json"))?,
            "{name}: configs differ"
        );
        let (ca, cb) = (curve_sans_wall(&ra.join("curve.csv"))?, curve_sans_wall(&rb.join("curve.csv"))?);
        if ca != cb {
            let row = ca.iter().zip(&cb).position(|(x, y)| x != y).unwrap_or(ca.len().min(cb.len()));
            bail!("{name}: curves differ from row {row}: {:?} vs {:?}", ca.get(row), cb.get(row));
        }
    }
    let (ja, jb) =
        (sans_wall(&read_json(&a.join("results.json"))?), sans_wall(&read_json(&b.join("results.json"))?));
    ensure!(ja == jb, "results.json differ beyond timings");
    Ok(na.len())
}

pub fn check_shards(args: &CheckShardsArgs) -> Result<()> {
    let work = args.work.clone().unwrap_or_else(|| root().join("target").join("check-shards"));
    if work.exists() {
        std::fs::remove_dir_all(&work).with_context(|| format!("emptying {}", work.display()))?;
    }
    let configs = root().join("xtask").join("configs").join("tiny");
    let sweep = |out: &Path, shard: Option<&str>| -> Result<()> {
        let mut a = ReproduceArgs::for_check(out.to_path_buf(), configs.clone(), 2);
        if let Some(s) = shard {
            a.shard = Some(s.parse().map_err(anyhow::Error::msg)?);
            a.no_figures = true;
        }
        reproduce::run(&a)
    };
    let whole = work.join("whole");
    sweep(&whole, None)?;
    sweep(&work.join("shard1"), Some("1/2"))?;
    sweep(&work.join("shard2"), Some("2/2"))?;
    let merged = work.join("merged");
    reproduce::merge(&MergeArgs {
        dirs: vec![work.join("shard1"), work.join("shard2")],
        out: merged.clone(),
        domain: reproduce::DEFAULT_DOMAIN.to_string(),
    })?;
    check_results_dir(&merged)?;
    let n = compare_outputs(&whole, &merged)?;
    println!(
        "2 shards merged equal 1 run: {n} runs, their curves, manifests and results.json (timings aside)"
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timings_are_the_only_thing_ignored() {
        let v = serde_json::json!({"a": 1, "wall_s": 2, "b": [{"wall_s": 3, "c": 4}],
            "final_eval_s": 0.1, "profile": {"act_s": 1.0}, "final_eval": {"success_rate": 0.5}});
        assert_eq!(
            sans_wall(&v),
            serde_json::json!({"a": 1, "b": [{"c": 4}], "final_eval": {"success_rate": 0.5}})
        );
        let d = std::env::temp_dir().join(format!("xtask-curve-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("curve.csv");
        std::fs::write(&p, "env_steps,wall_s,eval_success\n0,0.1,0.5\n10,0.2,0.6\n").unwrap();
        assert_eq!(curve_sans_wall(&p).unwrap(), ["env_steps,eval_success", "0,0.5", "10,0.6"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_tiny_rocksample_sweep_writes_its_figure_and_table() {
        // RockSample(4,4) with budgets of seconds (xtask/configs/tiny-rocksample): every row of
        // the domain, experts first, then the figure and the table, checked as CI checks them.
        let out = std::env::temp_dir().join(format!("xtask-rocksample-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let configs = root().join("xtask").join("configs").join("tiny-rocksample");
        let mut args = ReproduceArgs::for_check(out.clone(), configs, 2);
        args.domain = "rocksample".to_string();
        reproduce::run(&args).unwrap();
        let found = check_results_dir(&out).unwrap();
        // Every row the domain lists, however many it has.
        let n = domain_rows("rocksample").unwrap().1.len();
        assert!(
            found.contains("rocksample.png") && found.contains(&format!("{n} rows, 2 references")),
            "{found}"
        );
        // Finger's files are not written, and the curves carry the return beside the fixed
        // columns.
        assert!(!out.join("fig2.png").exists() && !out.join("fig4.png").exists());
        let curve = std::fs::read_to_string(out.join("runs/rocksample-dagger-mdp__seed1/curve.csv")).unwrap();
        let header = curve.lines().next().unwrap();
        assert!(
            header.starts_with("env_steps,wall_s,eval_success,eval_mean_length,eval_episodes,")
                && header.ends_with(",eval/discounted_return"),
            "{header}"
        );
        // A Finger table is not taken for a RockSample one, nor the other way round.
        assert_eq!(domain_in(&out).unwrap(), "rocksample");
        let rows = ["rocksample-pomdp-expert".to_string(), "dagger-pomdp".to_string()];
        let err = check_json(&out.join("results.json"), &rows).unwrap_err();
        assert!(format!("{err:#}").contains("no row for dagger-pomdp"), "{err:#}");
        // A table measured by the return whose rows lack it is refused.
        let path = out.join("results.json");
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        v["agents"][0].as_object_mut().unwrap().remove("final_discounted_return");
        let bad = out.join("bad.json");
        std::fs::write(&bad, v.to_string()).unwrap();
        let err = check_json(&bad, &[]).unwrap_err();
        assert!(format!("{err:#}").contains("no discounted return"), "{err:#}");
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_tiny_sweep_of_a_model_file_writes_its_figure_and_table_in_the_files_directory() {
        // Tiger with budgets of seconds (xtask/configs/tiny-pomdp): every row of the file
        // domain on one file, each run told the file by `--domain pomdp:FILE`, then the figure
        // and the table with the references written beside the file.
        let out = std::env::temp_dir().join(format!("xtask-pomdp-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let configs = root().join("xtask").join("configs").join("tiny-pomdp");
        let mut args = ReproduceArgs::for_check(out.clone(), configs, 1);
        args.domain = "pomdp".to_string();
        let tiger = root().join("crates").join("pomdp-classics").join("models").join("tiger.pomdp");
        args.files = vec![tiger.clone()];
        reproduce::run(&args).unwrap();
        let dir = out.join("tiger");
        let found = check_results_dir(&dir).unwrap();
        let n = domain_rows("pomdp").unwrap().1.len();
        assert!(found.contains("pomdp.png") && found.contains(&format!("{n} rows, 2 references")), "{found}");
        let config: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("runs/file-dagger-mdp__seed0/config.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(config["pomdp"]["file"], tiger.display().to_string());
        let md = std::fs::read_to_string(dir.join("results.md")).unwrap();
        assert!(md.starts_with("# tiger.pomdp results") && md.contains(" greedy, each seed ±"), "{md}");
        // Each row says how finely its runs' episodes resolve a seed's return, and a width
        // that cannot be is refused.
        let path = dir.join("results.json");
        let text = std::fs::read_to_string(&path).unwrap();
        let mut results: serde_json::Value = serde_json::from_str(&text).unwrap();
        let rows = results["agents"].as_array_mut().unwrap();
        assert!(
            rows.iter().all(|a| a["final_return_halfwidth"].as_f64().is_some_and(|h| h >= 0.0)),
            "{text}"
        );
        rows[0]["final_return_halfwidth"] = (-1.0).into();
        std::fs::write(&path, results.to_string()).unwrap();
        let err = format!("{:#}", check_results_dir(&dir).unwrap_err());
        assert!(err.contains("each seed's ±-1"), "{err}");
        std::fs::write(&path, text).unwrap();
        // A domain of files needs its files, and a domain of none refuses them.
        args.files.clear();
        let err = format!("{:#}", reproduce::run(&args).unwrap_err());
        assert!(err.contains("--files"), "{err}");
        args.domain = "rocksample".to_string();
        args.files = vec![tiger];
        let err = format!("{:#}", reproduce::run(&args).unwrap_err());
        assert!(err.contains("--files is for a domain of model files"), "{err}");
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn an_expected_commit_must_be_recorded_by_every_manifest_exactly() {
        let d = std::env::temp_dir().join(format!("xtask-commits-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let head = "0123456789abcdef0123456789abcdef01234567";
        let run = |name: &str, commit: &str| {
            let r = d.join("runs").join(name);
            std::fs::create_dir_all(&r).unwrap();
            std::fs::write(r.join("manifest.json"), serde_json::json!({ "commit": commit }).to_string())
                .unwrap();
        };
        run("a__seed0", head);
        run("b__seed0", head);
        // A run moved aside is part of no result.
        run("b__seed0.stale-1", "elsewhere");
        assert_eq!(check_commits(&d, head).unwrap(), 2);
        run("b__seed1", &format!("{head}-dirty-00000000000000ff"));
        let err = format!("{:#}", check_commits(&d, head).unwrap_err());
        assert!(err.contains("b__seed1") && err.contains("-dirty-") && !err.contains("a__seed0"), "{err}");
        std::fs::remove_dir_all(&d).unwrap();
        assert!(check_commits(&d, head).is_err(), "no runs at all is no proof");
    }

    #[test]
    fn a_results_file_missing_an_agent_is_refused() {
        let d = std::env::temp_dir().join(format!("xtask-results-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("results.json");
        std::fs::write(&p, r#"{"agents": [], "incomplete": []}"#).unwrap();
        let rows = ["pomdp-expert".to_string()];
        let err = check_json(&p, &rows).unwrap_err();
        assert!(format!("{err:#}").contains("no row for pomdp-expert"), "{err:#}");
        std::fs::write(&p, r#"{"agents": 3}"#).unwrap();
        assert!(check_json(&p, &rows).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
