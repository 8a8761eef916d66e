//! The arm's motion: linear and joint moves with trapezoidal profiles, commanded twists,
//! stops, and their integration over one control cycle.

use super::{Motion, World};
use robot_ur5e::kinematics::{Frame, fk, ik};

impl World {
    /// Joint values.
    pub fn joints(&self) -> [f64; 6] {
        self.q
    }

    /// The TCP pose (axis-angle), without noise.
    pub fn tcp_pose(&self) -> [f64; 6] {
        self.tcp.to_pose()
    }

    /// The TCP twist.
    pub fn tcp_speed(&self) -> [f64; 6] {
        self.twist
    }

    /// Whether the arm is moving (any twist component above 1e-9).
    pub fn is_moving(&self) -> bool {
        self.twist.iter().any(|x| x.abs() > 1e-9) || !matches!(self.motion, Motion::Idle)
    }

    /// Moves the TCP in a straight line to `pose` (the emulated `movel`).
    pub fn movel(&mut self, pose: [f64; 6], v: f64, a: f64) {
        if self.can_move() {
            self.start_linear(Frame::from_pose(pose), v, a);
        }
    }

    /// Stops motion instantly (brakes).
    pub(super) fn halt(&mut self) {
        self.motion = Motion::Idle;
        self.twist = [0.0; 6];
        self.qd = [0.0; 6];
        self.target = self.tcp;
    }

    pub(super) fn start_linear(&mut self, to: Frame, v: f64, a: f64) {
        let from = self.tcp;
        let e = from.error_to(&to);
        let lin = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
        let ang = (e[3] * e[3] + e[4] * e[4] + e[5] * e[5]).sqrt();
        // Pure rotations are timed on the angle, as if v and a were rad/s and rad/s².
        let length = lin.max(ang * 0.1);
        let v = v.clamp(1e-4, self.cfg.max_tcp_speed);
        let a = a.clamp(1e-3, self.cfg.max_tcp_accel);
        self.target = to;
        self.motion = if length < 1e-9 {
            Motion::Idle
        } else {
            Motion::Linear { from, to, length, v, a, s: 0.0, ds: 0.0 }
        };
    }

    pub(super) fn start_joint(&mut self, to: [f64; 6], v: f64, a: f64) {
        let from = self.q;
        let length = (0..6).map(|i| (to[i] - from[i]).abs()).fold(0.0, f64::max);
        let v = v.clamp(1e-4, self.cfg.max_joint_speed);
        let a = a.clamp(1e-3, self.cfg.max_joint_accel);
        self.target = fk(&to);
        self.motion = if length < 1e-9 {
            Motion::Idle
        } else {
            Motion::Joint { from, to, length, v, a, s: 0.0, ds: 0.0 }
        };
    }

    /// One step of a trapezoidal profile: path position `s`, speed `ds`, to reach `length`.
    fn profile(length: f64, v: f64, a: f64, s: &mut f64, ds: &mut f64, dt: f64) -> bool {
        let remaining = length - *s;
        // Brake when the distance needed to stop reaches what is left.
        let stop_dist = *ds * *ds / (2.0 * a);
        if stop_dist >= remaining {
            *ds = (*ds - a * dt).max(0.0);
            if *ds <= 0.0 || remaining <= 1e-12 {
                *ds = (2.0 * a * remaining.max(0.0)).sqrt().min(*ds);
            }
        } else {
            *ds = (*ds + a * dt).min(v);
        }
        *s = (*s + *ds * dt).min(length);
        let done = length - *s < 1e-9 || (*ds <= 1e-9 && remaining < 1e-6);
        if done {
            *s = length;
            *ds = 0.0;
        }
        done
    }

    pub(super) fn integrate_motion(&mut self, dt: f64) {
        let before = self.tcp;
        let q_before = self.q;
        match self.motion.clone() {
            Motion::Idle => {}
            Motion::Linear { from, to, length, v, a, mut s, mut ds } => {
                let done = Self::profile(length, v, a, &mut s, &mut ds, dt);
                let f = from.interpolate(&to, s / length);
                match ik(&f, &self.q) {
                    Some(q) => {
                        self.q = q;
                        self.tcp = fk(&q);
                        self.motion = if done {
                            Motion::Idle
                        } else {
                            Motion::Linear { from, to, length, v, a, s, ds }
                        };
                    }
                    None => {
                        self.log.push((1, "movel target not reachable: motion aborted".into()));
                        self.halt();
                    }
                }
            }
            Motion::Joint { from, to, length, v, a, mut s, mut ds } => {
                let done = Self::profile(length, v, a, &mut s, &mut ds, dt);
                let k = s / length;
                self.q = std::array::from_fn(|i| from[i] + k * (to[i] - from[i]));
                self.tcp = fk(&self.q);
                self.motion =
                    if done { Motion::Idle } else { Motion::Joint { from, to, length, v, a, s, ds } };
            }
            Motion::Speed { twist, a, until_s } => {
                let expired = until_s.is_some_and(|t| self.time_s >= t);
                let goal = if expired { [0.0; 6] } else { twist };
                self.ramp_twist(goal, a, dt);
                if expired && self.twist.iter().all(|x| x.abs() < 1e-12) {
                    self.motion = Motion::Idle;
                }
            }
            Motion::Stop { decel } => {
                self.ramp_twist([0.0; 6], decel, dt);
                if self.twist.iter().all(|x| x.abs() < 1e-12) {
                    self.motion = Motion::Idle;
                }
            }
        }
        if matches!(self.motion, Motion::Speed { .. } | Motion::Stop { .. }) {
            self.apply_twist(dt);
        }
        // The reported twist and joint speeds are the finite differences of the motion.
        if !matches!(self.motion, Motion::Speed { .. } | Motion::Stop { .. }) {
            let e = before.error_to(&self.tcp);
            self.twist = std::array::from_fn(|i| e[i] / dt);
            if matches!(self.motion, Motion::Idle) && self.tcp == before {
                self.twist = [0.0; 6];
            }
        }
        self.qd = std::array::from_fn(|i| (self.q[i] - q_before[i]) / dt);
    }

    fn ramp_twist(&mut self, goal: [f64; 6], a: f64, dt: f64) {
        let a = a.clamp(1e-3, self.cfg.max_tcp_accel);
        let diff: [f64; 6] = std::array::from_fn(|i| goal[i] - self.twist[i]);
        let n = diff[..3]
            .iter()
            .map(|x| x * x)
            .sum::<f64>()
            .sqrt()
            .max(diff[3..].iter().map(|x| x * x).sum::<f64>().sqrt() * 0.1);
        let k = if n <= a * dt || n < 1e-15 { 1.0 } else { a * dt / n };
        for (t, d) in self.twist.iter_mut().zip(diff) {
            *t += k * d;
        }
        // Clamp the linear speed.
        let lin = self.twist[..3].iter().map(|x| x * x).sum::<f64>().sqrt();
        if lin > self.cfg.max_tcp_speed {
            let s = self.cfg.max_tcp_speed / lin;
            for x in self.twist.iter_mut().take(3) {
                *x *= s;
            }
        }
    }

    fn apply_twist(&mut self, dt: f64) {
        let t = self.twist;
        let pos = std::array::from_fn(|i| self.tcp.pos[i] + t[i] * dt);
        let drot = robot_ur5e::kinematics::rotvec_to_mat([t[3] * dt, t[4] * dt, t[5] * dt]);
        let rot = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..3).map(|k| drot[i][k] * self.tcp.rot[k][j]).sum())
        });
        let f = Frame { pos, rot };
        match ik(&f, &self.q) {
            Some(q) => {
                self.q = q;
                self.tcp = fk(&q);
            }
            None => {
                self.log.push((1, "speed motion left the reachable space: stopped".into()));
                self.halt();
            }
        }
    }
}
