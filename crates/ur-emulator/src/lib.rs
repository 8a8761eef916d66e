//! A UR controller emulator on loopback: RTDE (30004), Dashboard (29999), the script ports
//! (30001–30003) and the authors' finger bridge (UDP), all served from one [`World`].
//!
//! It is faithful where clients can tell: the same codec as the driver (`robot-ur5e`), UR's
//! exact field types, input recipe ids counted from 1 per connection, `NOT_FOUND` and `IN_USE`
//! answers, input ownership released on disconnect, inputs applied with and without START,
//! outputs streamed at the requested rate (at most 500 Hz, 125 Hz for a 3.x version), a
//! plausible `timestamp`, several clients at once. Programs are recognised by name and
//! emulated: ur_rtde's `rtde_control` script (its register protocol) and ours
//! ([`robot_ur5e::control`]). The world's table plays `finger-sim`'s rules: the finger on the
//! tip, two bumps that move as the simulator's `transition` moves them.
//! Faults are switched on through [`EmulatorHandle`] (tests) or the Dashboard's `emulator`
//! commands (the CLI), which a real controller would not understand.
//! Every program run is recorded with the command words it received ([`ProgramRun`], the
//! Dashboard's `emulator programs`), so that a check in another process (ur_rtde's script
//! left behind by a killed client, `tests/ur_rtde/foreign_script.py`) can tell which program
//! was commanded.
//!
//! It is an unauthenticated fake controller, so it binds loopback addresses only
//! ([`EmulatorError::NotLoopback`]) and serves at most [`MAX_CONNECTIONS`] connections per
//! port at a time.
//!
//! This crate is the controller side only and has no command line: the `ur-emulator`
//! binary that serves it on an address is in `ur-tools`. A user of the driver alone does not
//! compile it. [`EmulatorHandle`] is a [`robot_ur5e::env::Scene`] (the emulated table) and
//! [`EmulatorFinger`] a [`robot_ur5e::finger::Finger`], so a `RobotEnv` runs on it in process.

#![warn(clippy::unwrap_used, clippy::expect_used)]

mod dashboard;
mod finger;
mod rtde;
mod script;
mod world;

use std::io;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub use dashboard::dashboard_reply;
pub use finger::EmulatorFinger;
pub use script::{compile_error, recognise_program};
pub use world::{
    Faults, MAX_RECORDED_COMMANDS, MAX_RECORDED_RUNS, Program, ProgramRun, Push, SceneState, Track,
    WatchdogAction, World, WorldConfig, ur_rtde_cmd,
};

use finger_sim::BumpPair;
use robot_ur5e::codec::ControllerVersion;
use robot_ur5e::env::{Scene, SceneError};

/// The most connections one port of the emulator serves at a time; more are closed at once.
pub const MAX_CONNECTIONS: usize = 16;

/// Why the emulator did not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmulatorError {
    /// The address is not a loopback address.
    #[error(
        "refusing to serve the emulator on {0}: it is an unauthenticated fake controller, so it binds loopback addresses only (127.0.0.0/8 or ::1)"
    )]
    NotLoopback(IpAddr),
    /// Binding or starting a thread failed.
    #[error("emulator: {0}")]
    Io(#[from] io::Error),
}

/// Ports and versions of the emulator.
#[derive(Clone, Debug, PartialEq)]
pub struct EmulatorConfig {
    /// The address every port binds to (give each emulator its own loopback address, such as
    /// 127.0.0.2, to serve clients that cannot be told a port).
    pub bind: IpAddr,
    /// RTDE port (30004; 0 picks a free one).
    pub rtde_port: u16,
    /// Dashboard port (29999).
    pub dashboard_port: u16,
    /// Primary client port (30001).
    pub primary_port: u16,
    /// Secondary client port (30002).
    pub secondary_port: u16,
    /// Real-time client port (30003).
    pub realtime_port: u16,
    /// The finger bridge's UDP port (the authors' bridge listens on 56800).
    pub finger_port: u16,
    /// What `v` and `PolyscopeVersion` answer.
    pub controller: ControllerVersion,
    /// What `get serial number` answers.
    pub serial: String,
    /// The arm, the finger and the table.
    pub world: WorldConfig,
    /// Start powered off (the operator must `power on` and `brake release`), as a real arm.
    pub start_powered_off: bool,
}

impl EmulatorConfig {
    /// The standard ports on `bind`.
    pub fn standard(bind: IpAddr) -> EmulatorConfig {
        EmulatorConfig {
            bind,
            rtde_port: 30004,
            dashboard_port: 29999,
            primary_port: 30001,
            secondary_port: 30002,
            realtime_port: 30003,
            finger_port: 56800,
            controller: ControllerVersion { major: 5, minor: 11, bugfix: 0, build: 0 },
            serial: "20205500000".to_owned(),
            world: WorldConfig::default(),
            start_powered_off: false,
        }
    }

    /// Every port 0 on 127.0.0.1: what tests use, so that they can run side by side.
    pub fn ephemeral() -> EmulatorConfig {
        EmulatorConfig {
            rtde_port: 0,
            dashboard_port: 0,
            primary_port: 0,
            secondary_port: 0,
            realtime_port: 0,
            finger_port: 0,
            ..EmulatorConfig::standard(IpAddr::V4(Ipv4Addr::LOCALHOST))
        }
    }
}

/// The track file of the emulated cell: its bump track under the tool orientation of its home
/// pose, 41 cells, `limits`, registers from 24, a 10 Hz watchdog, and its tool (the emulated
/// finger: TCP at the flange, 0.5 kg 5 cm out; the emulator's kinematics report the flange).
pub fn cell_track(
    world: &WorldConfig,
    limits: robot_ur5e::track::MotionLimits,
) -> robot_ur5e::track::ControlScriptConfig {
    let t = world.track;
    let home = robot_ur5e::kinematics::fk(&world.home_q).to_pose();
    robot_ur5e::track::ControlScriptConfig {
        origin: [t.origin[0], t.origin[1], t.origin[2], home[3], home[4], home[5]],
        axis: t.axis,
        cell_m: t.cell_m,
        n_cells: i32::from(finger_sim::CART_MAX) + 1,
        limits,
        register_offset: 24,
        watchdog_hz: 10.0,
        tool: Some(robot_ur5e::track::ToolConfig { tcp: [0.0; 6], payload_kg: 0.5, cog_m: [0.0, 0.0, 0.05] }),
    }
}

/// The safety file of the emulated cell, as an operator would write it for this table: the
/// workspace box 5 cm around the emulator's bump track (its world, never a track file), the
/// emulator's fast limits as maxima (1 m/s, 50 m/s²), a 2 cm stopping distance, 0.05 rad of
/// orientation and 5 mm of sideways tolerance.
pub fn cell_safety(world: &WorldConfig) -> robot_ur5e::safety::SafetyConfig {
    let t = world.track;
    let a = t.origin;
    let b = t.cell_position(f64::from(finger_sim::CART_MAX));
    robot_ur5e::safety::SafetyConfig {
        workspace: robot_ur5e::safety::Workspace {
            min: std::array::from_fn(|i| a[i].min(b[i]) - 0.05),
            max: std::array::from_fn(|i| a[i].max(b[i]) + 0.05),
        },
        max: robot_ur5e::track::MotionLimits { speed: 1.0, accel: 50.0, stop_decel: 50.0 },
        max_stop_distance_m: 0.02,
        orientation_tolerance_rad: 0.05,
        lateral_tolerance_m: 0.005,
    }
}

/// Where the emulator's services listen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EmulatorAddrs {
    /// RTDE.
    pub rtde: SocketAddr,
    /// Dashboard.
    pub dashboard: SocketAddr,
    /// Primary client (script).
    pub primary: SocketAddr,
    /// Secondary client (script).
    pub secondary: SocketAddr,
    /// Real-time client (script).
    pub realtime: SocketAddr,
    /// Finger bridge (UDP).
    pub finger: SocketAddr,
}

#[derive(Debug)]
struct Shared {
    stop: AtomicBool,
    next_conn: AtomicU64,
    cfg: EmulatorConfig,
    /// RTDE connections open now.
    rtde_clients: AtomicU64,
    /// Control cycles run so far; streamers wait on `tick_cv` for the next one.
    tick: Mutex<u64>,
    tick_cv: Condvar,
    /// Every RTDE connection, for the control cycle to sample.
    conns: Mutex<Vec<std::sync::Weak<rtde::ConnShared>>>,
}

/// Access to a running emulator's world: faults, the scene, the arm's state.
#[derive(Clone, Debug)]
pub struct EmulatorHandle {
    world: Arc<Mutex<World>>,
    shared: Arc<Shared>,
}

fn lock(world: &Mutex<World>) -> MutexGuard<'_, World> {
    // A panic in a server thread must not take the emulator's state with it.
    world.lock().unwrap_or_else(|e| e.into_inner())
}

impl EmulatorHandle {
    /// Runs `f` on the world under its lock.
    pub fn with_world<T>(&self, f: impl FnOnce(&mut World) -> T) -> T {
        f(&mut lock(&self.world))
    }

    /// Places the bumps (the operator's job between episodes).
    pub fn place_bumps(&self, left: u8, right: u8) -> Result<(), String> {
        self.with_world(|w| w.place_bumps(left, right))
    }

    /// The scene.
    pub fn scene(&self) -> SceneState {
        self.with_world(|w| w.scene())
    }

    /// Triggers a protective stop.
    pub fn protective_stop(&self) {
        self.with_world(World::protective_stop);
    }

    /// Closes every open connection (RTDE, Dashboard, script); new ones are accepted.
    pub fn drop_connections(&self) {
        self.with_world(|w| w.drop_generation += 1);
    }

    /// Freezes the finger reading (or releases it).
    pub fn set_stuck_finger(&self, stuck: bool) {
        self.with_world(|w| w.set_stuck_finger(stuck));
    }

    /// Noise on the finger reading (rad, standard deviation).
    pub fn set_finger_noise(&self, sigma_rad: f64) {
        self.with_world(|w| w.faults.finger_noise_rad = sigma_rad.max(0.0));
    }

    /// Noise on the reported TCP position (m, standard deviation).
    pub fn set_pose_noise(&self, sigma_m: f64) {
        self.with_world(|w| w.faults.pose_noise_m = sigma_m.max(0.0));
    }

    /// A constant offset on the reported TCP position (m).
    pub fn set_pose_offset(&self, offset_m: [f64; 3]) {
        self.with_world(|w| w.faults.pose_offset_m = offset_m);
    }

    /// Stale data: from now on `timestamp` and `actual_TCP_pose` keep their present values
    /// while the arm goes on moving.
    pub fn freeze_data(&self) {
        self.with_world(|w| w.faults.frozen = Some((w.time_s, w.tcp_pose())));
    }

    /// Delays every RTDE reply (not the samples) by `ms`.
    pub fn set_rtde_reply_delay(&self, ms: u64) {
        self.with_world(|w| w.faults.rtde_reply_delay_ms = ms);
    }

    /// Delays every finger bridge reply by `ms`.
    pub fn set_finger_reply_delay(&self, ms: u64) {
        self.with_world(|w| w.faults.finger_reply_delay_ms = ms);
    }

    /// Delays every Dashboard reply by `ms`.
    pub fn set_dashboard_reply_delay(&self, ms: u64) {
        self.with_world(|w| w.faults.dashboard_reply_delay_ms = ms);
    }

    /// Pauses the running program (as the Dashboard's `pause`).
    pub fn pause_program(&self) -> bool {
        self.with_world(World::pause_program)
    }

    /// Clears every fault (a protective stop is cleared by unlocking it).
    pub fn clear_faults(&self) {
        self.with_world(|w| w.faults = Faults::default());
    }

    /// Whether a program runs.
    pub fn program_running(&self) -> bool {
        self.with_world(|w| w.program_running())
    }

    /// Whether the arm moves.
    pub fn is_moving(&self) -> bool {
        self.with_world(|w| w.is_moving())
    }

    /// The TCP pose.
    pub fn tcp_pose(&self) -> [f64; 6] {
        self.with_world(|w| w.tcp_pose())
    }

    /// Number of RTDE connections open.
    pub fn rtde_clients(&self) -> u64 {
        self.shared.rtde_clients.load(Ordering::SeqCst)
    }
}

/// The emulated table as the robot environment's scene: the bumps are placed in the world,
/// and read back from it.
impl Scene for EmulatorHandle {
    fn place(&mut self, bumps: BumpPair) -> Result<(), SceneError> {
        self.place_bumps(bumps.left, bumps.right).map_err(SceneError::Refused)
    }

    fn bumps(&mut self) -> Result<BumpPair, SceneError> {
        Ok(self.scene().state.bumps)
    }
}

/// A running emulator; dropping it stops every thread.
#[derive(Debug)]
pub struct Emulator {
    addrs: EmulatorAddrs,
    handle: EmulatorHandle,
    threads: Vec<JoinHandle<()>>,
}

impl Emulator {
    /// Binds every port and starts serving; refuses an address that is not loopback.
    pub fn start(cfg: EmulatorConfig) -> Result<Emulator, EmulatorError> {
        if !cfg.bind.is_loopback() {
            return Err(EmulatorError::NotLoopback(cfg.bind));
        }
        let mut world = World::new(cfg.world.clone());
        if cfg.start_powered_off {
            world.power_off();
        }
        let bind = |port: u16| TcpListener::bind(SocketAddr::new(cfg.bind, port));
        let rtde = bind(cfg.rtde_port)?;
        let dashboard = bind(cfg.dashboard_port)?;
        let primary = bind(cfg.primary_port)?;
        let secondary = bind(cfg.secondary_port)?;
        let realtime = bind(cfg.realtime_port)?;
        let finger = UdpSocket::bind(SocketAddr::new(cfg.bind, cfg.finger_port))?;
        let addrs = EmulatorAddrs {
            rtde: rtde.local_addr()?,
            dashboard: dashboard.local_addr()?,
            primary: primary.local_addr()?,
            secondary: secondary.local_addr()?,
            realtime: realtime.local_addr()?,
            finger: finger.local_addr()?,
        };
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            next_conn: AtomicU64::new(1),
            cfg,
            rtde_clients: AtomicU64::new(0),
            tick: Mutex::new(0),
            tick_cv: Condvar::new(),
            conns: Mutex::new(Vec::new()),
        });
        let handle = EmulatorHandle { world: Arc::new(Mutex::new(world)), shared };
        let mut threads = Vec::new();
        let h = handle.clone();
        threads.push(std::thread::Builder::new().name("emu-sim".into()).spawn(move || run_sim(&h))?);
        for (listener, service) in [
            (rtde, Service::Rtde),
            (dashboard, Service::Dashboard),
            (primary, Service::Script),
            (secondary, Service::Script),
            (realtime, Service::Script),
        ] {
            let h = handle.clone();
            threads.push(
                std::thread::Builder::new()
                    .name("emu-accept".into())
                    .spawn(move || accept_loop(listener, service, h))?,
            );
        }
        let h = handle.clone();
        threads.push(
            std::thread::Builder::new()
                .name("emu-finger".into())
                .spawn(move || finger::serve_finger(finger, &h))?,
        );
        tracing::info!(target: "emulator", "serving RTDE on {}, dashboard on {}", addrs.rtde, addrs.dashboard);
        Ok(Emulator { addrs, handle, threads })
    }

    /// Where the services listen.
    pub fn addrs(&self) -> EmulatorAddrs {
        self.addrs
    }

    /// A handle on the world.
    pub fn handle(&self) -> EmulatorHandle {
        self.handle.clone()
    }

    /// An in-process finger on this emulator's tool.
    pub fn finger(&self) -> EmulatorFinger {
        EmulatorFinger::new(self.handle())
    }

    /// Stops serving and joins every thread.
    pub fn shutdown(&mut self) {
        self.handle.shared.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}

// ---------------------------------------------------------------------------- threads

/// The control cycle: 500 Hz, as an e-Series controller.
const CYCLE: Duration = Duration::from_millis(2);

fn run_sim(h: &EmulatorHandle) {
    let mut next = Instant::now();
    while !h.shared.stop.load(Ordering::SeqCst) {
        next += CYCLE;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else if now - next > Duration::from_millis(100) {
            // Far behind (a stopped process, a loaded machine): skip rather than race.
            next = now;
        }
        let log = h.with_world(|w| {
            w.tick(CYCLE.as_secs_f64());
            rtde::sample_connections(w, &h.shared.conns);
            std::mem::take(&mut w.log)
        });
        *h.shared.tick.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        h.shared.tick_cv.notify_all();
        for (level, text) in log {
            if level <= 1 {
                tracing::warn!(target: "emulator", "{text}");
            } else {
                tracing::info!(target: "emulator", "{text}");
            }
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Service {
    Rtde,
    Dashboard,
    Script,
}

/// Counts a connection while it lives.
struct ConnSlot(Arc<std::sync::atomic::AtomicUsize>);

impl Drop for ConnSlot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

fn accept_loop(listener: TcpListener, service: Service, h: EmulatorHandle) {
    if listener.set_nonblocking(true).is_err() {
        return;
    }
    let open = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    while !h.shared.stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, peer)) => {
                if open.load(Ordering::SeqCst) >= MAX_CONNECTIONS {
                    tracing::warn!(
                        target: "emulator",
                        "{service:?}: refusing a connection from {peer}: {MAX_CONNECTIONS} already open"
                    );
                    let _ = stream.shutdown(std::net::Shutdown::Both);
                    continue;
                }
                open.fetch_add(1, Ordering::SeqCst);
                let slot = ConnSlot(open.clone());
                if stream.set_nonblocking(false).is_err() {
                    continue;
                }
                let _ = stream.set_nodelay(true);
                let h2 = h.clone();
                let conn = h.shared.next_conn.fetch_add(1, Ordering::SeqCst);
                tracing::debug!(target: "emulator", "{service:?} connection {conn} from {peer}");
                let spawned =
                    std::thread::Builder::new().name(format!("emu-{service:?}-{conn}")).spawn(move || {
                        let _slot = slot;
                        match service {
                            Service::Rtde => {
                                h2.shared.rtde_clients.fetch_add(1, Ordering::SeqCst);
                                let r = rtde::serve_rtde(stream, &h2, conn);
                                h2.with_world(|w| w.release_inputs(conn));
                                h2.shared.rtde_clients.fetch_sub(1, Ordering::SeqCst);
                                if let Err(e) = r {
                                    tracing::debug!(target: "emulator", "RTDE connection {conn} ended: {e}");
                                }
                            }
                            Service::Dashboard => {
                                let _ = dashboard::serve_dashboard(stream, &h2);
                            }
                            Service::Script => {
                                let _ = script::serve_script(stream, &h2);
                            }
                        }
                    });
                if spawned.is_err() {
                    tracing::warn!(target: "emulator", "could not start a thread for connection {conn}");
                }
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(5)),
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

fn should_close(h: &EmulatorHandle, generation: u64) -> bool {
    h.shared.stop.load(Ordering::SeqCst) || h.with_world(|w| w.drop_generation) != generation
}
