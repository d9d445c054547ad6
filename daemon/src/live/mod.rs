//! The live Foxglove WebSocket server (cargo feature `foxglove`, `waylinkd --foxglove ADDR`):
//! each robot's pose, transform, metrics, reference path, driven track, events and link
//! statistics on the
//! channels of [`crate::topics`] under `/{robot}`, so Foxglove's 3D, Plot and Raw Messages panels
//! show the robots as the browser UI does. Built on the official `foxglove` SDK.
//!
//! ```text
//! session ──poses, events, status──▶ publisher (one per robot) ──▶ SDK server (loopback, ephemeral)
//!                                                                      ▲ relayed bytes
//! Foxglove ──ws://ADDR/?token=…──▶ gate (ADDR: Host and token check) ──┘
//! ```
//!
//! Poses are published as they arrive (the newest wins if the publisher falls behind); the
//! reference path, the track of the current (or last) run and the link statistics every
//! second, so a panel opened late has them. The
//! SDK drops the oldest messages for a client that does not keep up. The server only publishes:
//! it offers no services and accepts no client channels.

pub mod gate;

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};
use serde_json::{Value, json};
use tokio::sync::broadcast::error::RecvError;
use tokio::task::JoinHandle;

use crate::access::{AllowedHost, HostRules};
use crate::ids::MissionId;
use crate::session::status::{MissionEventKind, SessionEvent};
use crate::session::task::{PoseSample, SessionHandle};
use crate::topics;

/// Why the live server did not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The `--foxglove` address could not be bound.
    #[error("cannot listen on {address} for Foxglove: {source}")]
    Bind {
        /// The address.
        address: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The SDK refused to start or to create a channel.
    #[error("Foxglove SDK: {0}")]
    Sdk(#[from] foxglove::FoxgloveError),
}

/// A running live server.
pub struct LiveServer {
    address: SocketAddr,
    /// Owns the channels (the SDK holds it weakly).
    _context: Arc<Context>,
    server: WebSocketServerHandle,
    tasks: Vec<JoinHandle<()>>,
}

impl LiveServer {
    /// Starts the server on `address` for `sessions`; clients must name it in `Host` (its
    /// address's names, or `allowed_hosts`) and present `token` when it is set. Mission
    /// waypoints for the reference paths come from the sessions.
    pub async fn start(
        address: SocketAddr,
        token: Option<Arc<str>>,
        allowed_hosts: &[AllowedHost],
        sessions: &[SessionHandle],
    ) -> Result<Self, LiveError> {
        let listener = tokio::net::TcpListener::bind(address)
            .await
            .map_err(|source| LiveError::Bind { address, source })?;
        let address = listener
            .local_addr()
            .map_err(|source| LiveError::Bind { address, source })?;
        let context = Context::new();
        let server = context
            .websocket_server()
            .name("waylinkd")
            .bind("127.0.0.1", 0)
            .start()
            .await?;
        let upstream = SocketAddr::from(([127, 0, 0, 1], server.port()));
        let hosts = Arc::new(HostRules::new(address, allowed_hosts));
        let mut tasks = vec![tokio::spawn(gate::serve(listener, upstream, token, hosts))];
        for session in sessions {
            let channels = RobotChannels::new(&context, &session.name)?;
            tasks.push(tokio::spawn(publish(session.clone(), channels)));
        }
        Ok(Self {
            address,
            _context: context,
            server,
            tasks,
        })
    }

    /// The address clients connect to.
    pub fn local_addr(&self) -> SocketAddr {
        self.address
    }

    /// Foxglove clients connected now.
    pub fn client_count(&self) -> usize {
        self.server.client_count()
    }

    /// Stops publishing, closes every client and waits for the SDK's server to end.
    pub async fn stop(self) {
        for task in &self.tasks {
            task.abort();
        }
        self.server.stop().wait().await;
    }
}

/// The channels of one robot.
struct RobotChannels {
    frame: String,
    channels: BTreeMap<&'static str, Arc<RawChannel>>,
}

impl RobotChannels {
    fn new(context: &Arc<Context>, robot: &str) -> Result<Self, LiveError> {
        let mut channels = BTreeMap::new();
        for channel in topics::LIVE {
            let schema = channel.schema.map(|name| {
                Schema::new(
                    name,
                    "jsonschema",
                    topics::json_schema(name).unwrap_or_default().into_bytes(),
                )
            });
            let raw = context
                .channel_builder(format!("/{robot}{}", channel.topic))
                .message_encoding(channel.encoding)
                .schema(schema)
                .add_metadata("robot", robot)
                .build_raw()?;
            channels.insert(channel.topic, raw);
        }
        Ok(Self {
            frame: format!("{robot}/base_link"),
            channels,
        })
    }

    fn subscribed(&self, topic: &str) -> bool {
        self.channels.get(topic).is_some_and(|c| c.has_sinks())
    }

    fn log(&self, topic: &str, ns: u64, message: &Value) {
        if let Some(channel) = self.channels.get(topic).filter(|c| c.has_sinks()) {
            channel.log_with_meta(
                message.to_string().as_bytes(),
                PartialMetadata { log_time: Some(ns) },
            );
        }
    }
}

fn now_ns() -> u64 {
    u64::try_from(crate::clock::unix_time().as_nanos()).unwrap_or(u64::MAX)
}

/// Interval of the poses kept in the live track, ms of robot time (as the run report's).
const TRACK_INTERVAL_MS: u32 = 100;

/// The driven track of the current or last run: a pose every [`TRACK_INTERVAL_MS`] while it
/// runs, then the run report's track.
#[derive(Default)]
struct Track {
    points: Vec<(f64, f64)>,
    driving: bool,
    last_t_ms: Option<u32>,
}

impl Track {
    fn on_event(&mut self, event: &SessionEvent) {
        match event {
            SessionEvent::Mission {
                event: MissionEventKind::Started,
                ..
            } => {
                self.points.clear();
                self.driving = true;
                self.last_t_ms = None;
            }
            SessionEvent::Run { report } => {
                // The run report's track is complete (the live one may have missed samples).
                self.points = report
                    .track
                    .iter()
                    .map(|p| (f64::from(p[0]), f64::from(p[1])))
                    .collect();
                self.driving = false;
            }
            _ => {}
        }
    }

    fn on_pose(&mut self, sample: &PoseSample) {
        let t = sample.pose.t_ms;
        if self.driving
            && self
                .last_t_ms
                .is_none_or(|last| t.wrapping_sub(last) >= TRACK_INTERVAL_MS)
        {
            self.points.push((sample.pose.x, sample.pose.y));
            self.last_t_ms = Some(t);
        }
    }
}

/// Publishes one robot's session until the session ends.
async fn publish(session: SessionHandle, channels: RobotChannels) {
    let mut poses = session.poses();
    let mut events = session.events();
    let mut every_second = tokio::time::interval(Duration::from_secs(1));
    // The mission the robot holds, converted once per mission id.
    let mut reference_id: Option<MissionId> = None;
    let mut reference: Vec<(f64, f64)> = Vec::new();
    let mut track = Track::default();
    loop {
        tokio::select! {
            changed = poses.changed() => {
                if changed.is_err() {
                    return;
                }
                let Some(sample) = poses.borrow_and_update().clone() else { continue };
                track.on_pose(&sample);
                if ![topics::POSE, topics::TF, topics::METRICS].iter().any(|t| channels.subscribed(t)) {
                    continue;
                }
                let ns = sample.received_at_us * 1000;
                for (topic, message) in topics::pose_messages(ns, &channels.frame, &sample.pose) {
                    channels.log(topic, ns, &message);
                }
            }
            event = events.recv() => {
                let message = match event {
                    Ok(event) => {
                        track.on_event(&event);
                        serde_json::to_value(&*event).unwrap_or_default()
                    }
                    Err(RecvError::Lagged(missed)) => json!({ "type": "lagged", "missed_events": missed }),
                    Err(RecvError::Closed) => return,
                };
                channels.log(topics::EVENTS, now_ns(), &message);
            }
            _ = every_second.tick() => {
                let status = session.status();
                let ns = now_ns();
                channels.log(topics::LINK, ns, &serde_json::to_value(status.stats).unwrap_or_default());
                let held = session.mission();
                let held_id = held.as_ref().map(|m| m.mission_id);
                if held_id != reference_id {
                    reference_id = held_id;
                    reference = held
                        .map(|m| m.waypoints.iter().map(|p| (p.x, p.y)).collect())
                        .unwrap_or_default();
                }
                if !reference.is_empty() {
                    channels.log(topics::REFERENCE, ns, &topics::path(ns, reference.iter().copied()));
                }
                if !track.points.is_empty() {
                    channels.log(topics::TRACK, ns, &topics::path(ns, track.points.iter().copied()));
                }
            }
        }
    }
}
