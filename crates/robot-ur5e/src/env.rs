//! [`RobotEnv`]: the Finger task on an arm, as an [`rl_core::Env`] with the simulator's
//! observation type, so that policies trained in `finger-sim` run on it unchanged.
//!
//! Each discrete action is one cell along the track with the action's stiffness: set the
//! finger's stiffness, move (through the [`SafetyEnvelope`]), read the finger angle and the
//! TCP pose back, and turn them into `(θ, x_c)`. A reading that cannot be an observation of
//! the domain (the TCP between cells or not where it was sent, an angle beyond the finger's
//! range, a TCP further sideways from the track's line than the safety file allows) is an
//! error, never rounded into one. Any error aborts the episode and stops the arm.
//!
//! Every reset first checks the track and its limits against the envelope (the operator's
//! safety file, [`SafetyEnvelope::check_program`]), and every move is approved from the
//! TCP's full pose, orientation included ([`SafetyEnvelope::approve_move`]). While the
//! environment waits on the finger or the scene (an operator at the table), the arm's
//! heartbeat goes on ([`Arm::begin_wait`]).
//!
//! The robot has no ground truth: [`RobotEnv`] does not implement [`rl_core::Privileged`], so
//! the compiler refuses to hand it to an algorithm that needs it:
//!
//! ```compile_fail
//! use robot_ur5e::arm::DryRunArm;
//! use robot_ur5e::env::{FixedScene, RobotEnv};
//! use robot_ur5e::finger::DryRunFinger;
//! fn expert_needs_ground_truth<E: rl_core::Privileged>(_: &E) {}
//! fn hand_over(env: &RobotEnv<DryRunArm, DryRunFinger, FixedScene>) {
//!     expert_needs_ground_truth(env);
//! }
//! ```
//!
//! while the same code with the plain [`rl_core::Env`] bound compiles:
//!
//! ```
//! use robot_ur5e::arm::DryRunArm;
//! use robot_ur5e::env::{FixedScene, RobotEnv};
//! use robot_ur5e::finger::DryRunFinger;
//! fn agent_needs_an_env<E: rl_core::Env>(_: &E) {}
//! fn hand_over(env: &RobotEnv<DryRunArm, DryRunFinger, FixedScene>) {
//!     agent_needs_an_env(env);
//! }
//! ```
//!
//! A belief tracker needs, per step, the previous observation, the action, the new
//! observation and whether the episode ended: [`RobotEnv::last_transition`].

use std::io::{BufRead, Write};

use finger_sim::{
    Action, BumpPair, CART_MAX, FingerEnv, FingerObs, HORIZON, N_ACTIONS, OBS_DIM, Theta, reward,
};
use rl_core::{Env, EnvSpec, Step};

use crate::arm::{Arm, ArmError};
use crate::finger::{Finger, FingerError};
use crate::safety::{SafetyEnvelope, SafetyError};
use crate::track::ControlScriptConfig;

/// Who places the bumps and says whether one moved: an operator on a real table, the
/// emulator on an emulated one.
pub trait Scene {
    /// Puts the bumps at `bumps` before an episode.
    fn place(&mut self, bumps: BumpPair) -> Result<(), SceneError>;
    /// Where the bumps are now.
    fn bumps(&mut self) -> Result<BumpPair, SceneError>;
}

/// Errors of a [`Scene`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// Talking to the scene failed.
    #[error("scene: {0}")]
    Io(#[from] std::io::Error),
    /// The scene refused or answered something unreadable.
    #[error("scene: {0}")]
    Refused(String),
}

/// A scene where nothing ever moves (dry runs).
#[derive(Clone, Copy, Debug, Default)]
pub struct FixedScene {
    bumps: Option<BumpPair>,
}

impl Scene for FixedScene {
    fn place(&mut self, bumps: BumpPair) -> Result<(), SceneError> {
        self.bumps = Some(bumps);
        Ok(())
    }

    fn bumps(&mut self) -> Result<BumpPair, SceneError> {
        self.bumps.ok_or_else(|| SceneError::Refused("no bumps placed".into()))
    }
}

/// A person at the table: asked to place the bumps, and after every stiff move whether a
/// bump moved (as in the authors' robot runs).
#[derive(Debug)]
pub struct OperatorScene<R, W> {
    input: R,
    output: W,
    bumps: Option<BumpPair>,
}

impl<R: BufRead, W: Write> OperatorScene<R, W> {
    /// An operator reading from `input` and prompted on `output`.
    pub fn new(input: R, output: W) -> Self {
        OperatorScene { input, output, bumps: None }
    }

    fn ask(&mut self, prompt: &str) -> Result<String, SceneError> {
        write!(self.output, "{prompt}")?;
        self.output.flush()?;
        let mut line = String::new();
        if self.input.read_line(&mut line)? == 0 {
            return Err(SceneError::Refused("the operator closed the input".into()));
        }
        Ok(line.trim().to_owned())
    }
}

impl<R: BufRead, W: Write> Scene for OperatorScene<R, W> {
    fn place(&mut self, bumps: BumpPair) -> Result<(), SceneError> {
        self.ask(&format!(
            "Place the left bump at cell {} and the right bump at cell {}, then press Enter: ",
            bumps.left, bumps.right
        ))?;
        self.bumps = Some(bumps);
        Ok(())
    }

    fn bumps(&mut self) -> Result<BumpPair, SceneError> {
        let mut b = self.bumps.ok_or_else(|| SceneError::Refused("no bumps placed".into()))?;
        loop {
            let a = self
                .ask("Did a bump move? [n = no, l+ / l- = left bump right/left, r+ / r- = right bump]: ")?;
            match a.as_str() {
                "n" | "" => return Ok(b),
                "l+" => b.left += 1,
                "l-" => b.left = b.left.saturating_sub(1),
                "r+" => b.right += 1,
                "r-" => b.right = b.right.saturating_sub(1),
                _ => continue,
            }
            self.bumps = Some(b);
            return Ok(b);
        }
    }
}

/// How actions and readings map to the robot.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotEnvConfig {
    /// The track and motion parameters (the same the control program is generated from).
    pub program: ControlScriptConfig,
    /// Finger stiffness of the soft actions (the authors' robot: 0.2).
    pub soft_stiffness: f64,
    /// Finger stiffness of the stiff actions (the authors' robot: 4).
    pub stiff_stiffness: f64,
    /// Angles below this read as `Neg` (the authors' robot: -0.11 rad).
    pub neg_below_rad: f64,
    /// Angles above this read as `Pos` (the authors' robot: 0.12 rad).
    pub pos_above_rad: f64,
    /// A reading beyond ± this is not a finger angle but a fault.
    pub max_angle_rad: f64,
    /// How far (in cells) the TCP may be from the commanded cell's centre.
    pub cell_tolerance: f64,
}

impl RobotEnvConfig {
    /// The authors' stiffness and angle thresholds for a track `program`.
    pub fn new(program: ControlScriptConfig) -> RobotEnvConfig {
        RobotEnvConfig {
            program,
            soft_stiffness: 0.2,
            stiff_stiffness: 4.0,
            neg_below_rad: -0.11,
            pos_above_rad: 0.12,
            max_angle_rad: 1.5,
            cell_tolerance: 0.25,
        }
    }

    /// The TCP position over `cell`.
    pub fn cell_position(&self, cell: u8) -> [f64; 3] {
        self.program.cell_position(i32::from(cell))
    }

    /// The position along the track (in cells) of a TCP pose.
    pub fn cells_along(&self, pose: &[f64; 6]) -> f64 {
        let p = &self.program;
        let along: f64 = (0..3).map(|i| (pose[i] - p.origin[i]) * p.axis[i]).sum();
        along / p.cell_m
    }
}

/// Errors of the robot environment. Every one aborts the episode.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RobotEnvError {
    /// The arm failed (connection, protective stop, program).
    #[error(transparent)]
    Arm(#[from] ArmError),
    /// The finger failed.
    #[error(transparent)]
    Finger(#[from] FingerError),
    /// The scene failed.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The safety envelope refused the move.
    #[error(transparent)]
    Safety(#[from] SafetyError),
    /// An action outside `0..4`.
    #[error("action {0} is out of range: the Finger domain has actions 0..4")]
    InvalidAction(usize),
    /// Stepping a finished (or aborted) episode.
    #[error("the episode is over: call reset")]
    EpisodeOver,
    /// The TCP is not over a cell centre: not an observation of the domain.
    #[error("TCP at {cells:.3} cells along the track: not within {tolerance} of a cell")]
    CartOffGrid {
        /// Position along the track in cells.
        cells: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// The TCP is over another cell than the one commanded.
    #[error("TCP over cell {observed}, but cell {expected} was commanded")]
    CartMismatch {
        /// The commanded cell.
        expected: u8,
        /// The observed cell.
        observed: i64,
    },
    /// A finger reading beyond its physical range.
    #[error("finger angle {angle_rad} rad is beyond ±{max_rad} rad: not a finger reading")]
    AngleOutOfRange {
        /// The reading.
        angle_rad: f64,
        /// The range.
        max_rad: f64,
    },
    /// The first observation of an episode must be a pointing-down finger.
    #[error("at the start cell the finger reads {0:?}, it must point down (is a bump under it?)")]
    StartNotNeutral(Theta),
}

/// One step as a belief tracker needs it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// The observation before the action.
    pub prev: FingerObs,
    /// The action.
    pub action: Action,
    /// The observation after it.
    pub obs: FingerObs,
    /// Whether the episode ended in a terminal state.
    pub terminated: bool,
    /// Whether it hit the time limit.
    pub truncated: bool,
}

/// The robot environment.
#[derive(Debug)]
pub struct RobotEnv<A, F, S> {
    arm: A,
    finger: F,
    scene: S,
    envelope: SafetyEnvelope,
    cfg: RobotEnvConfig,
    sampler: FingerEnv,
    obs: FingerObs,
    start: BumpPair,
    t: u32,
    done: bool,
    last: Option<Transition>,
}

impl<A: Arm, F: Finger, S: Scene> RobotEnv<A, F, S> {
    /// An environment that must be reset before its first step.
    pub fn new(arm: A, finger: F, scene: S, envelope: SafetyEnvelope, cfg: RobotEnvConfig) -> Self {
        RobotEnv {
            arm,
            finger,
            scene,
            envelope,
            cfg,
            sampler: FingerEnv::new(),
            obs: FingerObs { theta: Theta::Zero, cart: 0 },
            start: BumpPair { left: 0, right: 0 },
            t: 0,
            done: true,
            last: None,
        }
    }

    /// The arm (to reconnect after a lost connection).
    pub fn arm_mut(&mut self) -> &mut A {
        &mut self.arm
    }

    /// The finger.
    pub fn finger_mut(&mut self) -> &mut F {
        &mut self.finger
    }

    /// The last step, for a belief tracker.
    pub fn last_transition(&self) -> Option<Transition> {
        self.last
    }

    /// The current observation.
    pub fn obs(&self) -> FingerObs {
        self.obs
    }

    /// The configuration.
    pub fn config(&self) -> &RobotEnvConfig {
        &self.cfg
    }

    fn abort<T>(&mut self, e: RobotEnvError) -> Result<T, RobotEnvError> {
        self.done = true;
        let _ = self.arm.stop();
        tracing::warn!(target: "robot_env", "episode aborted: {e}");
        Err(e)
    }

    fn move_to_cell(&mut self, cell: u8) -> Result<(), RobotEnvError> {
        let state = self.arm.state()?;
        let mv = self.envelope.approve_move(
            state.robot_state(),
            state.tcp_pose,
            &self.cfg.program,
            i32::from(cell),
        )?;
        self.arm.move_to(mv)?;
        Ok(())
    }

    /// Runs `f` on the finger and the scene while the arm's heartbeat goes on.
    fn waiting<T>(
        &mut self,
        f: impl FnOnce(&mut F, &mut S) -> Result<T, RobotEnvError>,
    ) -> Result<T, RobotEnvError> {
        self.arm.begin_wait()?;
        let r = f(&mut self.finger, &mut self.scene);
        let ended = self.arm.end_wait();
        let v = r?;
        ended?;
        Ok(v)
    }

    /// Reads `(θ, x_c)`, checking that the TCP is over `expected` and on the track's line.
    fn observe(&mut self, expected: u8) -> Result<FingerObs, RobotEnvError> {
        let state = self.arm.state()?;
        let p = state.tcp_pose;
        self.envelope.check_lateral([p[0], p[1], p[2]], &self.cfg.program)?;
        let cells = self.cfg.cells_along(&state.tcp_pose);
        let nearest = cells.round();
        if !cells.is_finite() || (cells - nearest).abs() > self.cfg.cell_tolerance {
            return Err(RobotEnvError::CartOffGrid { cells, tolerance: self.cfg.cell_tolerance });
        }
        if nearest != f64::from(expected) {
            return Err(RobotEnvError::CartMismatch { expected, observed: nearest as i64 });
        }
        let angle = self.waiting(|f, _| Ok(f.read_angle()?))?;
        if !(angle.is_finite() && angle.abs() <= self.cfg.max_angle_rad) {
            return Err(RobotEnvError::AngleOutOfRange { angle_rad: angle, max_rad: self.cfg.max_angle_rad });
        }
        let theta = if angle < self.cfg.neg_below_rad {
            Theta::Neg
        } else if angle > self.cfg.pos_above_rad {
            Theta::Pos
        } else {
            Theta::Zero
        };
        Ok(FingerObs { theta, cart: expected })
    }

    fn try_reset(&mut self, seed: Option<u64>) -> Result<FingerObs, RobotEnvError> {
        // The start state is drawn exactly as the simulator draws it, so the same seed gives
        // the same episode start on the robot and in `finger-sim`.
        self.sampler.reset(seed).map_err(|e| SceneError::Refused(e.to_string()))?;
        // The track and its limits must be what the operator's safety file allows.
        self.envelope.check_program(&self.cfg.program)?;
        let start = self.sampler.state();
        let soft = self.cfg.soft_stiffness;
        self.waiting(|f, s| {
            f.set_stiffness(soft)?;
            s.place(start.bumps)?;
            Ok(())
        })?;
        // A soft finger brushes over the bumps without moving them on the way to the start.
        self.move_to_cell(start.cart)?;
        self.waiting(|f, _| Ok(f.zero()?))?;
        let obs = self.observe(start.cart)?;
        if obs.theta != Theta::Zero {
            return Err(RobotEnvError::StartNotNeutral(obs.theta));
        }
        self.start = start.bumps;
        self.obs = obs;
        self.t = 0;
        self.done = false;
        self.last = None;
        Ok(obs)
    }

    fn try_step(&mut self, a: Action) -> Result<Step<FingerObs>, RobotEnvError> {
        let prev = self.obs;
        let stiffness = if a.is_hard() { self.cfg.stiff_stiffness } else { self.cfg.soft_stiffness };
        self.waiting(|f, _| Ok(f.set_stiffness(stiffness)?))?;
        let target = i16::from(prev.cart) + i16::from(a.direction());
        // At a wall the cart stays (the domain clamps); the finger still takes the stiffness.
        let cell = target.clamp(0, i16::from(CART_MAX)) as u8;
        if cell != prev.cart {
            self.move_to_cell(cell)?;
        }
        let obs = self.observe(cell)?;
        // Soft moves never push; after a stiff one, ask the scene.
        let bumps = if a.is_hard() { self.waiting(|_, s| Ok(s.bumps()?))? } else { self.start };
        self.t += 1;
        let terminated = bumps != self.start;
        let truncated = !terminated && self.t >= HORIZON;
        self.done = terminated || truncated;
        self.obs = obs;
        self.last = Some(Transition { prev, action: a, obs, terminated, truncated });
        Ok(Step { obs, reward: reward(self.start, bumps), terminated, truncated })
    }
}

impl<A: Arm, F: Finger, S: Scene> Env for RobotEnv<A, F, S> {
    type Obs = FingerObs;
    type Error = RobotEnvError;

    fn spec(&self) -> EnvSpec {
        EnvSpec { obs_dim: OBS_DIM, n_actions: N_ACTIONS, max_steps: HORIZON as usize }
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<FingerObs, RobotEnvError> {
        match self.try_reset(seed) {
            Ok(o) => Ok(o),
            Err(e) => self.abort(e),
        }
    }

    fn step(&mut self, action: usize) -> Result<Step<FingerObs>, RobotEnvError> {
        if self.done {
            return Err(RobotEnvError::EpisodeOver);
        }
        let a = Action::from_index(action).ok_or(RobotEnvError::InvalidAction(action))?;
        match self.try_step(a) {
            Ok(s) => Ok(s),
            Err(e) => self.abort(e),
        }
    }
}

/// The emulator's scene reached through its Dashboard (`emulator place`, `emulator scene`):
/// what a robot run against a separately started `ur-emulator` uses.
#[derive(Debug)]
pub struct DashboardScene {
    dashboard: crate::dashboard::DashboardClient,
}

impl DashboardScene {
    /// Uses an open Dashboard connection to an emulator.
    pub fn new(dashboard: crate::dashboard::DashboardClient) -> DashboardScene {
        DashboardScene { dashboard }
    }

    fn command(&mut self, c: &str) -> Result<String, SceneError> {
        self.dashboard.command(c).map_err(|e| SceneError::Refused(e.to_string()))
    }
}

impl Scene for DashboardScene {
    fn place(&mut self, bumps: BumpPair) -> Result<(), SceneError> {
        let reply = self.command(&format!("emulator place {} {}", bumps.left, bumps.right))?;
        if reply.starts_with("Bumps placed") { Ok(()) } else { Err(SceneError::Refused(reply)) }
    }

    fn bumps(&mut self) -> Result<BumpPair, SceneError> {
        let reply = self.command("emulator scene")?;
        let v: serde_json::Value =
            serde_json::from_str(&reply).map_err(|_| SceneError::Refused(reply.clone()))?;
        let get = |k: &str| v["state"]["bumps"][k].as_u64().and_then(|x| u8::try_from(x).ok());
        match (get("left"), get("right")) {
            (Some(left), Some(right)) => Ok(BumpPair { left, right }),
            _ => Err(SceneError::Refused(reply)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_operator_is_asked_and_answers_are_read() {
        let input = std::io::Cursor::new(b"\nmaybe\nr+\nn\n".to_vec());
        let mut out = Vec::new();
        let mut s = OperatorScene::new(input, &mut out);
        s.place(BumpPair { left: 10, right: 20 }).unwrap();
        // "maybe" is asked again; "r+" moves the right bump one cell right.
        assert_eq!(s.bumps().unwrap(), BumpPair { left: 10, right: 21 });
        assert_eq!(s.bumps().unwrap(), BumpPair { left: 10, right: 21 });
        assert!(s.bumps().is_err(), "closed input is an error, not a silent answer");
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains("left bump at cell 10 and the right bump at cell 20"));
    }

    #[test]
    fn angles_are_discretised_at_the_authors_thresholds() {
        let cfg = RobotEnvConfig::new(ControlScriptConfig {
            origin: [0.0; 6],
            axis: [0.0, 1.0, 0.0],
            cell_m: 0.02,
            n_cells: 41,
            limits: crate::track::MotionLimits::CAUTIOUS,
            register_offset: 24,
            watchdog_hz: 10.0,
            tool: None,
        });
        assert_eq!((cfg.neg_below_rad, cfg.pos_above_rad), (-0.11, 0.12));
        assert_eq!(cfg.cells_along(&[0.0, 0.2, 0.0, 0.0, 0.0, 0.0]), 10.0);
        assert_eq!(cfg.cell_position(40), [0.0, 0.8, 0.0]);
    }
}
