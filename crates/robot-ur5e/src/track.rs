//! The track: what the control program is generated from and what the safety envelope polices.
//!
//! A track is the line of cells the TCP moves along ([`ControlScriptConfig`]: the pose over
//! cell 0, the axis, the cell length and count), the [`MotionLimits`] of its moves, the
//! register range of the protocol, the watchdog rate and the tool on the flange. It is read
//! from the operator's track file, and every field has a bound ([`ControlScriptConfig::validate`],
//! a [`TrackError`] naming the field).
//!
//! This module is a leaf: it imports no other module of the crate. [`crate::control`] turns a
//! track into URScript and [`crate::safety`] checks one against the cell's safety file; both
//! read it here, so neither of them imports the other.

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

/// A track file field outside its bounds.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TrackError {
    /// The field and what it must be.
    #[error("track: `{field}` = {value} is not {bound}")]
    Field {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        bound: &'static str,
    },
}

/// The slowest watchdog a track may ask for (Hz): the arm stops within 200 ms of silence.
pub const MIN_WATCHDOG_HZ: f64 = 5.0;
/// The fastest watchdog (Hz): the RTDE rate of a CB3 controller.
pub const MAX_WATCHDOG_HZ: f64 = 125.0;
/// The longest cell (m).
pub const MAX_CELL_M: f64 = 0.1;
/// The most cells a track may have.
pub const MAX_CELLS: i32 = 1000;
/// The highest register offset (the protocol uses four registers of the 48).
pub const MAX_REGISTER_OFFSET: usize = 44;

/// The tool on the flange, as the program sets it before its first move (`set_tcp`,
/// `set_payload`), so that the controller's TCP and its collision detection match the finger.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolConfig {
    /// The TCP in the flange frame (`[x, y, z, rx, ry, rz]`), at most 0.5 m from the flange.
    pub tcp: [f64; 6],
    /// Payload mass (kg), within [0, 5] (a UR5e carries 5 kg).
    pub payload_kg: f64,
    /// Payload centre of gravity in the flange frame (m), at most 0.5 m from the flange.
    pub cog_m: [f64; 3],
}

/// What the program is generated from.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlScriptConfig {
    /// TCP pose over cell 0 (`[x, y, z, rx, ry, rz]`, base frame).
    pub origin: [f64; 6],
    /// Unit vector from cell 0 towards the last cell.
    pub axis: [f64; 3],
    /// Cell length in metres.
    pub cell_m: f64,
    /// Number of cells (41 in the Finger domain).
    pub n_cells: i32,
    /// Speed, acceleration and stop deceleration of the moves.
    pub limits: MotionLimits,
    /// First register of the protocol (24: the upper range).
    pub register_offset: usize,
    /// Watchdog: the program stops when the heartbeat is not rewritten at this rate (Hz).
    pub watchdog_hz: f64,
    /// The tool's TCP and payload, set by the program; `None` keeps the controller's
    /// (refused for a real controller by `experiments robot`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool: Option<ToolConfig>,
}

impl ControlScriptConfig {
    /// Checks every field against its bounds; the error names the field.
    pub fn validate(&self) -> Result<(), TrackError> {
        let bad = |field, value: f64, bound| Err(TrackError::Field { field, value, bound });
        for (i, &v) in self.origin.iter().enumerate() {
            if !v.is_finite() {
                let field = ["origin[0]", "origin[1]", "origin[2]", "origin[3]", "origin[4]", "origin[5]"][i];
                return bad(field, v, "a finite number");
            }
        }
        let norm = self.axis.iter().map(|a| a * a).sum::<f64>().sqrt();
        if !(norm.is_finite() && (norm - 1.0).abs() <= 1e-6) {
            return bad("axis", norm, "a unit vector (its length must be 1 within 1e-6)");
        }
        if !(self.cell_m.is_finite() && self.cell_m > 0.0 && self.cell_m <= MAX_CELL_M) {
            return bad("cell_m", self.cell_m, "within (0, 0.1] m");
        }
        if !(2..=MAX_CELLS).contains(&self.n_cells) {
            return bad("n_cells", f64::from(self.n_cells), "within [2, 1000]");
        }
        if self.register_offset > MAX_REGISTER_OFFSET {
            return bad("register_offset", self.register_offset as f64, "within [0, 44]");
        }
        if !(self.watchdog_hz.is_finite() && (MIN_WATCHDOG_HZ..=MAX_WATCHDOG_HZ).contains(&self.watchdog_hz))
        {
            return bad("watchdog_hz", self.watchdog_hz, "within [5, 125] Hz");
        }
        let l = &self.limits;
        for (field, v) in
            [("limits.speed", l.speed), ("limits.accel", l.accel), ("limits.stop_decel", l.stop_decel)]
        {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "a positive number");
            }
        }
        if let Some(t) = &self.tool {
            let reach = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !(t.tcp.iter().all(|x| x.is_finite()) && reach(&t.tcp[..3]) <= 0.5) {
                return bad("tool.tcp", reach(&t.tcp[..3]), "finite and within 0.5 m of the flange");
            }
            if !(t.payload_kg.is_finite() && (0.0..=5.0).contains(&t.payload_kg)) {
                return bad("tool.payload_kg", t.payload_kg, "within [0, 5] kg");
            }
            if !(t.cog_m.iter().all(|x| x.is_finite()) && reach(&t.cog_m) <= 0.5) {
                return bad("tool.cog_m", reach(&t.cog_m), "finite and within 0.5 m of the flange");
            }
        }
        Ok(())
    }

    /// The TCP position over `cell`.
    pub fn cell_position(&self, cell: i32) -> [f64; 3] {
        std::array::from_fn(|i| self.origin[i] + f64::from(cell) * self.cell_m * self.axis[i])
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A valid track of 41 cells, 2 cm apart, along y; `control`'s tests use it too.
    pub(crate) fn cfg() -> ControlScriptConfig {
        ControlScriptConfig {
            origin: [-0.5, -0.5, 0.2, 0.0, 3.0, 0.0],
            axis: [0.0, 1.0, 0.0],
            cell_m: 0.02,
            n_cells: 41,
            limits: MotionLimits { speed: 0.05, accel: 0.5, stop_decel: 2.0 },
            register_offset: 24,
            watchdog_hz: 10.0,
            tool: None,
        }
    }

    #[test]
    fn every_field_has_a_bound_and_the_error_names_it() {
        assert_eq!(cfg().validate(), Ok(()));
        let field = |c: ControlScriptConfig| match c.validate() {
            Err(TrackError::Field { field, .. }) => field,
            Ok(()) => "ok",
        };
        let mut c = cfg();
        c.axis = [0.0, 0.9, 0.0];
        assert_eq!(field(c), "axis");
        let mut c = cfg();
        c.watchdog_hz = 0.01;
        assert_eq!(field(c), "watchdog_hz");
        let mut c = cfg();
        c.watchdog_hz = 0.0;
        assert_eq!(field(c), "watchdog_hz");
        let mut c = cfg();
        c.n_cells = 0;
        assert_eq!(field(c), "n_cells");
        let mut c = cfg();
        c.register_offset = 45;
        assert_eq!(field(c), "register_offset");
        let mut c = cfg();
        c.cell_m = -0.02;
        assert_eq!(field(c), "cell_m");
        let mut c = cfg();
        c.origin[4] = f64::NAN;
        assert_eq!(field(c), "origin[4]");
        let mut c = cfg();
        c.limits.stop_decel = 0.0;
        assert_eq!(field(c), "limits.stop_decel");
        let mut c = cfg();
        c.tool = Some(ToolConfig { tcp: [0.0, 0.0, 0.15, 0.0, 0.0, 0.0], payload_kg: 7.0, cog_m: [0.0; 3] });
        assert_eq!(field(c), "tool.payload_kg");
        let e = TrackError::Field { field: "watchdog_hz", value: 0.01, bound: "within [5, 125] Hz" };
        assert_eq!(e.to_string(), "track: `watchdog_hz` = 0.01 is not within [5, 125] Hz");
    }
}
