//! The client's time from a data package received to the next input written, at 500 Hz on
//! loopback: `cargo run --release -p ur-tools --example rtde_latency [-- SECONDS [OUT.md]]`.
//!
//! An emulator runs in process on 127.0.0.1; the client streams the arm driver's output
//! recipe at 500 Hz and answers every sample with an input package (the command registers,
//! as `UrArm` does). The latency is measured from the return of the read that completed a
//! sample to the return of the write of the answer. Percentiles are printed and, with a
//! second argument, written as a Markdown report.

use std::time::{Duration, Instant};

use robot_ur5e::client::{ClientConfig, RtdeClient};
use robot_ur5e::codec::Value;
use robot_ur5e::session::SessionConfig;
use ur_emulator::{Emulator, EmulatorConfig};

fn percentile(sorted: &[u64], p: f64) -> u64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seconds: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let emu = Emulator::start(EmulatorConfig::ephemeral())?;
    let outputs = [
        "timestamp",
        "actual_TCP_pose",
        "robot_mode",
        "safety_mode",
        "robot_status_bits",
        "output_int_register_24",
        "output_int_register_25",
        "output_int_register_26",
    ];
    let inputs =
        ["input_int_register_24", "input_int_register_25", "input_int_register_26", "input_int_register_27"];
    let cfg = ClientConfig::new(SessionConfig::new(&outputs, Some(500.0)).with_inputs(&inputs));
    let mut c = RtdeClient::connect(emu.addrs().rtde, cfg)?;
    // Warm up for half a second.
    let warm = Instant::now();
    while warm.elapsed() < Duration::from_millis(500) {
        c.recv_latest()?;
    }
    let before = c.stats();
    let mut lat_ns: Vec<u64> = Vec::new();
    let mut gaps_us: Vec<u64> = Vec::new();
    let mut last_ts: Option<f64> = None;
    let t0 = Instant::now();
    let mut beat = 0i32;
    while t0.elapsed().as_secs_f64() < seconds {
        let ts = c.recv_latest()?.f64("timestamp").unwrap_or(0.0);
        let received = c.received_at();
        beat = beat.wrapping_add(1);
        c.send_input(0, &[Value::Int32(0), Value::Int32(0), Value::Int32(0), Value::Int32(beat)])?;
        lat_ns.push(received.elapsed().as_nanos() as u64);
        if let Some(prev) = last_ts {
            gaps_us.push(((ts - prev) * 1e6).round() as u64);
        }
        last_ts = Some(ts);
    }
    let after = c.stats();
    lat_ns.sort_unstable();
    let n = lat_ns.len();
    let skipped = after.skipped - before.skipped;
    let missed = gaps_us.iter().filter(|&&g| g > 2_000).count();
    let (p50, p99, max) = (percentile(&lat_ns, 0.5), percentile(&lat_ns, 0.99), lat_ns[n - 1]);
    let report = format!(
        "samples answered: {n} in {seconds} s ({:.1} Hz)\n\
         receive -> input written: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs\n\
         samples superseded before the loop saw them: {skipped}; controller timestamp gaps above one cycle: {missed}\n",
        n as f64 / seconds,
        p50 as f64 / 1e3,
        p99 as f64 / 1e3,
        max as f64 / 1e3,
    );
    print!("{report}");
    if let Some(path) = args.get(2) {
        let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
        let md = format!(
            "# RTDE client latency at 500 Hz on loopback\n\n\
             Measured with `cargo run --release -p ur-tools --example rtde_latency -- {seconds} {path}`.\n\
             The emulator ran in the same process on 127.0.0.1; the client streamed the arm driver's output recipe (8 fields) at 500 Hz and answered every sample with a 4-register input package, as `UrArm` does during a move.\n\
             Latency is from the return of the read that completed a sample to the return of the write of the answer.\n\
             Load average when measured: `{}`.\n\n\
             | quantity | value |\n|---|---|\n\
             | samples answered | {n} in {seconds} s ({:.1} Hz) |\n\
             | p50 receive → input written | {:.1} µs |\n\
             | p99 receive → input written | {:.1} µs |\n\
             | max | {:.1} µs |\n\
             | samples superseded before the loop saw them | {skipped} |\n\
             | controller timestamp gaps above one 2 ms cycle | {missed} |\n\n\
             The emulator takes samples on its 2 ms control grid, so a timestamp gap means the client, descheduled for more than a cycle on the shared 2-core machine, found several samples queued and kept the newest (the superseded count); it then answered the newest, which is the point of draining.\n\n\
             What this does not measure: the controller's side (a real UR5e applies inputs in the next 2 ms cycle), and the network between a lab PC and the arm.\n",
            load.trim(),
            n as f64 / seconds,
            p50 as f64 / 1e3,
            p99 as f64 / 1e3,
            max as f64 / 1e3,
        );
        std::fs::write(path, md)?;
    }
    Ok(())
}
