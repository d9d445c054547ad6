//! Run recordings in MCAP: pose samples, mission events, command outcomes, link statistics,
//! and the raw link bytes in both directions with their times (a tlog, but in MCAP). Poses use
//! Foxglove's well-known schemas (JSON encoding, metres and quaternions), so Foxglove opens a
//! recording with no setup; scalar series go in plain JSON messages the Plot panel can chart.
//!
//! The writer finishes a chunk every second, so a recording cut short by a crash stays
//! readable up to its last chunk; the run's end finishes and indexes the file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::store::StoredMission;
use mcap::records::MessageHeader;
use serde_json::{Value, json};

/// Topics of a recording.
pub mod topics {
    /// `foxglove.PoseInFrame`: the robot's pose in `map`.
    pub const POSE: &str = "/pose";
    /// `foxglove.FrameTransform`: map → base_link.
    pub const TF: &str = "/tf";
    /// `foxglove.PosesInFrame`: the mission's waypoints, once at the start.
    pub const REFERENCE: &str = "/reference_path";
    /// JSON: the mission exactly as uploaded (`mission_id`, `crc`, `waypoints` in mm), once at
    /// the start, so a replay can score the run.
    pub const MISSION: &str = "/mission";
    /// `foxglove.PosesInFrame`: the driven track, at the end.
    pub const TRACK: &str = "/track";
    /// JSON: cross-track error, commanded and measured velocities, target.
    pub const METRICS: &str = "/metrics";
    /// JSON: mission events and link state changes.
    pub const EVENTS: &str = "/events";
    /// JSON: commands and how they ended.
    pub const COMMANDS: &str = "/commands";
    /// JSON: link statistics, every second.
    pub const LINK: &str = "/link_stats";
    /// Raw bytes received from the robot (schema-less, encoding `waylink-bytes`).
    pub const RX: &str = "/raw/rx";
    /// Raw frames sent to the robot.
    pub const TX: &str = "/raw/tx";
}

const TIME: &str =
    r#"{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}}"#;
const VECTOR: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const QUATERNION: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;

fn pose_schema() -> String {
    format!(
        r#"{{"type":"object","properties":{{"position":{VECTOR},"orientation":{QUATERNION}}}}}"#
    )
}

fn schemas() -> [(&'static str, String); 3] {
    let pose = pose_schema();
    [
        (
            "foxglove.PoseInFrame",
            format!(
                r#"{{"title":"foxglove.PoseInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{pose}}}}}"#
            ),
        ),
        (
            "foxglove.PosesInFrame",
            format!(
                r#"{{"title":"foxglove.PosesInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"poses":{{"type":"array","items":{pose}}}}}}}"#
            ),
        ),
        (
            "foxglove.FrameTransform",
            format!(
                r#"{{"title":"foxglove.FrameTransform","type":"object","properties":{{"timestamp":{TIME},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{VECTOR},"rotation":{QUATERNION}}}}}"#
            ),
        ),
    ]
}

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
#[error("recording {path}: {message}")]
pub struct RecordingError {
    /// The file.
    pub path: PathBuf,
    /// What failed.
    pub message: String,
}

/// An MCAP recording being written.
pub struct Recorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    last_flush_ns: u64,
    track: Vec<[f64; 2]>,
}

fn stamp(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn quaternion(theta: f64) -> Value {
    json!({ "x": 0.0, "y": 0.0, "z": (theta / 2.0).sin(), "w": (theta / 2.0).cos() })
}

fn pose(x_mm: f64, y_mm: f64, theta: f64) -> Value {
    json!({ "position": { "x": x_mm / 1000.0, "y": y_mm / 1000.0, "z": 0.0 }, "orientation": quaternion(theta) })
}

impl Recorder {
    /// Creates `path` for the run of robot `robot` on `mission` starting at `now_ns` (Unix
    /// ns). `hello`, the robot's hello as a wire frame, opens the raw received bytes, so a replay
    /// starts with a handshake.
    pub fn create(
        path: &Path,
        robot: &str,
        mission: &StoredMission,
        hello: Option<&[u8]>,
        now_ns: u64,
    ) -> Result<Self, RecordingError> {
        let fail = |message: String| RecordingError {
            path: path.to_path_buf(),
            message,
        };
        let file = File::create(path).map_err(|e| fail(e.to_string()))?;
        let mut writer =
            mcap::Writer::new(BufWriter::new(file)).map_err(|e| fail(e.to_string()))?;
        let mut schema_ids = BTreeMap::new();
        for (name, schema) in schemas() {
            let id = writer
                .add_schema(name, "jsonschema", schema.as_bytes())
                .map_err(|e| fail(e.to_string()))?;
            schema_ids.insert(name, id);
        }
        let metadata = BTreeMap::from([("robot".to_string(), robot.to_string())]);
        let mut channels = BTreeMap::new();
        let layout: [(&str, Option<&str>, &str); 11] = [
            (topics::MISSION, None, "json"),
            (topics::POSE, Some("foxglove.PoseInFrame"), "json"),
            (topics::TF, Some("foxglove.FrameTransform"), "json"),
            (topics::REFERENCE, Some("foxglove.PosesInFrame"), "json"),
            (topics::TRACK, Some("foxglove.PosesInFrame"), "json"),
            (topics::METRICS, None, "json"),
            (topics::EVENTS, None, "json"),
            (topics::COMMANDS, None, "json"),
            (topics::LINK, None, "json"),
            (topics::RX, None, "waylink-bytes"),
            (topics::TX, None, "waylink-bytes"),
        ];
        for (topic, schema, encoding) in layout {
            let schema_id = schema.map_or(0, |s| schema_ids[s]);
            let id = writer
                .add_channel(schema_id, topic, encoding, &metadata)
                .map_err(|e| fail(e.to_string()))?;
            channels.insert(topic, id);
        }
        let mut recorder = Self {
            path: path.to_path_buf(),
            writer,
            channels,
            sequence: 0,
            last_flush_ns: now_ns,
            track: Vec::new(),
        };
        recorder.json(
            topics::MISSION,
            now_ns,
            &serde_json::to_value(mission).unwrap_or_default(),
        );
        if let Some(hello) = hello {
            recorder.rx(now_ns, hello);
        }
        let poses: Vec<Value> = mission
            .waypoints
            .iter()
            .map(|p| pose(p.x, p.y, 0.0))
            .collect();
        recorder.json(
            topics::REFERENCE,
            now_ns,
            &json!({ "timestamp": stamp(now_ns), "frame_id": "map", "poses": poses }),
        );
        Ok(recorder)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn write(&mut self, topic: &str, now_ns: u64, data: &[u8]) {
        let Some(&channel_id) = self.channels.get(topic) else {
            return;
        };
        self.sequence += 1;
        let header = MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: now_ns,
            publish_time: now_ns,
        };
        let result = self
            .writer
            .write_to_known_channel(&header, data)
            .and_then(|()| {
                if now_ns.saturating_sub(self.last_flush_ns) >= 1_000_000_000 {
                    self.last_flush_ns = now_ns;
                    self.writer.flush()
                } else {
                    Ok(())
                }
            });
        if let Err(error) = result {
            tracing::error!(path = %self.path.display(), %error, "recording write failed");
        }
    }

    fn json(&mut self, topic: &str, now_ns: u64, value: &Value) {
        self.write(topic, now_ns, value.to_string().as_bytes());
    }

    /// Records a pose sample with its metrics.
    #[allow(clippy::too_many_arguments)]
    pub fn pose(
        &mut self,
        now_ns: u64,
        x: f64,
        y: f64,
        theta: f64,
        v_cmd: f64,
        v_meas: f64,
        omega_cmd: f64,
        omega_meas: f64,
        target: u16,
        cross_track_error_mm: Option<f64>,
    ) {
        let t = stamp(now_ns);
        self.json(
            topics::POSE,
            now_ns,
            &json!({ "timestamp": t, "frame_id": "map", "pose": pose(x, y, theta) }),
        );
        self.json(
            topics::TF,
            now_ns,
            &json!({ "timestamp": t, "parent_frame_id": "map", "child_frame_id": "base_link",
                     "translation": { "x": x / 1000.0, "y": y / 1000.0, "z": 0.0 }, "rotation": quaternion(theta) }),
        );
        self.json(
            topics::METRICS,
            now_ns,
            &json!({ "cross_track_error_mm": cross_track_error_mm, "v_cmd": v_cmd, "v_meas": v_meas,
                     "omega_cmd": omega_cmd, "omega_meas": omega_meas, "target": target, "x_mm": x, "y_mm": y }),
        );
        self.track.push([x, y]);
    }

    /// Records an event (mission or link).
    pub fn event(&mut self, now_ns: u64, event: &Value) {
        self.json(topics::EVENTS, now_ns, event);
    }

    /// Records a command outcome.
    pub fn command(&mut self, now_ns: u64, command: &Value) {
        self.json(topics::COMMANDS, now_ns, command);
    }

    /// Records link statistics.
    pub fn link_stats(&mut self, now_ns: u64, stats: &Value) {
        self.json(topics::LINK, now_ns, stats);
    }

    /// Records bytes received from the robot.
    pub fn rx(&mut self, now_ns: u64, bytes: &[u8]) {
        self.write(topics::RX, now_ns, bytes);
    }

    /// Records a frame sent to the robot.
    pub fn tx(&mut self, now_ns: u64, bytes: &[u8]) {
        self.write(topics::TX, now_ns, bytes);
    }

    /// Writes the driven track, then finishes and indexes the file.
    pub fn finish(mut self, now_ns: u64) -> Result<PathBuf, RecordingError> {
        let poses: Vec<Value> = self.track.iter().map(|p| pose(p[0], p[1], 0.0)).collect();
        let track = json!({ "timestamp": stamp(now_ns), "frame_id": "map", "poses": poses });
        self.json(topics::TRACK, now_ns, &track);
        self.writer.finish().map_err(|e| RecordingError {
            path: self.path.clone(),
            message: e.to_string(),
        })?;
        Ok(self.path)
    }
}

/// What a replay needs from a recording: the mission and the received bytes with their times.
pub struct Replay {
    /// The mission the run drove.
    pub mission: Option<StoredMission>,
    /// Received bytes, with their log times in ns.
    pub rx: Vec<(u64, Vec<u8>)>,
}

/// Reads a recording for replay (a recording cut short is read up to its last chunk).
pub fn read_replay(path: &Path) -> Result<Replay, RecordingError> {
    let fail = |message: String| RecordingError {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    let stream = mcap::MessageStream::new_with_options(
        &bytes,
        enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic),
    )
    .map_err(|e| fail(e.to_string()))?;
    let mut replay = Replay {
        mission: None,
        rx: Vec::new(),
    };
    for message in stream {
        let Ok(message) = message else { break };
        match message.channel.topic.as_str() {
            topics::MISSION => replay.mission = serde_json::from_slice(&message.data).ok(),
            topics::RX => replay
                .rx
                .push((message.log_time, message.data.into_owned())),
            _ => {}
        }
    }
    if replay.rx.is_empty() {
        return Err(fail("no received bytes to replay".into()));
    }
    Ok(replay)
}
