//! Fault injection on the emulator: a connection dropped mid-move (motion stopped, clear
//! error, reconnect works), a protective stop, a robot that is not running, and observations
//! that cannot come from the Finger domain (reported, never rounded into one).

mod common;

use std::time::{Duration, Instant};

use common::{FAST, emulator};
use finger_sim::{Action, BumpPair, FingerObs, State, legal_pairs, transition};
use rl_core::Env;
use robot_ur5e::arm::{Arm, ArmError};
use robot_ur5e::env::RobotEnvError;
use robot_ur5e::safety::SafetyError;
use robot_ur5e::track::MotionLimits;
use ur_emulator::{EmulatorFinger, EmulatorHandle};

/// Slow enough that a one-cell move lasts about a second.
const SLOW: MotionLimits = MotionLimits { speed: 0.02, accel: 0.1, stop_decel: 5.0 };

fn wait_until(what: &str, timeout: Duration, f: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < timeout, "{what} did not happen within {timeout:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Runs `fault` on the emulator `after` into the step.
fn during_step(h: &EmulatorHandle, after: Duration, fault: impl FnOnce(&EmulatorHandle) + Send + 'static) {
    let h = h.clone();
    std::thread::spawn(move || {
        std::thread::sleep(after);
        fault(&h);
    });
}

#[test]
fn connection_dropped_mid_move_stops_the_arm_and_reconnect_works() {
    let emu = emulator();
    let h = emu.handle();
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), SLOW);
    let seed = common::seed_next_to_home();
    env.reset(Some(seed)).unwrap();
    during_step(&h, Duration::from_millis(300), |h| h.drop_connections());
    let err = env.step(Action::RightSoft.index()).unwrap_err();
    assert!(matches!(err, RobotEnvError::Arm(ArmError::ConnectionLost(_))), "{err}");
    assert!(err.to_string().contains("connection to the controller lost"), "{err}");
    // The watchdog (10 Hz) stops the program and the arm stops.
    let t0 = Instant::now();
    wait_until("the program stops", Duration::from_secs(1), || !h.program_running());
    wait_until("the arm stops", Duration::from_secs(1), || !h.is_moving());
    println!("FAULT drop_connections mid-move: {err}; arm at rest {:?} after the error", t0.elapsed());
    let stopped_at = h.tcp_pose();
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(h.tcp_pose(), stopped_at);
    // The episode is over; stepping again is refused without touching the arm.
    assert!(matches!(env.step(0), Err(RobotEnvError::EpisodeOver)));
    // Reconnect, re-upload the program, and run an episode again.
    env.arm_mut().reconnect().unwrap();
    let obs = env.reset(Some(seed)).unwrap();
    assert_eq!(obs.cart, 21);
    let step = env.step(Action::LeftSoft.index()).unwrap();
    assert_eq!(step.obs.cart, 20);
}

#[test]
fn a_protective_stop_aborts_the_episode_and_blocks_motion_until_unlocked() {
    let emu = emulator();
    let h = emu.handle();
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), SLOW);
    let seed = common::seed_next_to_home();
    env.reset(Some(seed)).unwrap();
    during_step(&h, Duration::from_millis(300), |h| h.protective_stop());
    let err = env.step(Action::RightSoft.index()).unwrap_err();
    match &err {
        RobotEnvError::Arm(ArmError::SafetyStop { mode: 3, name }) => assert_eq!(*name, "PROTECTIVE_STOP"),
        e => panic!("{e}"),
    }
    assert!(!h.is_moving() && !h.program_running());
    println!("FAULT protective_stop mid-move: {err}; arm at rest when the error returned");
    // Refused while the stop lasts, with the reason.
    let err = env.reset(Some(seed)).unwrap_err();
    assert!(matches!(err, RobotEnvError::Safety(SafetyError::SafetyNotNormal { mode: 3, .. })), "{err}");
    assert!(!h.is_moving());
    // The operator unlocks; the driver uploads its program again and goes on.
    let mut d =
        robot_ur5e::dashboard::DashboardClient::connect(emu.addrs().dashboard, Duration::from_secs(1))
            .unwrap();
    d.unlock_protective_stop().unwrap();
    if let Err(e) = env.reset(Some(seed)) {
        panic!("{e:?}");
    }
    assert!(h.program_running());
}

/// The refusal for a robot that is not RUNNING, found by the envelope or, when the newest
/// sample predates the change by a cycle, by the driver's own check before its upload.
fn not_running(err: &RobotEnvError) -> Option<i32> {
    match err {
        RobotEnvError::Safety(SafetyError::RobotNotRunning { mode, .. })
        | RobotEnvError::Arm(ArmError::Safety(SafetyError::RobotNotRunning { mode, .. })) => Some(*mode),
        _ => None,
    }
}

#[test]
fn refuses_to_move_unless_the_robot_is_running() {
    let emu = emulator();
    let h = emu.handle();
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    let mut d =
        robot_ur5e::dashboard::DashboardClient::connect(emu.addrs().dashboard, Duration::from_secs(1))
            .unwrap();
    d.power_off().unwrap();
    let pose = h.tcp_pose();
    let err = env.reset(Some(1)).unwrap_err();
    assert_eq!(not_running(&err), Some(3), "{err:?}");
    assert_eq!(h.tcp_pose(), pose);
    d.power_on().unwrap();
    let err = env.reset(Some(1)).unwrap_err();
    assert_eq!(not_running(&err), Some(5), "{err:?}");
    d.brake_release().unwrap();
    env.reset(Some(1)).unwrap();
}

#[test]
fn readings_outside_the_domain_are_errors() {
    let emu = emulator();
    let h = emu.handle();
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    env.reset(Some(3)).unwrap();
    // A finger reading far beyond the finger's range.
    h.set_finger_noise(50.0);
    let err = (0..20)
        .find_map(|_| env.step(Action::LeftSoft.index()).err())
        .expect("a reading of 50 rad noise is refused");
    assert!(matches!(err, RobotEnvError::AngleOutOfRange { .. }), "{err}");
    h.clear_faults();
    // A TCP position that is between cells.
    env.reset(Some(3)).unwrap();
    h.set_pose_noise(0.02);
    let mut saw = None;
    for _ in 0..20 {
        match env.step(Action::LeftSoft.index()) {
            Ok(_) => {}
            Err(e) => {
                saw = Some(e);
                break;
            }
        }
    }
    let err = saw.expect("noisy poses are refused");
    // 2 cm of noise on every axis: off the grid along the track, off the line sideways, or
    // (three sigmas) a start outside the box.
    assert!(
        matches!(
            err,
            RobotEnvError::CartOffGrid { .. }
                | RobotEnvError::CartMismatch { .. }
                | RobotEnvError::Safety(SafetyError::OffTrack { .. })
                | RobotEnvError::Safety(SafetyError::StartOutsideWorkspace { .. })
        ),
        "{err}"
    );
}

/// The exact set of bump pairs consistent with a run of non-terminal observations: each step
/// keeps the pairs under which `finger-sim`'s transition predicts the observation.
fn consistent(support: &mut Vec<BumpPair>, prev: FingerObs, a: Action, obs: FingerObs) {
    support.retain(|&b| {
        let s = State { theta: prev.theta, cart: prev.cart, bumps: b };
        let n = transition(s, a);
        s.is_valid() && n.is_valid() && n.bumps == b && n.theta == obs.theta && n.cart == obs.cart
    });
}

#[test]
fn a_stuck_finger_makes_the_observations_impossible_and_a_tracker_sees_it() {
    let emu = emulator();
    let h = emu.handle();
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    let obs = env.reset(Some(5)).unwrap();
    let mut support: Vec<BumpPair> = legal_pairs()
        .iter()
        .copied()
        .filter(|b| State { theta: obs.theta, cart: obs.cart, bumps: *b }.is_valid())
        .collect();
    // Frozen at "pointing down": a soft sweep over the whole track never feels a bump.
    h.set_stuck_finger(true);
    let mut policy = common::Scripted::default();
    let mut obs = obs;
    for _ in 0..100 {
        let a = match policy.act(obs) {
            Action::RightHard => Action::RightSoft,
            a => a,
        };
        let step = env.step(a.index()).unwrap();
        let t = env.last_transition().unwrap();
        assert_eq!((t.prev, t.action, t.obs), (obs, a, step.obs));
        consistent(&mut support, obs, a, step.obs);
        obs = step.obs;
        if support.is_empty() || step.done() {
            break;
        }
    }
    assert!(support.is_empty(), "{} pairs still consistent", support.len());
}

#[test]
fn an_arm_refuses_a_move_its_program_would_not_make_as_approved() {
    // The environment approves with other limits than the arm's program was generated with.
    let emu = emulator();
    let h = emu.handle();
    let p = common::program(&emu, FAST);
    let mut other = p.clone();
    other.limits = MotionLimits { speed: 0.5, ..FAST };
    let mut env = robot_ur5e::env::RobotEnv::new(
        common::arm(&emu, &p),
        EmulatorFinger::new(h.clone()),
        h.clone(),
        common::envelope(&emu, FAST),
        robot_ur5e::env::RobotEnvConfig::new(other),
    );
    let pose = h.tcp_pose();
    let err = env.reset(Some(2)).unwrap_err();
    assert!(matches!(err, RobotEnvError::Arm(ArmError::NotWhatWasApproved { .. })), "{err:?}");
    assert_eq!(h.tcp_pose(), pose);
}

#[test]
fn a_new_driver_continues_the_numbering_of_a_program_left_running() {
    let emu = emulator();
    let h = emu.handle();
    let mut first = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    // One move: the program's last finished command is number 1, which is also the number a
    // fresh driver would give its first move.
    first.reset(Some(4)).unwrap();
    // The first driver goes away without stopping the program; a second one takes over
    // before the watchdog fires.
    drop(first);
    let mut second = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    let obs = second.reset(Some(9)).unwrap();
    let mut sim = finger_sim::FingerEnv::new();
    assert_eq!(obs, sim.reset(Some(9)).unwrap());
    let step = second.step(Action::RightSoft.index()).unwrap();
    assert_eq!(step.obs, sim.step(Action::RightSoft.index()).unwrap().obs);
}
