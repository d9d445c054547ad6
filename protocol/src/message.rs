//! The messages of the wire protocol: what the ground station sends ([`GroundMessage`]) and
//! what the robot sends ([`RobotMessage`]).
//!
//! Units are fixed for the whole protocol: millimetres, radians, seconds (or milliseconds
//! where a field says so). Angles are positive counter-clockwise. Every enum is encoded by
//! postcard as a varint discriminant (one byte for the first 128 variants) followed by its
//! fields; new variants are only ever appended, so existing discriminants never change.

use serde::{Deserialize, Serialize};

/// Maximum number of waypoints carried by one [`GroundMessage::MissionChunk`].
///
/// 24 points of 8 bytes keep a chunk frame under [`crate::MAX_FRAME_LEN`].
pub const CHUNK_POINTS: usize = 24;

/// A point in the arena plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// X coordinate in mm. Finite; the protocol does not restrict the range further.
    pub x: f32,
    /// Y coordinate in mm. Finite.
    pub y: f32,
}

/// A robot pose: position of the axle midpoint and heading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// X coordinate in mm.
    pub x: f32,
    /// Y coordinate in mm.
    pub y: f32,
    /// Heading in rad, in (−π, π], 0 along +x, positive counter-clockwise.
    pub theta: f32,
}

/// Controller parameters the ground station may change at run time (docs/CONTROL.md, "Parameters").
/// Their defaults and valid ranges are the robot's: the parameter table in `waylink-firmware`
/// (`params::CONTROLLER_PARAMS`, in this field order), served by `GET /api/params`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerParams {
    /// Kanayama gain on the longitudinal error x_e, 1/s.
    pub k1: f32,
    /// Kanayama gain on the lateral error y_e, rad/mm².
    pub k2: f32,
    /// Kanayama gain on the heading error, rad/mm.
    pub k3: f32,
    /// Reference linear velocity v_r, mm/s.
    pub v_r: f32,
    /// Lower linear velocity limit v_min, mm/s.
    pub v_min: f32,
    /// Upper linear velocity limit v_max, mm/s.
    pub v_max: f32,
    /// Lower angular velocity limit ω_min, rad/s.
    pub omega_min: f32,
    /// Upper angular velocity limit ω_max, rad/s.
    pub omega_max: f32,
    /// Waypoint transition distance d_T, mm.
    pub d_t: f32,
    /// Effective track width w_T, mm (new in version 3).
    pub track_width: f32,
    /// Effective diameter of the right wheel, mm (new in version 3).
    pub right_wheel_diameter: f32,
    /// Effective diameter of the left wheel, mm (new in version 3).
    pub left_wheel_diameter: f32,
}

/// What the robot does when the ground station goes silent while it drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailsafeAction {
    /// Stop at once; the mission ends in state `Failsafe`.
    Stop,
    /// Keep driving the mission.
    Continue,
}

/// The robot's failsafe: after how much ground silence it acts while driving, and how.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FailsafeSetting {
    /// Ground silence after which the failsafe acts, ms of link time.
    pub timeout_ms: u32,
    /// What it does then.
    pub action: FailsafeAction,
}

/// State of the robot's mission, as the robot sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum MissionState {
    /// No mission is loaded.
    Empty,
    /// A mission is loaded and has not been started (or was stopped and rewound).
    Ready,
    /// The robot is driving the mission.
    Running,
    /// The mission is paused; the robot stands still and keeps its target.
    Paused,
    /// The last waypoint was reached.
    Completed,
    /// The mission was stopped by a command before completion.
    Aborted,
    /// The robot stopped because the ground station went silent (see [`MissionEvent::Failsafe`]).
    Failsafe,
    /// The robot stopped because it made no progress toward its target (see
    /// [`MissionEvent::Stalled`]).
    Stalled,
}

impl MissionState {
    /// The state's name in snake case (`empty`, `ready`, `running`, ...), as APIs show it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Empty => "empty",
            Self::Ready => "ready",
            Self::Running => "running",
            Self::Paused => "paused",
            Self::Completed => "completed",
            Self::Aborted => "aborted",
            Self::Failsafe => "failsafe",
            Self::Stalled => "stalled",
        }
    }
}

impl core::fmt::Display for MissionState {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What a command asks the robot to do. Every command is acknowledged with a [`RobotMessage::Ack`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Command {
    /// Start (or restart from the first target) the loaded mission. Needs state `Ready`,
    /// `Completed`, `Aborted`, `Failsafe` or `Stalled`.
    Start,
    /// Stop at once and abort the mission. Accepted in every state (idempotent).
    Stop,
    /// Stand still, keeping the current target. Needs state `Running`.
    Pause,
    /// Continue a paused mission. Needs state `Paused`.
    Resume,
    /// Overwrite the robot's dead-reckoned pose. Refused while `Running`, or when a value is
    /// NaN or infinite (`OutOfRange` with the index of the field: 0 x, 1 y, 2 θ).
    SetPose(Pose),
    /// Replace the controller parameters. Refused while `Running`, or when out of range.
    SetParams(ControllerParams),
    /// Set the telemetry rate in Hz, 1 to 200 (200 Hz is once per control period).
    SetTelemetryRate {
        /// Frames per second of robot time.
        hz: u16,
    },
    /// Forget the loaded mission. Refused while `Running` or `Paused`.
    ClearMission,
    /// Report the controller parameters in use: the robot answers `Done` and sends
    /// [`RobotMessage::Params`]. Accepted in every state.
    ReportParams,
}

/// Why the robot refused a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum CommandRefusal {
    /// The command needs a loaded mission and there is none.
    NoMission,
    /// The command is not allowed in the robot's current mission state.
    WrongState(MissionState),
    /// A parameter was outside its valid range; the value is the index of the first bad field
    /// in declaration order of [`ControllerParams`] (or 0 for a single-valued command).
    OutOfRange(u8),
}

impl core::fmt::Display for CommandRefusal {
    /// Why, in words: "no mission is loaded", "not allowed while the mission is running",
    /// "field 3 is out of range".
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NoMission => f.write_str("no mission is loaded"),
            Self::WrongState(state) => write!(f, "not allowed while the mission is {state}"),
            Self::OutOfRange(index) => write!(f, "field {index} is out of range"),
        }
    }
}

/// The robot's answer to a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum AckResult {
    /// The command was carried out (or had already been carried out: commands are idempotent).
    Done,
    /// The command was refused; nothing changed.
    Refused(CommandRefusal),
}

/// Why the robot refused a mission upload.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum MissionRefusal {
    /// More waypoints than the robot can hold.
    OverCapacity {
        /// The robot's waypoint capacity.
        capacity: u16,
    },
    /// A mission needs at least two waypoints (the start and one target).
    TooFew,
    /// The robot is driving a mission; stop it first.
    Busy,
    /// The commit named a mission the robot is not receiving.
    UnknownMission,
    /// The commit came before every waypoint arrived.
    Incomplete {
        /// Index of the first chunk not yet received.
        first_missing_chunk: u16,
    },
    /// Every waypoint arrived but the CRC-32 of the list differs from the announced one.
    CrcMismatch {
        /// CRC-32 computed over the received list.
        actual: u32,
    },
    /// A waypoint was NaN or infinite.
    InvalidPoint {
        /// Index of the waypoint in the mission.
        index: u16,
    },
}

/// Mission events the robot reports as they happen. They are sent once; the mission state in
/// every [`Telemetry`] frame lets the ground recover from a lost event.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum MissionEvent {
    /// A new mission was verified and switched in.
    Accepted {
        /// Mission id.
        mission_id: u32,
        /// Number of waypoints.
        count: u16,
        /// CRC-32 of the waypoint list (see [`crate::mission_crc`]).
        crc: u32,
    },
    /// The mission started driving.
    Started {
        /// Mission id.
        mission_id: u32,
    },
    /// A target waypoint came within d_T.
    WaypointReached {
        /// Mission id.
        mission_id: u32,
        /// Index of the reached waypoint (1 is the first target).
        index: u16,
    },
    /// The last waypoint was reached; the robot has stopped.
    Completed {
        /// Mission id.
        mission_id: u32,
        /// The run's tracking metrics, computed by the robot over every control period.
        metrics: RunMetrics,
    },
    /// The mission was stopped before completion.
    Aborted {
        /// Mission id.
        mission_id: u32,
        /// The run's tracking metrics up to the stop.
        metrics: RunMetrics,
    },
    /// The ground station went silent while the robot was moving.
    Failsafe {
        /// Mission id.
        mission_id: u32,
        /// How long the ground had been silent when the failsafe fired, ms.
        silent_ms: u32,
        /// True if the robot stopped; false if it was configured to carry on.
        stopped: bool,
        /// The run's tracking metrics up to the failsafe.
        metrics: RunMetrics,
    },
    /// The robot came no closer to its target for its stall timeout, so it stopped and ended
    /// the mission (state [`MissionState::Stalled`]).
    Stalled {
        /// Mission id.
        mission_id: u32,
        /// Index of the target it could not reach.
        target: u16,
        /// Distance to that target when it stopped, mm.
        distance_mm: f32,
        /// Robot time without progress, ms.
        stalled_ms: u32,
        /// The run's tracking metrics up to the stall.
        metrics: RunMetrics,
    },
}

/// A run's tracking metrics as the robot computes them: one sample per control period of the
/// run, over the dead-reckoned pose, with the definitions of docs/CONTROL.md ("Metrics").
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RunMetrics {
    /// Control periods sampled.
    pub samples: u32,
    /// Average distance to the line through the previous and the current target, mm.
    pub avg_cross_track_error_mm: f64,
    /// Largest such distance, mm.
    pub max_cross_track_error_mm: f64,
    /// Average |v − v_r| of the command applied in each period, mm/s.
    pub avg_velocity_error_mm_s: f64,
    /// Average |v − v_r| of the velocity measured from each period's steps, mm/s.
    pub avg_measured_velocity_error_mm_s: f64,
}

/// A telemetry sample, sent at the configured rate while the robot is powered.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    /// Robot clock, ms since boot (wraps after 49.7 days).
    pub time_ms: u32,
    /// Dead-reckoned pose.
    pub pose: Pose,
    /// Commanded linear velocity for the current control period, mm/s.
    pub v_cmd: f32,
    /// Commanded angular velocity for the current control period, rad/s.
    pub omega_cmd: f32,
    /// Linear velocity measured from wheel steps over the last control period, mm/s.
    pub v_meas: f32,
    /// Angular velocity measured from wheel steps over the last control period, rad/s.
    pub omega_meas: f32,
    /// Index of the current target waypoint (1 is the first target; 0 without a mission).
    pub target_index: u16,
    /// Id of the loaded mission, 0 if none.
    pub mission_id: u32,
    /// Mission state.
    pub state: MissionState,
    /// Cumulative right-wheel (wheel 1) steps since boot, forward positive.
    pub steps_right: i32,
    /// Cumulative left-wheel (wheel 2) steps since boot, forward positive.
    pub steps_left: i32,
}

/// What the robot holds, as reported in its heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct MissionSummary {
    /// Mission id, 0 if none.
    pub mission_id: u32,
    /// Number of waypoints held.
    pub count: u16,
    /// CRC-32 of the waypoint list held (see [`crate::mission_crc`]).
    pub crc: u32,
    /// Mission state.
    pub state: MissionState,
}

/// Messages from the ground station to the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum GroundMessage {
    /// Opens a session; the robot answers with [`RobotMessage::Hello`].
    Hello {
        /// Ground station's protocol version ([`crate::PROTOCOL_VERSION`]).
        protocol_version: u8,
    },
    /// Sign of life, sent every second; the robot echoes `time_ms` in its heartbeat.
    Heartbeat {
        /// Ground clock, ms (any origin), echoed for round-trip measurement.
        time_ms: u32,
    },
    /// Announces a mission upload.
    MissionBegin {
        /// Mission id chosen by the ground station, never 0.
        mission_id: u32,
        /// Number of waypoints.
        count: u16,
        /// CRC-32 of the whole waypoint list.
        crc: u32,
    },
    /// Carries waypoints `chunk * CHUNK_POINTS ..` of a mission.
    MissionChunk {
        /// Mission id.
        mission_id: u32,
        /// Chunk index.
        chunk: u16,
        /// 1 to [`CHUNK_POINTS`] waypoints (only the last chunk may be shorter).
        points: heapless::Vec<Point, CHUNK_POINTS>,
    },
    /// Asks the robot to verify and switch in the mission.
    MissionCommit {
        /// Mission id.
        mission_id: u32,
    },
    /// Abandons an upload; the robot drops what it staged and keeps its previous mission.
    MissionCancel {
        /// Mission id.
        mission_id: u32,
    },
    /// A command, acknowledged with [`RobotMessage::Ack`] carrying the same id.
    Command {
        /// Command id; a repeated id is a retransmission and is not executed twice.
        id: u16,
        /// What to do.
        command: Command,
    },
}

/// Messages from the robot to the ground station.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum RobotMessage {
    /// Answer to [`GroundMessage::Hello`], also sent unasked at boot and when a new
    /// connection attaches (the emulator's TCP or PTY clients).
    Hello {
        /// Robot's protocol version.
        protocol_version: u8,
        /// Random id drawn at every boot: a new id means the robot rebooted.
        boot_id: u32,
        /// How many waypoints a mission may hold.
        waypoint_capacity: u16,
        /// What the robot holds.
        mission: MissionSummary,
        /// The controller parameters in use.
        params: ControllerParams,
        /// The failsafe setting (new in version 3).
        failsafe: FailsafeSetting,
    },
    /// Answer to every ground heartbeat.
    Heartbeat {
        /// The `time_ms` of the ground heartbeat being answered.
        echo_ms: u32,
        /// Robot clock, ms since boot.
        time_ms: u32,
        /// What the robot holds.
        mission: MissionSummary,
    },
    /// Answer to a [`GroundMessage::Command`].
    Ack {
        /// Id of the command.
        id: u16,
        /// Outcome.
        result: AckResult,
    },
    /// Answer to [`GroundMessage::MissionBegin`].
    MissionBeginAck {
        /// Mission id.
        mission_id: u32,
        /// `None` if the robot is ready for chunks, else why it refuses.
        refusal: Option<MissionRefusal>,
    },
    /// Selective acknowledgement of mission chunks.
    MissionChunkAck {
        /// Mission id.
        mission_id: u32,
        /// Every chunk below this index has arrived.
        next_missing: u16,
        /// Bit i set: chunk `next_missing + 1 + i` has arrived too.
        received: u32,
    },
    /// Answer to [`GroundMessage::MissionCommit`].
    MissionCommitAck {
        /// Mission id.
        mission_id: u32,
        /// `None` if the mission is verified and active, else why not.
        refusal: Option<MissionRefusal>,
    },
    /// A telemetry sample.
    Telemetry(Telemetry),
    /// A mission event.
    Event(MissionEvent),
    /// The controller parameters in use: sent after every accepted `SetParams` and in answer
    /// to `ReportParams`.
    Params(ControllerParams),
}

#[cfg(test)]
mod tests {
    extern crate std;

    use std::string::ToString;

    use super::*;

    #[test]
    fn mission_states_show_in_snake_case() {
        let states = [
            (MissionState::Empty, "empty"),
            (MissionState::Ready, "ready"),
            (MissionState::Running, "running"),
            (MissionState::Paused, "paused"),
            (MissionState::Completed, "completed"),
            (MissionState::Aborted, "aborted"),
            (MissionState::Failsafe, "failsafe"),
            (MissionState::Stalled, "stalled"),
        ];
        for (state, name) in states {
            assert_eq!(state.as_str(), name);
            assert_eq!(state.to_string(), name);
        }
    }

    #[test]
    fn command_refusals_say_why_in_words() {
        assert_eq!(
            CommandRefusal::NoMission.to_string(),
            "no mission is loaded"
        );
        assert_eq!(
            CommandRefusal::WrongState(MissionState::Running).to_string(),
            "not allowed while the mission is running"
        );
        assert_eq!(
            CommandRefusal::OutOfRange(3).to_string(),
            "field 3 is out of range"
        );
    }
}
