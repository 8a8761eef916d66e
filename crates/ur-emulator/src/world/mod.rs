//! The emulated controller's state and its 2 ms control cycle: the kinematic arm, the
//! registers, the running program, the finger on the tool and the two bumps on the table.
//!
//! The bumps follow `finger-sim`'s rules exactly: whenever the TCP, on the track, crosses into
//! a neighbouring cell, the world applies [`finger_sim::transition`] with the direction of the
//! crossing and the finger's stiffness at that moment. Moves of whole cells therefore produce
//! the simulator's trajectory; other motion is still defined (each crossing is one step).
//!
//! The state and its types are here, with [`World::new`] and [`World::tick`]; the behaviour is
//! split by concern: `motion` (moves and their profiles), `safety` (power, protective stops),
//! `registers` (RTDE inputs and outputs), `programs` (start, stop, pause), `watchdogs`, the two
//! program interpreters (`rtde_control`, ur_rtde's; `finger_cart`, ours) and `scene` (the finger
//! and the bumps).

mod finger_cart;
mod motion;
mod programs;
mod registers;
mod rtde_control;
mod safety;
mod scene;
mod watchdogs;

use std::collections::HashMap;

use finger_sim::{BumpPair, State, Theta};
use rand_pcg::Pcg64;
use rl_core::seed;

use robot_ur5e::fields::modes;
use robot_ur5e::kinematics::{Frame, fk};
use robot_ur5e::track::ControlScriptConfig;

pub use rtde_control::ur_rtde_cmd;

/// Where the bumps lie: a straight track of 41 cells on the table, in the base frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Track {
    /// TCP position over cell 0, in metres.
    pub origin: [f64; 3],
    /// Unit vector from cell 0 towards cell 40.
    pub axis: [f64; 3],
    /// Length of one cell, in metres.
    pub cell_m: f64,
    /// How far (m) the TCP may be from the track line and still touch the bumps.
    pub band_m: f64,
}

impl Track {
    /// The TCP position over `cell`.
    pub fn cell_position(&self, cell: f64) -> [f64; 3] {
        std::array::from_fn(|i| self.origin[i] + cell * self.cell_m * self.axis[i])
    }

    /// The position along the track in cells, and the distance from the track line in metres.
    pub fn locate(&self, p: [f64; 3]) -> (f64, f64) {
        let d: [f64; 3] = std::array::from_fn(|i| p[i] - self.origin[i]);
        let along = d[0] * self.axis[0] + d[1] * self.axis[1] + d[2] * self.axis[2];
        let off: f64 = (0..3).map(|i| (d[i] - along * self.axis[i]).powi(2)).sum::<f64>().sqrt();
        (along / self.cell_m, off)
    }
}

/// Physical settings of the emulated arm and finger.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorldConfig {
    /// Joint values at power-on.
    pub home_q: [f64; 6],
    /// The bump track.
    pub track: Track,
    /// The largest TCP speed the arm will run (m/s); faster requests are clamped.
    pub max_tcp_speed: f64,
    /// The largest TCP acceleration (m/s²).
    pub max_tcp_accel: f64,
    /// The largest joint speed (rad/s) of joint moves.
    pub max_joint_speed: f64,
    /// The largest joint acceleration (rad/s²).
    pub max_joint_accel: f64,
    /// Finger stiffness at or above which the finger counts as stiff. The authors' robot
    /// used 0.2 (soft) and 4 (stiff).
    pub stiff_threshold: f64,
    /// Finger deflection (rad) when brushing a bump; the authors' robot discretised at
    /// -0.11 and +0.12 rad.
    pub deflection_rad: f64,
    /// Seconds after a protective stop during which `unlock protective stop` is refused
    /// (5 s on a controller).
    pub unlock_delay_s: f64,
    /// Seed of the noise faults.
    pub seed: u64,
    /// `timestamp` at start (s): URCL waits for > 40 s before trusting a link.
    pub boot_time_s: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        let home_q = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];
        let home = fk(&home_q);
        // Cell 20 (the middle) under the home pose; the track runs along the base y axis.
        // Deviation from paper: the authors' robot had 15 cells of 8 cm; we keep the
        // simulator's 41 cells so the same policies apply, at 2 cm (0.8 m of track).
        let cell_m = 0.02;
        let axis = [0.0, 1.0, 0.0];
        let origin = std::array::from_fn(|i| home.pos[i] - 20.0 * cell_m * axis[i]);
        WorldConfig {
            home_q,
            track: Track { origin, axis, cell_m, band_m: 0.005 },
            max_tcp_speed: 1.0,
            max_tcp_accel: 50.0,
            max_joint_speed: std::f64::consts::PI,
            max_joint_accel: 40.0,
            stiff_threshold: 1.0,
            deflection_rad: 0.3,
            unlock_delay_s: 5.0,
            seed: 0,
            boot_time_s: 1000.0,
        }
    }
}

/// A motion the arm is executing.
#[derive(Clone, Debug, PartialEq)]
enum Motion {
    /// At rest.
    Idle,
    /// A straight line in Cartesian space with a trapezoidal speed profile.
    Linear { from: Frame, to: Frame, length: f64, v: f64, a: f64, s: f64, ds: f64 },
    /// Joint interpolation with a trapezoidal profile on the largest joint change.
    Joint { from: [f64; 6], to: [f64; 6], length: f64, v: f64, a: f64, s: f64, ds: f64 },
    /// A commanded TCP twist (speedL), reached with acceleration `a`, until `until_s`.
    Speed { twist: [f64; 6], a: f64, until_s: Option<f64> },
    /// Decelerating the current twist to rest.
    Stop { decel: f64 },
}

/// A watchdog installed by `rtde_set_watchdog`.
#[derive(Clone, Debug, PartialEq)]
struct Watchdog {
    field: String,
    min_frequency_hz: f64,
    action: WatchdogAction,
}

/// What a watchdog does when its field goes stale.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WatchdogAction {
    /// Only logs.
    Ignore,
    /// Pauses the program.
    Pause,
    /// Stops the program (and the arm).
    Stop,
}

/// One program run, as the Dashboard's `emulator programs` lists it: what a test outside the
/// process (the ur_rtde check) can ask afterwards about which program received which inputs.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ProgramRun {
    /// The program's name (`rtde_control`, `finger_cart`, a `.urp` file).
    pub name: String,
    /// Controller time at its start (s).
    pub started_s: f64,
    /// The TCP pose at its start.
    pub tcp_at_start: [f64; 6],
    /// Why it ended; `None` while it runs.
    pub ended: Option<String>,
    /// Each change of its command register (`input_int_register_<o>`) to a nonzero word while
    /// it ran: (controller time, word). At most [`MAX_RECORDED_COMMANDS`] are kept.
    pub commands: Vec<(f64, i32)>,
    /// Writes that changed a register ur_rtde's script reads its targets from
    /// (`input_double_register_<o>` to `<o+23>`) while it ran; always 0 for other programs.
    pub target_writes: u64,
}

/// The most command words one [`ProgramRun`] keeps.
pub const MAX_RECORDED_COMMANDS: usize = 4096;
/// The most program runs [`World::program_runs`] keeps (the oldest go first).
pub const MAX_RECORDED_RUNS: usize = 64;

/// A program the controller runs.
#[derive(Clone, Debug, PartialEq)]
pub enum Program {
    /// ur_rtde's control script, with its register offset (0 or 24).
    RtdeControl {
        /// Register offset.
        offset: usize,
    },
    /// Our control script, with the parameters [`robot_ur5e::control::parse_control_script`]
    /// read out of its text.
    FingerCart(ControlScriptConfig),
    /// Any other program: it is accepted and ends at once.
    Other {
        /// Its name.
        name: String,
    },
    /// A `.urp` program started with the Dashboard's `play`: it runs until `stop`.
    Urp {
        /// Its file name.
        name: String,
    },
}

#[derive(Clone, Debug, PartialEq)]
struct Running {
    program: Program,
    /// The command word handled last (ur_rtde protocol) or the sequence number (ours).
    busy: bool,
    last_cmd: i32,
    started_s: f64,
}

/// A record of a bump that moved, for tests and the log.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Push {
    /// Bumps before the step.
    pub before: BumpPair,
    /// Bumps after the step.
    pub after: BumpPair,
}

/// What the table and the finger look like now.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SceneState {
    /// The discrete state; `cart` is the TCP's cell (its last cell when off the track).
    pub state: State,
    /// Whether the TCP is on the track (touching the bumps).
    pub on_track: bool,
    /// The two finger joint stiffnesses.
    pub stiffness: [f64; 2],
    /// Bumps the episode started with (as last placed).
    pub placed: BumpPair,
}

/// The faults a test or an operator can switch on.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Faults {
    /// The finger reading is frozen at this value.
    pub stuck_finger: Option<f64>,
    /// Standard deviation of noise added to the finger reading (rad).
    pub finger_noise_rad: f64,
    /// Standard deviation of noise added to the reported TCP position (m).
    pub pose_noise_m: f64,
    /// A constant offset added to the reported TCP position (m): a TCP drifting off the
    /// track, or a wrong tool offset.
    pub pose_offset_m: [f64; 3],
    /// Stale data: `timestamp` and `actual_TCP_pose` keep these values while the arm moves
    /// on (a controller whose data stopped updating).
    pub frozen: Option<(f64, [f64; 6])>,
    /// The RTDE server answers every request this much later (ms).
    pub rtde_reply_delay_ms: u64,
    /// The finger bridge answers every request this much later (ms).
    pub finger_reply_delay_ms: u64,
    /// The Dashboard answers every command this much later (ms).
    pub dashboard_reply_delay_ms: u64,
    /// Every program is refused with a compile error (a controller that cannot run it).
    pub reject_programs: bool,
}

/// The whole emulated controller state.
#[derive(Debug)]
pub struct World {
    cfg: WorldConfig,
    /// Seconds since boot.
    pub time_s: f64,
    q: [f64; 6],
    qd: [f64; 6],
    tcp: Frame,
    twist: [f64; 6],
    target: Frame,
    motion: Motion,
    /// `robot_mode`.
    pub robot_mode: i32,
    /// `safety_mode`.
    pub safety_mode: i32,
    protective_since_s: Option<f64>,
    running: Option<Running>,
    /// Set when a program ends, so that `programState` can name it.
    pub last_program: String,
    in_int: [i32; 48],
    in_double: [f64; 48],
    in_bits: u128,
    out_int: [i32; 48],
    out_double: [f64; 48],
    out_bits: u128,
    speed_slider: f64,
    /// Input field → owning connection id.
    owners: HashMap<String, u64>,
    /// Input field → time of its last update (s).
    last_update: HashMap<String, f64>,
    watchdogs: Vec<Watchdog>,
    scene: State,
    on_track: bool,
    placed: BumpPair,
    stiffness: [f64; 2],
    finger_origin: [f64; 2],
    pushes: Vec<Push>,
    /// Faults in force.
    pub faults: Faults,
    rng: Pcg64,
    /// Text messages for the log (level, text), drained by the server.
    pub log: Vec<(u8, String)>,
    /// Incremented to make every connection close (the drop-connections fault).
    pub drop_generation: u64,
    /// Whether the dashboard reports remote control.
    pub remote_control: bool,
    loaded_program: Option<String>,
    /// The running program is paused (dashboard `pause`): `runtime_state` PAUSED, motion
    /// decelerates, commands wait.
    paused: bool,
    /// Command words ur_rtde's control script executed, in order (0, idle, left out).
    pub rtde_control_commands: Vec<i32>,
    /// Programs started so far.
    pub program_starts: u64,
    /// The last [`MAX_RECORDED_RUNS`] programs run, oldest first, with the command words each
    /// received.
    pub program_runs: Vec<ProgramRun>,
}

impl World {
    /// A powered, brake-released robot at its home pose, no program, bumps at 10 and 20.
    pub fn new(cfg: WorldConfig) -> World {
        let q = cfg.home_q;
        let tcp = fk(&q);
        let rng = seed::rng(cfg.seed, &[0x0e_u64]);
        let placed = BumpPair { left: 10, right: 20 };
        let mut w = World {
            time_s: cfg.boot_time_s,
            q,
            qd: [0.0; 6],
            tcp,
            twist: [0.0; 6],
            target: tcp,
            motion: Motion::Idle,
            robot_mode: modes::ROBOT_RUNNING,
            safety_mode: modes::SAFETY_NORMAL,
            protective_since_s: None,
            running: None,
            last_program: String::new(),
            in_int: [0; 48],
            in_double: [0.0; 48],
            in_bits: 0,
            out_int: [0; 48],
            out_double: [0.0; 48],
            out_bits: 0,
            speed_slider: 1.0,
            owners: HashMap::new(),
            last_update: HashMap::new(),
            watchdogs: Vec::new(),
            scene: State::new(Theta::Zero, 0, placed.left, placed.right),
            on_track: false,
            placed,
            stiffness: [1.0, 1.0],
            finger_origin: [0.0, 0.0],
            pushes: Vec::new(),
            faults: Faults::default(),
            rng,
            log: Vec::new(),
            drop_generation: 0,
            remote_control: true,
            loaded_program: None,
            paused: false,
            rtde_control_commands: Vec::new(),
            program_starts: 0,
            program_runs: Vec::new(),
            cfg,
        };
        w.update_scene(true);
        w
    }

    /// The configuration.
    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }

    /// Advances the world by `dt` seconds (one control cycle is 2 ms).
    pub fn tick(&mut self, dt: f64) {
        self.time_s += dt;
        self.check_watchdogs();
        self.run_program();
        if !self.can_move() {
            self.halt();
        }
        self.integrate_motion(dt);
        self.update_scene(false);
        self.relax_if_soft();
    }

    fn gauss(&mut self) -> f64 {
        // Box-Muller from two uniform draws of the seeded stream.
        let u1 = seed::unit_f64(&mut self.rng).max(1e-300);
        let u2 = seed::unit_f64(&mut self.rng);
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot_ur5e::fields;

    #[test]
    fn every_output_value_has_urs_type() {
        let mut w = World::new(WorldConfig::default());
        let mut names: Vec<String> = fields::tests_support::all_output_names();
        names.push("no_such_field".into());
        for n in &names {
            match (w.output_value(n), fields::output_type(n)) {
                (Some(v), Some(t)) => assert_eq!(v.data_type(), t, "{n}"),
                (None, None) => {}
                (v, t) => panic!("{n}: {v:?} vs {t:?}"),
            }
        }
    }

    #[test]
    fn motion_respects_the_speed_and_acceleration_limits() {
        let cfg = WorldConfig { max_tcp_speed: 0.25, max_tcp_accel: 2.0, ..WorldConfig::default() };
        let mut w = World::new(cfg);
        let mut p = w.tcp_pose();
        p[1] += 0.15;
        // Asked for 10 m/s and 1000 m/s²: clamped to the arm's limits.
        w.movel(p, 10.0, 1000.0);
        let (mut peak_v, mut peak_a, mut last_v) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..2000 {
            w.tick(0.002);
            let t = w.tcp_speed();
            let v = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
            peak_v = peak_v.max(v);
            peak_a = peak_a.max((v - last_v).abs() / 0.002);
            last_v = v;
        }
        assert!(peak_v <= 0.25 + 1e-6 && peak_v > 0.2, "peak speed {peak_v}");
        assert!(peak_a <= 2.0 * 1.05, "peak acceleration {peak_a}");
        assert!((w.tcp_pose()[1] - p[1]).abs() < 1e-6, "reached the target");
        assert!(!w.is_moving());
    }

    #[test]
    fn whole_cell_moves_follow_the_finger_rules() {
        let mut w = World::new(WorldConfig::default());
        w.place_bumps(22, 30).unwrap();
        let track = w.config().track;
        let pose = w.tcp_pose();
        let stiff_at = |w: &mut World, s: f64| w.set_stiffness([s, 1.0]);
        // From cell 20: soft right twice onto the bump at 22 deflects the finger negative.
        stiff_at(&mut w, 0.2);
        for cell in [21.0, 22.0] {
            let p = track.cell_position(cell);
            w.movel([p[0], p[1], p[2], pose[3], pose[4], pose[5]], 0.5, 20.0);
            for _ in 0..500 {
                w.tick(0.002);
            }
        }
        assert_eq!(w.scene().state.cart, 22);
        assert_eq!(w.scene().state.theta, Theta::Neg);
        assert!(w.finger_positions()[0] < -0.11);
        // Stiff right from on top of it with a Neg finger pushes it.
        stiff_at(&mut w, 4.0);
        let p = track.cell_position(23.0);
        w.movel([p[0], p[1], p[2], pose[3], pose[4], pose[5]], 0.5, 20.0);
        for _ in 0..500 {
            w.tick(0.002);
        }
        assert_eq!(w.pushes().len(), 1);
        assert_eq!(w.scene().state.bumps, BumpPair { left: 23, right: 30 });
    }

    #[test]
    fn program_runs_record_the_inputs_each_program_received() {
        use robot_ur5e::codec::Value;
        let mut w = World::new(WorldConfig::default());
        let pose = w.tcp_pose();
        w.start_program(Program::RtdeControl { offset: 24 }).unwrap();
        // A command word, repeated (one record), cleared (none), a target; registers below
        // the offset are not the script's.
        for (name, v) in [
            ("input_double_register_24", Value::Double(0.5)),
            ("input_double_register_24", Value::Double(0.5)),
            ("input_double_register_23", Value::Double(0.5)),
            ("input_int_register_24", Value::Int32(3)),
            ("input_int_register_24", Value::Int32(3)),
            ("input_int_register_24", Value::Int32(0)),
            ("input_int_register_25", Value::Int32(7)),
            ("input_int_register_0", Value::Int32(1)),
        ] {
            w.write_input(name, v);
        }
        w.tick(0.002);
        w.start_program(Program::Urp { name: "push.urp".into() }).unwrap();
        w.write_input("input_int_register_24", Value::Int32(1));
        let runs = &w.program_runs;
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[0].name, "rtde_control");
        assert_eq!(runs[0].tcp_at_start, pose);
        assert_eq!(runs[0].commands.iter().map(|c| c.1).collect::<Vec<_>>(), [3]);
        assert_eq!(runs[0].target_writes, 1);
        assert_eq!(runs[0].ended.as_deref(), Some("replaced by a new program"));
        assert!(runs[1].commands.is_empty() && runs[1].ended.is_none());
    }
}
