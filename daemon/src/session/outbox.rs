//! A session's writes on their way to the store, and its events on their way to viewers,
//! without ever waiting for the store.
//!
//! A write goes straight into the store's queue when there is room. When the queue is full
//! (the disk is stalled), writes that must not be lost (missions, upload outcomes, link
//! events, recordings opened and finished, run reports) wait here in order, and so does every
//! event decided after them: an event reaches viewers only once the writes decided before it
//! are in the store's queue, so a client that reads the store after an event finds what the
//! event announced. Recording samples are dropped and counted instead of waiting, since a
//! recording with a gap is better than a session that stops to wait.

use std::collections::VecDeque;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::broadcast;

use super::effect::Persist;
use super::status::SessionEvent;
use crate::store::{Rejected, Store, WritePermit};

/// Writes and events a session holds at most while the store is stalled. Past it, link events
/// and upload records make room for run records (a run opened or finished); anything else is
/// dropped, counted in the store's write errors and logged.
pub const BACKLOG_CAPACITY: usize = 8192;

/// Longest wait at shutdown for the store to take what a session holds.
pub const DRAIN_LIMIT: Duration = Duration::from_secs(2);

enum Held {
    Write(Persist),
    Event(Arc<SessionEvent>),
}

type Reservation = Pin<Box<dyn Future<Output = Option<WritePermit>> + Send>>;

/// The writes and events of one session.
pub struct Outbox {
    store: Store,
    events: broadcast::Sender<Arc<SessionEvent>>,
    held: VecDeque<Held>,
    reserving: Option<Reservation>,
}

impl Outbox {
    /// An outbox to `store`, publishing events to `events`.
    pub fn new(store: Store, events: broadcast::Sender<Arc<SessionEvent>>) -> Self {
        Self {
            store,
            events,
            held: VecDeque::new(),
            reserving: None,
        }
    }

    /// The store the writes go to.
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// True while writes wait for room in the store's queue.
    pub fn is_waiting(&self) -> bool {
        !self.held.is_empty()
    }

    /// Hands `write` to the store, or keeps it (in order) if the store's queue is full.
    pub fn push(&mut self, write: Persist) {
        let write = if self.held.is_empty() {
            match self.store.try_persist(write) {
                Ok(()) => return,
                Err(Rejected::Closed) => {
                    self.store.count_lost_write();
                    return;
                }
                Err(Rejected::Full(write)) => write,
            }
        } else {
            write
        };
        if write.is_droppable() {
            self.store.count_dropped_record();
            return;
        }
        if self.held.len() >= BACKLOG_CAPACITY && !self.make_room(&write) {
            self.store.count_lost_write();
            tracing::error!(
                "the store has not taken this session's writes for {BACKLOG_CAPACITY} writes: one is dropped"
            );
            return;
        }
        self.held.push_back(Held::Write(write));
    }

    /// Publishes `event` to viewers once the writes decided before it are in the store's queue.
    pub fn publish(&mut self, event: Arc<SessionEvent>) {
        if self.held.is_empty() {
            let _ = self.events.send(event);
        } else {
            self.held.push_back(Held::Event(event));
        }
    }

    /// Drops the oldest link event or upload record to make room for a run record.
    fn make_room(&mut self, write: &Persist) -> bool {
        if !matches!(
            write,
            Persist::OpenRecording { .. } | Persist::FinishRun { .. }
        ) {
            return false;
        }
        let expendable = self.held.iter().position(|held| {
            matches!(
                held,
                Held::Write(Persist::LinkEvent { .. } | Persist::Upload { .. })
            )
        });
        match expendable.and_then(|index| self.held.remove(index)) {
            Some(_) => {
                self.store.count_lost_write();
                true
            }
            None => false,
        }
    }

    /// Waits for room in the store's queue for the oldest held write. The place in the queue is
    /// kept when this future is dropped, so a session that polls it again keeps its turn.
    pub async fn room(&mut self) -> Option<WritePermit> {
        let reservation = match &mut self.reserving {
            Some(reservation) => reservation,
            None => {
                let store = self.store.clone();
                self.reserving
                    .insert(Box::pin(async move { store.reserve().await }))
            }
        };
        let permit = reservation.await;
        self.reserving = None;
        permit
    }

    /// Hands the oldest held write to the store through `permit`, then as many more as fit,
    /// publishing the events held behind them.
    pub fn send_held(&mut self, permit: WritePermit) {
        let mut permit = Some(permit);
        while let Some(held) = self.held.pop_front() {
            match held {
                Held::Event(event) => {
                    let _ = self.events.send(event);
                }
                Held::Write(write) => match permit.take() {
                    Some(permit) => permit.send(write),
                    None => match self.store.try_persist(write) {
                        Ok(()) => {}
                        Err(Rejected::Closed) => self.store.count_lost_write(),
                        Err(Rejected::Full(write)) => {
                            self.held.push_front(Held::Write(write));
                            return;
                        }
                    },
                },
            }
        }
    }

    /// At shutdown: hands what is held to the store, waiting at most [`DRAIN_LIMIT`]; counts
    /// what is left as lost.
    pub async fn drain(&mut self) {
        let drained = tokio::time::timeout(DRAIN_LIMIT, async {
            while self.is_waiting() {
                match self.room().await {
                    Some(permit) => self.send_held(permit),
                    None => break,
                }
            }
        })
        .await;
        let lost = self
            .held
            .iter()
            .filter(|held| matches!(held, Held::Write(_)))
            .count();
        if drained.is_err() || lost > 0 {
            for _ in 0..lost {
                self.store.count_lost_write();
            }
            tracing::error!(lost, "the store did not take every write before shutdown");
        }
        self.held.clear();
    }
}
