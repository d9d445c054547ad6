//! The robot session's logic, sans-IO: bytes and the current time in, bytes, status and
//! events out. Handshake (with the protocol version check), heartbeats and liveness, mission
//! upload through [`MissionUploader`], commands through [`CommandClient`], telemetry intake,
//! link statistics, and live run scoring.

use std::sync::Arc;

use waylink_protocol::{
    AckResult, Command, CommandClient, CommandOutcome, ControllerParams, FrameDecoder,
    FrameEncoder, FrameError, HeartbeatSchedule, Liveness, MAX_FRAME_LEN, Millis, MissionEvent,
    MissionState, MissionSummary, MissionUploader, PROTOCOL_VERSION, RetryPolicy, RobotMessage,
    Telemetry, UploadConfig, UploadStatus, mission_crc,
};
use waylink_robot::control::Point;
use waylink_robot::params::RobotParams;

use super::status::*;
use crate::recording::Recorder;
use crate::runs::{RunOutcome, RunScorer};
use crate::store::{Store, StoredMission, UploadRecord};

/// Timing of a session.
#[derive(Debug, Clone, Copy)]
pub struct SessionConfig {
    /// Silence after which the link counts as lost, ms.
    pub link_timeout_ms: u32,
    /// Heartbeat (and handshake retry) interval, ms.
    pub heartbeat_ms: u32,
    /// Mission upload settings.
    pub upload: UploadConfig,
    /// Command retry settings.
    pub commands: RetryPolicy,
}

impl Default for SessionConfig {
    /// 3 s liveness, 1 s heartbeats, the protocol's default upload and retry settings.
    fn default() -> Self {
        Self {
            link_timeout_ms: waylink_protocol::liveness::DEFAULT_LINK_TIMEOUT_MS,
            heartbeat_ms: waylink_protocol::liveness::DEFAULT_HEARTBEAT_INTERVAL_MS,
            upload: UploadConfig::default(),
            commands: RetryPolicy::default(),
        }
    }
}

/// Why a request to the session was refused before anything was sent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// The robot is not connected.
    #[error("robot is not connected ({0})")]
    NotConnected(String),
    /// The request conflicts with what the robot is doing.
    #[error("{0}")]
    Conflict(String),
    /// The mission exceeds the robot's capacity.
    #[error("mission has {count} waypoints, the robot holds at most {capacity}")]
    OverCapacity {
        /// Waypoints given.
        count: usize,
        /// Robot capacity.
        capacity: u16,
    },
}

/// The session's state machine.
pub struct SessionCore {
    name: String,
    address: String,
    config: SessionConfig,
    epoch_unix_ms: u64,
    store: Arc<Store>,
    encoder: FrameEncoder,
    decoder: FrameDecoder<RobotMessage>,
    heartbeat: HeartbeatSchedule,
    liveness: Liveness,
    uploader: MissionUploader,
    commands: CommandClient,
    transport_open: bool,
    incompatible: bool,
    link: LinkState,
    reason: Option<String>,
    robot: Option<RobotInfo>,
    summary: Option<MissionSummary>,
    notice: Option<(MissionStateView, String)>,
    upload: Option<UploadView>,
    telemetry: Option<Telemetry>,
    pose_seq: u64,
    run: Option<RunScorer>,
    params: ControllerParams,
    stats: LinkStats,
    rtt_ms: Option<f64>,
    out: Vec<u8>,
    events: Vec<SessionEvent>,
    outcomes: Vec<(u16, Command, CommandOutcome)>,
    /// A mission the robot drives that this daemon did not upload (warned about once).
    unscored: Option<u32>,
    /// The recording of the run in progress.
    recording: Option<Recorder>,
    /// The latest time passed in, ms (for timestamps of frames sent).
    now: Millis,
}

/// An `f32` telemetry value as `f64`, rounded to `1/scale` (below the `f32` resolution of
/// the values the robot sends), so JSON shows 282.29 rather than 282.2900085449219.
fn hex(id: u32) -> String {
    format!("{id:08x}")
}

impl SessionCore {
    /// A session for robot `name` at `address`; `epoch_unix_ms` is the wall clock at time 0.
    pub fn new(
        name: &str,
        address: &str,
        config: SessionConfig,
        store: Arc<Store>,
        epoch_unix_ms: u64,
    ) -> Self {
        Self {
            name: name.to_string(),
            address: address.to_string(),
            config,
            epoch_unix_ms,
            store,
            encoder: FrameEncoder::new(),
            decoder: FrameDecoder::new(),
            heartbeat: HeartbeatSchedule::new(config.heartbeat_ms),
            liveness: Liveness::new(config.link_timeout_ms),
            uploader: MissionUploader::new(config.upload),
            commands: CommandClient::new(config.commands, rand::random()),
            transport_open: false,
            incompatible: false,
            link: LinkState::Connecting,
            reason: None,
            robot: None,
            summary: None,
            notice: None,
            upload: None,
            telemetry: None,
            pose_seq: 0,
            run: None,
            params: RobotParams::default().controller(),
            stats: LinkStats::default(),
            rtt_ms: None,
            out: Vec::new(),
            events: Vec::new(),
            outcomes: Vec::new(),
            unscored: None,
            recording: None,
            now: 0,
        }
    }

    fn set_link(&mut self, state: LinkState, reason: Option<String>) {
        if self.link != state || self.reason != reason {
            if state == LinkState::Lost && self.link == LinkState::Connected {
                self.stats.link_losses += 1;
                if let Some(run) = self.run.as_mut() {
                    run.on_link_lost();
                }
            }
            match &reason {
                Some(reason) => tracing::warn!(robot = %self.name, ?state, %reason, "link"),
                None => tracing::info!(robot = %self.name, ?state, "link"),
            }
            self.link = state;
            self.reason = reason.clone();
            let name = serde_json::to_value(state)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default();
            if let Err(error) = self
                .store
                .add_link_event(&self.name, &name, reason.as_deref())
            {
                tracing::error!(%error, "cannot record the link event");
            }
            self.emit(SessionEvent::Link { state, reason });
        }
    }

    fn now_ns(&self) -> u64 {
        (self.epoch_unix_ms + self.now) * 1_000_000
    }

    /// Publishes an event to viewers and records it in the run's recording.
    fn emit(&mut self, event: SessionEvent) {
        let now_ns = self.now_ns();
        if let Some(recording) = self.recording.as_mut() {
            recording.event(now_ns, &serde_json::to_value(&event).unwrap_or_default());
        }
        self.events.push(event);
    }

    fn send(&mut self, message: &waylink_protocol::GroundMessage) {
        let mut buf = [0u8; MAX_FRAME_LEN];
        match self.encoder.encode(message, &mut buf) {
            Ok(frame) => {
                self.stats.frames_out += 1;
                self.stats.bytes_out += frame.len() as u64;
                let now_ns = self.now_ns();
                if let Some(recording) = self.recording.as_mut() {
                    recording.tx(now_ns, frame);
                }
                self.out.extend_from_slice(frame);
            }
            Err(error) => tracing::error!(?message, %error, "cannot encode"),
        }
    }

    /// The transport was (re)opened at `now`: start the handshake.
    pub fn on_connected(&mut self, now: Millis) {
        self.transport_open = true;
        self.incompatible = false;
        self.decoder.reset();
        self.liveness.reset();
        self.heartbeat = HeartbeatSchedule::new(self.config.heartbeat_ms);
        self.stats.connects += 1;
        self.set_link(LinkState::Connecting, None);
        self.poll(now);
    }

    /// The transport failed or closed, for `reason`.
    pub fn on_disconnected(&mut self, reason: String) {
        if self.transport_open {
            self.stats = self.stats.with_counters(self.decoder.counters());
            self.decoder.reset();
        }
        self.transport_open = false;
        self.out.clear();
        self.commands.abandon_all();
        self.collect_outcomes();
        if matches!(self.uploader.status(), UploadStatus::Uploading { .. }) {
            self.uploader.cancel();
            self.update_upload(Some("link closed during the upload".into()));
        }
        self.set_link(LinkState::Error, Some(reason));
    }

    /// Bytes received from the robot at `now`.
    pub fn on_bytes(&mut self, now: Millis, mut bytes: &[u8]) {
        self.now = now;
        let now_ns = self.now_ns();
        if let Some(recording) = self.recording.as_mut() {
            recording.rx(now_ns, bytes);
        }
        while let Some(result) = self.decoder.decode_next(&mut bytes) {
            match result {
                Ok(frame) => {
                    if self.incompatible {
                        continue;
                    }
                    self.liveness.on_frame(now);
                    self.on_message(now, frame.message);
                }
                Err(FrameError::Version { received, expected }) => {
                    self.mismatch(received, expected)
                }
                Err(error) => tracing::debug!(robot = %self.name, %error, "bad frame"),
            }
        }
        self.poll(now);
    }

    fn mismatch(&mut self, robot: u8, ours: u8) {
        if !self.incompatible {
            self.incompatible = true;
            self.uploader.cancel();
            self.uploader.poll_transmit(0);
            self.out.clear();
            self.set_link(
                LinkState::Error,
                Some(format!("protocol version mismatch: robot speaks version {robot}, waylinkd speaks version {ours}; nothing is sent to it")),
            );
        }
    }

    fn on_message(&mut self, now: Millis, message: RobotMessage) {
        self.uploader.on_message(now, &message);
        self.commands.on_message(now, &message);
        match message {
            RobotMessage::Hello {
                protocol_version,
                boot_id,
                waypoint_capacity,
                mission,
            } => {
                if protocol_version != PROTOCOL_VERSION {
                    self.mismatch(protocol_version, PROTOCOL_VERSION);
                    return;
                }
                let info = RobotInfo {
                    protocol_version,
                    boot_id,
                    waypoint_capacity,
                };
                let rebooted = self.robot.is_some_and(|r| r.boot_id != boot_id);
                if rebooted {
                    let old = self.robot.map_or(0, |r| r.boot_id);
                    let reason = format!("robot rebooted (boot id {old:08x} → {boot_id:08x})");
                    if self.run.is_some() {
                        self.end_run(now, RunOutcome::Interrupted, Some(reason.clone()));
                        self.notice = Some((MissionStateView::Interrupted, reason));
                    }
                    if matches!(self.uploader.status(), UploadStatus::Uploading { .. }) {
                        self.uploader.cancel();
                        self.update_upload(Some("robot rebooted during the upload".into()));
                    }
                }
                if self.robot != Some(info) {
                    self.emit(SessionEvent::Robot {
                        robot: info,
                        rebooted,
                    });
                }
                self.robot = Some(info);
                self.summary = Some(mission);
            }
            RobotMessage::Heartbeat {
                echo_ms, mission, ..
            } => {
                let rtt = (now as u32).wrapping_sub(echo_ms);
                if rtt < 60_000 {
                    self.rtt_ms = Some(f64::from(rtt));
                    self.uploader.observe_round_trip(u64::from(rtt));
                    self.commands.observe_round_trip(u64::from(rtt));
                }
                self.summary = Some(mission);
            }
            RobotMessage::Telemetry(t) => self.on_telemetry(now, t),
            RobotMessage::Event(event) => self.on_event(now, event),
            _ => {}
        }
        if self.robot.is_some() {
            self.set_link(LinkState::Connected, None);
        }
        self.update_upload(None);
        self.collect_outcomes();
    }

    fn mission_points(&self, mission_id: u32) -> Option<Vec<Point>> {
        self.store.mission(mission_id).map(|m| m.waypoints)
    }

    fn start_run(&mut self, now: Millis, mission_id: u32) {
        if self
            .run
            .as_ref()
            .is_some_and(|r| r.mission_id() == mission_id)
        {
            return;
        }
        let Some(path) = self.mission_points(mission_id) else {
            if self.unscored != Some(mission_id) {
                self.unscored = Some(mission_id);
                tracing::warn!(robot = %self.name, mission = %hex(mission_id), "robot drives a mission this daemon did not upload; not scored");
            }
            return;
        };
        self.notice = None;
        let run = RunScorer::new(
            &self.name,
            mission_id,
            path.clone(),
            f64::from(self.params.v_r),
            self.epoch_unix_ms + now,
        );
        self.now = now;
        let file = self
            .store
            .recordings_dir()
            .join(format!("{}.mcap", run.id()));
        let crc = self.store.mission(mission_id).map_or(0, |m| m.crc);
        let stored = StoredMission {
            mission_id,
            crc,
            waypoints: path,
        };
        let hello = self.robot.map(|robot| {
            let message = RobotMessage::Hello {
                protocol_version: robot.protocol_version,
                boot_id: robot.boot_id,
                waypoint_capacity: robot.waypoint_capacity,
                mission: self.summary.unwrap_or(MissionSummary {
                    mission_id,
                    count: 0,
                    crc,
                    state: MissionState::Running,
                }),
            };
            let mut buf = [0u8; MAX_FRAME_LEN];
            FrameEncoder::new()
                .encode(&message, &mut buf)
                .map(<[u8]>::to_vec)
                .unwrap_or_default()
        });
        self.recording =
            match Recorder::create(&file, &self.name, &stored, hello.as_deref(), self.now_ns()) {
                Ok(recording) => Some(recording),
                Err(error) => {
                    tracing::error!(%error, "run not recorded");
                    None
                }
            };
        tracing::info!(robot = %self.name, run = run.id(), mission = %hex(mission_id), "run started");
        self.run = Some(run);
    }

    fn end_run(&mut self, now: Millis, outcome: RunOutcome, reason: Option<String>) {
        let Some(run) = self.run.take() else { return };
        self.now = now;
        let mut report = run.finish(outcome, reason, self.epoch_unix_ms + now);
        if let Some(recording) = self.recording.take() {
            match recording.finish(self.now_ns()) {
                Ok(path) => {
                    report.recording = path.file_name().map(|f| f.to_string_lossy().into_owned())
                }
                Err(error) => tracing::error!(%error, "cannot finish the recording"),
            }
        }
        tracing::info!(robot = %self.name, run = %report.id, ?outcome, cte = report.metrics.avg_cross_track_error_mm, "run ended");
        if let Err(error) = self.store.add_run(&report) {
            tracing::error!(%error, "cannot store the run report");
        }
        self.emit(SessionEvent::Run {
            report: Box::new(report),
        });
    }

    fn on_telemetry(&mut self, now: Millis, t: Telemetry) {
        self.pose_seq += 1;
        if let Some(summary) = self.summary.as_mut() {
            summary.state = t.state;
        }
        match t.state {
            MissionState::Running if self.run.is_none() => self.start_run(now, t.mission_id),
            MissionState::Completed => self.end_run(now, RunOutcome::Completed, None),
            MissionState::Aborted => self.end_run(now, RunOutcome::Aborted, Some("stopped".into())),
            MissionState::Failsafe => self.end_run(
                now,
                RunOutcome::Failsafe,
                Some("the robot's failsafe stopped it: the ground station was silent for longer than its timeout".into()),
            ),
            MissionState::Empty | MissionState::Ready => self.end_run(
                now,
                RunOutcome::Interrupted,
                Some("the robot no longer runs the mission".into()),
            ),
            _ => {}
        }
        if let Some(run) = self
            .run
            .as_mut()
            .filter(|r| r.mission_id() == t.mission_id && t.state == MissionState::Running)
        {
            run.on_telemetry(&t);
            let (x, y) = (f64::from(t.pose.x), f64::from(t.pose.y));
            let cte = run.cross_track(x, y, usize::from(t.target_index));
            self.now = now;
            let now_ns = self.now_ns();
            if let Some(recording) = self.recording.as_mut() {
                recording.pose(now_ns, &PoseView::from_telemetry(&t, cte));
            }
        }
        self.telemetry = Some(t);
    }

    fn on_event(&mut self, now: Millis, event: MissionEvent) {
        let state = match event {
            MissionEvent::Started { .. } => Some(MissionState::Running),
            MissionEvent::Completed { .. } => Some(MissionState::Completed),
            MissionEvent::Aborted { .. } => Some(MissionState::Aborted),
            MissionEvent::Failsafe { stopped: true, .. } => Some(MissionState::Failsafe),
            _ => None,
        };
        if let (Some(state), Some(summary)) = (state, self.summary.as_mut()) {
            summary.state = state;
        }
        let (name, mission_id, index, detail) = match event {
            MissionEvent::Accepted {
                mission_id,
                count,
                crc,
            } => {
                self.summary = Some(MissionSummary {
                    mission_id,
                    count,
                    crc,
                    state: MissionState::Ready,
                });
                (
                    "accepted",
                    mission_id,
                    None,
                    Some(format!("{count} waypoints, CRC {crc:08x}")),
                )
            }
            MissionEvent::Started { mission_id } => {
                self.start_run(now, mission_id);
                ("started", mission_id, None, None)
            }
            MissionEvent::WaypointReached { mission_id, index } => {
                if let Some(run) = self.run.as_mut() {
                    run.on_waypoint_reached(usize::from(index));
                }
                ("waypoint_reached", mission_id, Some(index), None)
            }
            MissionEvent::Completed { mission_id } => {
                self.end_run(now, RunOutcome::Completed, None);
                ("completed", mission_id, None, None)
            }
            MissionEvent::Aborted { mission_id } => {
                self.end_run(now, RunOutcome::Aborted, Some("stopped".into()));
                ("aborted", mission_id, None, None)
            }
            MissionEvent::Failsafe {
                mission_id,
                silent_ms,
                stopped,
            } => {
                let detail = format!(
                    "ground station silent for {:.1} s: the robot {}",
                    f64::from(silent_ms) / 1000.0,
                    if stopped { "stopped" } else { "carried on" }
                );
                if stopped {
                    self.end_run(now, RunOutcome::Failsafe, Some(detail.clone()));
                    self.notice = Some((MissionStateView::Aborted, format!("failsafe: {detail}")));
                }
                ("failsafe", mission_id, None, Some(detail))
            }
            _ => return,
        };
        self.emit(SessionEvent::Mission {
            event: name,
            mission_id: hex(mission_id),
            index,
            detail,
        });
    }

    fn update_upload(&mut self, error_override: Option<String>) {
        let view = match self.uploader.status() {
            UploadStatus::Idle => return,
            UploadStatus::Uploading {
                mission_id,
                acked,
                total,
            } => UploadView {
                mission_id,
                state: "uploading",
                acked,
                total,
                elapsed_ms: None,
                error: None,
            },
            UploadStatus::Completed {
                mission_id,
                elapsed_ms,
            } => {
                let total = self.uploader.points().len();
                UploadView {
                    mission_id,
                    state: "completed",
                    acked: total,
                    total,
                    elapsed_ms: Some(elapsed_ms),
                    error: None,
                }
            }
            UploadStatus::Failed { mission_id, error } => UploadView {
                mission_id,
                state: "failed",
                acked: self.upload.as_ref().map_or(0, |u| u.acked),
                total: self.uploader.points().len(),
                elapsed_ms: None,
                error: Some(error_override.unwrap_or_else(|| error.to_string())),
            },
        };
        if self.upload.as_ref() == Some(&view) {
            return;
        }
        match view.state {
            "completed" => {
                tracing::info!(robot = %self.name, mission = %hex(view.mission_id), elapsed_ms = view.elapsed_ms, "upload completed")
            }
            "failed" => {
                tracing::warn!(robot = %self.name, mission = %hex(view.mission_id), error = view.error.as_deref(), "upload failed");
                self.notice = Some((
                    MissionStateView::Failed,
                    format!("upload failed: {}", view.error.as_deref().unwrap_or("")),
                ));
            }
            _ => {}
        }
        if view.state != "uploading" {
            let record = UploadRecord {
                robot: self.name.clone(),
                mission_id: view.mission_id,
                outcome: view.state.to_string(),
                error: view.error.clone(),
                elapsed_ms: view.elapsed_ms,
            };
            if let Err(error) = self.store.add_upload(&record) {
                tracing::error!(%error, "cannot record the upload");
            }
        }
        self.upload = Some(view.clone());
        self.emit(SessionEvent::Upload(view));
    }

    fn collect_outcomes(&mut self) {
        while let Some((id, command, outcome)) = self.commands.poll_outcome() {
            if outcome == CommandOutcome::Answered(AckResult::Done) {
                match command {
                    Command::SetParams(params) => self.params = params,
                    Command::Start => self.notice = None,
                    _ => {}
                }
            }
            let (ending, detail) = super::outcome::describe(&command, outcome);
            self.emit(SessionEvent::Command {
                id,
                command: super::outcome::command_name(&command),
                result: ending.as_str(),
                detail,
            });
            self.outcomes.push((id, command, outcome));
        }
    }

    /// Runs the timers at `now`: heartbeats (or handshake retries), liveness, retransmissions.
    pub fn poll(&mut self, now: Millis) {
        self.now = now;
        if !self.transport_open || self.incompatible {
            return;
        }
        if self.heartbeat.poll(now) {
            if self.recording.is_some() {
                let stats = serde_json::to_value(self.status().stats).unwrap_or_default();
                let now_ns = self.now_ns();
                if let Some(recording) = self.recording.as_mut() {
                    recording.link_stats(now_ns, &stats);
                }
            }
            let message = match self.robot {
                Some(_) if self.link != LinkState::Connecting => {
                    waylink_protocol::GroundMessage::Heartbeat {
                        time_ms: now as u32,
                    }
                }
                _ => waylink_protocol::GroundMessage::Hello {
                    protocol_version: PROTOCOL_VERSION,
                },
            };
            self.send(&message);
        }
        if self.link == LinkState::Connected && !self.liveness.is_alive(now) {
            let silent = self.liveness.silent_for(now).unwrap_or(0) as f64 / 1000.0;
            self.set_link(
                LinkState::Lost,
                Some(format!("no frame from the robot for {silent:.1} s")),
            );
        }
        if self.link == LinkState::Connecting {
            return;
        }
        while let Some(message) = self.uploader.poll_transmit(now) {
            self.send(&message);
        }
        while let Some(message) = self.commands.poll_transmit(now) {
            self.send(&message);
        }
        self.update_upload(None);
        self.collect_outcomes();
    }

    /// When [`poll`](Self::poll) must run next, if nothing arrives before.
    pub fn next_deadline(&self) -> Option<Millis> {
        if !self.transport_open || self.incompatible {
            return None;
        }
        let liveness = (self.link == LinkState::Connected)
            .then(|| self.liveness.deadline())
            .flatten();
        [
            Some(self.heartbeat.next_due()),
            liveness,
            self.uploader.poll_timeout(),
            self.commands.poll_timeout(),
        ]
        .into_iter()
        .flatten()
        .min()
    }

    /// Bytes to write to the transport.
    pub fn take_output(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.out)
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<SessionEvent> {
        std::mem::take(&mut self.events)
    }

    /// Finished commands since the last call: id, command, outcome.
    pub fn take_outcomes(&mut self) -> Vec<(u16, Command, CommandOutcome)> {
        std::mem::take(&mut self.outcomes)
    }

    fn require_connected(&self) -> Result<RobotInfo, Refusal> {
        match (self.link, self.robot) {
            (LinkState::Connected, Some(robot)) if !self.incompatible => Ok(robot),
            (state, _) => Err(Refusal::NotConnected(
                self.reason
                    .clone()
                    .unwrap_or_else(|| format!("{state:?}").to_lowercase()),
            )),
        }
    }

    /// Starts uploading `points` (already validated as a path) and returns the mission id.
    pub fn upload(&mut self, now: Millis, points: &[Point]) -> Result<u32, Refusal> {
        let robot = self.require_connected()?;
        if points.len() > usize::from(robot.waypoint_capacity) {
            return Err(Refusal::OverCapacity {
                count: points.len(),
                capacity: robot.waypoint_capacity,
            });
        }
        if let Some(state @ (MissionState::Running | MissionState::Paused)) =
            self.summary.map(|s| s.state)
        {
            return Err(Refusal::Conflict(format!(
                "the robot is {}: stop it before uploading",
                format!("{state:?}").to_lowercase()
            )));
        }
        if matches!(self.uploader.status(), UploadStatus::Uploading { .. }) {
            return Err(Refusal::Conflict("an upload is already in progress".into()));
        }
        let wire: Vec<waylink_protocol::Point> = points
            .iter()
            .map(|p| waylink_protocol::Point {
                x: p.x as f32,
                y: p.y as f32,
            })
            .collect();
        let held: Vec<Point> = wire
            .iter()
            .map(|p| Point {
                x: f64::from(p.x),
                y: f64::from(p.y),
            })
            .collect();
        let mission_id = loop {
            let id: u32 = rand::random();
            if id != 0 && self.store.mission(id).is_none() {
                break id;
            }
        };
        let stored = StoredMission {
            mission_id,
            crc: mission_crc(&wire),
            waypoints: held,
        };
        if let Err(error) = self.store.add_mission(stored) {
            return Err(Refusal::Conflict(format!(
                "cannot store the mission: {error}"
            )));
        }
        self.notice = None;
        self.uploader
            .start(now, mission_id, wire, robot.waypoint_capacity);
        self.update_upload(None);
        self.poll(now);
        Ok(mission_id)
    }

    /// Queues `command` for the robot and returns its id; the outcome comes from
    /// [`take_outcomes`](Self::take_outcomes).
    pub fn command(&mut self, now: Millis, command: Command) -> Result<u16, Refusal> {
        self.require_connected()?;
        let id = self.commands.submit(command);
        self.poll(now);
        Ok(id)
    }

    /// The mission the robot holds (as uploaded by this daemon), if known.
    pub fn mission(&self) -> Option<StoredMission> {
        let id = self.summary.filter(|s| s.mission_id != 0)?.mission_id;
        self.store.mission(id)
    }

    /// Sequence number of the latest telemetry sample (for viewers: newest wins).
    pub fn pose_seq(&self) -> u64 {
        self.pose_seq
    }

    /// The status snapshot.
    pub fn status(&self) -> RobotStatus {
        let counters = if self.transport_open {
            *self.decoder.counters()
        } else {
            Default::default()
        };
        let mut stats = self.stats.with_counters(&counters);
        stats.retransmissions = self.uploader.retransmissions() + self.commands.retransmissions();
        stats.rtt_ms = self.rtt_ms;
        stats.srtt_ms = self
            .commands
            .srtt_ms()
            .or(self.uploader.srtt_ms())
            .map(f64::from);
        let pose = self.telemetry.map(|t| {
            let cte = self.run.as_ref().and_then(|r| {
                r.cross_track(
                    f64::from(t.pose.x),
                    f64::from(t.pose.y),
                    usize::from(t.target_index),
                )
            });
            PoseView::from_telemetry(&t, cte).rounded()
        });
        let uploading = matches!(self.uploader.status(), UploadStatus::Uploading { .. });
        let summary = self.summary;
        let (state, reason) = if uploading {
            (MissionStateView::Uploading, None)
        } else if let Some((state, reason)) = &self.notice {
            (*state, Some(reason.clone()))
        } else {
            let state = match summary.map(|s| s.state) {
                None | Some(MissionState::Empty) => MissionStateView::None,
                Some(MissionState::Ready) => MissionStateView::Ready,
                Some(MissionState::Running) => MissionStateView::Running,
                Some(MissionState::Paused) => MissionStateView::Paused,
                Some(MissionState::Completed) => MissionStateView::Completed,
                Some(_) => MissionStateView::Aborted,
            };
            (state, None)
        };
        let running = summary
            .is_some_and(|s| matches!(s.state, MissionState::Running | MissionState::Paused));
        RobotStatus {
            name: self.name.clone(),
            address: self.address.clone(),
            link: self.link,
            reason: self.reason.clone(),
            robot: self.robot,
            pose,
            mission: MissionView {
                state,
                reason,
                mission_id: summary
                    .filter(|s| s.mission_id != 0)
                    .map(|s| hex(s.mission_id)),
                count: summary.map_or(0, |s| s.count),
                crc: summary.filter(|s| s.mission_id != 0).map(|s| hex(s.crc)),
                target: self.telemetry.filter(|_| running).map(|t| t.target_index),
                upload: self.upload.clone(),
            },
            run_id: self.run.as_ref().map(|r| r.id().to_string()),
            params: self.params,
            stats,
        }
    }

    /// The latest telemetry sample.
    pub fn telemetry(&self) -> Option<&Telemetry> {
        self.telemetry.as_ref()
    }
}
