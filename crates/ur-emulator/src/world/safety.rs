//! Robot and safety modes: whether the arm may move, power off, protective stops and their
//! unlocking, and the status bits RTDE reports for them.

use super::World;
use robot_ur5e::fields::modes;

impl World {
    /// Whether the arm may move.
    pub fn can_move(&self) -> bool {
        self.robot_mode == modes::ROBOT_RUNNING && self.safety_mode == modes::SAFETY_NORMAL
    }

    /// Powers the arm down (dashboard `power off`).
    pub fn power_off(&mut self) {
        self.halt();
        self.end_program("power off");
        self.robot_mode = modes::ROBOT_POWER_OFF;
    }

    /// Triggers a protective stop: motion halts at once and the program stops.
    pub fn protective_stop(&mut self) {
        self.safety_mode = modes::SAFETY_PROTECTIVE_STOP;
        self.protective_since_s = Some(self.time_s);
        self.halt();
        self.end_program("protective stop");
    }

    /// The dashboard's `unlock protective stop`: refused during the first seconds.
    pub fn unlock_protective_stop(&mut self) -> bool {
        match self.protective_since_s {
            Some(t) if self.time_s - t < self.cfg.unlock_delay_s => false,
            _ => {
                self.protective_since_s = None;
                if self.safety_mode == modes::SAFETY_PROTECTIVE_STOP {
                    self.safety_mode = modes::SAFETY_NORMAL;
                }
                true
            }
        }
    }

    /// `robot_status_bits`: power on, program running.
    pub fn robot_status_bits(&self) -> u32 {
        let mut b = 0;
        if self.robot_mode >= 4 {
            b |= modes::STATUS_POWER_ON;
        }
        if self.running.is_some() {
            b |= modes::STATUS_PROGRAM_RUNNING;
        }
        b
    }

    /// `safety_status_bits`.
    pub fn safety_status_bits(&self) -> u32 {
        match self.safety_mode {
            modes::SAFETY_NORMAL => modes::SAFETY_BIT_NORMAL,
            modes::SAFETY_PROTECTIVE_STOP => modes::SAFETY_BIT_PROTECTIVE_STOP,
            m => 1 << (m - 1).clamp(0, 10),
        }
    }
}
