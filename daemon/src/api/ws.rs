//! `GET /api/robots/{name}/telemetry`: the live WebSocket stream of one robot.
//!
//! Poses come from a `watch` channel (newest wins: a slow client skips samples and each pose
//! message says how many it missed); events come from a bounded broadcast (a client that lags
//! is told how many events it missed); a status summary is sent every second. A client that
//! never reads holds back nobody else.
//!
//! Each client has its own task, for its events, its status summary and what it sends, while
//! one task per robot writes each pose to every client that keeps up (`ws/hub.rs`): a pose costs
//! such a client one socket write and no wake-up of its own task, and its message is encoded
//! once per sample and shared ([`format`]). A client whose socket cannot take a pose at once
//! is served by its own task until it has caught up: the newest pose, with the number
//! missed, and the events due, with one flush.
//!
//! The daemon pings every client every [`PING_PERIOD`]; a client that has sent nothing (no
//! pong) for [`SILENCE_LIMIT`] is disconnected. Without it a client that never reads would
//! hold its connection, and megabytes of kernel buffers, for as long as the TCP windows
//! take to fill at the telemetry rate (minutes) plus the idle timeout.

mod format;
mod hub;

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::response::Response;
use serde::Deserialize;
use serde_json::json;
use tokio::sync::broadcast::error::{RecvError, TryRecvError};
use tokio::time::{Instant, MissedTickBehavior};

pub use self::format::{FORMATS, Format, SharedPose};
pub use self::hub::Hubs;
use self::hub::{Cursor, Slot};
use super::AppState;
use super::error::ApiError;
use crate::session::task::SessionHandle;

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

/// Most events written with one flush; more that are due wait for the next.
const BATCH_LIMIT: usize = 64;

/// Period of the status summary.
const STATS_PERIOD: Duration = Duration::from_secs(1);

/// Period of the daemon's pings.
pub const PING_PERIOD: Duration = Duration::from_secs(5);

/// Longest a client may send nothing, not even the pong of a ping, before it is
/// disconnected: four pings unanswered.
pub const SILENCE_LIMIT: Duration = Duration::from_secs(20);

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
    let hubs = state.telemetry.clone();
    let upgrade = upgrade
        .read_buffer_size(READ_BUFFER)
        .max_message_size(MAX_CLIENT_MESSAGE)
        .max_frame_size(MAX_CLIENT_MESSAGE);
    Ok(upgrade.on_upgrade(move |socket| async move {
        clients.fetch_add(1, Ordering::Relaxed);
        stream(socket, session, hubs, interval, format).await;
        clients.fetch_sub(1, Ordering::Relaxed);
    }))
}

async fn stream(
    mut socket: WebSocket,
    session: SessionHandle,
    hubs: Arc<Hubs>,
    interval: Option<Duration>,
    format: Format,
) {
    let hello = format.message(&json!({ "type": "hello", "robot": session.status() }));
    if socket.send(hello).await.is_err() {
        return;
    }
    let mut events = session.events();
    let poses = session.poses();
    let cursor = Cursor {
        last_seq: poses.borrow().as_ref().map_or(0, |p| p.seq),
        interval,
        next_at: Instant::now(),
    };
    let slot = Arc::new(Slot::new(socket, format, cursor, poses));
    let _membership = hubs.join(&session, slot.clone());
    let mut stats = tokio::time::interval(STATS_PERIOD);
    stats.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut ping = tokio::time::interval_at(Instant::now() + PING_PERIOD, PING_PERIOD);
    ping.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut batch = VecDeque::new();
    loop {
        tokio::select! {
            biased;
            _ = std::future::poll_fn(|cx| slot.poll_socket(cx)) => return,
            () = silent(&slot) => return,
            _ = ping.tick() => batch.push_back(Message::Ping(Default::default())),
            event = events.recv() => match event {
                Ok(event) => batch.push_back(format.message(&*event)),
                Err(RecvError::Lagged(missed)) => batch.push_back(lagged(format, missed)),
                Err(RecvError::Closed) => return,
            },
            _ = stats.tick() => batch.push_back(stats_message(&session, format)),
        }
        // Events that came meanwhile go out with the same flush.
        while batch.len() < BATCH_LIMIT {
            match events.try_recv() {
                Ok(event) => batch.push_back(format.message(&*event)),
                Err(TryRecvError::Lagged(missed)) => batch.push_back(lagged(format, missed)),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Closed) => return,
            }
        }
        tokio::select! {
            sent = std::future::poll_fn(|cx| slot.poll_send(cx, &mut batch)) => {
                if sent.is_err() {
                    return;
                }
            }
            // A client that reads nothing never lets the write complete.
            () = silent(&slot) => return,
        }
    }
}

/// Resolves once the client of `slot` has sent nothing for [`SILENCE_LIMIT`].
async fn silent(slot: &Slot) {
    loop {
        let limit = slot.heard() + SILENCE_LIMIT;
        if Instant::now() >= limit {
            tracing::debug!(
                limit_s = SILENCE_LIMIT.as_secs(),
                "telemetry client answered no ping: disconnected"
            );
            return;
        }
        tokio::time::sleep_until(limit).await;
    }
}

fn lagged(format: Format, missed: u64) -> Message {
    format.message(&json!({ "type": "lagged", "missed_events": missed }))
}

/// The status summary.
fn stats_message(session: &SessionHandle, format: Format) -> Message {
    let s = session.status();
    format.message(&json!({ "type": "stats", "link": s.link, "reason": s.reason, "robot": s.robot, "mission": s.mission, "run_id": s.run_id, "stats": s.stats }))
}
