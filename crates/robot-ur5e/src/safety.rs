//! The safety envelope every motion command passes through before it can reach an arm.
//!
//! A real arm runs this code, so the rules are enforced by types as well as by checks: the
//! only way to obtain an [`ApprovedMove`] (what [`crate::arm::Arm`] accepts) is
//! [`SafetyEnvelope::approve`], which refuses unless the robot is RUNNING with safety mode
//! NORMAL, the TCP's current position and the target lie inside the configured workspace box
//! (the box is convex, so the straight move between them stays inside too), the tool
//! orientation is the track's within a tolerance, and the speed, acceleration and stopping
//! distance are within the configured limits.
//!
//! The envelope's settings ([`SafetyConfig`]) are the cell's, written once by the operator in
//! a safety file of their own; they are never derived from the track or the program they
//! police. [`SafetyEnvelope::check_program`] checks a track and its limits against them
//! before anything moves. The property tests at the bottom drive random action sequences and
//! random configurations through the envelope.

use crate::fields::modes;
use crate::kinematics::Frame;
use crate::track::{ControlScriptConfig, MotionLimits, TrackError};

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

/// The envelope's settings: the cell's safety file, written by the operator for the cell and
/// independent of the track file (unknown fields are refused, so a typo is not a default).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Where the TCP may go.
    pub workspace: Workspace,
    /// The largest speed, acceleration and deceleration a command may use.
    pub max: MotionLimits,
    /// The longest stop from the program's speed at its stop deceleration (m):
    /// `speed² / (2 · stop_decel)` must not exceed it. At most [`MAX_STOP_DISTANCE_M`].
    pub max_stop_distance_m: f64,
    /// How far the tool orientation may be from the track's before a move (rad), at most
    /// [`MAX_ORIENTATION_TOLERANCE_RAD`].
    pub orientation_tolerance_rad: f64,
    /// How far the TCP may be from the track's line, sideways, in any observation (m), at
    /// most [`MAX_LATERAL_TOLERANCE_M`].
    pub lateral_tolerance_m: f64,
}

/// The largest `max_stop_distance_m` a safety file may give.
pub const MAX_STOP_DISTANCE_M: f64 = 0.05;
/// The largest `orientation_tolerance_rad` a safety file may give (about 6°).
pub const MAX_ORIENTATION_TOLERANCE_RAD: f64 = 0.1;
/// The largest `lateral_tolerance_m` a safety file may give.
pub const MAX_LATERAL_TOLERANCE_M: f64 = 0.02;

impl SafetyConfig {
    /// Reads a safety file (JSON).
    pub fn from_json(text: &str) -> Result<SafetyConfig, SafetyError> {
        serde_json::from_str(text).map_err(|e| SafetyError::BadFile(e.to_string()))
    }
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
    /// A field of the safety file outside its bounds.
    #[error("safety file: `{field}` = {value} is not {bound}")]
    BadField {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        bound: &'static str,
    },
    /// The safety file is not JSON of the expected shape.
    #[error("safety file: {0}")]
    BadFile(String),
    /// The track file is malformed.
    #[error(transparent)]
    Track(#[from] TrackError),
    /// A cell of the track lies outside the workspace box of the safety file.
    #[error("track cell {cell} at {position:?} is outside the safety file's workspace box {min:?}..{max:?}")]
    TrackOutsideWorkspace {
        /// The cell.
        cell: i32,
        /// Its TCP position.
        position: [f64; 3],
        /// The box's lower corner.
        min: [f64; 3],
        /// The box's upper corner.
        max: [f64; 3],
    },
    /// Stopping from the program's speed at its stop deceleration takes too long a way.
    #[error(
        "stopping from {speed} m/s at {stop_decel} m/s² takes {distance_m:.4} m, more than the safety file's {limit_m} m"
    )]
    StopTooLong {
        /// The speed.
        speed: f64,
        /// The stop deceleration.
        stop_decel: f64,
        /// `speed² / (2 · stop_decel)`.
        distance_m: f64,
        /// `max_stop_distance_m`.
        limit_m: f64,
    },
    /// The tool is not held as the track wants it: a straight move would swing the wrist.
    #[error(
        "the tool orientation is {angle_rad:.4} rad from the track's (tolerance {tolerance_rad} rad): bring the arm to the track's orientation by hand"
    )]
    OrientationMismatch {
        /// The angle between the two orientations.
        angle_rad: f64,
        /// The tolerance.
        tolerance_rad: f64,
    },
    /// The TCP is off the track's line sideways.
    #[error("the TCP is {distance_m:.4} m sideways from the track's line (tolerance {tolerance_m} m)")]
    OffTrack {
        /// The distance from the line.
        distance_m: f64,
        /// The tolerance.
        tolerance_m: f64,
    },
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
        for (field, v) in [("max.speed", m.speed), ("max.accel", m.accel), ("max.stop_decel", m.stop_decel)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SafetyError::BadField { field, value: v, bound: "a positive number" });
            }
        }
        for (field, v, limit, bound) in [
            ("max_stop_distance_m", cfg.max_stop_distance_m, MAX_STOP_DISTANCE_M, "within (0, 0.05] m"),
            (
                "orientation_tolerance_rad",
                cfg.orientation_tolerance_rad,
                MAX_ORIENTATION_TOLERANCE_RAD,
                "within (0, 0.1] rad",
            ),
            ("lateral_tolerance_m", cfg.lateral_tolerance_m, MAX_LATERAL_TOLERANCE_M, "within (0, 0.02] m"),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= limit) {
                return Err(SafetyError::BadField { field, value: v, bound });
            }
        }
        Ok(SafetyEnvelope { cfg })
    }

    /// Checks a track and its motion limits against the safety file before anything moves:
    /// the track's own field bounds ([`ControlScriptConfig::validate`]), every cell inside
    /// the workspace box, the limits at or below the maxima, and the stopping distance.
    pub fn check_program(&self, p: &ControlScriptConfig) -> Result<(), SafetyError> {
        p.validate()?;
        let w = self.cfg.workspace;
        for cell in 0..p.n_cells {
            let position = p.cell_position(cell);
            if !w.contains(position) {
                return Err(SafetyError::TrackOutsideWorkspace { cell, position, min: w.min, max: w.max });
            }
        }
        self.check_limits(&p.limits)
    }

    /// Refuses a tool orientation (the rotation vector of `pose`) further than the tolerance
    /// from `expected` (a rotation vector).
    pub fn check_orientation(&self, pose: [f64; 6], expected: [f64; 3]) -> Result<(), SafetyError> {
        let want = Frame::from_pose([0.0, 0.0, 0.0, expected[0], expected[1], expected[2]]);
        let e = Frame::from_pose(pose).error_to(&want);
        let angle_rad = (e[3] * e[3] + e[4] * e[4] + e[5] * e[5]).sqrt();
        let tolerance_rad = self.cfg.orientation_tolerance_rad;
        if angle_rad.is_finite() && angle_rad <= tolerance_rad {
            Ok(())
        } else {
            Err(SafetyError::OrientationMismatch { angle_rad, tolerance_rad })
        }
    }

    /// Refuses a TCP position further than the tolerance from the line of track `p`.
    pub fn check_lateral(&self, position: [f64; 3], p: &ControlScriptConfig) -> Result<(), SafetyError> {
        let d: [f64; 3] = std::array::from_fn(|i| position[i] - p.origin[i]);
        let along: f64 = (0..3).map(|i| d[i] * p.axis[i]).sum();
        let distance_m = (0..3).map(|i| (d[i] - along * p.axis[i]).powi(2)).sum::<f64>().sqrt();
        let tolerance_m = self.cfg.lateral_tolerance_m;
        if distance_m.is_finite() && distance_m <= tolerance_m {
            Ok(())
        } else {
            Err(SafetyError::OffTrack { distance_m, tolerance_m })
        }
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
        let distance_m = l.speed * l.speed / (2.0 * l.stop_decel);
        let limit_m = self.cfg.max_stop_distance_m;
        // NaN (a non-finite limit was refused above, so only from 0/0) is refused too.
        if distance_m.is_nan() || distance_m > limit_m {
            return Err(SafetyError::StopTooLong {
                speed: l.speed,
                stop_decel: l.stop_decel,
                distance_m,
                limit_m,
            });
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
    /// `limits`, in robot state `state`. The orientation is checked apart
    /// ([`SafetyEnvelope::check_orientation`]), by [`SafetyEnvelope::approve_move`].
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

    /// Approves a move of track `p` to `cell` from the TCP pose `from`: the tool must hold the
    /// track's orientation (within the tolerance; the move keeps the track's orientation, so
    /// a tool held otherwise would swing), then as [`SafetyEnvelope::approve`].
    pub fn approve_move(
        &self,
        state: RobotState,
        from: [f64; 6],
        p: &ControlScriptConfig,
        cell: i32,
    ) -> Result<ApprovedMove, SafetyError> {
        self.check_state(state)?;
        self.check_orientation(from, [p.origin[3], p.origin[4], p.origin[5]])?;
        self.approve(state, [from[0], from[1], from[2]], cell, p.cell_position(cell), p.limits)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const OK: RobotState = RobotState { robot_mode: modes::ROBOT_RUNNING, safety_mode: modes::SAFETY_NORMAL };

    fn safety(workspace: Workspace, max: MotionLimits) -> SafetyConfig {
        SafetyConfig {
            workspace,
            max,
            max_stop_distance_m: 0.05,
            orientation_tolerance_rad: 0.05,
            lateral_tolerance_m: 0.005,
        }
    }

    fn envelope() -> SafetyEnvelope {
        SafetyEnvelope::new(safety(
            Workspace { min: [-0.6, -0.5, 0.0], max: [-0.3, 0.5, 0.5] },
            MotionLimits { speed: 0.1, accel: 1.0, stop_decel: 4.0 },
        ))
        .unwrap()
    }

    fn track() -> ControlScriptConfig {
        ControlScriptConfig {
            origin: [-0.45, -0.4, 0.2, 0.0, 3.1, 0.0],
            axis: [0.0, 1.0, 0.0],
            cell_m: 0.02,
            n_cells: 41,
            limits: MotionLimits::CAUTIOUS,
            register_offset: 24,
            watchdog_hz: 10.0,
            tool: None,
        }
    }

    #[test]
    fn the_track_is_checked_against_the_safety_file() {
        let e = envelope();
        assert_eq!(e.check_program(&track()), Ok(()));
        // A wrong origin puts the far end of the track outside the box.
        let mut t = track();
        t.origin[1] = 0.0;
        assert!(matches!(e.check_program(&t), Err(SafetyError::TrackOutsideWorkspace { cell: 26, .. })));
        // A wrong axis (x instead of y) leaves the box too.
        let mut t = track();
        t.axis = [1.0, 0.0, 0.0];
        assert!(matches!(e.check_program(&t), Err(SafetyError::TrackOutsideWorkspace { .. })));
        // The track's own field bounds come first, with the field named.
        let mut t = track();
        t.watchdog_hz = 0.01;
        assert!(matches!(
            e.check_program(&t),
            Err(SafetyError::Track(TrackError::Field { field: "watchdog_hz", .. }))
        ));
        // Limits above the safety file's, and a stop too long.
        let mut t = track();
        t.limits = MotionLimits { speed: 1.0, accel: 50.0, stop_decel: 50.0 };
        assert!(matches!(e.check_program(&t), Err(SafetyError::LimitExceeded { what: "speed", .. })));
        let mut t = track();
        t.limits.stop_decel = 0.001;
        let err = e.check_program(&t).unwrap_err();
        assert!(matches!(err, SafetyError::StopTooLong { .. }), "{err}");
        assert!(err.to_string().contains("takes 1.2500 m"), "{err}");
    }

    #[test]
    fn safety_file_fields_have_bounds_and_unknown_fields_are_refused() {
        let w = Workspace { min: [-0.6, -0.5, 0.0], max: [-0.3, 0.5, 0.5] };
        let field = |c: SafetyConfig| match SafetyEnvelope::new(c) {
            Err(SafetyError::BadField { field, .. }) => field,
            Err(e) => panic!("{e}"),
            Ok(_) => "ok",
        };
        assert_eq!(field(safety(w, MotionLimits::CAUTIOUS)), "ok");
        let mut c = safety(w, MotionLimits::CAUTIOUS);
        c.max_stop_distance_m = 2.0;
        assert_eq!(field(c), "max_stop_distance_m");
        let mut c = safety(w, MotionLimits::CAUTIOUS);
        c.orientation_tolerance_rad = 0.0;
        assert_eq!(field(c), "orientation_tolerance_rad");
        let mut c = safety(w, MotionLimits::CAUTIOUS);
        c.lateral_tolerance_m = f64::NAN;
        assert_eq!(field(c), "lateral_tolerance_m");
        let mut c = safety(w, MotionLimits::CAUTIOUS);
        c.max.stop_decel = -1.0;
        assert_eq!(field(c), "max.stop_decel");
        let json = serde_json::to_string(&safety(w, MotionLimits::CAUTIOUS)).unwrap();
        assert_eq!(SafetyConfig::from_json(&json), Ok(safety(w, MotionLimits::CAUTIOUS)));
        let typo = json.replace("lateral_tolerance_m", "lateral_tolerance");
        assert!(matches!(SafetyConfig::from_json(&typo), Err(SafetyError::BadFile(_))));
        assert!(matches!(SafetyConfig::from_json("{"), Err(SafetyError::BadFile(_))));
    }

    #[test]
    fn orientation_and_sideways_distance_are_checked() {
        let e = envelope();
        let t = track();
        let over = |cell: i32| {
            let p = t.cell_position(cell);
            [p[0], p[1], p[2], t.origin[3], t.origin[4], t.origin[5]]
        };
        assert!(e.approve_move(OK, over(3), &t, 4).is_ok());
        // The wrist turned 0.2 rad about the tool's z axis (by hand, on the pendant).
        let mut turned = over(3);
        let r = crate::kinematics::Frame::from_pose(turned);
        let rz = crate::kinematics::rotvec_to_mat([0.0, 0.0, 0.2]);
        let m: crate::kinematics::Mat3 =
            std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| r.rot[i][k] * rz[k][j]).sum()));
        let v = crate::kinematics::mat_to_rotvec(&m);
        turned[3..].copy_from_slice(&v);
        match e.approve_move(OK, turned, &t, 4) {
            Err(SafetyError::OrientationMismatch { angle_rad, .. }) => {
                assert!((angle_rad - 0.2).abs() < 1e-9)
            }
            other => panic!("{other:?}"),
        }
        // Sideways: 4 mm passes a 5 mm tolerance, 6 mm does not; along the track is free.
        let p = t.cell_position(10);
        assert!(e.check_lateral([p[0] + 0.004, p[1] + 0.013, p[2]], &t).is_ok());
        assert!(matches!(e.check_lateral([p[0], p[1], p[2] + 0.006], &t), Err(SafetyError::OffTrack { .. })));
        assert!(e.check_lateral([f64::NAN, p[1], p[2]], &t).is_err());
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
        let bad = safety(Workspace { min: [0.0; 3], max: [0.0, 1.0, 1.0] }, MotionLimits::CAUTIOUS);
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
            let e = SafetyEnvelope::new(safety(
                Workspace { min: [-1.0, lo, 0.0], max: [1.0, lo + width, 1.0] },
                MotionLimits { speed: max_speed, accel: max_accel, stop_decel: 4.0 },
            )).unwrap();
            // At 4 m/s² a stop from 0.5 m/s takes 3.1 cm, within the 5 cm of the file.
            let limits = MotionLimits { speed, accel, stop_decel: 4.0 };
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
