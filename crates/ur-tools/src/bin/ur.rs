//! `ur`: the operator's command line for a UR controller (or the emulator).
//!
//! `ur status --host ADDR` prints the robot and safety mode and the TCP pose;
//! `ur stream FIELDS --host ADDR` prints RTDE samples of the given fields;
//! `ur dashboard CMD --host ADDR` sends one Dashboard command and prints the reply.

use std::net::{IpAddr, SocketAddr};
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use robot_ur5e::client::{ClientConfig, RtdeClient};
use robot_ur5e::dashboard::DashboardClient;
use robot_ur5e::fields::modes;
use robot_ur5e::session::SessionConfig;

#[derive(Parser, Debug)]
#[command(name = "ur", about = "Operator tools for a UR controller: status, RTDE stream, Dashboard")]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// The controller's address.
    #[arg(long, global = true, default_value = "127.0.0.2")]
    host: IpAddr,
    /// RTDE port.
    #[arg(long, global = true, default_value_t = 30004)]
    rtde_port: u16,
    /// Dashboard port.
    #[arg(long, global = true, default_value_t = 29999)]
    dashboard_port: u16,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Robot mode, safety mode, program state and TCP pose.
    Status,
    /// Print samples of comma-separated output fields.
    Stream {
        /// Comma-separated RTDE output field names.
        fields: String,
        /// Samples per second.
        #[arg(long, default_value_t = 10.0)]
        frequency: f64,
        /// Number of samples (0: until interrupted).
        #[arg(long, default_value_t = 10)]
        count: u64,
    },
    /// Send one Dashboard command (quote it: `ur dashboard "unlock protective stop"`).
    Dashboard {
        /// The command line.
        command: Vec<String>,
    },
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .init();
    let cli = Cli::parse();
    let rtde = SocketAddr::new(cli.host, cli.rtde_port);
    let dash = SocketAddr::new(cli.host, cli.dashboard_port);
    match cli.command {
        Command::Status => {
            let fields = [
                "timestamp",
                "robot_mode",
                "safety_mode",
                "runtime_state",
                "robot_status_bits",
                "actual_TCP_pose",
            ];
            let mut c = RtdeClient::connect(rtde, ClientConfig::new(SessionConfig::new(&fields, Some(10.0))))
                .with_context(|| format!("connecting to RTDE at {rtde}"))?;
            let v = c.session().controller().map(|v| v.to_string()).unwrap_or_default();
            let s = c.recv_latest().context("reading a sample")?;
            let rm = s.i64("robot_mode").unwrap_or(-1) as i32;
            let sm = s.i64("safety_mode").unwrap_or(-1) as i32;
            println!("controller {v} at {}", cli.host);
            println!("robot mode   {} ({rm})", modes::robot_mode_name(rm));
            println!("safety mode  {} ({sm})", modes::safety_mode_name(sm));
            println!("runtime      {}", s.i64("runtime_state").unwrap_or(-1));
            println!(
                "program      {}",
                if s.i64("robot_status_bits").unwrap_or(0) & 2 != 0 { "running" } else { "not running" }
            );
            println!("timestamp    {:.3} s", s.f64("timestamp").unwrap_or(f64::NAN));
            println!("TCP pose     {:?}", s.vector6d("actual_TCP_pose").unwrap_or([f64::NAN; 6]));
        }
        Command::Stream { fields, frequency, count } => {
            let names: Vec<&str> = fields.split(',').map(str::trim).filter(|s| !s.is_empty()).collect();
            let mut cfg = ClientConfig::new(SessionConfig::new(&names, Some(frequency)));
            // A slow stream must not time out between two samples.
            cfg.read_timeout = cfg.read_timeout.max(Duration::from_secs_f64(3.0 / frequency.max(0.1)));
            let mut c =
                RtdeClient::connect(rtde, cfg).with_context(|| format!("streaming {fields} from {rtde}"))?;
            println!("{}", names.join("\t"));
            let mut n = 0;
            while count == 0 || n < count {
                let s = c.recv_latest()?;
                let row: Vec<String> =
                    (0..names.len()).map(|i| s.value(i).map(|v| v.to_string()).unwrap_or_default()).collect();
                println!("{}", row.join("\t"));
                n += 1;
            }
        }
        Command::Dashboard { command } => {
            let line = command.join(" ");
            let mut d = DashboardClient::connect(dash, Duration::from_secs(2))
                .with_context(|| format!("connecting to the Dashboard at {dash}"))?;
            println!("{}", d.command(&line)?);
        }
    }
    Ok(())
}
