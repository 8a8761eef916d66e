//! Dry run: the robot environment with `DryRunArm` and `DryRunFinger` logs every command,
//! sends none, and still passes every move through the safety envelope.

#![allow(clippy::disallowed_types, clippy::disallowed_methods)] // sockets and clocks: see clippy.toml

use finger_sim::{FingerEnv, Theta};
use rl_core::Env;
use robot_ur5e::arm::DryRunArm;
use robot_ur5e::env::{FixedScene, RobotEnv, RobotEnvConfig, RobotEnvError};
use robot_ur5e::finger::DryRunFinger;
use robot_ur5e::safety::{SafetyConfig, SafetyEnvelope, SafetyError, Workspace};
use robot_ur5e::track::{ControlScriptConfig, MotionLimits};

fn program() -> ControlScriptConfig {
    ControlScriptConfig {
        origin: [-0.49, -0.53, 0.49, 2.22, 2.22, 0.0],
        axis: [0.0, 1.0, 0.0],
        cell_m: 0.02,
        n_cells: 41,
        limits: MotionLimits::CAUTIOUS,
        register_offset: 24,
        watchdog_hz: 10.0,
        tool: None,
    }
}

fn envelope(max_y: f64) -> SafetyEnvelope {
    SafetyEnvelope::new(SafetyConfig {
        workspace: Workspace { min: [-0.6, -0.6, 0.4], max: [-0.4, max_y, 0.6] },
        max: MotionLimits::CAUTIOUS,
        max_stop_distance_m: 0.01,
        orientation_tolerance_rad: 0.05,
        lateral_tolerance_m: 0.005,
    })
    .unwrap()
}

#[test]
fn a_dry_run_logs_every_command_and_moves_one_cell_at_a_time() {
    let arm = DryRunArm::new(program().origin);
    let mut env = RobotEnv::new(
        arm,
        DryRunFinger::default(),
        FixedScene::default(),
        envelope(0.30),
        RobotEnvConfig::new(program()),
    );
    let obs = env.reset(Some(11)).unwrap();
    let mut sim = FingerEnv::new();
    assert_eq!(sim.reset(Some(11)).unwrap(), obs, "same start as the simulator");
    let mut cart = obs.cart;
    let mut moves = 1; // the move to the start cell
    for a in [2usize, 2, 0, 3, 1, 0] {
        let step = env.step(a).unwrap();
        // A dry run feels nothing: the finger reads 0, so θ is Zero and no bump moves.
        assert_eq!(step.obs.theta, Theta::Zero);
        assert!(!step.terminated);
        assert!(i16::from(step.obs.cart).abs_diff(i16::from(cart)) <= 1);
        moves += usize::from(step.obs.cart != cart);
        cart = step.obs.cart;
    }
    let logged = &env.arm_mut().commands;
    assert_eq!(logged.len(), moves, "{logged:?}");
    assert!(logged.iter().all(|c| c.contains("not sent (dry run)")));
    let finger = &env.finger_mut().commands;
    // One stiffness per step and one at reset: soft 0.2, stiff 4.
    assert_eq!(finger.iter().filter(|c| c.starts_with("set_rdda_stiffness,")).count(), 7);
    assert!(finger.contains(&"set_rdda_stiffness,4.000000,1.000000".to_owned()));
}

#[test]
fn a_dry_run_refuses_a_track_that_leaves_the_box_before_any_move() {
    // The box ends at cell 10 (y = -0.53 + 10 * 0.02 = -0.33): the track's far cells are
    // outside, so no episode starts, whatever its start cell.
    let arm = DryRunArm::new(program().origin);
    let mut env = RobotEnv::new(
        arm,
        DryRunFinger::default(),
        FixedScene::default(),
        envelope(-0.33),
        RobotEnvConfig::new(program()),
    );
    for seed in 0..20 {
        match env.reset(Some(seed)) {
            Err(RobotEnvError::Safety(SafetyError::TrackOutsideWorkspace { cell, position, .. })) => {
                assert!((10..=11).contains(&cell) && position[1] > -0.33, "{cell} {position:?}");
            }
            other => panic!("{other:?}"),
        }
    }
    assert!(env.arm_mut().commands.iter().all(|c| c == "stop"), "{:?}", env.arm_mut().commands);
}

#[test]
fn a_dry_run_still_refuses_targets_outside_the_box() {
    // The envelope itself, below the track check: a target past the box is refused.
    let e = envelope(-0.33);
    let p = program();
    let from = p.origin;
    let state = robot_ur5e::safety::RobotState { robot_mode: 7, safety_mode: 1 };
    assert!(e.approve_move(state, from, &p, 5).is_ok());
    assert!(matches!(e.approve_move(state, from, &p, 12), Err(SafetyError::OutsideWorkspace { .. })));
}
