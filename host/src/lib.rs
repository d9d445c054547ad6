//! What Waylink's host programs (the daemon `waylinkd` and the `robot-emulator`) share, none
//! of which a robot runs:
//!
//! - [`logging`]: the log output of both binaries, text or JSON (`--log-format`);
//! - [`signal`]: waiting for SIGINT or SIGTERM;
//! - [`stream`]: the byte stream a robot link runs over;
//! - [`paths`]: the paper's built-in paths, and CSV or JSON path files;
//! - [`speed`]: the speed factor of a clock (an emulated robot's, a replay's).
//! - [`umbmark`]: the UMBmark odometry calibration (Borenstein and Feng), its maths alone.

pub mod logging;
pub mod paths;
pub mod signal;
pub mod speed;
pub mod stream;
pub mod umbmark;
