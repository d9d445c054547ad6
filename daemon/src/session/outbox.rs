//! A session's writes on their way to the store, without ever waiting for it.
//!
//! A write goes straight into the store's queue when there is room. When the queue is full
//! (the disk is stalled), writes that must not be lost (missions, upload outcomes, link
//! events, recordings opened and finished, run reports) wait here in order and are handed
//! over as room appears; recording samples are dropped and counted instead, since a recording
//! with a gap is better than a session that stops to wait.

use std::collections::VecDeque;

use super::effect::Persist;
use crate::store::{Store, WritePermit};

/// Writes a session holds at most while the store is stalled; beyond that the oldest reason
/// to keep them (a live robot) wins and the write is dropped with an error in the log.
pub const BACKLOG_CAPACITY: usize = 8192;

/// The writes of one session.
pub struct Outbox {
    store: Store,
    backlog: VecDeque<Persist>,
}

impl Outbox {
    /// An outbox to `store`.
    pub fn new(store: Store) -> Self {
        Self {
            store,
            backlog: VecDeque::new(),
        }
    }

    /// The store the writes go to.
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// True while writes wait for room in the store's queue.
    pub fn is_waiting(&self) -> bool {
        !self.backlog.is_empty()
    }

    /// Hands `write` to the store, or keeps it (in order) if the store's queue is full.
    pub fn push(&mut self, write: Persist) {
        let write = if self.backlog.is_empty() {
            match self.store.try_persist(write) {
                Ok(()) => return,
                Err(write) => write,
            }
        } else {
            write
        };
        if write.is_droppable() {
            self.store.count_dropped_record();
        } else if self.backlog.len() >= BACKLOG_CAPACITY {
            self.store.count_lost_write();
            tracing::error!(
                "the store has been stalled for {BACKLOG_CAPACITY} writes of this session: a write is dropped"
            );
        } else {
            self.backlog.push_back(write);
        }
    }

    /// Hands the oldest waiting write to the store through `permit`, then as many more as fit.
    pub fn send_waiting(&mut self, permit: WritePermit<'_>) {
        if let Some(write) = self.backlog.pop_front() {
            permit.send(write);
        }
        while let Some(write) = self.backlog.pop_front() {
            if let Err(write) = self.store.try_persist(write) {
                self.backlog.push_front(write);
                break;
            }
        }
    }
}
