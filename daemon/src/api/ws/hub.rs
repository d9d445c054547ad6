//! The pose fan-out: one task per robot with clients ([`Hubs`]) writes each new pose to
//! every client whose socket takes it at once, so a pose costs a client one socket write and
//! no task wake-up of its own.
//!
//! A client's socket is shared with the client's own task through a [`Slot`]. The hub only
//! ever writes without waiting: when a socket cannot take a pose at once (the client reads
//! slowly), the write is left to the client's task, woken by the socket when it drains, which
//! then sends the newest pose with the number missed and hands the client back to the hub.
//! Both sides decide under the slot's lock, so no pose is sent twice or counted wrong.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::task::{Context, Poll, Waker};
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket};
use futures_util::{SinkExt, StreamExt};
use tokio::sync::watch;
use tokio::time::Instant;

use super::format::Format;
use crate::session::task::{PoseSample, SessionHandle};

/// The hubs of the robots that have telemetry clients, by robot name.
#[derive(Default)]
pub struct Hubs {
    robots: Mutex<HashMap<String, Arc<Hub>>>,
}

/// One robot's clients.
#[derive(Default)]
struct Hub {
    slots: Mutex<Vec<Arc<Slot>>>,
}

fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Hubs {
    /// Adds `slot` to the hub of `session`'s robot, starting the hub if it has none; the
    /// client leaves it when the returned membership is dropped.
    pub fn join(self: &Arc<Self>, session: &SessionHandle, slot: Arc<Slot>) -> Membership {
        let mut robots = lock(&self.robots);
        let hub = robots
            .entry(session.name.clone())
            .or_insert_with(|| {
                let hub = Arc::new(Hub::default());
                let run = fan_out(
                    self.clone(),
                    session.name.clone(),
                    hub.clone(),
                    session.poses(),
                );
                tokio::spawn(tokio::task::unconstrained(run));
                hub
            })
            .clone();
        lock(&hub.slots).push(slot.clone());
        Membership { hub, slot }
    }
}

/// A client's place in its robot's hub.
pub struct Membership {
    hub: Arc<Hub>,
    slot: Arc<Slot>,
}

impl Drop for Membership {
    fn drop(&mut self) {
        lock(&self.hub.slots).retain(|slot| !Arc::ptr_eq(slot, &self.slot));
    }
}

/// The fan-out task of one robot: runs until the session ends or the hub has no client.
/// Tokio's cooperative budget is lifted (the caller wraps it in `unconstrained`): one pose
/// polls as many sockets as there are clients, and each socket that is not ready at once is
/// handed to its client's task anyway.
async fn fan_out(
    hubs: Arc<Hubs>,
    name: String,
    hub: Arc<Hub>,
    mut poses: watch::Receiver<Option<PoseSample>>,
) {
    while poses.changed().await.is_ok() {
        let Some(sample) = poses.borrow_and_update().clone() else {
            continue;
        };
        let mut now = None;
        let slots = lock(&hub.slots);
        if slots.is_empty() {
            drop(slots);
            let mut robots = lock(&hubs.robots);
            // A client may have joined meanwhile: it did so under the same lock.
            if lock(&hub.slots).is_empty() {
                remove(&mut robots, &name, &hub);
                return;
            }
            continue;
        }
        for slot in slots.iter() {
            lock(&slot.state).offer(&sample, &mut now);
        }
    }
    remove(&mut lock(&hubs.robots), &name, &hub);
}

/// Forgets `hub` as the hub of robot `name` (unless another has taken its place).
fn remove(robots: &mut HashMap<String, Arc<Hub>>, name: &str, hub: &Arc<Hub>) {
    if robots.get(name).is_some_and(|h| Arc::ptr_eq(h, hub)) {
        robots.remove(name);
    }
}

/// What a client was sent last and when it may have the next pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cursor {
    /// Sequence number of the last pose sent.
    pub last_seq: u64,
    /// Decimation: the least time between two poses, if the client asked for fewer.
    pub interval: Option<Duration>,
    /// When a decimated client may have its next pose.
    pub next_at: Instant,
}

impl Cursor {
    /// If pose `seq` is to be sent now (`now` is read only for a decimated client), the
    /// number of poses this client missed before it; the pose then counts as sent.
    pub fn take(&mut self, seq: u64, now: &mut Option<Instant>) -> Option<u64> {
        if seq <= self.last_seq {
            return None;
        }
        if let Some(every) = self.interval {
            let now = *now.get_or_insert_with(Instant::now);
            if now < self.next_at {
                return None;
            }
            self.next_at = now + every;
        }
        let missed = seq - self.last_seq - 1;
        self.last_seq = seq;
        Some(missed)
    }
}

/// A client's socket, shared by the hub and the client's own task.
pub struct Slot {
    state: Mutex<SlotState>,
}

struct SlotState {
    socket: WebSocket,
    format: Format,
    cursor: Cursor,
    /// The newest pose, for catching up.
    poses: watch::Receiver<Option<PoseSample>>,
    /// A write did not complete at once: the client's task finishes it; the hub skips the
    /// client until then.
    flushing: bool,
    /// The socket failed or the client closed it.
    ended: bool,
    /// The client task's waker: the socket wakes it when a write the hub left can go on.
    waker: Waker,
    /// When the client last sent anything (a pong counts).
    heard: Instant,
}

/// The client closed the connection or its socket failed.
#[derive(Debug, PartialEq, Eq)]
pub struct Closed;

/// How a write went.
enum Wrote {
    /// Done (queued, or written out by a flush).
    Done,
    /// The socket cannot take it now; it wakes the client's task when it can.
    Stalled,
    /// The socket failed or the connection has ended.
    Failed,
}

impl Slot {
    /// A slot for `socket`, sending poses from `poses` after `cursor`.
    pub fn new(
        socket: WebSocket,
        format: Format,
        cursor: Cursor,
        poses: watch::Receiver<Option<PoseSample>>,
    ) -> Self {
        Self {
            state: Mutex::new(SlotState {
                socket,
                format,
                cursor,
                poses,
                flushing: false,
                ended: false,
                waker: Waker::noop().clone(),
                heard: Instant::now(),
            }),
        }
    }

    /// For the client's task: reads what the client sent (answering pings), goes on with a
    /// write that did not complete and catches up on poses. Ready only once the connection
    /// has ended.
    pub fn poll_socket(&self, cx: &mut Context<'_>) -> Poll<Closed> {
        let mut state = lock(&self.state);
        state.register(cx);
        state.read(cx);
        state.finish(cx);
        state.catch_up(cx);
        state.status()
    }

    /// When the client last sent a message (control frames count: pongs, pings).
    pub fn heard(&self) -> Instant {
        lock(&self.state).heard
    }

    /// For the client's task: writes `batch` and the newest pose if this client lacks it,
    /// with one flush. Pending while an earlier write has not completed.
    pub fn poll_send(
        &self,
        cx: &mut Context<'_>,
        batch: &mut VecDeque<Message>,
    ) -> Poll<Result<(), Closed>> {
        let mut state = lock(&self.state);
        state.register(cx);
        state.read(cx);
        state.finish(cx);
        while !state.flushing && !state.ended && !batch.is_empty() {
            let outcome = state.queue(cx, |_| batch.pop_front());
            state.apply(outcome);
        }
        state.catch_up(cx);
        if state.ended {
            Poll::Ready(Err(Closed))
        } else if batch.is_empty() {
            Poll::Ready(Ok(()))
        } else {
            Poll::Pending
        }
    }
}

impl SlotState {
    fn register(&mut self, cx: &Context<'_>) {
        if !self.waker.will_wake(cx.waker()) {
            self.waker = cx.waker().clone();
        }
    }

    fn status(&self) -> Poll<Closed> {
        if self.ended {
            Poll::Ready(Closed)
        } else {
            Poll::Pending
        }
    }

    fn apply(&mut self, outcome: Wrote) {
        match outcome {
            Wrote::Done => {}
            Wrote::Stalled => self.flushing = true,
            Wrote::Failed => {
                if !self.ended {
                    self.ended = true;
                    // The client's task closes the connection.
                    self.waker.wake_by_ref();
                }
            }
        }
    }

    /// Queues the message `make` gives once the socket takes one (nothing if it gives none).
    /// The message is made only then, so a pose is counted as sent only if it was.
    fn queue(
        &mut self,
        cx: &mut Context<'_>,
        make: impl FnOnce(&mut Self) -> Option<Message>,
    ) -> Wrote {
        if self.ended {
            return Wrote::Failed;
        }
        match self.socket.poll_ready_unpin(cx) {
            Poll::Ready(Ok(())) => {}
            // A frame queued earlier is not written yet.
            Poll::Pending => return Wrote::Stalled,
            Poll::Ready(Err(_)) => return Wrote::Failed,
        }
        let Some(message) = make(self) else {
            return Wrote::Done;
        };
        match self.socket.start_send_unpin(message) {
            Ok(()) => Wrote::Done,
            Err(_) => Wrote::Failed,
        }
    }

    /// Writes what is queued.
    fn flush(&mut self, cx: &mut Context<'_>) -> Wrote {
        if self.ended {
            return Wrote::Failed;
        }
        match self.socket.poll_flush_unpin(cx) {
            Poll::Ready(Ok(())) => Wrote::Done,
            Poll::Pending => Wrote::Stalled,
            Poll::Ready(Err(_)) => Wrote::Failed,
        }
    }

    /// For the hub: sends `sample` if this client takes it now. `now` is read once per pose,
    /// for the decimated clients.
    fn offer(&mut self, sample: &PoseSample, now: &mut Option<Instant>) {
        if self.flushing || self.ended || sample.seq <= self.cursor.last_seq {
            return;
        }
        // The socket wakes the client's task, not the hub, if it cannot take the pose.
        let waker = std::mem::replace(&mut self.waker, Waker::noop().clone());
        let mut cx = Context::from_waker(&waker);
        let mut sent = false;
        let queued = self.queue(&mut cx, |state| {
            let missed = state.cursor.take(sample.seq, now)?;
            sent = true;
            Some(state.format.pose(sample, missed))
        });
        let outcome = match queued {
            Wrote::Done if sent => self.flush(&mut cx),
            other => other,
        };
        self.waker = waker;
        self.apply(outcome);
    }

    /// Reads what the client sent until nothing is left, noting when; a close or an error
    /// ends the connection.
    fn read(&mut self, cx: &mut Context<'_>) {
        while !self.ended {
            match self.socket.poll_next_unpin(cx) {
                Poll::Pending => return,
                Poll::Ready(Some(Ok(Message::Close(_))) | Some(Err(_)) | None) => {
                    self.apply(Wrote::Failed);
                }
                Poll::Ready(Some(Ok(_))) => self.heard = Instant::now(),
            }
        }
    }

    /// Goes on with a write that did not complete.
    fn finish(&mut self, cx: &mut Context<'_>) {
        if self.flushing {
            self.flushing = false;
            let outcome = self.flush(cx);
            self.apply(outcome);
        }
    }

    /// Queues the newest pose if this client lacks it and may have it now, and flushes
    /// what is queued. (A decimated client's task comes here at least every second, with
    /// the status summary, so a held pose goes out even if no newer one comes.)
    fn catch_up(&mut self, cx: &mut Context<'_>) {
        if self.flushing || self.ended {
            return;
        }
        let mut now = None;
        let queued = self.queue(cx, |state| {
            let newest = state.poses.borrow();
            let sample = newest.as_ref()?;
            let missed = state.cursor.take(sample.seq, &mut now)?;
            Some(state.format.pose(sample, missed))
        });
        let outcome = match queued {
            Wrote::Done => self.flush(cx),
            other => other,
        };
        self.apply(outcome);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cursor(last_seq: u64, interval: Option<Duration>) -> Cursor {
        Cursor {
            last_seq,
            interval,
            next_at: Instant::now(),
        }
    }

    #[test]
    fn a_cursor_that_fell_behind_counts_what_it_missed() {
        let mut cursor = cursor(3, None);
        let mut now = None;
        assert_eq!(cursor.take(3, &mut now), None, "nothing new");
        assert_eq!(cursor.take(4, &mut now), Some(0));
        assert_eq!(cursor.take(9, &mut now), Some(4));
        assert_eq!(cursor.take(9, &mut now), None, "sent once");
        assert_eq!(
            cursor.take(8, &mut now),
            None,
            "an older pose never goes out"
        );
        assert_eq!(now, None, "the clock is read only for decimation");
    }

    #[tokio::test(start_paused = true)]
    async fn a_decimated_cursor_sends_at_most_one_pose_per_interval() {
        let mut cursor = cursor(0, Some(Duration::from_millis(100)));
        let start = Instant::now();
        let at = |ms: u64| Some(start + Duration::from_millis(ms));
        assert_eq!(cursor.take(1, &mut at(0)), Some(0));
        assert_eq!(cursor.take(2, &mut at(50)), None, "too early");
        assert_eq!(cursor.take(3, &mut at(99)), None, "too early");
        assert_eq!(cursor.take(4, &mut at(100)), Some(2));
        assert_eq!(cursor.next_at, start + Duration::from_millis(200));
        let mut unread = None;
        tokio::time::advance(Duration::from_millis(250)).await;
        assert_eq!(cursor.take(5, &mut unread), Some(0));
        assert_eq!(unread, Some(start + Duration::from_millis(250)));
    }
}
