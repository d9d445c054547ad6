//! The Waylink ground-station daemon.
//!
//! ```text
//! HTTP / WebSocket (api) ──requests──▶ session task (one per robot) ──bytes──▶ transport
//!        ▲                               │ SessionCore decides (sans-IO): handshake,
//!        │                               │ heartbeats, liveness, uploads, commands,
//!        │                               │ telemetry, run lifecycle → bytes + effects
//!        └── status, poses, events ──────┤ the shell carries the effects out
//!                                        ▼
//!                      store: one writer thread (SQLite history, MCAP recordings)
//! ```
//!
//! - [`server`]: the daemon assembled, and [`server::run`], which serves it.
//! - [`access`]: the `Host`, `Origin` and token rules of the API and the Foxglove gate.
//! - [`address`]: robot addresses (`serial:`, `tcp:`, `emulator:`, `replay:`).
//! - [`api`]: the HTTP and WebSocket API.
//! - [`body_deadline`]: the deadline of a request's body.
//! - [`calibration`]: odometry calibration by UMBmark (the procedure; the maths is the host crate's).
//! - [`clock`]: the wall clock for outgoing timestamps, and a sleep to an optional deadline.
//! - [`config`]: flags over the TOML file over defaults.
//! - [`connections`]: the HTTP connection loop (connection limit, header and idle timeouts).
//! - [`fleet`]: the VDA 5050 gateway over MQTT (`--mqtt`).
//! - [`ids`]: mission and run ids, their hex form, and where new ones come from.
//! - `live` (feature `foxglove`): the live Foxglove WebSocket server.
//! - [`mission`]: missions as the daemon keeps them.
//! - [`session`]: the per-robot session, sans-IO core and async shell.
//! - [`plan`]: the PRM path planner.
//! - [`preflight`]: the checks of a start, which `--check-config` runs too.
//! - [`recording`]: MCAP recordings of runs (Foxglove schemas, raw link bytes).
//! - [`runs`]: live scoring of runs with the paper's metrics, and run reports.
//! - [`store`]: the data directory behind its writer thread.
//! - [`topics`]: the Foxglove channels of recordings and the live server.

pub mod access;
pub mod address;
pub mod api;
pub mod body_deadline;
pub mod calibration;
pub mod clock;
pub mod config;
pub mod connections;
pub mod fleet;
pub mod ids;
#[cfg(feature = "foxglove")]
pub mod live;
pub mod mission;
pub mod plan;
pub mod preflight;
pub mod recording;
pub mod runs;
pub mod server;
pub mod session;
pub mod store;
pub mod topics;
