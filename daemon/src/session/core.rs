//! The robot session's decisions, sans-IO: bytes, the time and requests in; bytes to send,
//! [`Effect`]s for the shell and events for viewers out. Handshake (with the protocol version
//! check), heartbeats and liveness, commands through [`CommandClient`], and telemetry intake
//! live here; uploads in [`super::upload`], the run lifecycle in [`super::run`], the status
//! projection in [`super::projection`].
//!
//! The core owns no store, file or random generator: missions it does not hold are asked for
//! with [`Effect::LoadMission`] and come back through [`SessionCore::on_mission_loaded`]; new
//! ids come from the injected [`IdSource`].

use std::sync::Arc;

use waylink_firmware::Point;
use waylink_firmware::params::RobotParams;
use waylink_firmware::path::validate_path;
use waylink_protocol::{
    AckResult, Command, CommandClient, CommandOutcome, ControllerParams, FailsafeAction,
    FailsafeSetting, FrameDecoder, FrameEncoder, FrameError, GroundMessage, HeartbeatSchedule,
    Liveness, MAX_FRAME_LEN, Millis, MissionEvent, MissionState, MissionSummary, PROTOCOL_VERSION,
    RetryPolicy, RobotMessage, SubmitError, Telemetry, UploadConfig,
};

use super::effect::{Decisions, Effect, RecordEntry};
use super::run::{RunLifecycle, Transition};
use super::sequence::RobotSequence;
use super::status::*;
use super::upload::{Uploads, persist_mission};
use crate::ids::{Hex, IdSource, MissionId, RunId};
use crate::mission::{KnownMissions, StoredMission};
use crate::runs::RunOutcome;

/// The reason of a run ended by the daemon's shutdown.
pub const SHUT_DOWN: &str = "the ground station shut down";

/// Mission ids drawn at most for one upload before it is refused.
const MISSION_ID_DRAWS: usize = 64;

/// What an unreachable robot's stop becomes: retried until its failsafe has certainly acted
/// (`failsafe_in_ms` from now), or until it answers, if its failsafe carries on.
fn until_failsafe(failsafe_in_ms: Option<u64>) -> String {
    match failsafe_in_ms {
        Some(ms) => format!(
            "the stop is sent the moment the link is back, for {:.1} s more, after which the robot's failsafe has stopped it (nothing else is sent to it meanwhile)",
            ms as f64 / 1000.0
        ),
        None => "the stop is sent the moment the link is back, until the robot answers: its failsafe is set to carry on, so nothing else stops it (nothing else is sent to it meanwhile)".to_string(),
    }
}

/// Time added to the robot's failsafe timeout before a stop that was never answered is given
/// up: the delivery and polling delays of the robot's failsafe check, ms.
pub const FAILSAFE_MARGIN_MS: u64 = 1000;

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
    /// Farthest the robot may stand from the mission's first waypoint for `start`, mm; `None`
    /// is the controller's d_T as last set on the robot.
    pub start_distance_mm: Option<f32>,
    /// The robot's failsafe timeout assumed until its `Hello` reports its own, ms: the ground
    /// silence after which a driving robot stops by itself (the firmware's
    /// `failsafe_timeout_ms`). An unanswered stop is retried until the robot's timeout (plus
    /// [`FAILSAFE_MARGIN_MS`]) has passed since anything else was sent.
    pub failsafe_timeout_ms: u32,
}

impl Default for SessionConfig {
    /// 3 s liveness, 1 s heartbeats, the protocol's default upload and retry settings, a
    /// start distance of d_T, the firmware's default failsafe timeout (3 s).
    fn default() -> Self {
        Self {
            link_timeout_ms: waylink_protocol::liveness::DEFAULT_LINK_TIMEOUT_MS,
            heartbeat_ms: waylink_protocol::liveness::DEFAULT_HEARTBEAT_INTERVAL_MS,
            upload: UploadConfig::default(),
            commands: RetryPolicy::default(),
            start_distance_mm: None,
            failsafe_timeout_ms: waylink_protocol::liveness::DEFAULT_LINK_TIMEOUT_MS,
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
    /// The session already holds as many commands as it may; try again once they are answered.
    #[error("the robot has not yet answered {0}; try again when it has")]
    Busy(String),
    /// A stop was asked for while the robot cannot be reached: it is kept, and sent the moment
    /// the link is back, until the robot's failsafe has certainly stopped it (nothing else is
    /// sent to the robot meanwhile); for a robot whose failsafe carries on, until it answers.
    #[error("the robot cannot be reached ({reason}): {}", until_failsafe(*.failsafe_in_ms))]
    Unreachable {
        /// Why the robot cannot be reached.
        reason: String,
        /// Time until the robot's failsafe has certainly stopped it, ms; `None` if its
        /// failsafe carries on.
        failsafe_in_ms: Option<u64>,
    },
    /// The run history cannot store the mission (a full disk): nothing was sent.
    #[error("{0}")]
    Unstorable(String),
    /// The robot stands too far from the mission's first waypoint to start it.
    #[error(
        "the robot is {distance_mm:.0} mm from the mission's first waypoint, farther than the {limit_mm:.0} mm a start allows: move it there, set its pose, or upload the mission with ?from=robot"
    )]
    TooFar {
        /// Distance from the robot's pose to waypoint 0, mm (rounded to 0.1 mm).
        distance_mm: f64,
        /// The start distance, mm.
        limit_mm: f64,
    },
    /// The mission exceeds the robot's capacity.
    #[error("mission has {count} waypoints, the robot holds at most {capacity}")]
    OverCapacity {
        /// Waypoints given.
        count: usize,
        /// Robot capacity.
        capacity: u16,
    },
}

/// The session's look-ups of missions in the store: one in flight at a time, so a robot that
/// reports ever new mission ids cannot flood the store.
#[derive(Debug, Default)]
struct Lookups {
    /// Asked for, no answer yet.
    in_flight: Option<MissionId>,
    /// Wanted while another was in flight: asked next.
    next: Option<MissionId>,
    /// Missions the store does not have: this daemon did not upload them (warned once each).
    foreign: std::collections::VecDeque<MissionId>,
}

impl Lookups {
    /// Foreign missions remembered.
    const FOREIGN: usize = 8;

    /// True if `id` is to be asked for now.
    fn want(&mut self, id: MissionId) -> bool {
        if self.foreign.contains(&id) || self.in_flight == Some(id) {
            return false;
        }
        if self.in_flight.is_some() {
            self.next = Some(id);
            return false;
        }
        self.in_flight = Some(id);
        true
    }

    /// The look-up of `id` ended (`foreign` if the store does not have it); false if `id` was
    /// not the one in flight.
    fn ended(&mut self, id: MissionId, foreign: bool) -> bool {
        if self.in_flight != Some(id) {
            return false;
        }
        self.in_flight = None;
        if foreign {
            if self.foreign.len() == Self::FOREIGN {
                self.foreign.pop_front();
            }
            self.foreign.push_back(id);
        }
        true
    }
}

/// The session's state machine.
pub struct SessionCore {
    pub(super) name: String,
    pub(super) address: String,
    config: SessionConfig,
    ids: Box<dyn IdSource>,
    encoder: FrameEncoder,
    pub(super) decoder: FrameDecoder<RobotMessage>,
    sequence: RobotSequence,
    heartbeat: HeartbeatSchedule,
    liveness: Liveness,
    pub(super) uploads: Uploads,
    pub(super) commands: CommandClient,
    pub(super) transport_open: bool,
    incompatible: bool,
    pub(super) link: LinkState,
    pub(super) reason: Option<String>,
    pub(super) robot: Option<RobotInfo>,
    pub(super) summary: Option<MissionSummary>,
    /// Why the mission state is what it is, where the robot's state does not say.
    pub(super) notice: Option<(MissionStateView, String)>,
    pub(super) telemetry: Option<Telemetry>,
    pose_seq: u64,
    pub(super) runs: RunLifecycle,
    known: KnownMissions,
    lookups: Lookups,
    pub(super) params: ControllerParams,
    pub(super) stats: LinkStats,
    pub(super) rtt_ms: Option<f64>,
    bytes_out: Vec<u8>,
    /// When the session last wrote a frame other than a stop (what keeps the robot's failsafe
    /// from firing), if ever.
    last_other_tx: Option<Millis>,
    /// When the stop waiting for its answer was first asked for.
    stop_since: Option<Millis>,
    out: Decisions,
    outcomes: Vec<(u16, Command, CommandOutcome)>,
    /// The robot's last run (id, mission) if it ended with the daemon's shutdown: a robot
    /// found still driving that mission is stopped, not taken up as a new run.
    left_at_shutdown: Option<(String, MissionId)>,
    /// The daemon shuts down: the run in progress has ended, and no run begins any more (a
    /// frame still on its way that shows the mission running makes none).
    shutting_down: bool,
}

impl SessionCore {
    /// A session for robot `name` at `address`; `epoch_unix_ms` is the wall clock at time 0
    /// and `ids` draws mission, run and command ids.
    pub fn new(
        name: &str,
        address: &str,
        config: SessionConfig,
        epoch_unix_ms: u64,
        mut ids: Box<dyn IdSource>,
    ) -> Self {
        let first_command = ids.first_command_id();
        Self {
            name: name.to_string(),
            address: address.to_string(),
            config,
            ids,
            encoder: FrameEncoder::new(),
            decoder: FrameDecoder::new(),
            sequence: RobotSequence::default(),
            heartbeat: HeartbeatSchedule::new(config.heartbeat_ms),
            liveness: Liveness::new(config.link_timeout_ms),
            uploads: Uploads::new(config.upload),
            commands: CommandClient::new(config.commands, first_command),
            transport_open: false,
            incompatible: false,
            link: LinkState::Connecting,
            reason: None,
            robot: None,
            summary: None,
            notice: None,
            telemetry: None,
            pose_seq: 0,
            runs: RunLifecycle::default(),
            known: KnownMissions::default(),
            lookups: Lookups::default(),
            params: RobotParams::default().controller(),
            stats: LinkStats::default(),
            rtt_ms: None,
            bytes_out: Vec::new(),
            last_other_tx: None,
            stop_since: None,
            out: Decisions::new(name, epoch_unix_ms),
            outcomes: Vec::new(),
            left_at_shutdown: None,
            shutting_down: false,
        }
    }

    /// The robot's last run, `run` of `mission`, ended when the ground station shut down (as
    /// the store found at start): if the robot is found still driving `mission` (its stop did
    /// not get through), the session stops it rather than score a new run, until a start is
    /// asked for.
    pub fn left_at_shutdown(&mut self, run: String, mission: MissionId) {
        self.left_at_shutdown = Some((run, mission));
    }

    /// Makes `mission` known (a replay's mission, read from its recording) and keeps it in
    /// the store.
    pub fn add_mission(&mut self, mission: StoredMission) {
        let mission = Arc::new(mission);
        self.known.insert(mission.clone());
        persist_mission(&mut self.out, mission);
    }

    fn set_now(&mut self, now: Millis) {
        self.out.set_now(now);
    }

    fn set_link(&mut self, state: LinkState, reason: Option<String>) {
        if self.link == state && self.reason == reason {
            return;
        }
        if state == LinkState::Lost && self.link == LinkState::Connected {
            self.stats.link_losses += 1;
            self.runs.on_link_lost();
        }
        match &reason {
            Some(reason) => {
                tracing::warn!(robot = %self.name, state = state.as_str(), %reason, "link")
            }
            None => tracing::info!(robot = %self.name, state = state.as_str(), "link"),
        }
        self.link = state;
        self.reason = reason.clone();
        let at_ms = self.out.unix_ms();
        self.out.persist(super::effect::Persist::LinkEvent {
            robot: self.name.clone(),
            state,
            reason: reason.clone(),
            at_ms,
        });
        self.out.emit(SessionEvent::Link { state, reason });
    }

    fn send(&mut self, message: &GroundMessage) {
        let mut buf = [0u8; MAX_FRAME_LEN];
        match self.encoder.encode(message, &mut buf) {
            Ok(frame) => {
                let stop = matches!(
                    message,
                    GroundMessage::Command {
                        command: Command::Stop,
                        ..
                    }
                );
                if !stop {
                    self.last_other_tx = Some(self.out.now());
                }
                self.stats.frames_out += 1;
                self.stats.bytes_out += frame.len() as u64;
                self.bytes_out.extend_from_slice(frame);
                if self.out.recording() {
                    self.out.record(RecordEntry::Tx(frame.to_vec()));
                }
            }
            Err(error) => tracing::error!(?message, %error, "cannot encode"),
        }
    }

    /// The transport was (re)opened at `now`: start the handshake.
    pub fn on_connected(&mut self, now: Millis) {
        self.set_now(now);
        self.transport_open = true;
        self.incompatible = false;
        self.decoder.reset();
        self.sequence.reset();
        self.liveness.reset();
        self.heartbeat = HeartbeatSchedule::new(self.config.heartbeat_ms);
        self.stats.connects += 1;
        self.set_link(LinkState::Connecting, None);
        self.poll(now);
    }

    /// The transport failed or closed at `now`, for `reason`.
    pub fn on_disconnected(&mut self, now: Millis, reason: String) {
        self.set_now(now);
        if self.transport_open {
            self.stats = self.stats.with_counters(self.decoder.counters());
            self.decoder.reset();
        }
        self.transport_open = false;
        self.bytes_out.clear();
        self.commands.abandon_all();
        self.collect_outcomes();
        self.cancel_upload("link closed during the upload");
        self.set_link(LinkState::Error, Some(reason));
    }

    /// Bytes received from the robot at `now`.
    pub fn on_bytes(&mut self, now: Millis, mut bytes: &[u8]) {
        self.set_now(now);
        if self.out.recording() {
            self.out.record(RecordEntry::Rx(bytes.to_vec()));
        }
        while let Some(result) = self.decoder.decode_next(&mut bytes) {
            match result {
                Ok(frame) => {
                    if self.incompatible {
                        continue;
                    }
                    self.liveness.on_frame(now);
                    let fresh = self.sequence.take(frame.seq, now);
                    self.on_message(now, frame.message, fresh, frame.seq);
                }
                Err(FrameError::Version { received, expected }) => {
                    self.mismatch(received, expected)
                }
                Err(error) => tracing::debug!(robot = %self.name, %error, "bad frame"),
            }
        }
        self.poll(now);
    }

    /// The store's answer to [`Effect::LoadMission`] for `id` at `now`: the mission, or `None`
    /// if the store does not have it.
    pub fn on_mission_loaded(
        &mut self,
        now: Millis,
        id: MissionId,
        mission: Option<StoredMission>,
    ) {
        self.set_now(now);
        if !self.lookups.ended(id, mission.is_none()) {
            return;
        }
        match mission {
            Some(mission) => {
                self.known.insert(Arc::new(mission));
                let driving = self
                    .telemetry
                    .is_some_and(|t| t.mission_id == id.get() && t.state == MissionState::Running);
                if driving {
                    self.start_run(id);
                }
            }
            None => {
                tracing::warn!(robot = %self.name, mission = %id, "robot holds a mission this daemon did not upload; its runs are not scored");
            }
        }
        self.ask_next();
    }

    /// The look-up of `id` failed (the store is stalled or broken): it is asked again when the
    /// robot next reports the mission.
    pub fn on_mission_lookup_failed(&mut self, now: Millis, id: MissionId) {
        self.set_now(now);
        if self.lookups.ended(id, false) {
            self.ask_next();
        }
    }

    fn ask_next(&mut self) {
        if let Some(next) = self.lookups.next.take() {
            self.want_mission(next.get());
        }
    }

    fn cancel_upload(&mut self, reason: &str) {
        if let Some(notice) = self.uploads.cancel(&mut self.out, reason) {
            self.notice = Some((MissionStateView::Failed, notice));
        }
    }

    fn update_upload(&mut self) {
        if let Some(notice) = self.uploads.update(&mut self.out, None) {
            self.notice = Some((MissionStateView::Failed, notice));
        }
    }

    fn mismatch(&mut self, robot: u8, ours: u8) {
        if !self.incompatible {
            self.incompatible = true;
            self.uploads.uploader().cancel();
            self.uploads.uploader().poll_transmit(0);
            self.bytes_out.clear();
            self.set_link(
                LinkState::Error,
                Some(format!("protocol version mismatch: robot speaks version {robot}, waylinkd speaks version {ours}; nothing is sent to it")),
            );
        }
    }

    /// Asks the store for mission `id` if the session does not hold it and has not asked.
    fn want_mission(&mut self, id: u32) {
        if id == 0 {
            return;
        }
        let id = MissionId::new(id);
        if self.known.get(id).is_none() && self.lookups.want(id) {
            self.out.effect(Effect::LoadMission(id));
        }
    }

    /// Handles a robot message; `fresh` is false for one the robot sent before a frame already
    /// taken (delayed, reordered or repeated by the link: see [`super::sequence`]), whose
    /// word on the mission's state is history and changes neither the state nor a run.
    fn on_message(&mut self, now: Millis, message: RobotMessage, fresh: bool, seq: u8) {
        self.uploads.uploader().on_message(now, &message);
        self.commands.on_message(now, &message);
        match message {
            RobotMessage::Hello {
                protocol_version,
                boot_id,
                waypoint_capacity,
                mission,
                params,
                failsafe,
            } => {
                if protocol_version != PROTOCOL_VERSION {
                    self.mismatch(protocol_version, PROTOCOL_VERSION);
                    return;
                }
                let info = RobotInfo {
                    protocol_version,
                    boot_id: Hex(boot_id),
                    waypoint_capacity,
                    failsafe,
                };
                let rebooted = self.robot.is_some_and(|r| r.boot_id != info.boot_id);
                if rebooted {
                    // A new boot numbers its frames from 0 again.
                    self.sequence.reset();
                    self.sequence.take(seq, now);
                    let old = self.robot.map_or(Hex(0), |r| r.boot_id);
                    let reason = format!("robot rebooted (boot id {old} → {})", info.boot_id);
                    if self.runs.active().is_some() {
                        self.runs.end(
                            &mut self.out,
                            RunOutcome::Interrupted,
                            Some(reason.clone()),
                            None,
                        );
                        self.notice = Some((MissionStateView::Interrupted, reason));
                    }
                    self.cancel_upload("robot rebooted during the upload");
                }
                if self.robot != Some(info) {
                    self.out.emit(SessionEvent::Robot {
                        robot: info,
                        rebooted,
                    });
                }
                self.robot = Some(info);
                self.params = params;
                if fresh || rebooted {
                    self.summary = Some(mission);
                }
                self.want_mission(mission.mission_id);
            }
            RobotMessage::Heartbeat {
                echo_ms, mission, ..
            } => {
                let rtt = (now as u32).wrapping_sub(echo_ms);
                if rtt < 60_000 {
                    self.rtt_ms = Some(f64::from(rtt));
                    self.uploads.uploader().observe_round_trip(u64::from(rtt));
                    self.commands.observe_round_trip(u64::from(rtt));
                }
                if fresh {
                    self.summary = Some(mission);
                }
                self.want_mission(mission.mission_id);
            }
            RobotMessage::Params(params) => self.params = params,
            RobotMessage::Telemetry(t) if fresh => self.on_telemetry(t),
            RobotMessage::Event(event) => self.on_event(event, fresh),
            _ => {}
        }
        if self.robot.is_some() {
            self.set_link(LinkState::Connected, None);
        }
        self.update_upload();
        self.collect_outcomes();
    }

    /// The robot's hello as a wire frame, for a recording to start with.
    fn hello_frame(&self, mission: &StoredMission) -> Option<Vec<u8>> {
        let robot = self.robot?;
        let message = RobotMessage::Hello {
            protocol_version: robot.protocol_version,
            boot_id: robot.boot_id.0,
            waypoint_capacity: robot.waypoint_capacity,
            mission: self.summary.unwrap_or(MissionSummary {
                mission_id: mission.mission_id.get(),
                count: 0,
                crc: mission.crc.0,
                state: MissionState::Running,
            }),
            params: self.params,
            failsafe: robot.failsafe,
        };
        let mut buf = [0u8; MAX_FRAME_LEN];
        FrameEncoder::new()
            .encode(&message, &mut buf)
            .ok()
            .map(<[u8]>::to_vec)
    }

    fn start_run(&mut self, id: MissionId) {
        if self.runs.is_running(id) || self.shutting_down {
            return;
        }
        if let Some((run, mission)) = self.left_at_shutdown.take()
            && mission == id
        {
            let reason = format!(
                "the robot was still driving mission {id}, whose run {run} ended when the ground station shut down: it was stopped, not taken up as a new run"
            );
            tracing::warn!(robot = %self.name, "{reason}");
            if let Err(error) = self.commands.submit(Command::Stop) {
                tracing::error!(robot = %self.name, %error, "cannot queue the stop");
            }
            self.notice = Some((MissionStateView::Interrupted, reason));
            return;
        }
        if self.runs.active().is_some() {
            let reason = format!("the robot started mission {id}");
            self.runs
                .end(&mut self.out, RunOutcome::Interrupted, Some(reason), None);
        }
        let Some(mission) = self.known.get(id).cloned() else {
            self.want_mission(id.get());
            return;
        };
        self.notice = None;
        let run_id = RunId::new(self.out.unix_ms(), self.ids.run_tag());
        let hello = self.hello_frame(&mission);
        let v_r = f64::from(self.params.v_r);
        self.runs.begin(&mut self.out, run_id, mission, v_r, hello);
    }

    fn on_telemetry(&mut self, t: Telemetry) {
        self.pose_seq += 1;
        if let Some(summary) = self.summary.as_mut() {
            summary.state = t.state;
        }
        match self.runs.transition(t.state, MissionId::new(t.mission_id)) {
            Transition::Start(id) => {
                self.keep_telemetry(t);
                self.start_run(id);
            }
            Transition::End(outcome, reason) => self.runs.end(&mut self.out, outcome, reason, None),
            Transition::None => {}
        }
        self.runs.on_telemetry(&mut self.out, &t);
        self.keep_telemetry(t);
    }

    /// Keeps `t` as the latest telemetry, with the last finite pose in place of one that is
    /// not (a robot's estimate gone bad must not erase where it was last known to be).
    fn keep_telemetry(&mut self, mut t: Telemetry) {
        let finite =
            |p: waylink_protocol::Pose| p.x.is_finite() && p.y.is_finite() && p.theta.is_finite();
        if !finite(t.pose)
            && let Some(last) = self.telemetry.filter(|last| finite(last.pose))
        {
            tracing::debug!(robot = %self.name, "telemetry with a pose that is not finite: the last finite pose is kept");
            t.pose = last.pose;
        }
        self.telemetry = Some(t);
    }

    /// A mission event; one that is not `fresh` (sent before a frame already taken) is still
    /// shown to viewers, but ends or starts no run and changes no state: the newer frame said
    /// what holds now.
    fn on_event(&mut self, event: MissionEvent, fresh: bool) {
        if !fresh {
            return self.on_late_event(event);
        }
        let state = match event {
            MissionEvent::Started { .. } => Some(MissionState::Running),
            MissionEvent::Completed { .. } => Some(MissionState::Completed),
            MissionEvent::Aborted { .. } => Some(MissionState::Aborted),
            MissionEvent::Failsafe { stopped: true, .. } => Some(MissionState::Failsafe),
            MissionEvent::Stalled { .. } => Some(MissionState::Stalled),
            _ => None,
        };
        if let (Some(state), Some(summary)) = (state, self.summary.as_mut()) {
            summary.state = state;
        }
        let (kind, mission_id, index, detail) = match event {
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
                let detail = format!("{count} waypoints, CRC {}", Hex(crc));
                (MissionEventKind::Accepted, mission_id, None, Some(detail))
            }
            MissionEvent::Started { mission_id } => {
                self.start_run(MissionId::new(mission_id));
                (MissionEventKind::Started, mission_id, None, None)
            }
            MissionEvent::WaypointReached { mission_id, index } => {
                self.runs.on_waypoint_reached(usize::from(index));
                (
                    MissionEventKind::WaypointReached,
                    mission_id,
                    Some(index),
                    None,
                )
            }
            MissionEvent::Completed {
                mission_id,
                metrics,
            } => {
                self.runs
                    .end(&mut self.out, RunOutcome::Completed, None, Some(metrics));
                (MissionEventKind::Completed, mission_id, None, None)
            }
            MissionEvent::Aborted {
                mission_id,
                metrics,
            } => {
                self.runs.end(
                    &mut self.out,
                    RunOutcome::Aborted,
                    Some("stopped".into()),
                    Some(metrics),
                );
                (MissionEventKind::Aborted, mission_id, None, None)
            }
            MissionEvent::Failsafe {
                mission_id,
                silent_ms,
                stopped,
                metrics,
            } => {
                let detail = format!(
                    "ground station silent for {:.1} s: the robot {}",
                    f64::from(silent_ms) / 1000.0,
                    if stopped { "stopped" } else { "carried on" }
                );
                if stopped {
                    self.runs.end(
                        &mut self.out,
                        RunOutcome::Failsafe,
                        Some(detail.clone()),
                        Some(metrics),
                    );
                    self.notice = Some((MissionStateView::Aborted, format!("failsafe: {detail}")));
                }
                (MissionEventKind::Failsafe, mission_id, None, Some(detail))
            }
            MissionEvent::Stalled {
                mission_id,
                target,
                distance_mm,
                stalled_ms,
                metrics,
            } => {
                let detail = format!(
                    "no progress toward waypoint {target} for {:.1} s: the robot stopped {distance_mm:.0} mm from it",
                    f64::from(stalled_ms) / 1000.0
                );
                self.runs.end(
                    &mut self.out,
                    RunOutcome::Stalled,
                    Some(detail.clone()),
                    Some(metrics),
                );
                self.notice = Some((MissionStateView::Stalled, format!("stalled: {detail}")));
                (
                    MissionEventKind::Stalled,
                    mission_id,
                    Some(target),
                    Some(detail),
                )
            }
            _ => return,
        };
        self.out.emit(SessionEvent::Mission {
            event: kind,
            mission_id: MissionId::new(mission_id),
            index,
            detail,
        });
    }

    /// An event the robot sent before a frame already taken: a mission it accepted still names
    /// what it holds, a waypoint reached still counts for the run, and viewers see it.
    fn on_late_event(&mut self, event: MissionEvent) {
        let (kind, mission_id, index) = match event {
            MissionEvent::Accepted {
                mission_id,
                count,
                crc,
            } => {
                if let Some(summary) = self.summary.as_mut() {
                    *summary = MissionSummary {
                        mission_id,
                        count,
                        crc,
                        state: summary.state,
                    };
                }
                (MissionEventKind::Accepted, mission_id, None)
            }
            MissionEvent::Started { mission_id } => (MissionEventKind::Started, mission_id, None),
            MissionEvent::WaypointReached { mission_id, index } => {
                if self.runs.is_running(MissionId::new(mission_id)) {
                    self.runs.on_waypoint_reached(usize::from(index));
                }
                (MissionEventKind::WaypointReached, mission_id, Some(index))
            }
            MissionEvent::Completed { mission_id, .. } => {
                (MissionEventKind::Completed, mission_id, None)
            }
            MissionEvent::Aborted { mission_id, .. } => {
                (MissionEventKind::Aborted, mission_id, None)
            }
            MissionEvent::Failsafe { mission_id, .. } => {
                (MissionEventKind::Failsafe, mission_id, None)
            }
            MissionEvent::Stalled {
                mission_id, target, ..
            } => (MissionEventKind::Stalled, mission_id, Some(target)),
            _ => return,
        };
        tracing::debug!(robot = %self.name, ?kind, "late mission event: history");
        self.out.emit(SessionEvent::Mission {
            event: kind,
            mission_id: MissionId::new(mission_id),
            index,
            detail: Some("delivered late: the robot had already reported what followed".into()),
        });
    }

    fn collect_outcomes(&mut self) {
        if self.commands.pending_stop().is_none() {
            self.stop_since = None;
        }
        while let Some((id, command, outcome)) = self.commands.poll_outcome() {
            if outcome == CommandOutcome::Answered(AckResult::Done) {
                match command {
                    Command::SetParams(params) => self.params = params,
                    Command::Start => self.notice = None,
                    _ => {}
                }
            }
            let (ending, detail) = super::outcome::describe(&command, outcome);
            self.out.emit(SessionEvent::Command {
                id,
                command: super::outcome::command_name(&command),
                result: ending.result(),
                detail,
            });
            self.outcomes.push((id, command, outcome));
        }
    }

    /// Runs the timers at `now`: heartbeats (or handshake retries), liveness, retransmissions.
    pub fn poll(&mut self, now: Millis) {
        self.set_now(now);
        self.expire_stop(now);
        if !self.transport_open || self.incompatible {
            self.collect_outcomes();
            return;
        }
        let stopping = self.commands.pending_stop().is_some();
        if self.heartbeat.poll(now) && !stopping {
            if self.out.recording() {
                let stats = self.status().stats;
                self.out.record(RecordEntry::LinkStats(Box::new(stats)));
            }
            let message = match self.robot {
                Some(_) if self.link != LinkState::Connecting => GroundMessage::Heartbeat {
                    time_ms: now as u32,
                },
                _ => GroundMessage::Hello {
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
        if stopping {
            // The stop goes out alone, whatever the link's state, so that the robot either
            // hears it or hears nothing and its failsafe stops it.
            while let Some(message) = self.commands.poll_transmit(now) {
                self.send(&message);
            }
            self.collect_outcomes();
            return;
        }
        if self.link == LinkState::Connecting {
            return;
        }
        while let Some(message) = self.uploads.uploader().poll_transmit(now) {
            self.send(&message);
        }
        while let Some(message) = self.commands.poll_transmit(now) {
            self.send(&message);
        }
        self.update_upload();
        self.collect_outcomes();
    }

    /// When the robot's failsafe has certainly stopped it, if the stop waiting for its answer
    /// never reaches it: its failsafe timeout (the one its `Hello` reported, else the
    /// configured assumption) plus [`FAILSAFE_MARGIN_MS`] after the last frame sent other than
    /// the stop (or after the stop was asked for, if none was sent). Never, for a robot whose
    /// `Hello` says its failsafe carries on: only the stop stops it.
    fn failsafe_certain_at(&self) -> Option<Millis> {
        let since = self.stop_since?;
        let heard = self.last_other_tx.unwrap_or(since);
        let timeout_ms = match self.robot.map(|r| r.failsafe) {
            None => self.config.failsafe_timeout_ms,
            Some(FailsafeSetting {
                action: FailsafeAction::Stop,
                timeout_ms,
            }) => timeout_ms,
            Some(_) => return None,
        };
        Some(heard + u64::from(timeout_ms) + FAILSAFE_MARGIN_MS)
    }

    /// Gives up the unanswered stop once the robot's failsafe has certainly stopped it.
    fn expire_stop(&mut self, now: Millis) {
        if self.failsafe_certain_at().is_some_and(|at| now >= at) {
            self.commands.expire_stop();
            self.stop_since = None;
        }
    }

    /// When [`poll`](Self::poll) must run next, if nothing arrives before.
    pub fn next_deadline(&self) -> Option<Millis> {
        let stop = self.failsafe_certain_at();
        if !self.transport_open || self.incompatible {
            return stop;
        }
        let liveness = (self.link == LinkState::Connected)
            .then(|| self.liveness.deadline())
            .flatten();
        [
            Some(self.heartbeat.next_due()),
            liveness,
            self.uploads.poll_timeout(),
            self.commands.poll_timeout(),
            stop,
        ]
        .into_iter()
        .flatten()
        .min()
    }

    /// Bytes to write to the transport.
    pub fn take_output(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.bytes_out)
    }

    /// Effects since the last call, in the order they were decided.
    pub fn take_effects(&mut self) -> Vec<Effect> {
        self.out.take_effects()
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<Arc<SessionEvent>> {
        self.out.take_events()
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
                    .unwrap_or_else(|| state.as_str().to_string()),
            )),
        }
    }

    /// Starts uploading `points` (already validated as a path) and returns the mission id;
    /// `start_added` says that the first point is the robot's position, prepended by
    /// [`Self::begin_at_robot`] (the mission report says so).
    pub fn upload(
        &mut self,
        now: Millis,
        points: &[Point],
        start_added: bool,
    ) -> Result<MissionId, Refusal> {
        self.set_now(now);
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
                "the robot is {state}: stop it before uploading"
            )));
        }
        if self.uploads.in_progress() {
            return Err(Refusal::Conflict("an upload is already in progress".into()));
        }
        let free = |id: MissionId| {
            let held = self.summary.is_some_and(|s| s.mission_id == id.get());
            id.get() != 0 && !held && self.known.get(id).is_none()
        };
        let mission_id = (0..MISSION_ID_DRAWS)
            .map(|_| MissionId::new(self.ids.mission_id()))
            .find(|id| free(*id))
            .ok_or_else(|| {
                Refusal::Conflict(format!(
                    "no free mission id in {MISSION_ID_DRAWS} draws of the id source"
                ))
            })?;
        let mission = Arc::new(StoredMission {
            start_added,
            ..StoredMission::new(mission_id, points)
        });
        self.known.insert(mission.clone());
        persist_mission(&mut self.out, mission.clone());
        self.notice = None;
        self.uploads.start(now, &mission, robot.waypoint_capacity);
        self.update_upload();
        self.poll(now);
        Ok(mission_id)
    }

    /// Queues `command` for the robot and returns its id; the outcome comes from
    /// [`take_outcomes`](Self::take_outcomes).
    ///
    /// A stop is never refused for pending commands, and is taken even while the robot cannot
    /// be reached (then it answers [`Refusal::Unreachable`], and the stop is sent the moment
    /// the link is back, until the robot's failsafe has certainly stopped it).
    pub fn command(&mut self, now: Millis, command: Command) -> Result<u16, Refusal> {
        self.set_now(now);
        if command == Command::Stop {
            return self.stop(now);
        }
        self.require_connected()?;
        if command == Command::Start {
            self.check_start()?;
            self.left_at_shutdown = None;
        }
        let id = self.commands.submit(command).map_err(|error| match error {
            SubmitError::QueueFull { capacity } => Refusal::Busy(format!("{capacity} commands")),
        })?;
        self.poll(now);
        Ok(id)
    }

    fn stop(&mut self, now: Millis) -> Result<u16, Refusal> {
        if self.incompatible {
            self.require_connected()?;
        }
        let id = self
            .commands
            .submit(Command::Stop)
            .map_err(|error| match error {
                SubmitError::QueueFull { capacity } => {
                    Refusal::Busy(format!("{capacity} commands"))
                }
            })?;
        self.stop_since.get_or_insert(now);
        self.poll(now);
        match self.require_connected() {
            Ok(_) => Ok(id),
            Err(Refusal::NotConnected(reason)) => Err(Refusal::Unreachable {
                reason,
                failsafe_in_ms: self.failsafe_certain_at().map(|at| at.saturating_sub(now)),
            }),
            Err(refusal) => Err(refusal),
        }
    }

    /// The stop waiting for the robot's answer, for the status.
    pub fn pending_stop(&self) -> Option<StopView> {
        let (id, attempts) = self.commands.pending_stop()?;
        let since = self.stop_since?;
        let unix = |at: Millis| self.out.unix_ms() - self.out.now() + at;
        Some(StopView {
            id,
            attempts,
            since_unix_ms: unix(since),
            failsafe_by_unix_ms: self.failsafe_certain_at().map(unix),
        })
    }

    /// At shutdown, at `now`: sends a stop if the robot drives (or pauses) a mission, and ends
    /// the run in progress as interrupted ([`SHUT_DOWN`]), closing its recording. The stop's
    /// command id, whose outcome comes from [`take_outcomes`](Self::take_outcomes); `None` if
    /// there was nothing to stop; or why no stop could be sent.
    pub fn shut_down(&mut self, now: Millis) -> Result<Option<u16>, Refusal> {
        self.set_now(now);
        self.shutting_down = true;
        let driving = self.runs.active().is_some()
            || matches!(
                self.summary.map(|s| s.state),
                Some(MissionState::Running | MissionState::Paused)
            );
        let stop = if driving {
            self.command(now, Command::Stop).map(Some)
        } else {
            Ok(None)
        };
        self.runs.end(
            &mut self.out,
            RunOutcome::Interrupted,
            Some(SHUT_DOWN.into()),
            None,
        );
        stop
    }

    /// Farthest the robot may stand from waypoint 0 for a start, mm.
    fn start_distance_mm(&self) -> f64 {
        f64::from(self.config.start_distance_mm.unwrap_or(self.params.d_t))
    }

    /// The robot's position from the latest telemetry, or why there is none.
    fn robot_position(&self) -> Result<Point, Refusal> {
        let pose = self.telemetry.map(|t| t.pose).ok_or_else(|| {
            Refusal::Conflict("the robot has not reported its pose yet; try again".into())
        })?;
        Ok(Point {
            x: f64::from(pose.x),
            y: f64::from(pose.y),
        })
    }

    /// Refuses a start of a held mission unless the robot stands within the start distance of
    /// its first waypoint. Without a mission (or while driving) the robot answers itself.
    fn check_start(&self) -> Result<(), Refusal> {
        let Some(summary) = self.summary.filter(|s| s.mission_id != 0) else {
            return Ok(());
        };
        if matches!(summary.state, MissionState::Running | MissionState::Paused) {
            return Ok(());
        }
        let mission = self.mission().ok_or_else(|| {
            Refusal::Conflict(format!(
                "the robot holds mission {}, whose waypoints this daemon does not have at hand, so it cannot check that the robot is at the first one: upload the mission again",
                MissionId::new(summary.mission_id)
            ))
        })?;
        let robot = self.robot_position()?;
        let first = mission.waypoints.first().copied().unwrap_or(robot);
        let distance_mm = (first.x - robot.x).hypot(first.y - robot.y);
        let limit_mm = self.start_distance_mm();
        if distance_mm > limit_mm {
            return Err(Refusal::TooFar {
                distance_mm: (distance_mm * 10.0).round() / 10.0,
                limit_mm,
            });
        }
        Ok(())
    }

    /// `points` beginning where the robot is: its position prepended as waypoint 0, unless it
    /// already stands within the start distance of the first one (then `points` as given);
    /// and whether it was prepended.
    pub fn begin_at_robot(&self, mut points: Vec<Point>) -> Result<(Vec<Point>, bool), Refusal> {
        let robot = self.robot_position()?;
        let near = points
            .first()
            .is_some_and(|p| (p.x - robot.x).hypot(p.y - robot.y) <= self.start_distance_mm());
        if !near {
            points.insert(0, robot);
        }
        validate_path(&points).map_err(|error| {
            Refusal::Conflict(format!(
                "the mission cannot begin at the robot's position ({:.1}, {:.1}): {error}",
                robot.x, robot.y
            ))
        })?;
        Ok((points, !near))
    }

    /// The mission the robot holds, if this daemon uploaded it and the session has it at hand.
    pub fn mission(&self) -> Option<Arc<StoredMission>> {
        let id = self.summary.filter(|s| s.mission_id != 0)?.mission_id;
        self.known.get(MissionId::new(id)).cloned()
    }

    /// Sequence number of the latest telemetry sample (for viewers: newest wins).
    pub fn pose_seq(&self) -> u64 {
        self.pose_seq
    }
}
