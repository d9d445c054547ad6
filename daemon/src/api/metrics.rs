//! `GET /metrics` in the Prometheus text exposition format.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::sync::atomic::Ordering;

use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use tokio::sync::broadcast::error::RecvError;

use super::AppState;
use crate::session::status::{LinkState, LinkStats, SessionEvent, UploadState};
use crate::session::task::SessionHandle;

/// Outcome counters: (metric, robot, outcome) → count.
#[derive(Default)]
pub struct Counters {
    counts: Mutex<BTreeMap<(&'static str, String, String), u64>>,
}

impl Counters {
    fn add(&self, metric: &'static str, robot: &str, outcome: &str) {
        *self
            .counts
            .lock()
            .expect("counters lock")
            .entry((metric, robot.to_string(), outcome.to_string()))
            .or_default() += 1;
    }
}

/// Counts a session's upload and run outcomes until it ends.
pub async fn count_outcomes(session: SessionHandle, counters: std::sync::Arc<Counters>) {
    let mut events = session.events();
    loop {
        match events.recv().await {
            Ok(event) => match &*event {
                SessionEvent::Upload(u) if u.state != UploadState::Uploading => {
                    counters.add("waylink_uploads_total", &session.name, u.state.as_str())
                }
                SessionEvent::Run { report } => {
                    counters.add("waylink_runs_total", &session.name, report.outcome.as_str());
                }
                _ => {}
            },
            Err(RecvError::Lagged(_)) => {}
            Err(RecvError::Closed) => return,
        }
    }
}

/// The handler.
pub async fn prometheus(State(state): State<AppState>) -> impl IntoResponse {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# HELP waylink_robots Robots configured.\n# TYPE waylink_robots gauge\nwaylink_robots {}",
        state.sessions.len()
    );
    let _ = writeln!(
        out,
        "# HELP waylink_link_state 1 for the current link state of each robot.\n# TYPE waylink_link_state gauge"
    );
    let statuses: Vec<_> = state.sessions.values().map(|s| s.status()).collect();
    for s in &statuses {
        for (name, st) in [
            ("connecting", LinkState::Connecting),
            ("connected", LinkState::Connected),
            ("lost", LinkState::Lost),
            ("error", LinkState::Error),
        ] {
            let _ = writeln!(
                out,
                "waylink_link_state{{robot=\"{}\",state=\"{name}\"}} {}",
                s.name,
                u8::from(s.link == st)
            );
        }
    }
    type Counter = (&'static str, &'static str, fn(&LinkStats) -> u64);
    let counters: [Counter; 8] = [
        (
            "waylink_frames_received_total",
            "Frames received intact.",
            |t| t.frames_in,
        ),
        ("waylink_frames_sent_total", "Frames sent.", |t| {
            t.frames_out
        }),
        ("waylink_bytes_received_total", "Bytes received.", |t| {
            t.bytes_in
        }),
        ("waylink_bytes_sent_total", "Bytes sent.", |t| t.bytes_out),
        ("waylink_crc_errors_total", "Frames with a bad CRC.", |t| {
            t.crc_errors
        }),
        (
            "waylink_lost_frames_total",
            "Frames missing from sequence numbers.",
            |t| t.lost_frames,
        ),
        ("waylink_retransmissions_total", "Messages resent.", |t| {
            t.retransmissions
        }),
        (
            "waylink_link_losses_total",
            "Times the link was lost.",
            |t| t.link_losses,
        ),
    ];
    for (metric, help, value) in counters {
        let _ = writeln!(out, "# HELP {metric} {help}\n# TYPE {metric} counter");
        for s in &statuses {
            let _ = writeln!(out, "{metric}{{robot=\"{}\"}} {}", s.name, value(&s.stats));
        }
    }
    let counts = state.counters.counts.lock().expect("counters lock").clone();
    for metric in ["waylink_uploads_total", "waylink_runs_total"] {
        let _ = writeln!(
            out,
            "# HELP {metric} Outcomes by robot.\n# TYPE {metric} counter"
        );
        for ((m, robot, outcome), n) in &counts {
            if *m == metric {
                let _ = writeln!(
                    out,
                    "{metric}{{robot=\"{robot}\",outcome=\"{outcome}\"}} {n}"
                );
            }
        }
    }
    let stats = state.store.stats();
    let singles: [(&str, &str, &str, u64); 5] = [
        (
            "waylink_websocket_clients",
            "gauge",
            "Open WebSocket connections.",
            state.ws_clients.load(Ordering::Relaxed) as u64,
        ),
        (
            "waylink_store_write_errors_total",
            "counter",
            "Store writes that failed or were dropped.",
            stats.write_errors.load(Ordering::Relaxed),
        ),
        (
            "waylink_recording_samples_dropped_total",
            "counter",
            "Recording samples dropped while the store was behind.",
            stats.dropped_records.load(Ordering::Relaxed),
        ),
        (
            "waylink_store_damaged_runs",
            "gauge",
            "Stored runs whose report does not read back, among those read since the start.",
            stats.damaged_runs.load(Ordering::Relaxed),
        ),
        (
            "waylink_store_unsaved_runs",
            "gauge",
            "Finished runs the database refused, kept in memory and retried.",
            state.store.unsaved_count() as u64,
        ),
    ];
    for (metric, kind, help, value) in singles {
        let _ = writeln!(
            out,
            "# HELP {metric} {help}\n# TYPE {metric} {kind}\n{metric} {value}"
        );
    }
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out)
}
