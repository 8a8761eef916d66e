//! The faults a real controller produces, injected on the emulator, and what the driver does:
//! a ur_rtde script left running (never commanded), stale data and a paused program during
//! a move (stopped within a few samples), a tool held at another orientation (nothing
//! moves), a TCP off the track sideways, the heartbeat while the driver waits on purpose
//! (and the watchdog when it really falls silent), slow RTDE, Dashboard and finger replies,
//! Remote Control off, and the emulator's loopback-only binding and connection cap.
//!
//! Each test prints one `FAULT` line with what it measured; docs/results/robot-faults.md is
//! the table of those lines.

mod common;

use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};

use common::{FAST, emulator};
use finger_sim::{Action, BumpPair};
use rl_core::Env;
use robot_ur5e::arm::{ArmError, STALE_SAMPLES};
use robot_ur5e::client::{ClientConfig, ClientError, RtdeClient};
use robot_ur5e::dashboard::DashboardClient;
use robot_ur5e::env::{RobotEnv, RobotEnvConfig, RobotEnvError, Scene, SceneError};
use robot_ur5e::finger::{Finger, FingerError, UdpFinger, UdpFingerConfig};
use robot_ur5e::kinematics::{Frame, mat_to_rotvec, rotvec_to_mat};
use robot_ur5e::safety::SafetyError;
use robot_ur5e::session::{SessionConfig, SessionError};
use robot_ur5e::track::MotionLimits;
use ur_emulator::{
    Emulator, EmulatorConfig, EmulatorError, EmulatorFinger, EmulatorHandle, MAX_CONNECTIONS, Program,
};

/// Slow enough that a one-cell move lasts about a second.
const SLOW: MotionLimits = MotionLimits { speed: 0.02, accel: 0.1, stop_decel: 5.0 };

fn wait_until(what: &str, timeout: Duration, f: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < timeout, "{what} did not happen within {timeout:?}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Runs `fault` on the emulator `after` from now, and returns when it ran (emulator time, s).
fn fault_after(
    h: &EmulatorHandle,
    after: Duration,
    fault: impl FnOnce(&EmulatorHandle) + Send + 'static,
) -> std::thread::JoinHandle<f64> {
    let h = h.clone();
    std::thread::spawn(move || {
        std::thread::sleep(after);
        fault(&h);
        h.with_world(|w| w.time_s)
    })
}

#[test]
fn a_ur_rtde_script_left_running_never_gets_a_motion_command() {
    let emu = emulator();
    let h = emu.handle();
    // ur_rtde's control script with the upper register range, left behind by a client that
    // crashed: it idles with output_int_register_24 at 1, as ours does when ready, and its
    // command 1 is a moveJ to input_double_register_24..29.
    let leftover = "def rtde_control():\n  # int register offset\n  24\n  textmsg(\"rtde_control\")\nend\n";
    robot_ur5e::script::send_program(emu.addrs().secondary, leftover, Duration::from_secs(1)).unwrap();
    wait_until("the leftover runs and idles", Duration::from_secs(1), || {
        h.with_world(|w| {
            matches!(w.program(), Some(Program::RtdeControl { offset: 24 })) && w.output_int(24) == 1
        })
    });
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    let obs = env.reset(Some(4)).unwrap();
    let step = env.step(Action::LeftSoft.index()).unwrap();
    assert_eq!(step.obs.cart, obs.cart.saturating_sub(1));
    // Our program replaced it; the foreign script executed no command at all.
    let (commands, ours) = h.with_world(|w| {
        (w.rtde_control_commands.clone(), matches!(w.program(), Some(Program::FingerCart(_))))
    });
    assert!(commands.is_empty(), "the foreign script executed {commands:?}");
    assert!(ours);
    println!(
        "FAULT leftover_ur_rtde_script: replaced by an upload, commands executed by it: {}",
        commands.len()
    );
}

#[test]
fn our_program_with_other_parameters_is_not_taken_as_ours() {
    let emu = emulator();
    let h = emu.handle();
    // Our program, generated for other limits, left running by another driver.
    let mut other = common::program(&emu, FAST);
    other.limits.speed = 0.5;
    let text = robot_ur5e::control::control_script(&other);
    robot_ur5e::script::send_program(emu.addrs().secondary, &text, Duration::from_secs(1)).unwrap();
    wait_until("the other program runs", Duration::from_secs(1), || h.program_running());
    let starts = h.with_world(|w| w.program_starts);
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    // The parameters the driver was given (taken from the pose now, as `common::env` did).
    let p = common::program(&emu, FAST);
    env.reset(Some(4)).unwrap();
    // Re-uploaded with our parameters before the first command.
    h.with_world(|w| {
        assert_eq!(w.program_starts, starts + 1);
        assert_eq!(w.program(), Some(&Program::FingerCart(p.clone())));
        assert_eq!(w.output_int(27), robot_ur5e::control::program_id(&p));
    });
}

std::thread_local! {
    /// After [`fault_mid_move`]: the command word in `input_int_register_24` and whether a
    /// program still ran.
    static LAST_WORD: std::cell::Cell<Option<(i32, bool)>> = const { std::cell::Cell::new(None) };
}

/// Runs one slow step with `fault` injected 300 ms into it; returns the error, the samples
/// the driver saw after the fault (by emulator time, 2 ms a cycle) and the stop distance.
fn fault_mid_move(fault: impl FnOnce(&EmulatorHandle) + Send + 'static) -> (RobotEnvError, f64, f64) {
    let emu = emulator();
    let h = emu.handle();
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), SLOW);
    env.reset(Some(common::seed_next_to_home())).unwrap();
    let injected = fault_after(&h, Duration::from_millis(300), fault);
    let err = env.step(Action::RightSoft.index()).unwrap_err();
    let detected_s = h.with_world(|w| w.time_s);
    let injected_s = injected.join().unwrap();
    let cycles = ((detected_s - injected_s) / 0.002).round();
    let at = h.tcp_pose();
    wait_until("the arm stops", Duration::from_secs(2), || !h.is_moving());
    let end = h.tcp_pose();
    // The driver's last command word reaches the controller with its next RTDE write, which
    // may come a cycle after the arm stopped: give the move word (1) up to half a second to be
    // replaced (a dead link never replaces it, and then the move word is what is recorded).
    let t0 = Instant::now();
    while h.with_world(|w| w.input_int(24)) == 1 && t0.elapsed() < Duration::from_millis(500) {
        std::thread::sleep(Duration::from_millis(2));
    }
    LAST_WORD.with(|w| w.set(Some((h.with_world(|w| w.input_int(24)), h.program_running()))));
    let stop_m = ((end[0] - at[0]).powi(2) + (end[1] - at[1]).powi(2) + (end[2] - at[2]).powi(2)).sqrt();
    (err, cycles, stop_m)
}

#[test]
fn stale_data_during_a_move_stops_the_arm() {
    let (err, cycles, stop_m) = fault_mid_move(|h| h.freeze_data());
    match &err {
        RobotEnvError::Arm(ArmError::StaleData { samples, .. }) => assert_eq!(*samples, STALE_SAMPLES),
        e => panic!("{e:?}"),
    }
    assert!(err.to_string().contains("stale data from the controller"), "{err}");
    // A move at 2 cm/s stops (at 5 m/s²) within a fraction of a millimetre.
    assert!(stop_m < 0.001, "{stop_m}");
    println!(
        "FAULT stale_data: {err}; detected {cycles} cycles after the freeze; stopped within {:.2} mm",
        stop_m * 1000.0
    );
}

#[test]
fn a_paused_program_during_a_move_stops_the_arm() {
    let (err, cycles, stop_m) = fault_mid_move(|h| {
        h.pause_program();
    });
    assert!(matches!(err, RobotEnvError::Arm(ArmError::ProgramPaused(4))), "{err:?}");
    assert!(stop_m < 0.001, "{stop_m}");
    println!(
        "FAULT paused_program: {err}; detected {cycles} cycles after the pause; stopped within {:.2} mm",
        stop_m * 1000.0
    );
}

#[test]
fn a_protective_stop_during_a_move_is_seen_at_the_next_sample() {
    let (err, cycles, stop_m) = fault_mid_move(|h| h.protective_stop());
    assert!(matches!(err, RobotEnvError::Arm(ArmError::SafetyStop { mode: 3, .. })), "{err:?}");
    println!(
        "FAULT protective_stop: {err}; detected {cycles} cycles after the stop; moved {:.2} mm after the error",
        stop_m * 1000.0
    );
}

#[test]
fn another_program_taking_over_during_a_move_stops_the_arm() {
    let (err, cycles, stop_m) = fault_mid_move(|h| {
        // Our program with other parameters replaces the running one (another driver).
        let mut other = h.with_world(|w| match w.program() {
            Some(Program::FingerCart(p)) => p.clone(),
            p => panic!("{p:?}"),
        });
        other.limits.speed = 0.5;
        h.with_world(|w| w.start_program(Program::FingerCart(other))).unwrap();
    });
    assert!(matches!(err, RobotEnvError::Arm(ArmError::NotOurProgram { .. })), "{err:?}");
    // The other program got the idle word 0, never our stop word (2: `moveJ_IK` to ur_rtde),
    // and the Dashboard `stop` ended it.
    assert_eq!(LAST_WORD.with(|w| w.get()), Some((0, false)));
    println!(
        "FAULT program_replaced_mid_move: {err}; detected {cycles} cycles after; stopped within {:.2} mm",
        stop_m * 1000.0
    );
}

#[test]
fn dropped_connections_during_a_move_leave_the_stop_to_the_watchdog() {
    let (err, cycles, stop_m) = fault_mid_move(|h| h.drop_connections());
    assert!(matches!(err, RobotEnvError::Arm(ArmError::ConnectionLost(_))), "{err:?}");
    // No stop reaches the controller over a dead link: the 10 Hz watchdog stops the arm, at
    // 2 cm/s within about 2 mm.
    assert!(stop_m < 0.003, "{stop_m}");
    println!(
        "FAULT drop_connections: {err}; detected {cycles} cycles after; moved {:.2} mm after the error",
        stop_m * 1000.0
    );
}

#[test]
fn a_tool_held_at_another_orientation_is_refused_before_the_first_move() {
    let emu = emulator();
    let h = emu.handle();
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    // The operator homed the arm by hand with the wrist turned 0.2 rad about the tool axis.
    let pose = h.tcp_pose();
    let r = Frame::from_pose(pose).rot;
    let rz = rotvec_to_mat([0.0, 0.0, 0.2]);
    let turned: [[f64; 3]; 3] =
        std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| r[i][k] * rz[k][j]).sum()));
    let v = mat_to_rotvec(&turned);
    h.with_world(|w| w.movel([pose[0], pose[1], pose[2], v[0], v[1], v[2]], 0.5, 5.0));
    wait_until("the wrist turned", Duration::from_secs(5), || !h.is_moving());
    let before = h.tcp_pose();
    let err = env.reset(Some(4)).unwrap_err();
    match &err {
        RobotEnvError::Safety(SafetyError::OrientationMismatch { angle_rad, .. }) => {
            assert!((angle_rad - 0.2).abs() < 1e-3, "{angle_rad}");
        }
        e => panic!("{e:?}"),
    }
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(h.tcp_pose(), before, "nothing moved");
    assert!(!h.program_running(), "no program was even uploaded");
    println!("FAULT orientation_mismatch: {err}; nothing moved");
}

#[test]
fn a_tcp_off_the_track_sideways_ends_the_episode() {
    let emu = emulator();
    let h = emu.handle();
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    env.reset(Some(4)).unwrap();
    // 8 mm up from the track's line (the cell's tolerance is 5 mm).
    h.set_pose_offset([0.0, 0.0, 0.008]);
    let err = env.step(Action::LeftSoft.index()).unwrap_err();
    assert!(matches!(err, RobotEnvError::Safety(SafetyError::OffTrack { .. })), "{err:?}");
    println!("FAULT tcp_off_track_sideways: {err}; at the first observation");
}

/// A scene that keeps the driver waiting, like an operator at the table.
struct SlowScene {
    inner: EmulatorHandle,
    delay: Duration,
    starts_during_waits: Vec<(u64, u64, bool)>,
}

impl Scene for SlowScene {
    fn place(&mut self, bumps: BumpPair) -> Result<(), SceneError> {
        let before = self.inner.with_world(|w| w.program_starts);
        std::thread::sleep(self.delay);
        let after = self.inner.with_world(|w| w.program_starts);
        self.starts_during_waits.push((before, after, self.inner.program_running()));
        self.inner.place(bumps)
    }

    fn bumps(&mut self) -> Result<BumpPair, SceneError> {
        self.inner.bumps()
    }
}

#[test]
fn the_heartbeat_goes_on_while_the_driver_waits_and_the_watchdog_stops_a_silent_one() {
    let emu = emulator();
    let h = emu.handle();
    let p = common::program(&emu, FAST);
    // The finger bridge over UDP answers after 150 ms (its timeout is 200 ms); the
    // operator takes half a second to place the bumps. The watchdog is 10 Hz (100 ms).
    h.set_finger_reply_delay(150);
    let finger = UdpFinger::connect(emu.addrs().finger).unwrap();
    let scene =
        SlowScene { inner: h.clone(), delay: Duration::from_millis(500), starts_during_waits: Vec::new() };
    let mut env = RobotEnv::new(
        common::arm(&emu, &p),
        finger,
        scene,
        common::envelope(&emu, FAST),
        RobotEnvConfig::new(p.clone()),
    );
    env.reset(Some(4)).unwrap();
    let starts = h.with_world(|w| w.program_starts);
    for _ in 0..3 {
        env.step(Action::LeftSoft.index()).unwrap();
    }
    env.reset(Some(9)).unwrap();
    // One upload for the whole run: the watchdog never fired while the driver waited.
    assert_eq!(h.with_world(|w| w.program_starts), starts);
    assert!(h.program_running());
    // And now the driver really falls silent (the process hangs): the watchdog stops the
    // program within 1/watchdog_hz.
    let silent_since = h.with_world(|w| w.time_s);
    wait_until("the watchdog fires", Duration::from_secs(1), || !h.program_running());
    let after_s = h.with_world(|w| w.time_s) - silent_since;
    assert!(after_s <= 1.0 / p.watchdog_hz + 0.05, "{after_s}");
    println!(
        "FAULT driver_waits (operator 500 ms, finger replies 150 ms): program kept running, 1 upload; driver silent: watchdog stopped the program after {:.0} ms",
        after_s * 1000.0
    );
    drop(env);
}

#[test]
fn one_rtde_reply_deadline_is_honoured() {
    let emu = emulator();
    let h = emu.handle();
    let session = || ClientConfig::new(SessionConfig::new(&["timestamp"], Some(125.0)));
    // Replies 300 ms late: longer than a socket read (100 ms), within the reply deadline (1 s).
    h.set_rtde_reply_delay(300);
    let t0 = Instant::now();
    RtdeClient::connect(emu.addrs().rtde, session()).unwrap();
    let slow_ok = t0.elapsed();
    // Replies 1.5 s late: the session's deadline, not a read timeout, ends the wait.
    h.set_rtde_reply_delay(1500);
    let t0 = Instant::now();
    let err = RtdeClient::connect(emu.addrs().rtde, session()).unwrap_err();
    let waited = t0.elapsed();
    assert!(matches!(err, ClientError::Session(SessionError::Timeout { .. })), "{err:?}");
    assert!(waited >= Duration::from_millis(1000) && waited < Duration::from_millis(1500), "{waited:?}");
    println!("FAULT rtde_reply_delay: 300 ms connected in {slow_ok:?}; 1500 ms: {err} after {waited:?}");
}

#[test]
fn late_finger_replies_are_never_taken_for_the_answer() {
    let emu = emulator();
    let h = emu.handle();
    let mut cfg = UdpFingerConfig::new(emu.addrs().finger);
    cfg.timeout = Duration::from_millis(100);
    let mut f = UdpFinger::new(cfg).unwrap();
    h.with_world(|w| w.set_stiffness([4.0, 1.0]));
    // A reading that times out: its position tuple arrives late.
    h.set_finger_reply_delay(150);
    assert!(matches!(f.read_angle(), Err(FingerError::Timeout { .. })));
    h.set_finger_reply_delay(0);
    std::thread::sleep(Duration::from_millis(100));
    // The late tuple is dropped, and the stiffness request gets its own `0`.
    f.set_stiffness(0.2).unwrap();
    assert_eq!(h.with_world(|w| w.scene().stiffness), [0.2, 1.0]);
    assert_eq!(f.late_replies(), 1);
    // A late `0` arriving while a reading waits is not a reading either.
    h.set_finger_reply_delay(150);
    assert!(f.set_stiffness(0.2).is_err());
    h.set_finger_reply_delay(0);
    let angle = f.read_angle().unwrap();
    assert!(angle.is_finite());
    assert!(f.late_replies() >= 2);
    println!(
        "FAULT late_finger_reply: dropped {} late replies, no reply taken for another request",
        f.late_replies()
    );
}

#[test]
fn a_dashboard_reply_that_times_out_does_not_answer_the_next_command() {
    let emu = emulator();
    let h = emu.handle();
    let mut d = DashboardClient::connect(emu.addrs().dashboard, Duration::from_millis(100)).unwrap();
    h.set_dashboard_reply_delay(200);
    assert!(d.command("robotmode").is_err());
    h.set_dashboard_reply_delay(0);
    std::thread::sleep(Duration::from_millis(200));
    // The late "Robotmode: RUNNING" is not the answer to `safetymode`.
    assert_eq!(d.command("safetymode").unwrap(), "Safetymode: NORMAL");
    assert_eq!(d.reconnects(), 1);
    println!("FAULT dashboard_reply_timeout: reconnected before the next command, replies in step");
}

#[test]
fn no_program_is_uploaded_unless_the_controller_is_in_remote_control() {
    let emu = emulator();
    let h = emu.handle();
    h.with_world(|w| w.remote_control = false);
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    let pose = h.tcp_pose();
    let err = env.reset(Some(4)).unwrap_err();
    assert!(matches!(err, RobotEnvError::Arm(ArmError::NotInRemoteControl(_))), "{err:?}");
    assert!(!h.program_running());
    assert_eq!(h.tcp_pose(), pose);
    h.with_world(|w| w.remote_control = true);
    env.reset(Some(4)).unwrap();
    println!("FAULT remote_control_off: {err}; nothing uploaded, nothing moved");
}

#[test]
fn the_emulator_serves_loopback_only_and_caps_connections() {
    for addr in [IpAddr::V4(Ipv4Addr::UNSPECIFIED), IpAddr::V4(Ipv4Addr::new(192, 0, 2, 1))] {
        let mut cfg = EmulatorConfig::ephemeral();
        cfg.bind = addr;
        let err = Emulator::start(cfg).unwrap_err();
        assert!(matches!(err, EmulatorError::NotLoopback(a) if a == addr), "{err}");
        assert!(err.to_string().contains("loopback addresses only"));
    }
    let emu = emulator();
    let a = emu.addrs().dashboard;
    let open: Vec<DashboardClient> =
        (0..MAX_CONNECTIONS).map(|_| DashboardClient::connect(a, Duration::from_secs(1)).unwrap()).collect();
    // One more is closed at once: no banner.
    assert!(DashboardClient::connect(a, Duration::from_secs(1)).is_err());
    drop(open);
    std::thread::sleep(Duration::from_millis(100));
    DashboardClient::connect(a, Duration::from_secs(1)).unwrap();
    println!(
        "FAULT emulator_bind_and_cap: 0.0.0.0 refused (NotLoopback); connection {} closed",
        MAX_CONNECTIONS + 1
    );
}

#[test]
fn a_program_the_controller_refuses_is_reported_with_its_message() {
    let emu = emulator();
    let h = emu.handle();
    // A number with an exponent, which URScript does not read: the controller's message.
    let bad = "def p():\n  x = 3e-05\nend\n";
    let mut up = robot_ur5e::script::upload(emu.addrs().secondary, bad, Duration::from_secs(1)).unwrap();
    let t0 = Instant::now();
    let err = loop {
        match up.check() {
            Err(e) => break e,
            Ok(()) => {
                assert!(t0.elapsed() < Duration::from_secs(1), "no answer to a bad program");
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    };
    match &err {
        robot_ur5e::script::ScriptError::Rejected { line: 2, message, .. } => {
            assert!(message.contains("3e-05"))
        }
        e => panic!("{e:?}"),
    }
    // Our driver reports the controller's refusal at once, not a silent 2 s timeout.
    h.with_world(|w| w.faults.reject_programs = true);
    let mut env = common::env(&emu, EmulatorFinger::new(h.clone()), FAST);
    let t0 = Instant::now();
    let err = env.reset(Some(4)).unwrap_err();
    let after = t0.elapsed();
    assert!(
        matches!(err, RobotEnvError::Arm(ArmError::Script(robot_ur5e::script::ScriptError::Rejected { .. }))),
        "{err:?}"
    );
    assert!(after < Duration::from_secs(1), "{after:?}");
    println!("FAULT program_refused: {err}; reported after {after:?}");
}
