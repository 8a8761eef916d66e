//! A trained agent on the (emulated) arm: the shipped POMDP expert plays the same start states
//! on the controller emulator (RTDE, our control script, the UDP finger bridge, the
//! emulator's bumps) and in `finger-sim`, with the same actions step for step and the same
//! success; `experiments robot --emulate` end to end (steps.jsonl well formed and consistent,
//! the belief figure decodes, the summary agrees with `experiments eval` on the same
//! episodes); and the dry run, which sends nothing and reports the impossible observations a
//! finger that feels nothing produces.

#![allow(clippy::unwrap_used)]

mod common;

use common::tmp;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use agents::trainer::{eval_action_rng, eval_episode_seed};
use experiments::policy::{self, ActMode};
use experiments::robot::{Limits, connect_arm, emulator_program, logged_env};
use finger_sim::FingerEnv;
use robot_ur5e::finger::UdpFinger;
use serde_json::Value;
use ur_emulator::{Emulator, EmulatorConfig, cell_safety};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/pomdp-expert")
}
fn exe(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_experiments"))
        .env("FINGER_NO_PROGRESS", "1")
        .env("RUST_LOG", "warn")
        .args(args)
        .output()
        .unwrap()
}

fn slow() -> bool {
    std::env::var_os("RUN_SLOW_TESTS").is_some()
}

#[test]
fn a_trained_agent_plays_the_same_episodes_on_the_emulator_as_in_simulation() {
    let emu = Emulator::start(EmulatorConfig::ephemeral()).unwrap();
    let world = emu.handle().with_world(|w| w.config().clone());
    let program = emulator_program(&world, Limits::Fast.motion());
    let a = emu.addrs();
    let arm = connect_arm(a.rtde, a.secondary, a.dashboard, &program).unwrap();
    // The authors' finger bridge protocol over UDP, as in the lab.
    let finger = UdpFinger::connect(a.finger).unwrap();
    let (mut robot, log) =
        logged_env(arm, finger, emu.handle(), &program, cell_safety(&world), true).unwrap();
    let mut p = policy::load(&fixture(), ActMode::Greedy).unwrap();
    let n = if slow() { 20 } else { 3 };
    let (mut on_robot, mut in_sim) = (0, 0);
    for i in 0..n {
        let s = eval_episode_seed(3, i);
        let robot_ep = policy::play(p.as_mut(), &mut robot, s, &mut eval_action_rng(3, i)).unwrap();
        let sim_ep = policy::play(p.as_mut(), &mut FingerEnv::new(), s, &mut eval_action_rng(3, i)).unwrap();
        assert_eq!(robot_ep, sim_ep, "episode {i}: the emulated arm and the simulator differ");
        on_robot += u32::from(robot_ep.success());
        in_sim += u32::from(sim_ep.success());
        // The robot's successes are the emulator's own record: the right bump, one cell right.
        if robot_ep.success() {
            let pushes = emu.handle().with_world(|w| w.pushes().to_vec());
            let last = pushes.last().unwrap();
            assert_eq!(last.after.right, last.before.right + 1, "{pushes:?}");
        }
    }
    assert_eq!(on_robot, in_sim);
    // The expert fixture solves these start states (0.99 over 200 in its manifest).
    assert!(on_robot >= n as u32 - 1, "{on_robot} successes in {n}");
    // Every move went to the controller and every finger command over UDP.
    let (commands, readings) = log.borrow_mut().take();
    assert!(commands.iter().all(|c| c["sent"] == true));
    assert!(commands.iter().any(|c| c["command"] == "move_to"));
    assert!(readings.iter().any(|r| r["device"] == "finger"));
}

fn lines(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect()
}

/// Checks the shape of `steps.jsonl`: per episode a reset line, then steps numbered from 1,
/// the support of the belief never growing before the end, and the last line done.
fn check_steps(steps: &[Value], episodes: u64) {
    let mut episode = None;
    let mut last_support = 0;
    for l in steps {
        for key in [
            "episode",
            "t",
            "kind",
            "theta",
            "cart",
            "belief_support",
            "reward",
            "done",
            "commands",
            "readings",
        ] {
            assert!(l.get(key).is_some(), "no {key} in {l}");
        }
        let e = l["episode"].as_u64().unwrap();
        let support = l["belief_support"].as_u64().unwrap_or(0);
        if l["kind"] == "reset" {
            assert_eq!(Some(e), episode.map_or(Some(0), |p: u64| Some(p + 1)), "episodes in order");
            assert_eq!(l["t"], 0);
            assert!(support > 0);
            episode = Some(e);
        } else {
            assert_eq!(l["kind"], "step");
            assert_eq!(Some(e), episode);
            assert!(l["action"].as_u64().unwrap() < 4);
            // Every step sets the finger's stiffness, and reads the finger angle back.
            let cmds = l["commands"].as_array().unwrap();
            assert!(cmds.iter().any(|c| c["command"] == "set_stiffness"), "{l}");
            assert!(l["readings"].as_array().unwrap().iter().any(|r| r["device"] == "finger"), "{l}");
            if l["terminated"] != true && l["error"].is_null() {
                assert!(support <= last_support && support > 0, "support grew: {last_support} -> {support}");
            }
        }
        last_support = support;
    }
    assert_eq!(episode, Some(episodes - 1));
    assert_eq!(steps.last().unwrap()["done"], true);
}

fn check_figure(out: &Path) {
    let decoder =
        png::Decoder::new(std::io::BufReader::new(std::fs::File::open(out.join("belief.png")).unwrap()));
    let reader = decoder.read_info().unwrap();
    assert!(reader.info().width > 1000 && reader.info().height > 400);
    let svg = std::fs::read_to_string(out.join("belief.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.trim_end().ends_with("</svg>"));
    let record: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("belief.json")).unwrap()).unwrap();
    assert_eq!(record["moments"].as_array().unwrap().len(), 4);
}

#[test]
fn the_robot_command_runs_the_agent_on_an_emulator_and_agrees_with_eval() {
    let out = tmp("emulate");
    let episodes = if slow() { "10" } else { "2" };
    let o = exe(&[
        "robot",
        "--policy",
        fixture().to_str().unwrap(),
        "--emulate",
        "--episodes",
        episodes,
        "--seed",
        "11",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["target"], "emulated");
    assert_eq!(summary["aborted"], Value::Null);
    assert_eq!(summary["impossible_observations"], 0);
    let n: u64 = episodes.parse().unwrap();
    assert_eq!(summary["completed"].as_u64(), Some(n));
    let steps = lines(&out.join("steps.jsonl"));
    check_steps(&steps, n);
    assert_eq!(
        steps.iter().filter(|l| l["kind"] == "step").count() as u64,
        summary["steps"].as_u64().unwrap()
    );
    check_figure(&out);
    // The same episodes in simulation: `experiments eval` with the same seed.
    let e = exe(&["eval", fixture().to_str().unwrap(), "--episodes", episodes, "--greedy", "--seed", "11"]);
    assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
    let eval: Value = serde_json::from_slice(&e.stdout).unwrap();
    assert_eq!(summary["success_rate"], eval["success_rate"]);
    assert_eq!(summary["mean_length"], eval["mean_length"]);
}

#[test]
fn a_dry_run_sends_nothing_and_reports_what_the_belief_refuses() {
    let out = tmp("dry");
    let o = exe(&[
        "robot",
        "--policy",
        fixture().to_str().unwrap(),
        "--dry-run",
        "--episodes",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["target"], "dry_run");
    let steps = lines(&out.join("steps.jsonl"));
    check_steps(&steps, 3);
    for l in &steps {
        // Nothing is sent, and the dry-run finger always reads 0 rad: the angle is Zero.
        assert!(l["commands"].as_array().unwrap().iter().all(|c| c["sent"] == false), "{l}");
        assert_eq!(l["theta"], 0);
    }
    // A finger that never feels a bump: the expert sweeps towards where the bumps must be, and
    // the belief runs out of hypotheses. That is reported per episode, never hidden.
    let impossible = summary["impossible_observations"].as_u64().unwrap();
    let completed = summary["completed"].as_u64().unwrap();
    assert_eq!(impossible + completed, 3);
    assert!(impossible > 0);
    let errors: Vec<&Value> = steps.iter().filter(|l| !l["error"].is_null()).collect();
    assert_eq!(errors.len() as u64, impossible);
    assert!(errors.iter().all(|l| l["error"].as_str().unwrap().contains("impossible")));
    check_figure(&out);
    // With no controller there is nothing to connect to: without --dry-run or --emulate,
    // --host is required.
    let o = exe(&["robot", "--policy", fixture().to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--host"));
}

#[test]
fn a_real_host_needs_a_track_and_a_safety_file_and_never_gets_the_fast_limits() {
    let out = tmp("real-host");
    let policy = fixture();
    let base = ["robot", "--policy", policy.to_str().unwrap(), "--out", out.to_str().unwrap()];
    let run = |extra: &[&str]| {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        let o = exe(&args);
        assert!(!o.status.success(), "{extra:?} was accepted");
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    // The address is never reached: every refusal comes before a connection.
    let host = ["--host", "192.0.2.10"];
    let track = out.join("track.json");
    let world = ur_emulator::WorldConfig::default();
    let t = emulator_program(&world, robot_ur5e::track::MotionLimits::CAUTIOUS);
    std::fs::write(&track, serde_json::to_string(&t).unwrap()).unwrap();
    let safety = out.join("safety.json");
    std::fs::write(&safety, serde_json::to_string(&cell_safety(&world)).unwrap()).unwrap();
    let (track_s, safety_s) = (track.to_str().unwrap(), safety.to_str().unwrap());
    let e = run(&[&host[..], &["--limits", "fast", "--track", track_s, "--safety", safety_s]].concat());
    assert!(e.contains("--limits fast") && e.contains("--emulate only"), "{e}");
    let e = run(&[&host[..], &["--safety", safety_s]].concat());
    assert!(e.contains("--host needs --track"), "{e}");
    let e = run(&[&host[..], &["--track", track_s]].concat());
    assert!(e.contains("--host needs --safety"), "{e}");
    // A track file whose origin is off the cell's table: refused by the safety file.
    let mut off = t.clone();
    off.origin[2] += 0.2;
    let off_path = out.join("off.json");
    std::fs::write(&off_path, serde_json::to_string(&off).unwrap()).unwrap();
    let e = run(&[&host[..], &["--track", off_path.to_str().unwrap(), "--safety", safety_s]].concat());
    assert!(e.contains("outside the safety file's workspace box"), "{e}");
    // A track without the tool's TCP and payload.
    let mut no_tool = t.clone();
    no_tool.tool = None;
    let no_tool_path = out.join("no-tool.json");
    std::fs::write(&no_tool_path, serde_json::to_string(&no_tool).unwrap()).unwrap();
    let e = run(&[&host[..], &["--track", no_tool_path.to_str().unwrap(), "--safety", safety_s]].concat());
    assert!(e.contains("`tool`"), "{e}");
    // A track field out of bounds is named.
    let mut slow_dog = t.clone();
    slow_dog.watchdog_hz = 0.01;
    let dog_path = out.join("dog.json");
    std::fs::write(&dog_path, serde_json::to_string(&slow_dog).unwrap()).unwrap();
    let e = run(&[&host[..], &["--track", dog_path.to_str().unwrap(), "--safety", safety_s]].concat());
    assert!(e.contains("`watchdog_hz` = 0.01"), "{e}");
    // The in-process emulator binds loopback only.
    let e = run(&["--emulate", "--host", "0.0.0.0"]);
    assert!(e.contains("loopback addresses only"), "{e}");
}
