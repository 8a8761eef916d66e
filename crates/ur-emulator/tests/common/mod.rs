//! Shared set-up of the emulator tests: an emulator on ephemeral loopback ports, a robot
//! environment wired to it, and the scripted policy whose outcome is known.

#![allow(dead_code)]

use std::time::Duration;

use finger_sim::{Action, FingerObs, Theta};
use robot_ur5e::arm::{UrArm, UrArmConfig};
use robot_ur5e::env::{RobotEnv, RobotEnvConfig};
use robot_ur5e::finger::Finger;
use robot_ur5e::safety::SafetyEnvelope;
use robot_ur5e::track::{ControlScriptConfig, MotionLimits};
use ur_emulator::{Emulator, EmulatorConfig, EmulatorHandle, cell_safety};

/// An emulator on 127.0.0.1 with every port picked by the OS, unlocking allowed at once.
pub fn emulator() -> Emulator {
    let mut cfg = EmulatorConfig::ephemeral();
    cfg.world.unlock_delay_s = 0.0;
    Emulator::start(cfg).expect("emulator starts")
}

/// The control program for the emulator's track, with the given motion limits.
pub fn program(emu: &Emulator, limits: MotionLimits) -> ControlScriptConfig {
    let track = emu.handle().with_world(|w| w.config().track);
    let home = emu.handle().tcp_pose();
    ControlScriptConfig {
        origin: [track.origin[0], track.origin[1], track.origin[2], home[3], home[4], home[5]],
        axis: track.axis,
        cell_m: track.cell_m,
        n_cells: 41,
        limits,
        register_offset: 24,
        watchdog_hz: 10.0,
        tool: None,
    }
}

/// Fast moves: a 2 cm cell in about 40 ms.
pub const FAST: MotionLimits = MotionLimits { speed: 1.0, accel: 50.0, stop_decel: 50.0 };

/// The emulated cell's safety file (a box 5 cm around the emulator's track), with maxima
/// `max`.
pub fn envelope(emu: &Emulator, max: MotionLimits) -> SafetyEnvelope {
    let mut cfg = cell_safety(&emu.handle().with_world(|w| w.config().clone()));
    cfg.max = max;
    SafetyEnvelope::new(cfg).unwrap()
}

/// The arm driver for the emulator.
pub fn arm(emu: &Emulator, p: &ControlScriptConfig) -> UrArm {
    let a = emu.addrs();
    UrArm::connect(UrArmConfig {
        rtde: a.rtde,
        script: a.secondary,
        dashboard: Some(a.dashboard),
        program: p.clone(),
        frequency_hz: 500.0,
        move_timeout: Duration::from_secs(20),
        start_timeout: Duration::from_secs(2),
    })
    .expect("arm connects")
}

/// A robot environment on the emulator with finger `finger` and limits `limits`.
pub fn env<F: Finger>(emu: &Emulator, finger: F, limits: MotionLimits) -> RobotEnv<UrArm, F, EmulatorHandle> {
    let p = program(emu, limits);
    let envelope = envelope(emu, limits);
    RobotEnv::new(arm(emu, &p), finger, emu.handle(), envelope, RobotEnvConfig::new(p))
}

/// Soft sweep left to the wall, soft right, stiff right on the second bump met: it pushes
/// the right bump right from every start state, so it always succeeds.
#[derive(Debug, Default)]
pub struct Scripted {
    at_wall: bool,
    met: u32,
}

impl Scripted {
    /// The next action after observing `obs` (the last action is implied by the phase).
    pub fn act(&mut self, obs: FingerObs) -> Action {
        if !self.at_wall {
            if obs.cart == 0 {
                self.at_wall = true;
            } else {
                return Action::LeftSoft;
            }
        }
        if obs.theta == Theta::Neg {
            self.met += 1;
            if self.met == 2 {
                return Action::RightHard;
            }
        }
        Action::RightSoft
    }
}

/// A seed whose start cell is 21, next to cell 20 where the emulator's arm starts, so that
/// the reset of a slow environment is one cell (with the left bump beyond cell 23).
pub fn seed_next_to_home() -> u64 {
    let mut sim = finger_sim::FingerEnv::new();
    (0..10_000u64)
        .find(|&s| {
            rl_core::Env::reset(&mut sim, Some(s)).unwrap();
            let st = sim.state();
            st.cart == 21 && st.bumps.left > 23
        })
        .unwrap()
}
