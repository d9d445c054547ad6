//! Odometry calibration by UMBmark (Borenstein and Feng, 1996): the robot drives a square n
//! times clockwise and n times counter-clockwise from a start mark, the operator measures
//! where it really stopped each time, and the two clusters of end-point errors give the
//! wheel-diameter ratio error E_d and the track-width error E_b; `apply` sets the corrected
//! geometry on the robot. The maths is `waylink_host::umbmark`'s; docs/CONTROL.md derives it
//! and docs/API.md gives the routes.
//!
//! ```text
//! API ──▶ shell (one step at a time) ──▶ core decides ──▶ session: set pose, upload, start,
//!            │                                              set parameters
//!            └──▶ store: the calibration after every step (its measurements and result)
//! ```
//!
//! - [`core`]: the procedure as a state machine, sans IO.
//! - [`square`]: whether the test square fits in the arena.
//! - [`geometry`]: the wheel diameters and track width among the controller parameters.
//! - [`shell`]: the async shell.

pub mod core;
pub mod geometry;
pub mod shell;
pub mod square;

pub use self::core::{Calibration, CalibrationError, Setup, Step};
pub use shell::Calibrations;
