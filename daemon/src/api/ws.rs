//! `GET /api/robots/{name}/telemetry`: the live WebSocket stream of one robot.
//!
//! Each client has its own task. Poses come from a `watch` channel (newest wins: a slow
//! client skips samples and each pose message says how many it missed); events come from a
//! bounded broadcast (a client that lags is told how many events it missed); a status
//! summary is sent every second. A client that never reads blocks only its own task.
//!
//! A pose costs each client that keeps up one socket write and little else: its message is
//! encoded once per sample and shared ([`format`]); the task's sources (poses, events, the
//! status timer, what the client sends) each wake only their own stream, so a pose polls
//! neither the event queue nor the socket's input; and everything due when the task wakes
//! is written with one flush, so a client that fell behind catches up in one write.

mod format;

use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::task::Poll;
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::response::Response;
use futures_util::stream::{BoxStream, SelectAll};
use futures_util::{SinkExt, Stream, StreamExt};
use serde::Deserialize;
use serde_json::json;
use tokio::sync::broadcast::error::RecvError;
use tokio::sync::watch;
use tokio::time::{Instant, MissedTickBehavior};

pub use self::format::{FORMATS, Format, SharedPose};
use super::AppState;
use super::error::ApiError;
use crate::session::status::SessionEvent;
use crate::session::task::{PoseSample, SessionHandle};

/// The decimation rates a client may ask for, poses per second: from one every 100 s to one
/// per millisecond (the robot sends at most 200 a second).
pub const HZ_RANGE: std::ops::RangeInclusive<f64> = 0.01..=1000.0;

/// Largest message a client may send, bytes: clients send nothing but control frames (close,
/// ping), so a longer message closes the connection.
pub const MAX_CLIENT_MESSAGE: usize = 4096;

/// Bytes read from a client's socket at a time. The WebSocket library zeroes this much of its
/// read buffer each time it polls the socket; at its default (128 KiB), polled once per pose
/// sent, that was half the daemon's CPU with 100 clients.
const READ_BUFFER: usize = 4096;

/// Most messages written with one flush; more that are due wait for the next.
const BATCH_LIMIT: usize = 64;

/// Period of the status summary.
const STATS_PERIOD: Duration = Duration::from_secs(1);

/// Query of the telemetry route.
#[derive(Debug, Deserialize)]
pub struct TelemetryQuery {
    /// Poses per second at most for this client (decimation); all of them by default.
    pub hz: Option<f64>,
    /// `json` (text messages, the default) or `cbor` (binary messages).
    pub format: Option<String>,
}

/// The upgrade handler.
pub async fn telemetry(
    State(state): State<AppState>,
    Path(name): Path<String>,
    Query(query): Query<TelemetryQuery>,
    upgrade: WebSocketUpgrade,
) -> Result<Response, ApiError> {
    let session = state
        .sessions
        .get(&name)
        .cloned()
        .ok_or_else(|| ApiError::unknown_robot(&name))?;
    let bad_request = |message: String| ApiError::new(axum::http::StatusCode::BAD_REQUEST, message);
    let interval = match query.hz {
        None => None,
        Some(hz) if HZ_RANGE.contains(&hz) => Some(Duration::from_secs_f64(1.0 / hz)),
        Some(hz) => {
            return Err(bad_request(format!(
                "hz={hz} is out of range: give {} to {} poses per second",
                HZ_RANGE.start(),
                HZ_RANGE.end()
            )));
        }
    };
    let format = match query.format.as_deref() {
        None => Format::default(),
        Some(name) => Format::parse(name).ok_or_else(|| {
            bad_request(format!(
                "format={name} is not offered: give {}",
                FORMATS.join(" or ")
            ))
        })?,
    };
    let clients = state.ws_clients.clone();
    let upgrade = upgrade
        .read_buffer_size(READ_BUFFER)
        .max_message_size(MAX_CLIENT_MESSAGE)
        .max_frame_size(MAX_CLIENT_MESSAGE);
    Ok(upgrade.on_upgrade(move |socket| async move {
        clients.fetch_add(1, Ordering::Relaxed);
        stream(socket, session, interval, format).await;
        clients.fetch_sub(1, Ordering::Relaxed);
    }))
}

/// Something to send besides a pose, or the end of the stream.
enum Due {
    /// An event.
    Event(Arc<SessionEvent>),
    /// This many events were dropped before this client read them.
    Lagged(u64),
    /// Time for the status summary.
    Stats,
    /// The client closed the connection or the session ended.
    End,
}

/// Streams of rare things to send (events, the status timer, what the client sends).
type Sources = SelectAll<BoxStream<'static, Due>>;

/// A client's sources besides poses, each waking only its own stream.
fn sources(
    session: &SessionHandle,
    incoming: impl Stream<Item = Result<Message, axum::Error>> + Send + 'static,
) -> Sources {
    let events = futures_util::stream::unfold(session.events(), |mut events| async move {
        let due = match events.recv().await {
            Ok(event) => Due::Event(event),
            Err(RecvError::Lagged(missed)) => Due::Lagged(missed),
            Err(RecvError::Closed) => Due::End,
        };
        Some((due, events))
    });
    let mut ticks = tokio::time::interval(STATS_PERIOD);
    ticks.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let stats = futures_util::stream::unfold(ticks, |mut ticks| async move {
        ticks.tick().await;
        Some((Due::Stats, ticks))
    });
    // The client sends nothing but control frames; pings are answered as they are read.
    let closed = incoming
        .filter_map(|message| async move {
            match message {
                Ok(Message::Close(_)) | Err(_) => Some(Due::End),
                Ok(_) => None,
            }
        })
        .chain(futures_util::stream::once(async { Due::End }));
    futures_util::stream::select_all([events.boxed(), stats.boxed(), closed.boxed()])
}

/// The next of `sources` that is due now, without waiting.
async fn due_now(sources: &mut Sources) -> Option<Due> {
    std::future::poll_fn(|cx| match Pin::new(&mut *sources).poll_next(cx) {
        Poll::Ready(due) => Poll::Ready(due),
        Poll::Pending => Poll::Ready(None),
    })
    .await
}

/// One client's pose stream: what it was sent last and when it may have the next.
struct PoseCursor {
    poses: watch::Receiver<Option<PoseSample>>,
    last_seq: u64,
    /// Decimation: the least time between two poses, if the client asked for fewer.
    interval: Option<Duration>,
    next_at: Instant,
    /// A pose came before `next_at` and waits for it.
    held: bool,
    format: Format,
}

impl PoseCursor {
    /// The newest pose's message if one is new and due now (else it is held for later).
    fn take(&mut self) -> Option<Message> {
        let now = self.interval.map(|_| Instant::now());
        if now.is_some_and(|now| now < self.next_at) {
            self.held = true;
            return None;
        }
        self.held = false;
        let newest = self.poses.borrow_and_update();
        let sample = newest.as_ref().filter(|p| p.seq > self.last_seq)?;
        let missed = sample.seq - self.last_seq - 1;
        self.last_seq = sample.seq;
        if let Some((now, every)) = now.zip(self.interval) {
            self.next_at = now + every;
        }
        Some(self.format.pose(sample, missed))
    }

    /// Waits for a pose to send (held or new), or for the session to end (false).
    async fn changed(&mut self) -> bool {
        if self.held {
            tokio::time::sleep_until(self.next_at).await;
            true
        } else {
            self.poses.changed().await.is_ok()
        }
    }
}

async fn stream(
    socket: WebSocket,
    session: SessionHandle,
    interval: Option<Duration>,
    format: Format,
) {
    let (mut sink, incoming) = socket.split();
    let hello = format.message(&json!({ "type": "hello", "robot": session.status() }));
    if sink.send(hello).await.is_err() {
        return;
    }
    let mut sources = sources(&session, incoming);
    let mut poses = session.poses();
    let last_seq = poses.borrow_and_update().as_ref().map_or(0, |p| p.seq);
    let mut cursor = PoseCursor {
        poses,
        last_seq,
        interval,
        next_at: Instant::now(),
        held: false,
        format,
    };
    loop {
        let mut pose_due = false;
        let mut due = tokio::select! {
            biased;
            changed = cursor.changed() => {
                if !changed {
                    return;
                }
                pose_due = true;
                // Poses never keep the rest waiting: what else is due goes in the same batch.
                due_now(&mut sources).await
            }
            due = sources.next() => due,
        };
        // Everything due now goes out with one flush; the pose last, as the newest.
        let mut batch = 0;
        while let Some(next) = due {
            let message = match next {
                Due::Event(event) => format.message(&*event),
                Due::Lagged(missed) => {
                    format.message(&json!({ "type": "lagged", "missed_events": missed }))
                }
                Due::Stats => stats(&session, format),
                Due::End => return,
            };
            if sink.feed(message).await.is_err() {
                return;
            }
            batch += 1;
            due = if batch < BATCH_LIMIT {
                due_now(&mut sources).await
            } else {
                None
            };
        }
        if (pose_due || cursor.held || cursor.poses.has_changed().unwrap_or(false))
            && let Some(message) = cursor.take()
            && sink.feed(message).await.is_err()
        {
            return;
        }
        if sink.flush().await.is_err() {
            return;
        }
    }
}

/// The status summary.
fn stats(session: &SessionHandle, format: Format) -> Message {
    let s = session.status();
    format.message(&json!({ "type": "stats", "link": s.link, "reason": s.reason, "robot": s.robot, "mission": s.mission, "run_id": s.run_id, "stats": s.stats }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(seq: u64) -> PoseSample {
        PoseSample {
            seq,
            pose: crate::session::status::PoseView {
                t_ms: seq as u32,
                x: 1.0,
                y: 2.0,
                theta: 0.0,
                v_cmd: 0.0,
                omega_cmd: 0.0,
                v_meas: 0.0,
                omega_meas: 0.0,
                target: 0,
                cross_track_error_mm: None,
            },
            received_at_us: 0,
            shared: SharedPose::default(),
        }
    }

    fn missed_of(message: Message) -> (u64, u64) {
        let Message::Text(text) = message else {
            panic!("not text")
        };
        let value: serde_json::Value = serde_json::from_str(&text).unwrap();
        (
            value["seq"].as_u64().unwrap(),
            value["missed"].as_u64().unwrap(),
        )
    }

    fn cursor(poses: watch::Receiver<Option<PoseSample>>, last_seq: u64) -> PoseCursor {
        PoseCursor {
            poses,
            last_seq,
            interval: None,
            next_at: Instant::now(),
            held: false,
            format: Format::Json,
        }
    }

    #[test]
    fn a_cursor_that_fell_behind_sends_the_newest_pose_with_what_it_missed() {
        let (tx, rx) = watch::channel(Some(sample(3)));
        let mut cursor = cursor(rx, 3);
        assert!(cursor.take().is_none(), "nothing new");
        tx.send_replace(Some(sample(4)));
        assert_eq!(missed_of(cursor.take().unwrap()), (4, 0));
        for seq in 5..=9 {
            tx.send_replace(Some(sample(seq)));
        }
        assert_eq!(missed_of(cursor.take().unwrap()), (9, 4));
        assert!(cursor.take().is_none(), "sent once");
    }

    #[tokio::test(start_paused = true)]
    async fn a_decimated_cursor_holds_a_pose_until_it_is_due() {
        let (tx, rx) = watch::channel(None);
        let mut cursor = PoseCursor {
            interval: Some(Duration::from_millis(100)),
            ..cursor(rx, 0)
        };
        tx.send_replace(Some(sample(1)));
        assert!(cursor.changed().await);
        assert_eq!(missed_of(cursor.take().unwrap()), (1, 0));
        tokio::time::advance(Duration::from_millis(50)).await;
        tx.send_replace(Some(sample(2)));
        assert!(cursor.changed().await);
        assert!(cursor.take().is_none(), "too early");
        assert!(cursor.held);
        tx.send_replace(Some(sample(3)));
        let start = Instant::now();
        assert!(cursor.changed().await, "the held pose comes due");
        assert_eq!(Instant::now() - start, Duration::from_millis(50));
        assert_eq!(missed_of(cursor.take().unwrap()), (3, 1));
        assert!(!cursor.held);
    }

    #[tokio::test]
    async fn a_cursor_ends_with_its_session() {
        let (tx, rx) = watch::channel(Some(sample(1)));
        let mut cursor = cursor(rx, 1);
        drop(tx);
        assert!(!cursor.changed().await);
    }
}
