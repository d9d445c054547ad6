//! `GET /api/robots/{name}/telemetry`: the live WebSocket stream of one robot.
//!
//! Each client has its own task. Poses come from a `watch` channel (newest wins: a slow
//! client skips samples and each pose message says how many it missed); events come from a
//! bounded broadcast (a client that lags is told how many events it missed); a status
//! summary is sent every second. A client that never reads blocks only its own task.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::response::Response;
use serde::Deserialize;
use serde_json::json;
use tokio::sync::broadcast::error::RecvError;
use tokio::time::Instant;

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
/// read buffer each time it polls the socket, once per message sent here; at its default
/// (128 KiB) that was half the daemon's CPU with 100 clients.
const READ_BUFFER: usize = 4096;

/// Query of the telemetry route.
#[derive(Debug, Deserialize)]
pub struct TelemetryQuery {
    /// Poses per second at most for this client (decimation); all of them by default.
    pub hz: Option<f64>,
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
    let interval = match query.hz {
        None => None,
        Some(hz) if HZ_RANGE.contains(&hz) => Some(Duration::from_secs_f64(1.0 / hz)),
        Some(hz) => {
            return Err(ApiError::new(
                axum::http::StatusCode::BAD_REQUEST,
                format!(
                    "hz={hz} is out of range: give {} to {} poses per second",
                    HZ_RANGE.start(),
                    HZ_RANGE.end()
                ),
            ));
        }
    };
    let clients = state.ws_clients.clone();
    let upgrade = upgrade
        .read_buffer_size(READ_BUFFER)
        .max_message_size(MAX_CLIENT_MESSAGE)
        .max_frame_size(MAX_CLIENT_MESSAGE);
    Ok(upgrade.on_upgrade(move |socket| async move {
        clients.fetch_add(1, Ordering::Relaxed);
        stream(socket, session, interval).await;
        clients.fetch_sub(1, Ordering::Relaxed);
    }))
}

fn text(value: serde_json::Value) -> Message {
    Message::Text(Utf8Bytes::from(value.to_string()))
}

async fn stream(mut socket: WebSocket, session: SessionHandle, interval: Option<Duration>) {
    let mut poses = session.poses();
    let mut events = session.events();
    let mut stats = tokio::time::interval(Duration::from_secs(1));
    let status = session.status();
    if socket
        .send(text(json!({ "type": "hello", "robot": status })))
        .await
        .is_err()
    {
        return;
    }
    let mut last_seq = poses.borrow().as_ref().map_or(0, |p| p.seq);
    let mut next_pose_at = Instant::now();
    let mut held = false;
    loop {
        let decimation = async {
            if held {
                tokio::time::sleep_until(next_pose_at).await
            } else {
                std::future::pending().await
            }
        };
        let send_pose = tokio::select! {
            changed = poses.changed() => {
                if changed.is_err() {
                    return;
                }
                match interval {
                    Some(_) if Instant::now() < next_pose_at => {
                        held = true;
                        false
                    }
                    _ => true,
                }
            }
            _ = decimation => { held = false; true }
            event = events.recv() => {
                let message = match event {
                    Ok(event) => serde_json::to_value(Arc::unwrap_or_clone(event)).unwrap_or_default(),
                    Err(RecvError::Lagged(missed)) => json!({ "type": "lagged", "missed_events": missed }),
                    Err(RecvError::Closed) => return,
                };
                if socket.send(text(message)).await.is_err() {
                    return;
                }
                false
            }
            _ = stats.tick() => {
                let s = session.status();
                let message = json!({ "type": "stats", "link": s.link, "reason": s.reason, "robot": s.robot, "mission": s.mission, "run_id": s.run_id, "stats": s.stats });
                if socket.send(text(message)).await.is_err() {
                    return;
                }
                false
            }
            incoming = socket.recv() => match incoming {
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return,
                Some(Ok(_)) => false,
            },
        };
        if send_pose {
            let Some((seq, json)) = poses
                .borrow_and_update()
                .as_ref()
                .map(|p| (p.seq, p.json.clone()))
            else {
                continue;
            };
            let missed = seq.saturating_sub(last_seq + 1);
            last_seq = seq;
            if let Some(every) = interval {
                next_pose_at = Instant::now() + every;
            }
            // The sample's JSON, serialised once for all viewers, with this client's fields in front.
            let body = json.strip_prefix('{').unwrap_or("}");
            let message = format!("{{\"type\":\"pose\",\"missed\":{missed},{body}");
            if socket
                .send(Message::Text(Utf8Bytes::from(message)))
                .await
                .is_err()
            {
                return;
            }
        }
    }
}
