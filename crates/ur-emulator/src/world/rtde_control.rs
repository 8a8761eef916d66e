//! The interpreter of ur_rtde's `rtde_control` script: its register protocol and the command
//! words it executes ([`ur_rtde_cmd`]).

use super::{Motion, Running, WatchdogAction, World};
use robot_ur5e::kinematics::{Frame, fk, ik};

/// The command words of ur_rtde's control script that the emulator executes (its register
/// protocol, `input_int_register_<o>`).
pub mod ur_rtde_cmd {
    /// Nothing to do: the script idles and reports ready.
    pub const NONE: i32 = 0;
    /// `moveJ` to the joint values in `input_double_register_<o>..+5`.
    pub const MOVE_J: i32 = 1;
    /// `moveJ_IK`: a joint move to the pose in the double registers.
    pub const MOVE_J_IK: i32 = 2;
    /// `moveL` to the pose in the double registers.
    pub const MOVE_L: i32 = 3;
    /// `moveL_FK`: a linear move to the forward kinematics of the joint values.
    pub const MOVE_L_FK: i32 = 4;
    /// `speedJ` (streaming).
    pub const SPEED_J: i32 = 9;
    /// `speedL` (streaming).
    pub const SPEED_L: i32 = 10;
    /// `servoJ` (streaming).
    pub const SERVO_J: i32 = 11;
    /// `servoL` (streaming).
    pub const SERVO_L: i32 = 24;
    /// `stopL`, `stopJ` and their asynchronous forms.
    pub const STOPS: [i32; 4] = [15, 16, 33, 34];
    /// `setWatchdog`: the minimum frequency in the first double register.
    pub const SET_WATCHDOG: i32 = 35;
    /// `stopScript`.
    pub const STOP_SCRIPT: i32 = 255;
    /// The streaming commands: executed at once, the script stays ready.
    pub const STREAMING: &[i32] = &[6, 9, 10, 11, 24, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71];
}

impl World {
    /// ur_rtde's control script: the command word in `input_int_register_<o>`, ready (1) and
    /// done (2) in `output_int_register_<o>` (protocol reference, section 8.4).
    pub(super) fn run_rtde_control(&mut self, o: usize, r: Running) {
        let cmd = self.in_int[o];
        let d = |w: &World, i: usize| w.in_double.get(o + i).copied().unwrap_or(0.0);
        let pose = |w: &World| -> [f64; 6] { std::array::from_fn(|i| d(w, i)) };
        use ur_rtde_cmd as c;
        if cmd == c::NONE {
            self.set_out_int(o, 1);
            self.set_busy(false, 0);
            return;
        }
        if cmd == c::STOP_SCRIPT {
            self.end_program("stopScript");
            return;
        }
        if c::STREAMING.contains(&cmd) {
            if r.last_cmd != cmd {
                self.rtde_control_commands.push(cmd);
            }
            match cmd {
                c::SPEED_L => {
                    // speedL: d0..5 twist, d6 accel, d7 time.
                    let t = d(self, 7);
                    let until_s = (t > 0.0).then_some(self.time_s + t);
                    self.motion = Motion::Speed { twist: pose(self), a: d(self, 6), until_s };
                }
                c::SPEED_J => {
                    // speedJ: joint speeds; emulated through the TCP twist they produce.
                    let qd: [f64; 6] = pose(self);
                    let q2: [f64; 6] = std::array::from_fn(|i| self.q[i] + qd[i] * 0.01);
                    let e = self.tcp.error_to(&fk(&q2));
                    let twist = std::array::from_fn(|i| e[i] / 0.01);
                    self.motion = Motion::Speed { twist, a: d(self, 6), until_s: None };
                }
                c::SERVO_J => {
                    let q = pose(self);
                    self.start_joint(q, self.cfg.max_joint_speed, self.cfg.max_joint_accel);
                }
                c::SERVO_L => {
                    let p = pose(self);
                    self.start_linear(Frame::from_pose(p), self.cfg.max_tcp_speed, self.cfg.max_tcp_accel);
                }
                _ => {}
            }
            self.set_out_int(o, 1);
            self.set_busy(false, cmd);
            return;
        }
        if r.busy {
            // Executing a blocking command: done when the motion ends.
            if matches!(self.motion, Motion::Idle) {
                self.set_out_int(o, 2);
            }
            return;
        }
        if r.last_cmd == cmd && self.out_int[o] == 2 {
            return; // Done; waiting for the client to clear the word.
        }
        self.set_out_int(o, 0);
        self.set_busy(true, cmd);
        self.rtde_control_commands.push(cmd);
        let v = d(self, 6);
        let a = d(self, 7);
        let asynchronous = self.in_int.get(o + 1).copied().unwrap_or(0) != 0;
        match cmd {
            c::MOVE_J => self.start_joint(pose(self), v, a),
            c::MOVE_J_IK => match ik(&Frame::from_pose(pose(self)), &self.q) {
                Some(q) => self.start_joint(q, v, a),
                None => self.log.push((1, "moveJ_IK: no solution".into())),
            },
            c::MOVE_L => self.start_linear(Frame::from_pose(pose(self)), v, a),
            c::MOVE_L_FK => self.start_linear(fk(&pose(self)), v, a),
            _ if c::STOPS.contains(&cmd) => {
                let decel = d(self, 0).max(0.1);
                if !matches!(self.motion, Motion::Idle) || self.twist.iter().any(|x| x.abs() > 0.0) {
                    self.motion = Motion::Stop { decel };
                }
            }
            c::SET_WATCHDOG => {
                let f = d(self, 0);
                let field = format!("input_int_register_{o}");
                self.set_watchdog(&field, f, WatchdogAction::Stop);
            }
            _ => {}
        }
        if asynchronous {
            self.set_out_int(o, 2);
            self.set_busy(false, cmd);
        }
    }
}
