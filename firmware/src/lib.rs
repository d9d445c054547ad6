//! The Waylink robot firmware: everything a stepper-driven differential-drive robot runs to
//! follow waypoint missions from a Waylink ground station, as a portable `#![no_std]` crate
//! with no heap. The emulator (`waylink-robot`) runs this same code; a real board implements
//! the traits of [`board`] and calls four methods of [`Firmware`] (docs/FIRMWARE.md).
//!
//! From the link to the wheels:
//!
//! ```text
//! bytes ─▶ Firmware::receive (frames, handshake, commands, mission transfer, failsafe)
//!   ─▶ Firmware::tick at 1 kHz ─▶ control::Drive (docs/CONTROL.md: eqs 3–31)
//!   ─▶ board::Steppers (a step pulse per wheel)
//! Firmware::poll (telemetry, timers) ─▶ Firmware::transmit ─▶ board::LinkTx
//! ```
//!
//! - [`params`]: every parameter of the robot and controller, the paper's values as default,
//!   and the table of the twelve the ground station may set, with their ranges.
//! - [`control`]: the control loop, pure and deterministic.
//! - [`metrics`]: the paper's tracking metrics, computed by the robot over its run and by the
//!   ground station and the simulator with the same definitions.
//! - [`path`]: the rules every mission must meet.
//! - [`robot`]: the robot end of the protocol, sans-IO.
//! - [`board`]: what a board provides (steppers, the link's transmit side, a boot id).
//!
//! Float math beyond `core` comes from `libm`, so every target computes the same bits.
#![no_std]

#[cfg(test)]
extern crate std;

pub mod board;
pub mod control;
pub mod metrics;
pub mod params;
pub mod path;
pub mod robot;

pub use board::{BootIdSource, Direction, LinkTx, Steppers, Wheel};
pub use control::{Point, Pose};
pub use robot::{FailsafeAction, Firmware, FirmwareConfig};
