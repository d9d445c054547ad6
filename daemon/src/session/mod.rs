//! Robot sessions: one task per robot, owning its link.
//!
//! [`core`] decides without IO (handshake, liveness, commands, telemetry), with [`upload`]
//! for upload bookkeeping, [`run`] for the run lifecycle, [`sequence`] for the robot's own order of its frames and [`projection`] for the status it
//! shows; what it decides beyond bytes are the [`effect`]s that [`task`], the async shell,
//! carries out (store writes through [`outbox`], look-ups) while it opens the transport,
//! reconnects with backoff, moves bytes and answers the API's requests. [`status`] holds the
//! shapes the API shows; [`outcome`] says how a command ended.

pub mod core;
pub mod effect;
pub mod outbox;
pub mod outcome;
pub mod projection;
pub mod run;
pub mod sequence;
pub mod status;
pub mod task;
pub mod upload;
