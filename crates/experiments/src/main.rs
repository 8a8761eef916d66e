//! The experiments command line: `cargo run --release -p experiments -- <command>`.
//!
//! Binaries are the only place that does IO and uses `anyhow`; every algorithm lives in a
//! library crate and is called from here with a typed config.

mod demo;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "experiments",
    about = "Finger-domain experiments (Nguyen et al., 2020)",
    version = experiments::provenance::VERSION
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run one episode of a scripted touch-and-push policy and print every step.
    Demo(demo::DemoArgs),
    /// Build a domain's figure and results table from a directory of runs (Finger: Fig. 2;
    /// `--domain rocksample`, `--domain pomdp`: the same on the discounted return).
    Figures(FiguresArgs),
    /// Train an agent (see `--agent`), or resume a run with `--resume DIR`.
    Train(experiments::train::TrainArgs),
    /// Evaluate a run's latest checkpoint and print one JSON line.
    Eval(experiments::train::EvalArgs),
    /// Draw Fig. 4: the POMDP expert's belief along one episode.
    Fig4(experiments::fig4::Fig4Args),
    /// Run a trained agent on a UR5e, the controller emulator (`--emulate`) or dry (`--dry-run`).
    Robot(experiments::robot::RobotArgs),
    /// List the agents: name, the expert each imitates, its rows of Fig. 2 (`--json`: the
    /// registry as `cargo xtask reproduce-figures` reads it).
    Agents(AgentsArgs),
    /// Draw an RTDE soak's figure (latency per window, memory over time) from the record
    /// `rtde-soak run` wrote, to `<out>.png` and `<out>.svg`.
    SoakFigure(experiments::soak_figure::SoakFigureArgs),
    /// What built this binary: its version, the commit of its sources and whether they
    /// differed from it (the label every run's manifest records).
    BuildInfo(BuildInfoArgs),
}

#[derive(clap::Args, Debug)]
struct BuildInfoArgs {
    /// Print one JSON object (`version`, `commit`, `sha`, `dirty`, `diff_hash`, `origin`).
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
struct AgentsArgs {
    /// Print the registry as one JSON object (agents, and rows in run order).
    #[arg(long)]
    json: bool,
    /// Only the domain, agents and rows of this domain (`finger`, `rocksample`, `pomdp`).
    #[arg(long)]
    domain: Option<String>,
}

#[derive(clap::Args, Debug)]
struct FiguresArgs {
    /// The directory holding one sub-directory per run.
    #[arg(long)]
    runs: std::path::PathBuf,
    /// Where to write fig2.{png,svg}, results.json and results.md.
    #[arg(long)]
    out: std::path::PathBuf,
    /// A paragraph for the top of results.md (how the runs were made).
    #[arg(long, default_value = "")]
    preamble: String,
    /// The domain whose rows to draw: `finger` (Fig. 2), `rocksample` (rocksample.{png,svg}) or
    /// `pomdp` (the runs of one `.pomdp` file: pomdp.{png,svg}). `pomdp:FILE` names where that
    /// file is now, for runs copied from where they were trained (it must be the file they
    /// recorded); its references are read from beside it.
    #[arg(long, default_value = "finger")]
    domain: String,
}

fn main() -> Result<()> {
    // Logs go to stderr, so that stdout carries only results (`eval`'s and `robot`'s JSON line).
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // Colours only on a terminal: log files (xtask's run logs) stay plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    tracing_subscriber::fmt().with_env_filter(filter).with_ansi(ansi).with_writer(std::io::stderr).init();
    // A forced kernel path that this CPU cannot run is an error, not a silent fallback.
    isa::check_override()?;
    tracing::debug!(cpu = %isa::cpu_model(), path = %isa::selected(), "kernel path");
    match Cli::parse().command {
        Command::Train(args) => experiments::train::train(&args),
        Command::Eval(args) => experiments::train::eval(&args),
        Command::Fig4(args) => experiments::fig4::run(&args),
        Command::Robot(args) => experiments::robot::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Agents(args) => {
            let domain = args.domain.as_deref().map(experiments::registry::find_domain).transpose()?;
            if args.json {
                println!("{}", experiments::registry::listing(domain));
            } else {
                for a in
                    experiments::registry::AGENTS.iter().filter(|a| domain.is_none_or(|d| a.domain() == d))
                {
                    let rows: Vec<&str> = a.rows().iter().map(|r| r.name).collect();
                    let expert = a.expert().map_or(String::new(), |e| format!(" [imitates {}]", e.name()));
                    println!("{}{expert}: {}; rows {}", a.name(), a.about(), rows.join(", "));
                }
            }
            Ok(())
        }
        Command::SoakFigure(args) => experiments::soak_figure::run(&args),
        Command::BuildInfo(args) => {
            let b = experiments::provenance::BUILD;
            if args.json {
                println!("{}", b.to_json());
            } else {
                println!("experiments {}", b.version);
                println!("commit {}", b.commit);
                let state = match (b.origin, b.dirty) {
                    ("git", None) => "the sources are the commit's".to_string(),
                    ("git", Some(h)) => format!("the sources differed from the commit (difference {h})"),
                    ("FINGER_COMMIT", _) => {
                        "not a git checkout: the label is FINGER_COMMIT's at build time".to_string()
                    }
                    _ => "not a git checkout, and no FINGER_COMMIT at build time".to_string(),
                };
                println!("{state}");
            }
            Ok(())
        }
        Command::Figures(args) => {
            let (name, model_file) = match args.domain.split_once(':') {
                Some((name, _)) => (name, Some(experiments::pomdp_file::model_file_arg(&args.domain)?)),
                None => (args.domain.as_str(), None),
            };
            let domain = experiments::registry::find_domain(name)?;
            let n = experiments::results::write_all(
                &args.runs,
                &args.out,
                &args.preamble,
                domain,
                model_file.as_deref(),
            )?
            .agents
            .len();
            println!("{n} agents in {}", args.out.display());
            Ok(())
        }
    }
}
