//! The Waylink wire protocol, shared by the ground station and the robot.
//!
//! Data passes through three layers, none of which does IO or reads a clock:
//!
//! 1. [`message`]: the two message enums, [`GroundMessage`] (ground → robot) and
//!    [`RobotMessage`] (robot → ground), serialised with postcard.
//! 2. [`frame`]: a header (version, sequence number) and a CRC-16 around each body, COBS
//!    encoded and ended by `0x00`. [`FrameEncoder`] writes frames; [`FrameDecoder`] takes bytes in
//!    any slicing and yields verified frames, counting every kind of error.
//! 3. Exchanges on top of frames, as sans-IO state machines that take the current time in
//!    milliseconds: [`mission`] (atomic, windowed, verified mission upload), [`command`]
//!    (acknowledged, idempotent commands), [`liveness`] (heartbeats and link-lost detection).
//!
//! `#![no_std]`; the `alloc` feature adds the ground-side state machines that own their data
//! ([`MissionUploader`], [`CommandClient`]), and `std` (default) implies it. The wire format
//! is specified byte by byte in `docs/PROTOCOL.md`. With `std` comes [`sim`], a seeded
//! simulated link for tests and the robot emulator's fault injection.
#![no_std]

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod command;
pub mod frame;
pub mod liveness;
pub mod message;
pub mod mission;
pub mod retry;
#[cfg(feature = "std")]
pub mod sim;

#[cfg(feature = "alloc")]
pub use command::CommandClient;
pub use command::{COMMAND_QUEUE_CAPACITY, CommandDeduper, CommandOutcome, SubmitError};
pub use frame::{
    EncodeError, Frame, FrameDecoder, FrameEncoder, FrameError, LinkCounters, encode_frame,
};
pub use liveness::{HeartbeatSchedule, Liveness};
pub use message::*;
pub use mission::{MissionReceiver, Received, chunk_count, mission_crc};
#[cfg(feature = "alloc")]
pub use mission::{MissionUploader, UploadConfig, UploadError, UploadStatus};
pub use retry::{Millis, RetryPolicy, RttEstimator};

/// Protocol version written in every frame header and exchanged in the hello messages.
pub const PROTOCOL_VERSION: u8 = 3;

/// Longest frame on the wire, delimiter included, in bytes. Longer runs are discarded.
pub const MAX_FRAME_LEN: usize = 256;
