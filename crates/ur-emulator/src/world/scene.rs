//! The scene: the finger on the tool and the two bumps on the table, which follow
//! `finger-sim`'s rules at every cell crossing.

use finger_sim::{Action, BumpPair, CART_MAX, Theta, transition};

use super::{Push, SceneState, World};

impl World {
    /// The scene.
    pub fn scene(&self) -> SceneState {
        SceneState {
            state: self.scene,
            on_track: self.on_track,
            stiffness: self.stiffness,
            placed: self.placed,
        }
    }

    /// Every push since the last placement.
    pub fn pushes(&self) -> &[Push] {
        &self.pushes
    }

    /// Puts the bumps at `(left, right)` (the operator's job between episodes).
    pub fn place_bumps(&mut self, left: u8, right: u8) -> Result<(), String> {
        let pair = BumpPair { left, right };
        if !pair.is_legal() {
            return Err(format!("bumps at {left} and {right} are not a legal pair"));
        }
        self.placed = pair;
        self.scene.bumps = pair;
        self.pushes.clear();
        // A finger standing on a bump is deflected; say it brushed it moving left.
        if pair.under(self.scene.cart) {
            if self.scene.theta == Theta::Zero {
                self.scene.theta = Theta::Pos;
            }
        } else {
            self.relax_if_soft();
        }
        Ok(())
    }

    /// Sets the finger joint stiffnesses (the bridge's `set_rdda_stiffness`).
    pub fn set_stiffness(&mut self, s: [f64; 2]) {
        self.stiffness = s;
        self.relax_if_soft();
    }

    /// The finger joint positions (rad) as the bridge reports them, faults applied.
    pub fn finger_positions(&mut self) -> [f64; 2] {
        if let Some(stuck) = self.faults.stuck_finger {
            return [stuck, self.finger_origin[1]];
        }
        let deflection = match self.scene.theta {
            Theta::Neg => -self.cfg.deflection_rad,
            Theta::Zero => 0.0,
            Theta::Pos => self.cfg.deflection_rad,
        };
        let mut a = self.finger_origin[0] + if self.on_track { deflection } else { 0.0 };
        if self.faults.finger_noise_rad > 0.0 {
            a += self.faults.finger_noise_rad * self.gauss();
        }
        [a, self.finger_origin[1]]
    }

    /// Freezes (or, with `false`, releases) the finger reading at its current value.
    pub fn set_stuck_finger(&mut self, stuck: bool) {
        self.faults.stuck_finger = if stuck { Some(self.finger_positions()[0]) } else { None };
    }

    /// A compliant finger off a bump springs back to pointing down; a stiff one holds its
    /// angle (that is what keeps a stale deflection in the Finger domain).
    pub(super) fn relax_if_soft(&mut self) {
        let soft = self.stiffness[0] < self.cfg.stiff_threshold;
        if soft && !self.scene.bumps.under(self.scene.cart) {
            self.scene.theta = Theta::Zero;
        }
    }

    pub(super) fn update_scene(&mut self, initial: bool) {
        let (along, off) = self.cfg.track.locate(self.tcp.pos);
        let on = off <= self.cfg.track.band_m && (-0.5..=f64::from(CART_MAX) + 0.5).contains(&along);
        let cell = along.round().clamp(0.0, f64::from(CART_MAX)) as u8;
        if !on {
            self.on_track = false;
            return;
        }
        if !self.on_track || initial {
            // Lowered onto the track: no crossing happened, the finger lands where it is.
            self.on_track = true;
            self.scene.cart = cell;
            self.scene.theta = if self.scene.bumps.under(cell) { Theta::Pos } else { Theta::Zero };
            return;
        }
        while self.scene.cart != cell {
            let right = cell > self.scene.cart;
            let stiff = self.stiffness[0] >= self.cfg.stiff_threshold;
            let action = match (right, stiff) {
                (false, false) => Action::LeftSoft,
                (false, true) => Action::LeftHard,
                (true, false) => Action::RightSoft,
                (true, true) => Action::RightHard,
            };
            let before = self.scene.bumps;
            self.scene = transition(self.scene, action);
            if self.scene.bumps != before {
                self.pushes.push(Push { before, after: self.scene.bumps });
                self.log.push((3, format!("bump pushed: {before:?} -> {:?}", self.scene.bumps)));
            }
        }
    }
}
