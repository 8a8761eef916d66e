//! The safety envelope every motion command passes through before it can reach an arm.
//!
//! A real arm runs this code, so the rules are enforced by types as well as by checks: the
//! only way to obtain an [`ApprovedMove`] (what [`crate::arm::Arm`] accepts) is
//! [`SafetyEnvelope::approve`], which refuses unless the robot is RUNNING with safety mode
//! NORMAL, both the TCP's current position and the target lie inside the configured
//! workspace box (the box is convex, so the straight move between them stays inside too), and
//! the speed and acceleration are within the configured limits. The property tests at the bottom drive
//! random action sequences and random configurations through it.

use crate::fields::modes;

/// Speed, acceleration and stop deceleration of TCP moves.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MotionLimits {
    /// TCP speed (m/s).
    pub speed: f64,
    /// TCP acceleration (m/s²).
    pub accel: f64,
    /// Deceleration of a stop (m/s²).
    pub stop_decel: f64,
}

impl MotionLimits {
    /// Conservative values for a first run next to people: 5 cm/s, 0.5 m/s², stop at 2 m/s².
    pub const CAUTIOUS: MotionLimits = MotionLimits { speed: 0.05, accel: 0.5, stop_decel: 2.0 };
}

/// An axis-aligned box in the base frame that the TCP must never leave.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Workspace {
    /// Lower corner (m).
    pub min: [f64; 3],
    /// Upper corner (m).
    pub max: [f64; 3],
}

impl Workspace {
    /// Whether `p` lies inside (boundary included).
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|i| p[i].is_finite() && self.min[i] <= p[i] && p[i] <= self.max[i])
    }
}

/// The envelope's settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SafetyConfig {
    /// Where the TCP may go.
    pub workspace: Workspace,
    /// The largest speed, acceleration and deceleration a command may use.
    pub max: MotionLimits,
}

/// A command the envelope refused, or a state in which no command may be sent.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SafetyError {
    /// The robot is not in RUNNING mode.
    #[error("refusing to move: robot mode is {name} ({mode}), it must be RUNNING")]
    RobotNotRunning {
        /// `robot_mode`.
        mode: i32,
        /// Its name.
        name: &'static str,
    },
    /// The safety system is not NORMAL (protective stop, safeguard stop, e-stop, ...).
    #[error("refusing to move: safety mode is {name} ({mode}), it must be NORMAL")]
    SafetyNotNormal {
        /// `safety_mode`.
        mode: i32,
        /// Its name.
        name: &'static str,
    },
    /// The target lies outside the workspace box.
    #[error("target {target:?} is outside the workspace box {min:?}..{max:?}")]
    OutsideWorkspace {
        /// The target position.
        target: [f64; 3],
        /// The box's lower corner.
        min: [f64; 3],
        /// The box's upper corner.
        max: [f64; 3],
    },
    /// The TCP is outside the workspace box already: no straight move from there is known
    /// to stay inside, so nothing moves until a person brings the arm back.
    #[error(
        "the TCP at {position:?} is outside the workspace box {min:?}..{max:?}: refusing to move from there"
    )]
    StartOutsideWorkspace {
        /// The TCP position.
        position: [f64; 3],
        /// The box's lower corner.
        min: [f64; 3],
        /// The box's upper corner.
        max: [f64; 3],
    },
    /// A speed, acceleration or deceleration above its limit, not positive, or not finite.
    #[error("{what} {value} is not within (0, {limit}]")]
    LimitExceeded {
        /// Which quantity.
        what: &'static str,
        /// The value asked for.
        value: f64,
        /// The limit.
        limit: f64,
    },
    /// A configuration that cannot be right (an empty box, a non-positive limit).
    #[error("invalid safety configuration: {0}")]
    BadConfig(String),
}

/// The state fields the envelope looks at, read from the controller just before a command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotState {
    /// `robot_mode`.
    pub robot_mode: i32,
    /// `safety_mode`.
    pub safety_mode: i32,
}

/// A move that passed the envelope. It can only be built by [`SafetyEnvelope::approve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApprovedMove {
    cell: i32,
    target: [f64; 3],
    limits: MotionLimits,
}

impl ApprovedMove {
    /// The target cell.
    pub fn cell(&self) -> i32 {
        self.cell
    }

    /// The target TCP position.
    pub fn target(&self) -> [f64; 3] {
        self.target
    }

    /// The speed and accelerations the move will use.
    pub fn limits(&self) -> MotionLimits {
        self.limits
    }
}

/// The envelope.
#[derive(Clone, Debug, PartialEq)]
pub struct SafetyEnvelope {
    cfg: SafetyConfig,
}

impl SafetyEnvelope {
    /// Checks the configuration itself.
    pub fn new(cfg: SafetyConfig) -> Result<SafetyEnvelope, SafetyError> {
        let w = cfg.workspace;
        if !(0..3).all(|i| w.min[i].is_finite() && w.max[i].is_finite() && w.min[i] < w.max[i]) {
            return Err(SafetyError::BadConfig(format!("workspace box {:?}..{:?} is empty", w.min, w.max)));
        }
        let m = cfg.max;
        for (what, v) in [("speed", m.speed), ("accel", m.accel), ("stop_decel", m.stop_decel)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SafetyError::BadConfig(format!("maximum {what} {v} must be positive")));
            }
        }
        Ok(SafetyEnvelope { cfg })
    }

    /// The configuration.
    pub fn config(&self) -> &SafetyConfig {
        &self.cfg
    }

    /// Refuses unless the robot is RUNNING and the safety mode NORMAL.
    pub fn check_state(&self, state: RobotState) -> Result<(), SafetyError> {
        Self::check_state_only(state)
    }

    /// [`SafetyEnvelope::check_state`] without an envelope: what the driver checks before it
    /// uploads its program.
    pub fn check_state_only(state: RobotState) -> Result<(), SafetyError> {
        if state.robot_mode != modes::ROBOT_RUNNING {
            return Err(SafetyError::RobotNotRunning {
                mode: state.robot_mode,
                name: modes::robot_mode_name(state.robot_mode),
            });
        }
        if state.safety_mode != modes::SAFETY_NORMAL {
            return Err(SafetyError::SafetyNotNormal {
                mode: state.safety_mode,
                name: modes::safety_mode_name(state.safety_mode),
            });
        }
        Ok(())
    }

    /// Refuses limits above the configured maxima (or not positive).
    pub fn check_limits(&self, l: &MotionLimits) -> Result<(), SafetyError> {
        let m = self.cfg.max;
        for (what, value, limit) in [
            ("speed", l.speed, m.speed),
            ("accel", l.accel, m.accel),
            ("stop_decel", l.stop_decel, m.stop_decel),
        ] {
            if !(value.is_finite() && value > 0.0 && value <= limit) {
                return Err(SafetyError::LimitExceeded { what, value, limit });
            }
        }
        Ok(())
    }

    /// Refuses a position outside the workspace box.
    pub fn check_target(&self, target: [f64; 3]) -> Result<(), SafetyError> {
        let w = self.cfg.workspace;
        if w.contains(target) {
            Ok(())
        } else {
            Err(SafetyError::OutsideWorkspace { target, min: w.min, max: w.max })
        }
    }

    /// Approves a straight move from the TCP position `from` to `cell` at `target` with
    /// `limits`, in robot state `state`.
    pub fn approve(
        &self,
        state: RobotState,
        from: [f64; 3],
        cell: i32,
        target: [f64; 3],
        limits: MotionLimits,
    ) -> Result<ApprovedMove, SafetyError> {
        self.check_state(state)?;
        self.check_limits(&limits)?;
        let w = self.cfg.workspace;
        if !w.contains(from) {
            return Err(SafetyError::StartOutsideWorkspace { position: from, min: w.min, max: w.max });
        }
        self.check_target(target)?;
        Ok(ApprovedMove { cell, target, limits })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const OK: RobotState = RobotState { robot_mode: modes::ROBOT_RUNNING, safety_mode: modes::SAFETY_NORMAL };

    fn envelope() -> SafetyEnvelope {
        SafetyEnvelope::new(SafetyConfig {
            workspace: Workspace { min: [-0.6, -0.5, 0.0], max: [-0.3, 0.5, 0.5] },
            max: MotionLimits { speed: 0.1, accel: 1.0, stop_decel: 4.0 },
        })
        .unwrap()
    }

    #[test]
    fn refuses_unless_running_and_normal() {
        let e = envelope();
        let l = MotionLimits { speed: 0.05, accel: 0.5, stop_decel: 2.0 };
        let t = [-0.4, 0.0, 0.2];
        assert!(e.approve(OK, t, 0, t, l).is_ok());
        for (rm, sm) in
            [(modes::ROBOT_IDLE, 1), (modes::ROBOT_POWER_OFF, 1), (7, modes::SAFETY_PROTECTIVE_STOP), (7, 7)]
        {
            let err = e.approve(RobotState { robot_mode: rm, safety_mode: sm }, t, 0, t, l).unwrap_err();
            assert!(matches!(err, SafetyError::RobotNotRunning { .. } | SafetyError::SafetyNotNormal { .. }));
        }
        let err = e.approve(RobotState { robot_mode: 7, safety_mode: 3 }, t, 0, t, l).unwrap_err();
        assert_eq!(
            err.to_string(),
            "refusing to move: safety mode is PROTECTIVE_STOP (3), it must be NORMAL"
        );
    }

    #[test]
    fn refuses_bad_configs_and_limits() {
        let bad = SafetyConfig {
            workspace: Workspace { min: [0.0; 3], max: [0.0, 1.0, 1.0] },
            max: MotionLimits::CAUTIOUS,
        };
        assert!(SafetyEnvelope::new(bad).is_err());
        let e = envelope();
        for l in [
            MotionLimits { speed: 0.2, accel: 0.5, stop_decel: 2.0 },
            MotionLimits { speed: f64::NAN, accel: 0.5, stop_decel: 2.0 },
            MotionLimits { speed: 0.05, accel: 0.0, stop_decel: 2.0 },
            MotionLimits { speed: 0.05, accel: 0.5, stop_decel: 9.0 },
        ] {
            assert!(matches!(
                e.approve(OK, [-0.4, 0.0, 0.2], 0, [-0.4, 0.0, 0.2], l),
                Err(SafetyError::LimitExceeded { .. })
            ));
        }
        assert!(matches!(
            e.approve(OK, [-0.4, 0.0, 0.2], 0, [-0.4, f64::INFINITY, 0.2], MotionLimits::CAUTIOUS),
            Err(SafetyError::OutsideWorkspace { .. })
        ));
    }

    proptest! {
        /// Random walks of left/right actions from random cells, with random boxes and
        /// limits: every approved move lies in the box and within the limits, and every move
        /// outside them is refused.
        #[test]
        fn approved_moves_never_leave_the_box_or_the_limits(
            start in 0i32..41,
            actions in proptest::collection::vec(0usize..4, 1..200),
            lo in -0.5f64..0.0, width in 0.05f64..1.0,
            speed in 0.001f64..0.5, accel in 0.01f64..5.0,
            max_speed in 0.01f64..0.3, max_accel in 0.1f64..3.0,
        ) {
            let e = SafetyEnvelope::new(SafetyConfig {
                workspace: Workspace { min: [-1.0, lo, 0.0], max: [1.0, lo + width, 1.0] },
                max: MotionLimits { speed: max_speed, accel: max_accel, stop_decel: 4.0 },
            }).unwrap();
            let limits = MotionLimits { speed, accel, stop_decel: 2.0 };
            let origin = [-0.4, -0.4, 0.2];
            let cell_m = 0.02;
            let mut cell = start;
            // The arm is where the last approved move put it.
            let mut at = [origin[0], origin[1] + f64::from(cell) * cell_m, origin[2]];
            let w = e.config().workspace;
            for a in actions {
                // Actions 0, 1 go left, 2, 3 right; the walk may run off both ends on purpose.
                let next = cell + if a < 2 { -1 } else { 1 };
                let target = [origin[0], origin[1] + f64::from(next) * cell_m, origin[2]];
                match e.approve(OK, at, next, target, limits) {
                    Ok(m) => {
                        // Every point of the straight move is inside the box.
                        for k in 0..=10 {
                            let s = f64::from(k) / 10.0;
                            let p: [f64; 3] = std::array::from_fn(|i| at[i] + s * (m.target()[i] - at[i]));
                            prop_assert!(w.contains(p), "{p:?}");
                        }
                        prop_assert!(m.limits().speed <= max_speed && m.limits().accel <= max_accel);
                        at = m.target();
                        cell = next;
                    }
                    Err(_) => {
                        prop_assert!(
                            !w.contains(target) || !w.contains(at) || speed > max_speed || accel > max_accel
                        );
                    }
                }
            }
        }
    }
}
