//! Robot sessions: one task per robot, owning its link.
//!
//! [`core`] is the protocol logic without IO; [`task`] is the async shell that opens the
//! transport, reconnects with backoff, moves bytes and answers the API's requests;
//! [`status`] holds the shapes the API shows; [`outcome`] says how a command ended.

pub mod core;
pub mod outcome;
pub mod status;
pub mod task;
