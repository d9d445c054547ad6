//! The Waylink robot emulator: a software e-puck that runs the control loop of
//! Mathew & Hiremath (2018) and speaks the Waylink wire protocol as real firmware would.
//!
//! Data flows from the link to the wheels:
//!
//! ```text
//! transport (PTY | serial | TCP | in-memory) ─▶ link::LinkShaper (baud pacing, faults)
//!   ─▶ firmware::Firmware (protocol, mission state, failsafe, telemetry)
//!   ─▶ control::Drive (docs/CONTROL.md: eqs 3–31, 200 Hz control, 1 kHz steppers)
//! ```
//!
//! - [`params`]: every parameter of the robot and controller, the paper's values as default.
//! - [`control`]: the control loop, pure and deterministic.
//! - [`metrics`]: the paper's tracking metrics, shared with the daemon's live scoring.
//! - [`sim`]: runs a path as fast as the CPU allows and scores it.
//! - [`paths`]: built-in paths, CSV/JSON files, validity rules.
//! - [`firmware`]: the robot side of the protocol, sans-IO.
//! - [`link`]: the async robot host: link shaping (pacing, faults) and connections.
//! - [`transport`]: PTY, serial device and TCP transports.
//! - [`options`]: emulator settings as CLI flags or `key=value` address options.
//! - [`plot`]: SVG plots of a simulated run.
//! - [`signal`]: waiting for SIGINT or SIGTERM.
//! - [`logging`]: the log output of both binaries, text or JSON (`--log-format`).
//! - [`mopso`], [`tune`]: multi-objective particle swarm tuning of the controller gains.

pub mod control;
pub mod firmware;
pub mod link;
pub mod logging;
pub mod metrics;
pub mod mopso;
pub mod options;
pub mod params;
pub mod paths;
pub mod plot;
pub mod signal;
pub mod sim;
pub mod transport;
pub mod tune;
