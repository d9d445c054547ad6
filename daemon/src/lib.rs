//! The Waylink ground-station daemon.
//!
//! ```text
//! HTTP / WebSocket (api) ──requests──▶ session task (one per robot) ──bytes──▶ transport
//!        ▲                               │ SessionCore: handshake, heartbeats, liveness,
//!        └── status, poses, events ──────┘ uploads, commands, telemetry, run scoring
//!                                          store: missions and run reports on disk
//! ```
//!
//! - [`address`]: robot addresses (`serial:`, `tcp:`, `emulator:`).
//! - [`api`]: the HTTP and WebSocket API.
//! - [`clock`]: the wall clock for outgoing timestamps.
//! - [`config`]: flags over the TOML file over defaults.
//! - `live` (feature `foxglove`): the live Foxglove WebSocket server.
//! - [`session`]: the per-robot session, sans-IO core and async shell.
//! - [`plan`]: the PRM path planner.
//! - [`recording`]: MCAP recordings of runs (Foxglove schemas, raw link bytes).
//! - [`runs`]: live scoring of runs with the paper's metrics, and run reports.
//! - [`store`]: the data directory.
//! - [`topics`]: the Foxglove channels of recordings and the live server.

pub mod address;
pub mod api;
pub mod clock;
pub mod config;
#[cfg(feature = "foxglove")]
pub mod live;
pub mod plan;
pub mod recording;
pub mod runs;
pub mod session;
pub mod store;
pub mod topics;
