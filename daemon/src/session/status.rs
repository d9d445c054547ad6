//! What a robot session shows the world: its status snapshot and the events it emits, in
//! the JSON shapes of the HTTP and WebSocket API (docs/API.md).

use serde::Serialize;
use waylink_protocol::{FailsafeSetting, LinkCounters, Telemetry};

use super::outcome::CommandResult;
use crate::ids::{Hex, MissionId, RunId};
use crate::runs::RunReport;

/// State of the link to the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkState {
    /// Opening the transport or waiting for the robot's hello.
    Connecting,
    /// Frames flow both ways.
    Connected,
    /// The transport is open but the robot has been silent past the liveness timeout.
    Lost,
    /// The transport failed or the robot is incompatible; see the reason.
    Error,
}

impl LinkState {
    /// The state's name, as the API and the store spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Connecting => "connecting",
            Self::Connected => "connected",
            Self::Lost => "lost",
            Self::Error => "error",
        }
    }
}

/// A stop the robot has not answered yet: sent alone, again and again, until it is answered
/// or the robot's failsafe has certainly stopped it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct StopView {
    /// Command id of the stop.
    pub id: u16,
    /// Transmissions so far.
    pub attempts: u8,
    /// When it was asked for, Unix ms.
    pub since_unix_ms: u64,
    /// When the robot's failsafe has certainly stopped it if the stop never arrives, Unix ms.
    pub failsafe_by_unix_ms: u64,
}

/// The robot's identity, from its hello.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct RobotInfo {
    /// Protocol version the robot speaks.
    pub protocol_version: u8,
    /// Boot id.
    pub boot_id: Hex,
    /// Waypoints a mission may hold.
    pub waypoint_capacity: u16,
    /// The robot's failsafe: its timeout and what it does then.
    pub failsafe: FailsafeSetting,
}

/// The last pose the robot reported.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseView {
    /// Robot clock, ms.
    pub t_ms: u32,
    /// X, mm.
    pub x: f64,
    /// Y, mm.
    pub y: f64,
    /// Heading, rad.
    pub theta: f64,
    /// Commanded linear velocity, mm/s.
    pub v_cmd: f64,
    /// Commanded angular velocity, rad/s.
    pub omega_cmd: f64,
    /// Linear velocity from steps, mm/s.
    pub v_meas: f64,
    /// Angular velocity from steps, rad/s.
    pub omega_meas: f64,
    /// Current target waypoint.
    pub target: u16,
    /// Distance to the line through the previous and current target, mm (if the mission is known).
    pub cross_track_error_mm: Option<f64>,
}

impl PoseView {
    /// The pose of a telemetry frame, with its cross-track error if the mission is known.
    pub fn from_telemetry(t: &Telemetry, cross_track_error_mm: Option<f64>) -> Self {
        Self {
            t_ms: t.time_ms,
            x: f64::from(t.pose.x),
            y: f64::from(t.pose.y),
            theta: f64::from(t.pose.theta),
            v_cmd: f64::from(t.v_cmd),
            omega_cmd: f64::from(t.omega_cmd),
            v_meas: f64::from(t.v_meas),
            omega_meas: f64::from(t.omega_meas),
            target: t.target_index,
            cross_track_error_mm,
        }
    }

    /// Rounded to what the sensors resolve (µm, 10 µrad, µm/s, 100 µrad/s), for the API: the
    /// f32 telemetry values read as short decimals.
    pub fn rounded(self) -> Self {
        let round = |value: f64, scale: f64| (value * scale).round() / scale;
        Self {
            x: round(self.x, 1e3),
            y: round(self.y, 1e3),
            theta: round(self.theta, 1e5),
            v_cmd: round(self.v_cmd, 1e3),
            omega_cmd: round(self.omega_cmd, 1e4),
            v_meas: round(self.v_meas, 1e3),
            omega_meas: round(self.omega_meas, 1e4),
            cross_track_error_mm: self.cross_track_error_mm.map(|e| round(e, 1e3)),
            ..self
        }
    }
}

/// Mission state as the API reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MissionStateView {
    /// No mission on the robot.
    None,
    /// An upload is under way.
    Uploading,
    /// Loaded, not started.
    Ready,
    /// Driving.
    Running,
    /// Paused.
    Paused,
    /// Reached its last waypoint.
    Completed,
    /// Stopped before completion (by a command or the failsafe; see `reason`).
    Aborted,
    /// The last upload failed; the robot keeps its previous mission.
    Failed,
    /// The robot rebooted during the run.
    Interrupted,
    /// The robot stopped itself: no progress toward its target (see `reason`).
    Stalled,
}

/// Where an upload stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UploadState {
    /// Chunks are being sent.
    Uploading,
    /// The robot switched to the new mission.
    Completed,
    /// The upload failed; the robot keeps its previous mission.
    Failed,
}

impl UploadState {
    /// The state's name, as the API and the store spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Uploading => "uploading",
            Self::Completed => "completed",
            Self::Failed => "failed",
        }
    }
}

/// Progress of the latest upload.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UploadView {
    /// Mission id being (or last) uploaded.
    pub mission_id: MissionId,
    /// Where it stands.
    pub state: UploadState,
    /// Waypoints acknowledged.
    pub acked: usize,
    /// Waypoints in the mission.
    pub total: usize,
    /// Time taken, ms, once completed.
    pub elapsed_ms: Option<u64>,
    /// Why it failed.
    pub error: Option<String>,
}

/// The mission part of the status.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissionView {
    /// State.
    pub state: MissionStateView,
    /// Why the mission is in this state, where there is more to say.
    pub reason: Option<String>,
    /// Id of the mission the robot holds, if any.
    pub mission_id: Option<MissionId>,
    /// Waypoints the robot holds.
    pub count: u16,
    /// CRC-32 of the waypoints the robot holds, as the robot reports it.
    pub crc: Option<Hex>,
    /// Current target waypoint while running.
    pub target: Option<u16>,
    /// The latest upload.
    pub upload: Option<UploadView>,
}

/// Link statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct LinkStats {
    /// Frames sent.
    pub frames_out: u64,
    /// Bytes sent.
    pub bytes_out: u64,
    /// Frames received intact.
    pub frames_in: u64,
    /// Bytes received.
    pub bytes_in: u64,
    /// Frames with a bad CRC.
    pub crc_errors: u64,
    /// Other malformed frames (COBS, length, body, version).
    pub other_errors: u64,
    /// Frames missing from the robot's sequence numbers.
    pub lost_frames: u64,
    /// Frames lost in percent of those the robot sent.
    pub loss_percent: f64,
    /// Messages resent (uploads and commands).
    pub retransmissions: u64,
    /// Round-trip time from the latest heartbeat, ms.
    pub rtt_ms: Option<f64>,
    /// Smoothed round-trip time, ms.
    pub srtt_ms: Option<f64>,
    /// Times the link was lost.
    pub link_losses: u64,
    /// Times the transport was (re)opened.
    pub connects: u64,
}

impl LinkStats {
    /// Adds the decoder's counters of the current connection to those of earlier ones.
    pub fn with_counters(mut self, c: &LinkCounters) -> Self {
        self.frames_in += c.frames;
        self.bytes_in += c.bytes;
        self.crc_errors += c.crc_errors;
        self.other_errors +=
            c.cobs_errors + c.too_short + c.oversize + c.version_errors + c.body_errors;
        self.lost_frames += c.lost;
        let sent = self.frames_in + self.lost_frames + self.crc_errors;
        self.loss_percent = if sent == 0 {
            0.0
        } else {
            100.0 * (self.lost_frames + self.crc_errors) as f64 / sent as f64
        };
        self
    }
}

/// A robot's status: `GET /api/robots/{name}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotStatus {
    /// Robot name.
    pub name: String,
    /// Robot address.
    pub address: String,
    /// Link state.
    pub link: LinkState,
    /// Why the link is in that state (errors, losses, version mismatch).
    pub reason: Option<String>,
    /// Robot identity, once it said hello.
    pub robot: Option<RobotInfo>,
    /// Last reported pose.
    pub pose: Option<PoseView>,
    /// Mission.
    pub mission: MissionView,
    /// Id of the run in progress.
    pub run_id: Option<RunId>,
    /// The stop being delivered, while the robot has not answered it.
    pub stop: Option<StopView>,
    /// Controller parameters last set on the robot (the paper's defaults until then).
    pub params: waylink_protocol::ControllerParams,
    /// Link statistics since the daemon started.
    pub stats: LinkStats,
}

/// A mission event's kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MissionEventKind {
    /// The robot switched to an uploaded mission.
    Accepted,
    /// The robot started driving it.
    Started,
    /// A target waypoint was reached.
    WaypointReached,
    /// The last waypoint was reached.
    Completed,
    /// Stopped by a command.
    Aborted,
    /// The robot's failsafe acted: the ground station was silent.
    Failsafe,
    /// The robot made no progress toward its target and stopped.
    Stalled,
}

/// Something that happened, for WebSocket clients.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum SessionEvent {
    /// The link changed state.
    Link {
        /// New state.
        state: LinkState,
        /// Why.
        reason: Option<String>,
    },
    /// The robot said hello; `rebooted` if its boot id changed.
    Robot {
        /// Identity.
        robot: RobotInfo,
        /// True if this is a new boot of a robot seen before.
        rebooted: bool,
    },
    /// A mission event reported by the robot.
    Mission {
        /// What happened.
        event: MissionEventKind,
        /// Mission id.
        mission_id: MissionId,
        /// Waypoint index, for `waypoint_reached`.
        index: Option<u16>,
        /// Details (failsafe: how long the ground was silent, whether the robot stopped).
        detail: Option<String>,
    },
    /// Upload progress.
    Upload(UploadView),
    /// A command ended.
    Command {
        /// Command id (as the robot saw it).
        id: u16,
        /// `start`, `stop`, `pause`, `resume`, `set_pose`, `set_params`,
        /// `set_telemetry_rate` or `clear_mission`.
        command: &'static str,
        /// How it ended.
        result: CommandResult,
        /// Why, unless done (the sentence of the HTTP answer).
        detail: Option<String>,
    },
    /// A run ended.
    Run {
        /// The report.
        report: Box<RunReport>,
    },
}
