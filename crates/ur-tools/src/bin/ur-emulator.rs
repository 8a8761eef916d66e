//! `ur-emulator`: a UR controller emulator on a loopback address.
//!
//! Serves RTDE (30004), Dashboard (29999), the script ports (30001–30003) and the finger
//! bridge (UDP 56800) on `--bind`; faults are switched on with the Dashboard's `emulator`
//! commands (`emulator fault protective_stop`, `emulator fault drop_connections`, ...).
//! Only loopback addresses are accepted. `--write-cell DIR` writes the emulated cell's track
//! and safety files (`DIR/track.json`, `DIR/safety.json`), which a driver pointed at this
//! emulator with `--host` needs as it would for a real arm.

use std::net::IpAddr;

use anyhow::{Context, Result};
use clap::Parser;
use robot_ur5e::codec::ControllerVersion;
use ur_emulator::{Emulator, EmulatorConfig};

#[derive(Parser, Debug)]
#[command(
    name = "ur-emulator",
    about = "A UR controller emulator (RTDE, Dashboard, script ports, finger bridge)"
)]
struct Args {
    /// Address to bind every service to; give each emulator its own loopback address.
    #[arg(long, default_value = "127.0.0.2")]
    bind: IpAddr,
    /// RTDE port (0: any free port).
    #[arg(long, default_value_t = 30004)]
    rtde_port: u16,
    /// Dashboard port.
    #[arg(long, default_value_t = 29999)]
    dashboard_port: u16,
    /// Primary client port.
    #[arg(long, default_value_t = 30001)]
    primary_port: u16,
    /// Secondary client port.
    #[arg(long, default_value_t = 30002)]
    secondary_port: u16,
    /// Real-time client port.
    #[arg(long, default_value_t = 30003)]
    realtime_port: u16,
    /// Finger bridge UDP port.
    #[arg(long, default_value_t = 56800)]
    finger_port: u16,
    /// Controller version to report, as MAJOR.MINOR.BUGFIX.BUILD (3.x streams at 125 Hz).
    #[arg(long, default_value = "5.11.0.0")]
    version: String,
    /// Start powered off, as a real arm: `power on` and `brake release` first.
    #[arg(long)]
    powered_off: bool,
    /// Seconds during which `unlock protective stop` is refused after a stop.
    #[arg(long, default_value_t = 5.0)]
    unlock_delay_s: f64,
    /// Write the emulated cell's `track.json` (cautious limits) and `safety.json` into this
    /// folder, then serve.
    #[arg(long)]
    write_cell: Option<std::path::PathBuf>,
    /// Stop after this many seconds (0: run until killed).
    #[arg(long, default_value_t = 0.0)]
    run_for_s: f64,
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let args = Args::parse();
    let v: Vec<u32> = args
        .version
        .split('.')
        .map(|p| p.parse::<u32>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--version {:?} is not MAJOR.MINOR.BUGFIX.BUILD", args.version))?;
    let [major, minor, bugfix, build] = v[..] else {
        anyhow::bail!("--version {:?} must have four numbers", args.version);
    };
    let mut cfg = EmulatorConfig::standard(args.bind);
    cfg.rtde_port = args.rtde_port;
    cfg.dashboard_port = args.dashboard_port;
    cfg.primary_port = args.primary_port;
    cfg.secondary_port = args.secondary_port;
    cfg.realtime_port = args.realtime_port;
    cfg.finger_port = args.finger_port;
    cfg.controller = ControllerVersion { major, minor, bugfix, build };
    cfg.start_powered_off = args.powered_off;
    cfg.world.unlock_delay_s = args.unlock_delay_s;
    if let Some(dir) = &args.write_cell {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let track = ur_emulator::cell_track(&cfg.world, robot_ur5e::track::MotionLimits::CAUTIOUS);
        let safety = ur_emulator::cell_safety(&cfg.world);
        for (name, text) in [
            ("track.json", serde_json::to_string_pretty(&track)?),
            ("safety.json", serde_json::to_string_pretty(&safety)?),
        ] {
            let path = dir.join(name);
            std::fs::write(&path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
        }
    }
    let emulator =
        Emulator::start(cfg).with_context(|| format!("binding the emulator's ports on {}", args.bind))?;
    let a = emulator.addrs();
    println!(
        "ur-emulator ready: rtde {} dashboard {} primary {} secondary {} realtime {} finger {}",
        a.rtde, a.dashboard, a.primary, a.secondary, a.realtime, a.finger
    );
    if args.run_for_s > 0.0 {
        std::thread::sleep(std::time::Duration::from_secs_f64(args.run_for_s));
    } else {
        loop {
            std::thread::park();
        }
    }
    Ok(())
}
