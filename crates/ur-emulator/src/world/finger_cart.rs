//! The interpreter of our control script (`finger_cart`, see [`robot_ur5e::control`]): one cell
//! move or stop at a time over its registers.

use super::{Motion, Running, World};
use robot_ur5e::kinematics::Frame;
use robot_ur5e::track::ControlScriptConfig;

impl World {
    /// Our control script (see [`robot_ur5e::control`]): registers `o..o+4`.
    pub(super) fn run_finger_cart(&mut self, p: &ControlScriptConfig, r: Running) {
        let o = p.register_offset;
        let a_stop = p.limits.stop_decel;
        let cmd = self.in_int[o];
        let seq = self.in_int[o + 1];
        let done_seq = self.out_int[o + 1];
        if r.busy {
            if matches!(self.motion, Motion::Idle) {
                self.set_out_int(o + 1, r.last_cmd);
                self.set_out_int(o, 1);
                self.set_busy(false, r.last_cmd);
            }
            if cmd == robot_ur5e::control::CMD_STOP {
                self.motion = Motion::Stop { decel: a_stop };
            }
            return;
        }
        match cmd {
            robot_ur5e::control::CMD_QUIT => self.end_program("quit command"),
            robot_ur5e::control::CMD_MOVE if seq != done_seq => {
                let cell = self.in_int[o + 2];
                if !(0..p.n_cells).contains(&cell) {
                    self.set_out_int(o + 2, robot_ur5e::control::ERR_BAD_CELL);
                    self.set_out_int(o + 1, seq);
                    return;
                }
                let mut target = p.origin;
                for (t, ax) in target.iter_mut().zip(p.axis) {
                    *t += f64::from(cell) * p.cell_m * ax;
                }
                self.set_out_int(o + 2, 0);
                self.set_out_int(o, 2);
                self.start_linear(Frame::from_pose(target), p.limits.speed, p.limits.accel);
                self.set_busy(true, seq);
            }
            robot_ur5e::control::CMD_STOP if seq != done_seq => {
                self.motion = Motion::Stop { decel: a_stop };
                self.set_out_int(o + 1, seq);
            }
            _ => {}
        }
    }
}
