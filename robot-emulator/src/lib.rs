//! The Waylink robot emulator: a software e-puck that runs the portable firmware
//! (`waylink-firmware`, the control loop of Mathew & Hiremath (2018) and the robot end of the
//! Waylink protocol) on a host, behind an emulated link.
//!
//! Data flows from the link to the wheels:
//!
//! ```text
//! transport (PTY | serial | TCP | in-memory) ─▶ link (baud pacing, faults, robot clock)
//!   ─▶ waylink_firmware::Firmware (protocol, mission state, failsafe, telemetry)
//!   ─▶ waylink_firmware::control::Drive (docs/CONTROL.md: eqs 3–31, 200 Hz, 1 kHz ticks)
//! ```
//!
//! - [`sim`]: runs a path as fast as the CPU allows and scores it, with optional slip and
//!   start-pose error.
//! - [`link`]: the async robot host: link shaping (pacing, faults), the robot clock and
//!   connections.
//! - [`transport`]: PTY, serial device and TCP transports.
//! - [`options`]: emulator settings as CLI flags or `key=value` address options.
//! - [`plot`]: SVG plots of a simulated run.
//! - [`mopso`], [`tune`]: multi-objective particle swarm tuning of the controller gains.
//! - [`calibrate`]: UMBmark odometry calibration on the simulator, with its check.
//!
//! All but [`link`] and [`options`] come with the `tools` feature (on by default), as does
//! the `robot-emulator` binary; `waylinkd` builds only those two for its `emulator:` robots.

#[cfg(feature = "tools")]
pub mod calibrate;
pub mod link;
#[cfg(feature = "tools")]
pub mod mopso;
pub mod options;
#[cfg(feature = "tools")]
pub mod plot;
#[cfg(feature = "tools")]
pub mod sim;
#[cfg(feature = "tools")]
pub mod transport;
#[cfg(feature = "tools")]
pub mod tune;
