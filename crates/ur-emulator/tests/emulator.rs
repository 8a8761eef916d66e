//! The driver against the emulator on loopback: RTDE handshake and streaming, refusals by
//! field name, input ownership, inputs without START, the Dashboard, the finger bridge, and
//! the robot environment playing the same episodes as `finger-sim`.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use common::{FAST, Scripted, emulator};
use finger_sim::{FingerEnv, FingerObs};
use rl_core::Env;
use robot_ur5e::client::{ClientConfig, ClientError, RtdeClient, exchange};
use robot_ur5e::codec::{self, Context, ControllerVersion, Package, ProtocolVersion, TypeAnswer, Value};
use robot_ur5e::dashboard::DashboardClient;
use robot_ur5e::finger::{Finger, UdpFinger};
use robot_ur5e::kinematics::fk;
use robot_ur5e::session::{SessionConfig, SessionError};
use ur_emulator::{Emulator, EmulatorConfig, EmulatorFinger};

const RECEIVE: [&str; 5] = ["timestamp", "actual_q", "actual_TCP_pose", "robot_mode", "safety_mode"];

#[test]
fn streams_consistent_samples_at_the_requested_rate() {
    let emu = emulator();
    for hz in [500.0, 125.0] {
        let mut c =
            RtdeClient::connect(emu.addrs().rtde, ClientConfig::new(SessionConfig::new(&RECEIVE, Some(hz))))
                .unwrap();
        assert_eq!(
            c.session().controller(),
            Some(ControllerVersion { major: 5, minor: 11, bugfix: 0, build: 0 })
        );
        let mut last = 0.0;
        let mut skipped = c.stats().skipped;
        for _ in 0..20 {
            let s = c.recv_latest().unwrap();
            let t = s.f64("timestamp").unwrap();
            assert!(t > 40.0 && t > last, "timestamp {t} after {last}");
            assert_eq!(s.i64("robot_mode"), Some(7));
            assert_eq!(s.i64("safety_mode"), Some(1));
            // The pose is the forward kinematics of the joints.
            let q = s.vector6d("actual_q").unwrap();
            let pose = s.vector6d("actual_TCP_pose").unwrap();
            let f = fk(&q).to_pose();
            assert!((0..6).all(|i| (f[i] - pose[i]).abs() < 1e-9), "{f:?} vs {pose:?}");
            // Samples are taken by the control cycle on the requested grid: exactly one period
            // apart in controller time, whatever the load on this machine (plus one period
            // for each sample the client superseded because this thread was late to read).
            let now_skipped = c.stats().skipped;
            if last > 0.0 {
                let dt = t - last;
                let periods = 1 + now_skipped - skipped;
                assert!((dt - periods as f64 / hz).abs() < 1e-9, "dt {dt} at {hz} Hz, {periods} periods");
            }
            skipped = now_skipped;
            last = t;
        }
        c.close();
    }
}

#[test]
fn not_found_and_frequency_refusals_name_the_problem() {
    let emu = emulator();
    let err = RtdeClient::connect(
        emu.addrs().rtde,
        ClientConfig::new(SessionConfig::new(&["timestamp", "no_such_field", "actual_q"], Some(10.0))),
    )
    .unwrap_err();
    match err {
        ClientError::Session(SessionError::OutputsNotFound { fields }) => {
            assert_eq!(fields, vec!["no_such_field"])
        }
        e => panic!("{e}"),
    }
    let err = RtdeClient::connect(
        emu.addrs().rtde,
        ClientConfig::new(SessionConfig::new(&["timestamp"], Some(1000.0))),
    )
    .unwrap_err();
    assert!(matches!(err, ClientError::Session(SessionError::FrequencyTooHigh { .. })), "{err}");
    // By hand: the emulator itself refuses 1000 Hz (recipe id 0) and then START.
    let mut s = TcpStream::connect(emu.addrs().rtde).unwrap();
    let ctx = Context::server(ProtocolVersion::V2);
    exchange(&mut s, &Package::RequestProtocolVersion { version: 2 }, ctx).unwrap();
    let r = exchange(
        &mut s,
        &Package::SetupOutputs { frequency_hz: Some(1000.0), names: vec!["timestamp".into()] },
        ctx,
    )
    .unwrap();
    assert!(matches!(r, Package::SetupOutputsReply { recipe_id: Some(0), .. }), "{r:?}");
    assert_eq!(exchange(&mut s, &Package::Start, ctx).unwrap(), Package::StartReply { accepted: false });
}

#[test]
fn cb3_controllers_stream_at_most_125_hz() {
    let mut cfg = EmulatorConfig::ephemeral();
    cfg.controller = ControllerVersion { major: 3, minor: 15, bugfix: 7, build: 0 };
    let emu = Emulator::start(cfg).unwrap();
    let err = RtdeClient::connect(
        emu.addrs().rtde,
        ClientConfig::new(SessionConfig::new(&["timestamp"], Some(500.0))),
    )
    .unwrap_err();
    assert!(
        matches!(err, ClientError::Session(SessionError::FrequencyTooHigh { max_hz: 125.0, .. })),
        "{err}"
    );
    let mut c =
        RtdeClient::connect(emu.addrs().rtde, ClientConfig::new(SessionConfig::new(&["timestamp"], None)))
            .unwrap();
    c.recv_latest().unwrap();
    // Dashboard commands of later software are unknown to a 3.15 controller.
    let mut d = DashboardClient::connect(emu.addrs().dashboard, Duration::from_secs(1)).unwrap();
    assert_eq!(d.command("is in remote control").unwrap(), "could not understand: 'is in remote control'");
    assert_eq!(d.command("get serial number").unwrap(), "20205500000");
}

#[test]
fn inputs_are_owned_per_connection_until_it_closes() {
    let emu = emulator();
    let cfg = |fields: &[&str]| {
        ClientConfig::new(SessionConfig::new(&["timestamp"], Some(125.0)).with_inputs(fields))
    };
    let mut a =
        RtdeClient::connect(emu.addrs().rtde, cfg(&["input_int_register_30", "input_double_register_30"]))
            .unwrap();
    // A second client may take other registers, not these.
    let mut b = RtdeClient::connect(emu.addrs().rtde, cfg(&["input_int_register_31"])).unwrap();
    let err =
        RtdeClient::connect(emu.addrs().rtde, cfg(&["input_int_register_32", "input_double_register_30"]))
            .unwrap_err();
    match err {
        ClientError::Session(SessionError::InputsInUse { recipe: 0, fields }) => {
            assert_eq!(fields, vec!["input_double_register_30"]);
        }
        e => panic!("{e}"),
    }
    a.send_input(0, &[Value::Int32(42), Value::Double(2.5)]).unwrap();
    b.send_input(0, &[Value::Int32(7)]).unwrap();
    // The inputs read back as outputs once applied.
    let mut r = RtdeClient::connect(
        emu.addrs().rtde,
        ClientConfig::new(SessionConfig::new(
            &["input_int_register_30", "input_double_register_30", "input_int_register_31"],
            Some(500.0),
        )),
    )
    .unwrap();
    let mut seen = (0, 0.0, 0);
    for _ in 0..50 {
        let s = r.recv_latest().unwrap();
        seen = (
            s.i64("input_int_register_30").unwrap(),
            s.f64("input_double_register_30").unwrap(),
            s.i64("input_int_register_31").unwrap(),
        );
        if seen == (42, 2.5, 7) {
            break;
        }
    }
    assert_eq!(seen, (42, 2.5, 7));
    a.close();
    // Ownership is released with the connection.
    let deadline = std::time::Instant::now() + Duration::from_secs(2);
    loop {
        match RtdeClient::connect(emu.addrs().rtde, cfg(&["input_double_register_30"])) {
            Ok(_) => break,
            Err(e) if std::time::Instant::now() < deadline => {
                assert!(matches!(e, ClientError::Session(SessionError::InputsInUse { .. })), "{e}");
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => panic!("never released: {e}"),
        }
    }
}

#[test]
fn inputs_apply_without_start_and_ids_count_from_one() {
    // As ur_rtde's RTDEIOInterface: V, input recipes, data, never START.
    let emu = emulator();
    let mut s = TcpStream::connect(emu.addrs().rtde).unwrap();
    let ctx = Context::server(ProtocolVersion::V2);
    assert_eq!(
        exchange(&mut s, &Package::RequestProtocolVersion { version: 2 }, ctx).unwrap(),
        Package::ProtocolVersionReply { accepted: true }
    );
    for (id, names) in [
        (1u8, "input_int_register_23"),
        (2, "input_int_register_23,standard_digital_output_mask,standard_digital_output"),
    ] {
        let r = exchange(
            &mut s,
            &Package::SetupInputs { names: names.split(',').map(String::from).collect() },
            ctx,
        )
        .unwrap();
        let Package::SetupInputsReply { recipe_id, types } = r else { panic!() };
        assert_eq!(recipe_id, id);
        assert!(types.iter().all(|t| matches!(t, TypeAnswer::Type(_))));
    }
    // A refused recipe still takes its number; the next one gets 4.
    let r = exchange(&mut s, &Package::SetupInputs { names: vec!["bogus".into()] }, ctx).unwrap();
    assert_eq!(r, Package::SetupInputsReply { recipe_id: 0, types: vec![TypeAnswer::NotFound] });
    let r =
        exchange(&mut s, &Package::SetupInputs { names: vec!["input_int_register_22".into()] }, ctx).unwrap();
    assert!(matches!(r, Package::SetupInputsReply { recipe_id: 4, .. }));
    // setInputIntRegister-style write through recipe 1, no START.
    let mut out = Vec::new();
    codec::encode(&Package::Data { recipe_id: Some(1), payload: 1234i32.to_be_bytes().to_vec() }, &mut out)
        .unwrap();
    s.write_all(&out).unwrap();
    let h = emu.handle();
    let deadline = std::time::Instant::now() + Duration::from_secs(2);
    while h.with_world(|w| w.input_int(23)) != 1234 {
        assert!(std::time::Instant::now() < deadline, "input never applied");
        std::thread::sleep(Duration::from_millis(5));
    }
    // Garbage closes the connection after a text message.
    s.write_all(&[0, 1, b'Z']).unwrap();
    let mut rest = Vec::new();
    s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    let _ = s.read_to_end(&mut rest);
    let (m, _) = codec::decode(&rest, ctx).unwrap().unwrap();
    assert!(matches!(m, Package::TextMessage(_)), "{m:?}");
}

#[test]
fn dashboard_commands_and_modes() {
    let emu = emulator();
    let mut d = DashboardClient::connect(emu.addrs().dashboard, Duration::from_secs(1)).unwrap();
    assert_eq!(d.banner(), "Connected: Universal Robots Dashboard Server");
    assert_eq!(d.robot_mode().unwrap(), 7);
    assert_eq!(d.safety_status().unwrap(), 1);
    assert_eq!(d.polyscope_version().unwrap(), [5, 11, 0, 0]);
    assert!(d.is_in_remote_control().unwrap());
    assert!(d.stop().is_err(), "nothing runs, so `stop` fails");
    d.power_off().unwrap();
    assert_eq!(d.robot_mode().unwrap(), 3);
    d.power_on().unwrap();
    assert_eq!(d.robot_mode().unwrap(), 5);
    d.brake_release().unwrap();
    assert_eq!(d.robot_mode().unwrap(), 7);
    assert_eq!(d.command("frobnicate").unwrap(), "could not understand: 'frobnicate'");
    d.load("/programs/push.urp").unwrap();
    assert_eq!(d.command("get loaded program").unwrap(), "Loaded program: /programs/push.urp");
    d.play().unwrap();
    assert_eq!(d.command("programState").unwrap(), "PLAYING /programs/push.urp");
    d.stop().unwrap();
    assert_eq!(d.command("running").unwrap(), "Program running: false");
    emu.handle().protective_stop();
    assert_eq!(d.safety_status().unwrap(), 3);
    d.unlock_protective_stop().unwrap();
    assert_eq!(d.safety_status().unwrap(), 1);
    assert!(d.command("two\nlines").is_err());
}

#[test]
fn the_finger_bridge_answers_over_udp() {
    let emu = emulator();
    let mut f = UdpFinger::connect(emu.addrs().finger).unwrap();
    f.home().unwrap();
    f.set_stiffness(4.0).unwrap();
    assert_eq!(emu.handle().scene().stiffness, [4.0, 1.0]);
    f.zero().unwrap();
    assert_eq!(f.read_angle().unwrap(), 0.0);
    assert!(matches!(f.request("bogus").unwrap().as_str(), "None"));
}

fn scripted_episode<E: Env<Obs = FingerObs>>(env: &mut E, seed: u64) -> Vec<(FingerObs, f32, bool, bool)>
where
    E::Error: std::fmt::Debug,
{
    let obs = env.reset(Some(seed)).unwrap();
    let mut policy = Scripted::default();
    let mut trace = vec![(obs, 0.0, false, false)];
    let mut obs = obs;
    loop {
        let a = policy.act(obs);
        let step = env.step(a.index()).unwrap();
        trace.push((step.obs, step.reward, step.terminated, step.truncated));
        obs = step.obs;
        if step.done() {
            return trace;
        }
    }
}

#[test]
fn scripted_episodes_match_the_simulator_step_for_step() {
    let emu = emulator();
    // The authors' finger bridge over UDP, as in the lab.
    let finger = UdpFinger::connect(emu.addrs().finger).unwrap();
    let mut robot = common::env(&emu, finger, FAST);
    let n = if std::env::var_os("RUN_SLOW_TESTS").is_some() { 10 } else { 2 };
    for seed in 0..n {
        let on_robot = scripted_episode(&mut robot, seed);
        let in_sim = scripted_episode(&mut FingerEnv::new(), seed);
        assert_eq!(on_robot, in_sim, "seed {seed}");
        let (_, reward, terminated, _) = *on_robot.last().unwrap();
        assert!(terminated && reward == 1.0, "the scripted policy always succeeds (seed {seed})");
        // The emulator saw exactly one push: the right bump, one cell right.
        let pushes = emu.handle().with_world(|w| w.pushes().to_vec());
        assert_eq!(pushes.len(), 1, "{pushes:?}");
        assert_eq!(pushes[0].after.right, pushes[0].before.right + 1);
    }
    let t = robot.last_transition().unwrap();
    assert!(t.terminated && t.action == finger_sim::Action::RightHard);
}

#[test]
fn the_robot_env_conforms_to_the_env_contract() {
    let emu = emulator();
    let mut robot = common::env(&emu, EmulatorFinger::new(emu.handle()), FAST);
    rl_core::check_env(&mut robot, 1).unwrap();
}

#[test]
fn the_rtde_client_reconnects_and_rebuilds_its_recipes() {
    let emu = emulator();
    let cfg =
        ClientConfig::new(SessionConfig::new(&RECEIVE, Some(500.0)).with_inputs(&["input_int_register_40"]));
    let mut c = RtdeClient::connect(emu.addrs().rtde, cfg).unwrap();
    c.recv_latest().unwrap();
    emu.handle().drop_connections();
    let err = loop {
        match c.recv_latest() {
            Ok(_) => continue,
            Err(e) => break e,
        }
    };
    assert!(err.is_connection_lost(), "{err}");
    c.reconnect().unwrap();
    assert_eq!(c.stats().reconnects, 1);
    c.send_input(0, &[Value::Int32(5)]).unwrap();
    assert_eq!(c.recv_latest().unwrap().i64("robot_mode"), Some(7));
}

#[test]
fn pause_stops_the_stream_and_start_resumes_it() {
    let emu = emulator();
    let mut c = RtdeClient::connect(
        emu.addrs().rtde,
        ClientConfig::new(SessionConfig::new(&["timestamp"], Some(500.0))),
    )
    .unwrap();
    let t0 = c.recv_latest().unwrap().f64("timestamp").unwrap();
    c.pause().unwrap();
    // Paused: nothing arrives within the read timeout.
    std::thread::sleep(Duration::from_millis(50));
    assert!(matches!(c.recv_latest(), Err(ClientError::Timeout { .. })));
    c.resume().unwrap();
    let t1 = c.recv_latest().unwrap().f64("timestamp").unwrap();
    assert!(t1 > t0 + 0.1, "{t0} -> {t1}");
}
