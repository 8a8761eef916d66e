//! Programs: starting, stopping, pausing and resuming them, `runtime_state`, and handing
//! each control cycle to the running program's interpreter.

use super::{
    MAX_RECORDED_COMMANDS, MAX_RECORDED_RUNS, Motion, Program, ProgramRun, Running, Watchdog, WatchdogAction,
    World,
};
use robot_ur5e::fields::modes;

impl World {
    /// Whether a program runs.
    pub fn program_running(&self) -> bool {
        self.running.is_some()
    }

    /// The running program, if any.
    pub fn program(&self) -> Option<&Program> {
        self.running.as_ref().map(|r| &r.program)
    }

    /// The loaded `.urp` name, if any (dashboard `load`).
    pub fn loaded_program(&self) -> Option<&str> {
        self.loaded_program.as_deref()
    }

    /// Records a dashboard `load`.
    pub fn set_loaded_program(&mut self, name: Option<String>) {
        self.loaded_program = name;
    }

    /// Starts a program (a script arrived on 30001–30003, or dashboard `play`).
    pub fn start_program(&mut self, program: Program) -> Result<(), String> {
        if !self.can_move() {
            let e = format!(
                "program refused: robot mode {}, safety mode {}",
                modes::robot_mode_name(self.robot_mode),
                modes::safety_mode_name(self.safety_mode)
            );
            self.log.push((1, e.clone()));
            return Err(e);
        }
        self.end_program("replaced by a new program");
        self.watchdogs.clear();
        let name = match &program {
            Program::RtdeControl { .. } => "rtde_control".to_owned(),
            Program::FingerCart(_) => "finger_cart".to_owned(),
            Program::Other { name } | Program::Urp { name } => name.clone(),
        };
        self.log.push((3, format!("program {name} started")));
        if let Program::FingerCart(p) = &program {
            let o = p.register_offset;
            self.watchdogs.push(Watchdog {
                field: format!("input_int_register_{}", o + 3),
                min_frequency_hz: p.watchdog_hz,
                action: WatchdogAction::Stop,
            });
            // The watchdog counts from the program start, as rtde_set_watchdog does.
            self.last_update.insert(format!("input_int_register_{}", o + 3), self.time_s);
            let seq = self.in_int[o + 1];
            self.set_out_int(o + 1, seq);
            self.set_out_int(o + 2, 0);
            self.set_out_int(o + 3, robot_ur5e::control::program_id(p));
            self.set_out_int(o, robot_ur5e::control::STATE_READY);
        }
        self.paused = false;
        self.program_starts += 1;
        if self.program_runs.len() >= MAX_RECORDED_RUNS {
            self.program_runs.remove(0);
        }
        self.program_runs.push(ProgramRun {
            name: name.clone(),
            started_s: self.time_s,
            tcp_at_start: self.tcp_pose(),
            ended: None,
            commands: Vec::new(),
            target_writes: 0,
        });
        self.last_program = name;
        self.running = Some(Running { program, busy: false, last_cmd: 0, started_s: self.time_s });
        Ok(())
    }

    /// Stops the running program (dashboard `stop`, a watchdog, a fault); the arm stops.
    pub fn end_program(&mut self, why: &str) {
        if let Some(r) = self.running.take() {
            self.log.push((2, format!("program stopped: {why}")));
            if let Some(run) = self.program_runs.last_mut() {
                run.ended = Some(why.to_owned());
            }
            if let Program::FingerCart(p) = r.program {
                self.set_out_int(p.register_offset, 0);
            }
            self.paused = false;
            self.watchdogs.clear();
            if !matches!(self.motion, Motion::Idle) || self.twist.iter().any(|x| x.abs() > 0.0) {
                self.motion = Motion::Stop { decel: self.cfg.max_tcp_accel };
            }
        }
    }

    /// The dashboard's `pause`: the program holds, the arm decelerates to rest.
    pub fn pause_program(&mut self) -> bool {
        if self.running.is_none() {
            return false;
        }
        self.paused = true;
        if self.is_moving() {
            self.motion = Motion::Stop { decel: self.cfg.max_tcp_accel };
        }
        true
    }

    /// The dashboard's `play` on a paused program.
    pub fn resume_program(&mut self) -> bool {
        let was = self.paused && self.running.is_some();
        self.paused = false;
        was
    }

    /// `runtime_state`.
    pub fn runtime_state(&self) -> u32 {
        match (&self.running, self.paused) {
            (None, _) => modes::RUNTIME_STOPPED,
            (Some(_), true) => modes::RUNTIME_PAUSED,
            (Some(_), false) => modes::RUNTIME_PLAYING,
        }
    }

    pub(super) fn run_program(&mut self) {
        let Some(r) = self.running.clone() else { return };
        if self.paused {
            return;
        }
        match r.program {
            Program::RtdeControl { offset } => self.run_rtde_control(offset, r),
            Program::FingerCart(ref p) => self.run_finger_cart(&p.clone(), r.clone()),
            Program::Urp { .. } => {}
            Program::Other { .. } => {
                // Unknown programs do nothing we can emulate; they end after one cycle.
                if self.time_s > r.started_s {
                    self.end_program("finished");
                }
            }
        }
    }

    /// Records a write of `input_int_register_<register>` (before it takes the value) into
    /// the running program's [`ProgramRun`]: a new nonzero word in its command register.
    pub(super) fn record_int_input(&mut self, register: usize, old: i32, new: i32) {
        let command_register = match self.program() {
            Some(Program::RtdeControl { offset }) => *offset,
            Some(Program::FingerCart(p)) => p.register_offset,
            _ => return,
        };
        let t = self.time_s;
        if let Some(run) = self.program_runs.last_mut()
            && register == command_register
            && new != old
            && new != 0
            && run.commands.len() < MAX_RECORDED_COMMANDS
        {
            run.commands.push((t, new));
        }
    }

    /// Records a change of `input_double_register_<register>` into the running program's
    /// [`ProgramRun`] when it is one of the registers ur_rtde's script takes its targets from.
    pub(super) fn record_double_input(&mut self, register: usize) {
        if let Some(Program::RtdeControl { offset }) = self.program()
            && (*offset..*offset + 24).contains(&register)
            && let Some(run) = self.program_runs.last_mut()
        {
            run.target_writes += 1;
        }
    }

    pub(super) fn set_busy(&mut self, busy: bool, last_cmd: i32) {
        if let Some(r) = &mut self.running {
            r.busy = busy;
            r.last_cmd = last_cmd;
        }
    }
}
