//! The UR5e driver: an RTDE driver, the control program, the safety envelope, the finger
//! bridge and the robot environment that runs a trained Finger agent on an arm.
//!
//! This crate is not a learner and holds no belief filter: it moves an arm one cell at a time
//! and reads `(θ, x_c)` back. It is not an emulator and has no command line either: the
//! loopback controller emulator is the crate `ur-emulator`, and the binaries `ur` and
//! `ur-emulator` are in `ur-tools`, so a user of the driver compiles neither.
//!
//! Layers, bottom up:
//! - [`codec`]: the RTDE wire format (bytes only) and [`fields`], UR's field types;
//! - [`session`]: the client handshake and recipe state machine, fed packages and the time;
//! - [`client`], [`dashboard`], [`script`]: the sockets (RTDE 30004, Dashboard 29999, URScript
//!   30001–30003), each with a timeout on every read;
//! - [`track`]: the track the arm moves along (cells, motion limits, tool) and its bounds, a
//!   leaf that [`control`] and [`safety`] both read;
//! - [`control`]: our URScript control program and the register protocol it speaks;
//! - [`safety`]: the envelope every motion command passes through (robot and safety mode,
//!   workspace box, speed and acceleration limits, dry run);
//! - [`finger`]: the [`finger::Finger`] trait and the authors' UDP finger bridge;
//! - [`arm`] and [`env`](mod@env): the arm driver and [`env::RobotEnv`], an [`rl_core::Env`] with the
//!   simulator's observation type;
//! - [`kinematics`]: the UR5e's forward and inverse kinematics and its pose convention.
//!
//! Invariants:
//! - [`codec`] and [`session`] use no socket, clock, thread, sleep or file: clippy's
//!   `disallowed_types` and `disallowed_methods` (the crate's `clippy.toml`) are denied in both
//!   modules, so they are deterministic and fuzzable;
//! - bytes from the network never panic: they are [`codec::DecodeError`]s or typed errors of
//!   the layer that read them;
//! - no motion command reaches a transport without passing [`safety::SafetyEnvelope`];
//! - [`env::RobotEnv`] does not implement [`rl_core::Privileged`];
//! - no module imports a module that imports it back (`tests/house_rules.rs` checks the
//!   `crate::` paths of every module).

#![warn(clippy::unwrap_used, clippy::expect_used)]
// Sockets, clocks, threads and files are allowed in this crate but for `codec` and `session`,
// which deny them (the list is in the crate's clippy.toml): they stay sans-IO by construction.
#![allow(clippy::disallowed_types, clippy::disallowed_methods)]

pub mod arm;
pub mod client;
pub mod codec;
pub mod control;
pub mod dashboard;
pub mod env;
pub mod fields;
pub mod finger;
pub mod kinematics;
pub mod safety;
pub mod script;
pub mod session;
pub mod track;
