//! The `ur` operator command line against the emulator: status, stream and dashboard, plus
//! the emulator's scene through the Dashboard (`DashboardScene`).

mod common;

use std::process::Command;
use std::time::Duration;

use finger_sim::BumpPair;
use robot_ur5e::dashboard::DashboardClient;
use robot_ur5e::env::{DashboardScene, Scene};

fn ur(emu: &ur_emulator::Emulator, args: &[&str]) -> (bool, String) {
    let a = emu.addrs();
    let out = Command::new(env!("CARGO_BIN_EXE_ur"))
        .args(args)
        .args(["--host", "127.0.0.1", "--rtde-port", &a.rtde.port().to_string()])
        .args(["--dashboard-port", &a.dashboard.port().to_string()])
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr),
    )
}

#[test]
fn status_stream_and_dashboard() {
    let emu = common::emulator();
    let (ok, text) = ur(&emu, &["status"]);
    assert!(ok, "{text}");
    assert!(text.contains("robot mode   RUNNING (7)") && text.contains("safety mode  NORMAL (1)"), "{text}");
    let (ok, text) = ur(&emu, &["stream", "timestamp,robot_mode", "--count", "3", "--frequency", "10"]);
    assert!(ok, "{text}");
    assert_eq!(text.lines().count(), 4, "{text}");
    assert!(text.lines().nth(1).unwrap().ends_with("\t7"), "{text}");
    let (ok, text) = ur(&emu, &["dashboard", "emulator", "fault", "protective_stop"]);
    assert!(ok && text.contains("Fault: protective stop"), "{text}");
    let (_, text) = ur(&emu, &["status"]);
    assert!(text.contains("PROTECTIVE_STOP"), "{text}");
    let (ok, text) = ur(&emu, &["stream", "timestamp,bogus"]);
    assert!(!ok && text.contains("bogus"), "{text}");
}

#[test]
fn the_scene_through_the_dashboard() {
    let emu = common::emulator();
    let d = DashboardClient::connect(emu.addrs().dashboard, Duration::from_secs(1)).unwrap();
    let mut scene = DashboardScene::new(d);
    scene.place(BumpPair { left: 5, right: 12 }).unwrap();
    assert_eq!(scene.bumps().unwrap(), BumpPair { left: 5, right: 12 });
    assert!(scene.place(BumpPair { left: 5, right: 6 }).is_err(), "an illegal pair is refused");
}
