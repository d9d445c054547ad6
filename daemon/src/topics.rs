//! The channels Waylink publishes for Foxglove, in run recordings and live: topic names, the
//! Foxglove well-known schemas they use (JSON encoding, metres and quaternions) and the JSON of
//! each message. Scalar series go in plain JSON messages the Plot panel can chart.
//!
//! A recording holds one robot, so its topics are the bare names below and the robot's frame is
//! `base_link`; the live server carries every robot, so it puts `/{robot}` in front of each topic
//! and names the frame `{robot}/base_link`. The messages are the same.

use base64::Engine;
use base64::engine::general_purpose::STANDARD as BASE64;
use serde_json::{Value, json};

use crate::session::status::PoseView;

/// `foxglove.PoseInFrame`: the robot's pose in `map`.
pub const POSE: &str = "/pose";
/// `foxglove.FrameTransform`: map → the robot's frame.
pub const TF: &str = "/tf";
/// `foxglove.PosesInFrame`: the mission's waypoints (recordings: once at the start; live:
/// every second, so a panel opened late shows it too).
pub const REFERENCE: &str = "/reference_path";
/// JSON: the mission exactly as uploaded (`mission_id`, `crc`, `waypoints` in mm), once at the
/// start of a recording, so a replay can score the run.
pub const MISSION: &str = "/mission";
/// `foxglove.PosesInFrame`: the driven track (recordings: at the end; live: every second, the
/// current or last run's, a pose every 100 ms).
pub const TRACK: &str = "/track";
/// JSON: robot time, cross-track error, commanded and measured velocities, target, position.
pub const METRICS: &str = "/metrics";
/// JSON: the session's events (docs/API.md, the WebSocket's `link`, `robot`, `mission`,
/// `upload`, `command` and `run` messages).
pub const EVENTS: &str = "/events";
/// JSON: link statistics, every second.
pub const LINK: &str = "/link_stats";
/// `waylink.RawBytes`: bytes received from the robot, as they came.
pub const RX: &str = "/raw/rx";
/// `waylink.RawBytes`: a frame sent to the robot.
pub const TX: &str = "/raw/tx";

/// The frame every pose is given in.
pub const MAP_FRAME: &str = "map";

/// A channel: topic, schema (by name, if any) and message encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Channel {
    /// Topic.
    pub topic: &'static str,
    /// Foxglove schema name, for the channels that have one.
    pub schema: Option<&'static str>,
    /// Message encoding: `json`.
    pub encoding: &'static str,
}

const fn channel(
    topic: &'static str,
    schema: Option<&'static str>,
    encoding: &'static str,
) -> Channel {
    Channel {
        topic,
        schema,
        encoding,
    }
}

const POSE_IN_FRAME: &str = "foxglove.PoseInFrame";
const POSES_IN_FRAME: &str = "foxglove.PosesInFrame";
const FRAME_TRANSFORM: &str = "foxglove.FrameTransform";
/// Link bytes in JSON: `{"timestamp": …, "data": BASE64}`, the way Foxglove's JSON schemas
/// carry a `bytes` field.
const RAW_BYTES: &str = "waylink.RawBytes";
/// The message encoding of raw link bytes in recordings made before they were JSON.
pub const LEGACY_RAW_ENCODING: &str = "waylink-bytes";

/// The channels published live.
pub const LIVE: [Channel; 7] = [
    channel(POSE, Some(POSE_IN_FRAME), "json"),
    channel(TF, Some(FRAME_TRANSFORM), "json"),
    channel(REFERENCE, Some(POSES_IN_FRAME), "json"),
    channel(TRACK, Some(POSES_IN_FRAME), "json"),
    channel(METRICS, None, "json"),
    channel(EVENTS, None, "json"),
    channel(LINK, None, "json"),
];

/// The channels of a recording: the live ones, then what only a recording holds.
pub const RECORDED: [Channel; 10] = [
    LIVE[0],
    LIVE[1],
    LIVE[2],
    LIVE[3],
    LIVE[4],
    LIVE[5],
    LIVE[6],
    channel(MISSION, None, "json"),
    channel(RX, Some(RAW_BYTES), "json"),
    channel(TX, Some(RAW_BYTES), "json"),
];

const TIME: &str =
    r#"{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}}"#;
const VECTOR: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const QUATERNION: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;

/// The JSON Schema of a schema this module uses, by name (`None` for other names).
pub fn json_schema(name: &str) -> Option<String> {
    let pose = format!(
        r#"{{"type":"object","properties":{{"position":{VECTOR},"orientation":{QUATERNION}}}}}"#
    );
    let properties = match name {
        POSE_IN_FRAME => format!(r#""frame_id":{{"type":"string"}},"pose":{pose}"#),
        POSES_IN_FRAME => {
            format!(r#""frame_id":{{"type":"string"}},"poses":{{"type":"array","items":{pose}}}"#)
        }
        FRAME_TRANSFORM => format!(
            r#""parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{VECTOR},"rotation":{QUATERNION}"#
        ),
        RAW_BYTES => r#""data":{"type":"string","contentEncoding":"base64"}"#.to_string(),
        _ => return None,
    };
    Some(format!(
        r#"{{"title":"{name}","type":"object","properties":{{"timestamp":{TIME},{properties}}}}}"#
    ))
}

/// The `waylink.RawBytes` message of `bytes` at `ns` (Unix ns).
pub fn raw_message(ns: u64, bytes: &[u8]) -> Vec<u8> {
    json!({ "timestamp": stamp(ns), "data": BASE64.encode(bytes) })
        .to_string()
        .into_bytes()
}

/// The bytes of a `waylink.RawBytes` message, or of a message in [`LEGACY_RAW_ENCODING`]
/// (the bytes themselves); `None` if it is neither.
pub fn raw_bytes(encoding: &str, message: &[u8]) -> Option<Vec<u8>> {
    if encoding == LEGACY_RAW_ENCODING {
        return Some(message.to_vec());
    }
    let value: Value = serde_json::from_slice(message).ok()?;
    BASE64.decode(value["data"].as_str()?).ok()
}

/// A Foxglove timestamp from Unix ns.
pub fn stamp(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn quaternion(theta: f64) -> Value {
    json!({ "x": 0.0, "y": 0.0, "z": (theta / 2.0).sin(), "w": (theta / 2.0).cos() })
}

fn pose(x_mm: f64, y_mm: f64, theta: f64) -> Value {
    json!({ "position": { "x": x_mm / 1000.0, "y": y_mm / 1000.0, "z": 0.0 }, "orientation": quaternion(theta) })
}

/// The messages of one pose sample at `ns` (Unix ns): [`POSE`], [`TF`] (map → `child_frame`)
/// and [`METRICS`].
pub fn pose_messages(ns: u64, child_frame: &str, p: &PoseView) -> [(&'static str, Value); 3] {
    let t = stamp(ns);
    [
        (
            POSE,
            json!({ "timestamp": t, "frame_id": MAP_FRAME, "pose": pose(p.x, p.y, p.theta) }),
        ),
        (
            TF,
            json!({ "timestamp": t, "parent_frame_id": MAP_FRAME, "child_frame_id": child_frame,
                    "translation": { "x": p.x / 1000.0, "y": p.y / 1000.0, "z": 0.0 }, "rotation": quaternion(p.theta) }),
        ),
        (
            METRICS,
            json!({ "t_ms": p.t_ms, "cross_track_error_mm": p.cross_track_error_mm, "v_cmd": p.v_cmd, "v_meas": p.v_meas,
                    "omega_cmd": p.omega_cmd, "omega_meas": p.omega_meas, "target": p.target, "x_mm": p.x, "y_mm": p.y }),
        ),
    ]
}

/// A `foxglove.PosesInFrame` of points in mm (a reference path or a track) at `ns`.
pub fn path(ns: u64, points: impl IntoIterator<Item = (f64, f64)>) -> Value {
    let poses: Vec<Value> = points.into_iter().map(|(x, y)| pose(x, y, 0.0)).collect();
    json!({ "timestamp": stamp(ns), "frame_id": MAP_FRAME, "poses": poses })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_named_by_a_channel_is_valid_json_with_its_title() {
        for channel in RECORDED {
            if let Some(name) = channel.schema {
                let schema: Value = serde_json::from_str(&json_schema(name).unwrap()).unwrap();
                assert_eq!(schema["title"], name);
                assert_eq!(schema["properties"]["timestamp"]["type"], "object");
            }
        }
        assert_eq!(json_schema("foxglove.Nothing"), None);
    }

    #[test]
    fn raw_bytes_are_base64_in_json_and_read_back_in_either_encoding() {
        let bytes = [0u8, 0xff, 0x10, b'w'];
        let message = raw_message(1_500_000_000, &bytes);
        let value: Value = serde_json::from_slice(&message).unwrap();
        assert_eq!(value["data"], "AP8Qdw==");
        assert_eq!(value["timestamp"], json!({"sec": 1, "nsec": 500_000_000}));
        assert_eq!(raw_bytes("json", &message).unwrap(), bytes);
        assert_eq!(raw_bytes(LEGACY_RAW_ENCODING, &bytes).unwrap(), bytes);
        assert_eq!(raw_bytes("json", b"{}"), None);
        let schema: Value = serde_json::from_str(&json_schema(RAW_BYTES).unwrap()).unwrap();
        assert_eq!(schema["properties"]["data"]["contentEncoding"], "base64");
    }

    #[test]
    fn a_pose_is_in_metres_with_a_yaw_quaternion() {
        let p = PoseView {
            t_ms: 0,
            x: 250.0,
            y: -500.0,
            theta: std::f64::consts::FRAC_PI_2,
            v_cmd: 30.0,
            omega_cmd: 0.1,
            v_meas: 29.0,
            omega_meas: 0.09,
            target: 2,
            cross_track_error_mm: Some(1.5),
        };
        let [(pose_topic, pose), (tf_topic, tf), (metrics_topic, metrics)] =
            pose_messages(1_500_000_000, "emu/base_link", &p);
        assert_eq!((pose_topic, tf_topic, metrics_topic), (POSE, TF, METRICS));
        assert_eq!(pose["timestamp"], json!({ "sec": 1, "nsec": 500_000_000 }));
        assert_eq!(
            pose["pose"]["position"],
            json!({ "x": 0.25, "y": -0.5, "z": 0.0 })
        );
        let w = pose["pose"]["orientation"]["w"].as_f64().unwrap();
        let z = pose["pose"]["orientation"]["z"].as_f64().unwrap();
        assert!((w - z).abs() < 1e-12 && (w - 0.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(tf["child_frame_id"], "emu/base_link");
        assert_eq!(tf["parent_frame_id"], MAP_FRAME);
        assert_eq!(metrics["cross_track_error_mm"], 1.5);
        assert_eq!(metrics["target"], 2);
        assert_eq!(metrics["t_ms"], 0);
    }
}
