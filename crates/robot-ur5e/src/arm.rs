//! The arm driver: our control script on the controller, commanded over RTDE at 500 Hz.
//!
//! [`UrArm`] uploads [`crate::control::control_script`], then for every move writes the
//! command registers once per received sample (which also feeds the script's watchdog) until
//! the script reports the move finished. A protective stop, a stopped program or a lost
//! connection ends the move with an [`ArmError`]; when the driver stops writing, the
//! watchdog stops the arm within 1/`watchdog_hz` seconds, and on an error the driver also
//! sends the stop command and, where a Dashboard link is up, `stop`.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use crate::client::{ClientConfig, ClientError, RtdeClient};
use crate::codec::Value;
use crate::control::{self, CMD_MOVE, CMD_NONE, CMD_STOP, ControlScriptConfig, ERR_BAD_CELL, STATE_READY};
use crate::dashboard::{DashboardClient, DashboardError};
use crate::fields::modes;
use crate::safety::{ApprovedMove, RobotState, SafetyError};
use crate::script::{self, ScriptError};
use crate::session::SessionConfig;

/// What the controller reported in the last sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmState {
    /// `timestamp` (s).
    pub timestamp: f64,
    /// `actual_TCP_pose`.
    pub tcp_pose: [f64; 6],
    /// `robot_mode`.
    pub robot_mode: i32,
    /// `safety_mode`.
    pub safety_mode: i32,
    /// Bit 1 of `robot_status_bits`.
    pub program_running: bool,
}

impl ArmState {
    /// The two fields the safety envelope checks.
    pub fn robot_state(&self) -> RobotState {
        RobotState { robot_mode: self.robot_mode, safety_mode: self.safety_mode }
    }
}

/// Errors of the arm.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArmError {
    /// The RTDE link is gone; the script's watchdog stops the arm.
    #[error("connection to the controller lost ({0}); the control script's watchdog stops the arm")]
    ConnectionLost(#[source] ClientError),
    /// Another RTDE failure.
    #[error(transparent)]
    Rtde(ClientError),
    /// The controller went into a protective stop (or another safety state) during a move.
    #[error("safety mode {name} ({mode}) during a move: motion stopped, episode aborted")]
    SafetyStop {
        /// `safety_mode`.
        mode: i32,
        /// Its name.
        name: &'static str,
    },
    /// The control program stopped (watchdog, dashboard `stop`, power off) during a move.
    #[error("the control program stopped during a move")]
    ProgramStopped,
    /// The approved move is not what this arm's program would execute (the environment and
    /// the arm were configured with different tracks or limits).
    #[error(
        "approved move to cell {cell} at {approved:?} with {limits:?}, but the control program would go to {would:?} with {program:?}"
    )]
    NotWhatWasApproved {
        /// The cell.
        cell: i32,
        /// The approved target.
        approved: [f64; 3],
        /// Where the program goes for that cell.
        would: [f64; 3],
        /// The approved limits.
        limits: crate::safety::MotionLimits,
        /// The program's limits.
        program: crate::safety::MotionLimits,
    },
    /// The control program did not report ready after the upload.
    #[error("the control program did not start within {0:?}")]
    ProgramDidNotStart(Duration),
    /// The script refused the target.
    #[error("the control program refused cell {0}")]
    BadCell(i32),
    /// A move did not finish in time.
    #[error("move to cell {cell} not finished after {after:?}: stop sent")]
    MoveTimeout {
        /// The target.
        cell: i32,
        /// The timeout.
        after: Duration,
    },
    /// The safety envelope refused.
    #[error(transparent)]
    Safety(#[from] SafetyError),
    /// Uploading the program failed.
    #[error(transparent)]
    Script(#[from] ScriptError),
    /// A Dashboard command failed.
    #[error(transparent)]
    Dashboard(#[from] DashboardError),
}

impl From<ClientError> for ArmError {
    fn from(e: ClientError) -> Self {
        if e.is_connection_lost() { ArmError::ConnectionLost(e) } else { ArmError::Rtde(e) }
    }
}

/// An arm that moves the TCP to cells of the track.
pub trait Arm {
    /// The newest state.
    fn state(&mut self) -> Result<ArmState, ArmError>;
    /// Moves to an approved target and waits until the move is finished.
    fn move_to(&mut self, mv: ApprovedMove) -> Result<ArmState, ArmError>;
    /// Stops any motion now.
    fn stop(&mut self) -> Result<(), ArmError>;
    /// Re-establishes the link after [`ArmError::ConnectionLost`].
    fn reconnect(&mut self) -> Result<(), ArmError>;
}

/// Where the controller is and how to drive it.
#[derive(Clone, Debug, PartialEq)]
pub struct UrArmConfig {
    /// RTDE (30004).
    pub rtde: SocketAddr,
    /// Script port (30002 or 30003).
    pub script: SocketAddr,
    /// Dashboard (29999); `None` to not use it.
    pub dashboard: Option<SocketAddr>,
    /// The control program's parameters.
    pub program: ControlScriptConfig,
    /// RTDE output rate (500 Hz on an e-Series).
    pub frequency_hz: f64,
    /// The longest a move may take.
    pub move_timeout: Duration,
    /// How long to wait for the uploaded program to report ready.
    pub start_timeout: Duration,
}

/// Output fields read by [`UrArm`].
fn outputs(o: usize) -> Vec<String> {
    let mut v: Vec<String> =
        ["timestamp", "actual_TCP_pose", "robot_mode", "safety_mode", "robot_status_bits"]
            .map(String::from)
            .to_vec();
    for i in 0..3 {
        v.push(format!("output_int_register_{}", o + i));
    }
    v
}

/// The UR arm over RTDE with our control program.
#[derive(Debug)]
pub struct UrArm {
    cfg: UrArmConfig,
    client: RtdeClient,
    dashboard: Option<DashboardClient>,
    seq: i32,
    heartbeat: i32,
    idx: [usize; 8],
    /// Latencies (µs) from a sample's arrival to the input written after it, when recording.
    pub latencies_us: Option<Vec<u32>>,
}

impl UrArm {
    /// Connects to RTDE (and the Dashboard), without uploading the program yet.
    pub fn connect(cfg: UrArmConfig) -> Result<UrArm, ArmError> {
        let o = cfg.program.register_offset;
        let names = outputs(o);
        let name_refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let inputs: Vec<String> = (0..4).map(|i| format!("input_int_register_{}", o + i)).collect();
        let input_refs: Vec<&str> = inputs.iter().map(String::as_str).collect();
        let session = SessionConfig::new(&name_refs, Some(cfg.frequency_hz)).with_inputs(&input_refs);
        // Registers of a driver that just went away stay IN_USE until the controller notices
        // the closed connection: retry for a moment, then report them by name.
        let t0 = Instant::now();
        let client = loop {
            match RtdeClient::connect(cfg.rtde, ClientConfig::new(session.clone())) {
                Ok(c) => break c,
                Err(ClientError::Session(crate::session::SessionError::InputsInUse { .. }))
                    if t0.elapsed() < Duration::from_secs(2) =>
                {
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(e) => return Err(e.into()),
            }
        };
        let mut idx = [0usize; 8];
        for (i, n) in names.iter().enumerate() {
            idx[i] = client.field_index(n)?;
        }
        let dashboard = match cfg.dashboard {
            Some(a) => Some(DashboardClient::connect(a, Duration::from_secs(1))?),
            None => None,
        };
        let mut arm = UrArm { cfg, client, dashboard, seq: 0, heartbeat: 0, idx, latencies_us: None };
        // A program left running by an earlier driver has its own idea of the last finished
        // command: continue its numbering, so that a first move is never taken as done.
        let (state, regs) = arm.read()?;
        if state.program_running {
            arm.seq = regs[1];
        }
        arm.write(CMD_NONE, 0)?;
        Ok(arm)
    }

    fn write(&mut self, cmd: i32, cell: i32) -> Result<(), ArmError> {
        self.heartbeat = self.heartbeat.wrapping_add(1);
        let v = [Value::Int32(cmd), Value::Int32(self.seq), Value::Int32(cell), Value::Int32(self.heartbeat)];
        self.client.send_input(0, &v)?;
        Ok(())
    }

    fn read(&mut self) -> Result<(ArmState, [i32; 3]), ArmError> {
        self.read_with(false)
    }

    /// Reads the newest sample, or with `fresh` one taken after the call (see
    /// [`RtdeClient::recv_fresh`]).
    fn read_with(&mut self, fresh: bool) -> Result<(ArmState, [i32; 3]), ArmError> {
        let idx = self.idx;
        let s = if fresh { self.client.recv_fresh()? } else { self.client.recv_latest()? };
        let int = |i: usize| s.value(idx[i]).and_then(|v| v.as_i64()).unwrap_or(-1) as i32;
        let state = ArmState {
            timestamp: s.value(idx[0]).and_then(|v| v.as_f64()).unwrap_or(0.0),
            tcp_pose: s.value(idx[1]).and_then(|v| v.as_vector6d()).unwrap_or([f64::NAN; 6]),
            robot_mode: int(2),
            safety_mode: int(3),
            program_running: int(4) as u32 & modes::STATUS_PROGRAM_RUNNING != 0,
        };
        let regs = [int(5), int(6), int(7)];
        Ok((state, regs))
    }

    /// Uploads the control program if it is not running, and waits until it reports ready.
    pub fn ensure_program(&mut self) -> Result<ArmState, ArmError> {
        let (state, regs) = self.read()?;
        if state.program_running && regs[0] == STATE_READY {
            return Ok(state);
        }
        crate::safety::SafetyEnvelope::check_state_only(state.robot_state())?;
        // The script takes the current sequence number as done, so nothing runs at start.
        self.write(CMD_NONE, 0)?;
        let text = control::control_script(&self.cfg.program);
        script::send_program(self.cfg.script, &text, Duration::from_secs(1))?;
        let t0 = Instant::now();
        loop {
            let (state, regs) = self.read()?;
            self.write(CMD_NONE, 0)?;
            if state.program_running && regs[0] == STATE_READY && regs[1] == self.seq {
                return Ok(state);
            }
            if t0.elapsed() > self.cfg.start_timeout {
                return Err(ArmError::ProgramDidNotStart(self.cfg.start_timeout));
            }
        }
    }

    /// The RTDE client (statistics).
    pub fn client(&self) -> &RtdeClient {
        &self.client
    }

    fn abort(&mut self) {
        let _ = self.write(CMD_STOP, 0);
        if let Some(d) = &mut self.dashboard {
            let _ = d.command("stop");
        }
    }
}

impl Arm for UrArm {
    fn state(&mut self) -> Result<ArmState, ArmError> {
        // Decisions are made on this state (may the arm move? where is the TCP?), so it must
        // postdate everything the caller already knows, such as an unlocked protective stop.
        let (s, _) = self.read_with(true)?;
        self.write(CMD_NONE, 0)?;
        Ok(s)
    }

    fn move_to(&mut self, mv: ApprovedMove) -> Result<ArmState, ArmError> {
        // The program moves by its own parameters: refuse unless that is exactly what was
        // approved.
        let p = &self.cfg.program;
        let would: [f64; 3] =
            std::array::from_fn(|i| p.origin[i] + f64::from(mv.cell()) * p.cell_m * p.axis[i]);
        let close = (0..3).all(|i| (would[i] - mv.target()[i]).abs() < 1e-9);
        if !close || mv.limits() != p.limits || !(0..p.n_cells).contains(&mv.cell()) {
            return Err(ArmError::NotWhatWasApproved {
                cell: mv.cell(),
                approved: mv.target(),
                would,
                limits: mv.limits(),
                program: p.limits,
            });
        }
        self.ensure_program()?;
        self.seq = self.seq.wrapping_add(1);
        let cell = mv.cell();
        self.write(CMD_MOVE, cell)?;
        let t0 = Instant::now();
        loop {
            let (state, regs) = match self.read() {
                Ok(r) => r,
                Err(e) => {
                    self.abort();
                    return Err(e);
                }
            };
            let received = self.client.received_at();
            if state.safety_mode != modes::SAFETY_NORMAL {
                self.abort();
                return Err(ArmError::SafetyStop {
                    mode: state.safety_mode,
                    name: modes::safety_mode_name(state.safety_mode),
                });
            }
            if !state.program_running {
                self.abort();
                return Err(ArmError::ProgramStopped);
            }
            if regs[1] == self.seq && regs[0] == STATE_READY {
                self.write(CMD_NONE, 0)?;
                if regs[2] == ERR_BAD_CELL {
                    return Err(ArmError::BadCell(cell));
                }
                return Ok(state);
            }
            if t0.elapsed() > self.cfg.move_timeout {
                self.abort();
                return Err(ArmError::MoveTimeout { cell, after: self.cfg.move_timeout });
            }
            self.write(CMD_MOVE, cell)?;
            if let Some(l) = &mut self.latencies_us {
                l.push(received.elapsed().as_micros().min(u128::from(u32::MAX)) as u32);
            }
        }
    }

    fn stop(&mut self) -> Result<(), ArmError> {
        self.seq = self.seq.wrapping_add(1);
        self.write(CMD_STOP, 0)?;
        Ok(())
    }

    fn reconnect(&mut self) -> Result<(), ArmError> {
        // The controller releases the old connection's input registers when it notices the
        // close; until then they are IN_USE, so retry for a moment.
        let t0 = Instant::now();
        loop {
            match self.client.reconnect() {
                Ok(()) => break,
                Err(ClientError::Session(crate::session::SessionError::InputsInUse { .. }))
                    if t0.elapsed() < Duration::from_secs(2) =>
                {
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(e) => return Err(e.into()),
            }
        }
        if let Some(a) = self.cfg.dashboard {
            self.dashboard = Some(DashboardClient::connect(a, Duration::from_secs(1))?);
        }
        self.write(CMD_NONE, 0)?;
        Ok(())
    }
}

/// An arm that logs every command and sends none; its TCP is wherever the last approved
/// move put it, and it is always RUNNING with safety NORMAL.
#[derive(Debug)]
pub struct DryRunArm {
    pose: [f64; 6],
    /// Every command, in order.
    pub commands: Vec<String>,
}

impl DryRunArm {
    /// A dry-run arm whose TCP starts at `pose`.
    pub fn new(pose: [f64; 6]) -> DryRunArm {
        DryRunArm { pose, commands: Vec::new() }
    }

    fn state_now(&self) -> ArmState {
        ArmState {
            timestamp: 0.0,
            tcp_pose: self.pose,
            robot_mode: modes::ROBOT_RUNNING,
            safety_mode: modes::SAFETY_NORMAL,
            program_running: true,
        }
    }
}

impl Arm for DryRunArm {
    fn state(&mut self) -> Result<ArmState, ArmError> {
        Ok(self.state_now())
    }

    fn move_to(&mut self, mv: ApprovedMove) -> Result<ArmState, ArmError> {
        let l = mv.limits();
        let c = format!(
            "move to cell {} at {:?} (v {} m/s, a {} m/s²): not sent (dry run)",
            mv.cell(),
            mv.target(),
            l.speed,
            l.accel
        );
        tracing::info!(target: "dry_run", "{c}");
        self.commands.push(c);
        let t = mv.target();
        self.pose[..3].copy_from_slice(&t);
        Ok(self.state_now())
    }

    fn stop(&mut self) -> Result<(), ArmError> {
        tracing::info!(target: "dry_run", "stop: not sent (dry run)");
        self.commands.push("stop".into());
        Ok(())
    }

    fn reconnect(&mut self) -> Result<(), ArmError> {
        Ok(())
    }
}
